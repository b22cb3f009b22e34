"""`--robot ros2:`: the head yaw out to a ROS 2 robot over DDS.

* `type=joint_angles` (default): naoqi_bridge_msgs/JointAnglesWithSpeed on `/joint_angles`, what
  naoqi_driver (ROS 2) takes: joint_names [HeadYaw], joint_angles [rad], speed = fraction of the
  joint's maximum speed (the NAO path's fractionMaxSpeed), relative 0.
* `type=joint_state,topic=...`: sensor_msgs/JointState (name, position [rad], velocity [rad/s]) on a
  position controller's command topic.
* `type=joint_trajectory` (default topic `/head_controller/joint_trajectory`): trajectory_msgs/
  JointTrajectory for a ros2_control joint_trajectory_controller: one point, positions [rad], reached
  `time_from_start` = one loop period after it arrives (a zero header stamp: start now), so that each
  command replaces the one before.
* `type=float64_array,topic=...`: std_msgs/Float64MultiArray (data [rad]) for a
  forward_command_controller (its `~/commands`, e.g. `/head_controller/commands`).

With a model that attends (the pointer), whom the head is turned to goes out as hri_msgs/Gaze on `gaze=`
(`/humans/interactions/gazing`; `none` for none) each step it looks at a person: sender empty (REP-155:
the robot), receiver the person's ROS4HRI id (the body's, where no person manager links one).

The candidates go out for RViz as visualization_msgs/MarkerArray on `markers=` (`/gazemimic/markers`,
in `marker_frame=`, `base_link`; `none` for none) each step the model decides: one arrow per entity of
the room toward its direction, as long as 0.3 m + its attention, red for the attended one and grey for
the others, each with a label (the entity, its sensor id, its attention); they last 0.5 s, so that
one no longer sent goes.

Once a second the loop's state goes out as diagnostic_msgs/DiagnosticArray on `diagnostics=`
(`/diagnostics`; `none` for none), as `gazemimic: robot loop`: OK while it decides (or fills its
window), WARN while perception is stale (hold, ease, waiting), with the state, perception age, steps
skipped and whether a subscriber takes the head commands.

An endpoint of another type on the same topic (a Float64MultiArray controller under a JointState
command) never receives a message, and DDS says nothing about it: one warning names both types.

The clamp +-min(max_yaw_deg, limit=): NAO's 119.5 deg for its HeadYaw (type=joint_angles, as `nao://`),
the joint's own range for another robot (NAO's HeadYaw sign: + = left); the loop's
`HeadSmoother` rate limits and smooths every command before it gets here, for every robot. Writes
never block (reliable, keep last 10). `connected` is whether a subscriber matches; when one appears
and `state=` (/joint_states) reports the joint, the loop continues from where the head is. On close:
the head back ahead, rate limited (a ramp at 20 Hz no faster than max_speed_deg_s), last command 0.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from gazemimic.config import RuntimeParams
from gazemimic.runtime.robots import DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
from gazemimic.runtime.ros2 import dds
from gazemimic.runtime.ros2.spec import RobotSpec
from gazemimic.runtime.ros2.types import (
    ColorRGBA,
    DiagnosticArray,
    DiagnosticStatus,
    Duration,
    Float64MultiArray,
    Gaze,
    Header,
    JointAnglesWithSpeed,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    KeyValue,
    Marker,
    MarkerArray,
    Point,
    Pose,
    Quaternion,
    Vector3,
    ros_type_name,
    stamp,
)
from gazemimic.runtime.smoothing import clamp, robot_to_viewer_deg, viewer_to_robot_rad

log = logging.getLogger("gazemimic.robot")

MESSAGE: dict[str, type[IdlStruct]] = {
    "joint_angles": JointAnglesWithSpeed,
    "joint_state": JointState,
    "joint_trajectory": JointTrajectory,
    "float64_array": Float64MultiArray,
}
OK, WARN = 0, 1  # diagnostic_msgs/DiagnosticStatus levels
STALE_STATES = ("hold", "ease", "waiting")
TYPE_OF = {kind.__idl_typename__: name for name, kind in MESSAGE.items()}  # DDS type name -> type=
CLOSE_RATE_HZ = 20.0
ACK_TIMEOUT_S = 1.0
STATE_MAX_AGE_S = 1.0


MARKER_LIFETIME = Duration(0, 500_000_000)
ATTENDED, OTHER = ColorRGBA(0.9, 0.1, 0.1, 1.0), ColorRGBA(0.6, 0.6, 0.6, 0.8)


def candidate_markers(
    candidates: Sequence[tuple[str, float, float]], attended: str | None, who: str | None, frame: str
) -> list[Marker]:
    """An arrow and a label per candidate with a known direction (REP-103 frame: x ahead, y left; our
    azimuth is + to the right), ids stable by the candidate's place in the list."""
    out = []
    header = Header(stamp(time.time()), frame)
    for i, (name, score, direction) in enumerate(candidates):
        if not math.isfinite(direction) or not math.isfinite(score):
            continue
        yaw = -math.radians(direction)
        length = 0.3 + max(0.0, min(score, 1.0))
        colour = ATTENDED if name == attended else OTHER
        turn = Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        arrow = Marker(header, "gazemimic", 2 * i, 0, 0, Pose(Point(), turn), Vector3(length, 0.04, 0.04), colour)
        arrow.lifetime = MARKER_LIFETIME
        tip = Point(length * math.cos(yaw), length * math.sin(yaw), 0.15)
        label = f"{name}{f' ({who})' if name == attended and who else ''} {score:.2f}"
        text = Marker(header, "gazemimic", 2 * i + 1, 9, 0, Pose(tip, Quaternion()), Vector3(0.0, 0.0, 0.1), colour)
        text.lifetime, text.text = MARKER_LIFETIME, label
        out += [arrow, text]
    return out


class Ros2Robot:
    name = "ros2"

    def __init__(self, spec: RobotSpec, params: RuntimeParams | None = None, *, max_speed_deg_s: float | None = None):
        self.spec = spec
        self.p = params or RuntimeParams()
        self.max_speed_rad = math.radians(max_speed_deg_s or self.p.max_speed_deg_s)
        self.yaw_limit_deg = spec.limit_deg  # the loop's smoother keeps within it too
        self.limit_rad = math.radians(min(self.p.max_yaw_deg, spec.limit_deg))
        self.joint_speed_rad = DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
        self.kind = MESSAGE[spec.type]
        self.dp = dds.acquire(spec.domain, spec.config)
        self._closed = False
        self.topic: Topic = Topic(self.dp, dds.ros_topic(spec.topic), self.kind)
        self.writer = DataWriter(self.dp, self.topic, qos=dds.writer_qos())
        self.gaze_writer: DataWriter | None = None
        if spec.gaze:
            self.gaze_topic: Topic = Topic(self.dp, dds.ros_topic(spec.gaze), Gaze)
            self.gaze_writer = DataWriter(self.dp, self.gaze_topic, qos=dds.writer_qos())
        self.gazes = 0
        self.marker_writer: DataWriter | None = None
        if spec.markers:
            self.marker_topic: Topic = Topic(self.dp, dds.ros_topic(spec.markers), MarkerArray)
            self.marker_writer = DataWriter(self.dp, self.marker_topic, qos=dds.writer_qos())
        self.diag_writer: DataWriter | None = None
        if spec.diagnostics:
            self.diag_topic: Topic = Topic(self.dp, dds.ros_topic(spec.diagnostics), DiagnosticArray)
            self.diag_writer = DataWriter(self.dp, self.diag_topic, qos=dds.writer_qos())
        self.state_reader = None
        if spec.state:
            self.state_topic = Topic(self.dp, dds.ros_topic(spec.state), JointState)
            self.state_reader = DataReader(self.dp, self.state_topic, qos=dds.reader_qos(5))
        # the graph's endpoints (DDS discovery), for a subscriber or publisher of another type on our topic
        builtins = (BuiltinTopicDcpsSubscription, BuiltinTopicDcpsPublication)
        self._endpoints = [BuiltinDataReader(self.dp, builtin) for builtin in builtins]
        self._warned_types: set[str] = set()
        self._last_sent: float | None = None
        self._matched = 0
        self._head: tuple[float, float] | None = None  # (received, rad) from state=
        self._resync: float | None = None
        self.sent = 0
        self.connected = False
        self.connections = 0

    def start(self) -> None:
        pass

    def _message(self, rad: float, speed_rad_s: float, period_s: float):
        if self.kind is Float64MultiArray:
            return Float64MultiArray(data=[rad])
        if self.kind is JointTrajectory:  # stamp 0: the controller starts it on arrival
            reach = max(period_s, 0.01)
            sec = int(reach)
            point = JointTrajectoryPoint(positions=[rad], time_from_start=Duration(sec, int((reach - sec) * 1e9)))
            return JointTrajectory(Header(), [self.spec.joint], [point])
        header = Header(stamp(time.time()), "")
        if self.kind is JointAnglesWithSpeed:
            fraction = max(0.01, min(1.0, speed_rad_s / self.joint_speed_rad))
            return JointAnglesWithSpeed(header, [self.spec.joint], [rad], fraction, 0)
        return JointState(header, [self.spec.joint], [rad], [speed_rad_s], [])

    def _publish(self, rad: float, speed_rad_s: float, period_s: float = 1.0 / CLOSE_RATE_HZ) -> None:
        self.writer.write(self._message(rad, speed_rad_s, period_s))
        self._last_sent = rad
        self.sent += 1

    def _check_types(self) -> None:
        """One warning per other type found on our topic: its endpoints and ours never match."""
        ours, name = self.kind.__idl_typename__, dds.ros_topic(self.spec.topic)
        for reader in self._endpoints:
            for ep in reader.take(N=64):
                theirs = getattr(ep, "type_name", None)
                if getattr(ep, "topic_name", None) != name or not theirs or theirs == ours:
                    continue
                if theirs not in self._warned_types:
                    self._warned_types.add(theirs)
                    log.warning(
                        "ros2: %s has an endpoint of type %s, this robot publishes %s there: none of its "
                        "commands reach it (type=%s publishes that type)",
                        self.spec.topic,
                        ros_type_name(theirs),
                        ros_type_name(ours),
                        TYPE_OF.get(theirs, "?"),
                    )

    def _poll_links(self) -> None:
        self._check_types()
        matched = self.writer.get_publication_matched_status().current_count
        if matched and not self._matched:
            self.connections += 1
            log.info("ros2: %s on %s has a subscriber", self.kind.__name__, self.spec.topic)
            if self._head is not None and time.monotonic() - self._head[0] <= STATE_MAX_AGE_S:
                self._resync = robot_to_viewer_deg(self._head[1])
        elif self._matched and not matched:
            log.warning("ros2: no subscriber on %s any more", self.spec.topic)
        self._matched = matched
        self.connected = matched > 0
        if self.state_reader is not None:
            for msg in self.state_reader.take(N=5):
                if not isinstance(msg, JointState):
                    continue
                try:
                    k = list(msg.name).index(self.spec.joint)
                    rad = float(msg.position[k])
                except (ValueError, IndexError):
                    continue
                if math.isfinite(rad):
                    self._head = (time.monotonic(), rad)

    def command(self, yaw_deg: float, t: float, period_s: float) -> None:
        rad = clamp(viewer_to_robot_rad(yaw_deg), self.limit_rad)
        self._poll_links()
        prev = rad if self._last_sent is None else self._last_sent
        # fast enough to cover this step within one period, never faster than the speed limit
        speed = min(self.max_speed_rad, 1.2 * abs(rad - prev) / max(period_s, 1e-3))
        self._publish(rad, max(speed, 0.01 * self.joint_speed_rad), period_s)

    def look_at(self, entity: str | None, who: str | None, candidates: Sequence[tuple[str, float, float]] = ()) -> None:
        """The loop's attended entity this step, its sensor id (a person with an id is a Gaze message) and
        every candidate (name, attention, direction deg; the markers)."""
        header = Header(stamp(time.time()), "")
        if self.gaze_writer is not None and who:
            self.gaze_writer.write(Gaze(header, "", who))
            self.gazes += 1
        if self.marker_writer is not None and candidates:
            self.marker_writer.write(MarkerArray(candidate_markers(candidates, entity, who, self.spec.marker_frame)))

    def report(self, status: dict) -> None:
        """The loop's status (its status file's content) as one DiagnosticStatus."""
        if self.diag_writer is None:
            return
        state, age = str(status.get("state", "")), status.get("perception_age_s")
        stale = state in STALE_STATES
        message = f"perception stale ({'never seen' if age is None else f'{age:.1f} s'}): {state}" if stale else state
        values = [
            KeyValue("state", state),
            KeyValue("perception_age_s", "" if age is None else f"{age:.3f}"),
            KeyValue("skipped_steps", str(status.get("skipped", 0))),
            KeyValue("head_subscribed", str(bool(self.connected)).lower()),
            KeyValue("commands_sent", str(self.sent)),
        ]
        level = WARN if stale else OK
        item = DiagnosticStatus(level, "gazemimic: robot loop", message, "gazemimic", values)
        self.diag_writer.write(DiagnosticArray(Header(stamp(time.time()), ""), [item]))

    def take_resync(self) -> float | None:
        yaw, self._resync = self._resync, None
        if yaw is not None:
            self._last_sent = viewer_to_robot_rad(yaw)
        return yaw

    def stats(self) -> dict:
        return {
            "sent": self.sent,
            "connected": self.connected,
            "connections": self.connections,
            "topic": self.spec.topic,
            "type": self.kind.__name__,
            "other_types_on_topic": sorted(ros_type_name(t) for t in self._warned_types),
            "gazes": self.gazes,
        }

    def close(self) -> None:
        """The head back ahead: rate limited steps to 0, then 0 (delivered, or 1 s given to it)."""
        if self._closed:
            return
        self._closed = True
        try:
            rad = self._last_sent or 0.0
            step = self.max_speed_rad / CLOSE_RATE_HZ
            while abs(rad) > step:
                rad -= math.copysign(step, rad)
                self._publish(rad, self.max_speed_rad)
                time.sleep(1.0 / CLOSE_RATE_HZ)
            self._publish(0.0, self.max_speed_rad)
            try:
                self.writer.wait_for_acks(dds.duration(seconds=ACK_TIMEOUT_S))
            except Exception:  # noqa: BLE001 - no reliable subscriber: nothing to wait for
                pass
            log.info("ros2: head ahead (%s on %s)", self.kind.__name__, self.spec.topic)
        except Exception as exc:  # noqa: BLE001
            log.error("ros2: could not return the head ahead: %s", exc)
        finally:
            for name in (
                "writer",
                "state_reader",
                "topic",
                "state_topic",
                "_endpoints",
                "gaze_writer",
                "gaze_topic",
                "diag_writer",
                "diag_topic",
                "marker_writer",
                "marker_topic",
            ):
                self.__dict__.pop(name, None)
            dds.release(self.spec.domain)
