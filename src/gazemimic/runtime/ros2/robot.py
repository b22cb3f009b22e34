"""`--robot ros2:`: the head (pan, and tilt with pitch_joint=) out to a ROS 2 robot, over an rclpy node or
bare Cyclone DDS (`transport.py`). Inactive (the node's lifecycle), it sends nothing.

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

With `pitch_joint=` (NAO: HeadPitch) each command names both joints, pan first (joint_names and
positions [pan, tilt]; Float64MultiArray data [pan, tilt], the controller's joints in that order), and
the head tilts to the attended entity's height (+ = down, as NAO's HeadPitch), within +-min(max_pitch_deg,
pitch_limit=).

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
from typing import Any

from gazemimic.config import RuntimeParams
from gazemimic.errors import GazemimicError
from gazemimic.runtime.robots import DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
from gazemimic.runtime.ros2 import transport
from gazemimic.runtime.ros2.spec import ROBOT_LIVE, RobotSpec, robot_items, with_items
from gazemimic.runtime.smoothing import clamp, robot_to_viewer_deg, viewer_to_robot_rad

log = logging.getLogger("gazemimic.robot")

MESSAGE = {  # type= -> the message's ROS name
    "joint_angles": "JointAnglesWithSpeed",
    "joint_state": "JointState",
    "joint_trajectory": "JointTrajectory",
    "float64_array": "Float64MultiArray",
}
TYPE_OF = {  # a ROS type on the graph -> the type= that publishes it
    "naoqi_bridge_msgs/msg/JointAnglesWithSpeed": "joint_angles",
    "sensor_msgs/msg/JointState": "joint_state",
    "trajectory_msgs/msg/JointTrajectory": "joint_trajectory",
    "std_msgs/msg/Float64MultiArray": "float64_array",
}
OK, WARN = 0, 1  # diagnostic_msgs/DiagnosticStatus levels
STALE_STATES = ("hold", "ease", "waiting")
CLOSE_RATE_HZ = 20.0
ACK_TIMEOUT_S = 1.0
STATE_MAX_AGE_S = 1.0
TYPES_CHECK_S = 1.0  # how often the graph is asked for other types on the command topic
MARKER_LIFETIME_S = 0.5


def stamp(m: Any, wall_s: float):
    """A builtin_interfaces/Time of the wall clock (ROS time)."""
    sec = int(wall_s)
    return m.Time(sec=sec, nanosec=int((wall_s - sec) * 1e9))


def duration(m: Any, s: float):
    sec = int(s)
    return m.Duration(sec=sec, nanosec=int((s - sec) * 1e9))


def candidate_markers(
    m: Any,
    candidates: Sequence[tuple[str, float, float]],
    attended: str | None,
    who: str | None,
    frame: str,
    now: float | None = None,
) -> list:
    """An arrow and a label per candidate with a known direction (REP-103 frame: x ahead, y left; our
    azimuth is + to the right), ids stable by the candidate's place in the list; `m` the transport's
    message classes."""
    out = []
    header = m.Header(stamp=stamp(m, time.time() if now is None else now), frame_id=frame)
    lifetime = duration(m, MARKER_LIFETIME_S)
    attended_colour = m.ColorRGBA(r=0.9, g=0.1, b=0.1, a=1.0)
    other_colour = m.ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.8)
    for i, (name, score, direction) in enumerate(candidates):
        if not math.isfinite(direction) or not math.isfinite(score):
            continue
        yaw = -math.radians(direction)
        length = 0.3 + max(0.0, min(float(score), 1.0))
        colour = attended_colour if name == attended else other_colour
        turn = m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        arrow = m.Marker(
            header=header,
            ns="gazemimic",
            id=2 * i,
            type=0,  # ARROW
            action=0,  # ADD
            pose=m.Pose(position=m.Point(), orientation=turn),
            scale=m.Vector3(x=length, y=0.04, z=0.04),
            color=colour,
            lifetime=lifetime,
        )
        tip = m.Point(x=length * math.cos(yaw), y=length * math.sin(yaw), z=0.15)
        label = f"{name}{f' ({who})' if name == attended and who else ''} {score:.2f}"
        text = m.Marker(
            header=header,
            ns="gazemimic",
            id=2 * i + 1,
            type=9,  # TEXT_VIEW_FACING
            action=0,
            pose=m.Pose(position=tip, orientation=m.Quaternion()),
            scale=m.Vector3(x=0.0, y=0.0, z=0.1),
            color=colour,
            lifetime=lifetime,
            text=label,
        )
        out += [arrow, text]
    return out


class Ros2Robot:
    name = "ros2"

    def __init__(
        self,
        spec: RobotSpec,
        params: RuntimeParams | None = None,
        *,
        max_speed_deg_s: float | None = None,
        ros_args: tuple[str, ...] = (),
    ):
        self.p = params or RuntimeParams()
        self.max_speed_rad = math.radians(max_speed_deg_s or self.p.max_speed_deg_s)
        self.joint_speed_rad = DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
        self.t = transport.acquire(spec.transport, spec.domain, spec.config, ros_args, flag="--robot")
        self.m = m = self.t.messages
        self._closed = False
        self._writers: list = []
        self.writer: Any = None  # until made: a close before it sends nothing
        self._warned_types: set[str] = set()
        self._types_checked = -math.inf
        self._last_sent: float | None = None
        self._last_pitch: float | None = None  # None until the head is tilted
        self._matched = 0
        self._head: tuple[float, float] | None = None  # (received, rad) from state=
        self._resync: float | None = None
        self.gazes = 0
        self.sent = 0
        self.inactive_steps = 0
        self.connected = False
        self.connections = 0
        try:
            # the node's robot.* parameters (their start-up values may differ from the spec's)
            values = self.t.parameters("robot", robot_items(spec), set(ROBOT_LIVE), self._reconfigure)
            self._set_spec(with_items(spec, values))
            spec = self.spec
            self.kind = getattr(m, MESSAGE[spec.type])
            if self.kind is None:
                raise GazemimicError(
                    f"--robot ros2:type={spec.type} needs naoqi_bridge_msgs, which this ROS installation lacks"
                )
            self.type_name = self.t.type_name(self.kind)
            self.writer = self._writer(spec.topic, self.kind)
            self.gaze_writer = self._writer(spec.gaze, m.Gaze) if spec.gaze else None
            self.marker_writer = self._writer(spec.markers, m.MarkerArray) if spec.markers else None
            self.diag_writer = self._writer(spec.diagnostics, m.DiagnosticArray) if spec.diagnostics else None
            self.state_reader = self.t.reader(spec.state, m.JointState, 5) if spec.state else None
        except Exception:
            self.close()
            raise
        self.t.on_activate(self._activated)

    def _writer(self, topic: str, kind):
        w = self.t.writer(topic, kind)
        self._writers.append(w)
        return w

    def _set_spec(self, spec: RobotSpec) -> None:
        self.spec = spec
        self.yaw_limit_deg = spec.limit_deg  # the loop's smoothers keep within these too
        self.limit_rad = math.radians(min(self.p.max_yaw_deg, spec.limit_deg))
        self.pitch_limit_deg = spec.pitch_limit_deg if spec.pitch_joint else 0.0  # 0: the head does not tilt
        self.pitch_limit_rad = math.radians(min(self.p.max_pitch_deg, self.pitch_limit_deg))

    def _reconfigure(self, values: dict[str, str]) -> str | None:
        """A `ros2 param set` of robot.*: taken from the next command, or refused with the reason."""
        try:
            self._set_spec(with_items(self.spec, values))
        except GazemimicError as exc:
            return str(exc)
        return None

    def _activated(self) -> None:
        """Continue from where the head is now, when state= reports it: on activation (lifecycle) and when a
        subscriber appears."""
        head = self._head
        if head is not None and time.monotonic() - head[0] <= STATE_MAX_AGE_S:
            self._resync = robot_to_viewer_deg(head[1])

    def bind_stop(self, stop) -> None:
        """The loop's stop event: set by the node's lifecycle shutdown."""
        self.t.on_shutdown(stop.set)

    def start(self) -> None:
        pass

    def _message(self, rad: float, speed_rad_s: float, period_s: float, pitch: tuple[float, float] | None = None):
        """The command of `type=`: the pan joint, and the tilt joint after it when `pitch` ((rad, speed)) is
        given."""
        m, joint, positions, speeds = self.m, [self.spec.joint], [rad], [speed_rad_s]
        if pitch is not None:
            joint, positions, speeds = [*joint, self.spec.pitch_joint], [rad, pitch[0]], [speed_rad_s, pitch[1]]
        if self.spec.type == "float64_array":
            return m.Float64MultiArray(data=positions)
        if self.spec.type == "joint_trajectory":  # stamp 0: the controller starts it on arrival
            point = m.JointTrajectoryPoint(positions=positions, time_from_start=duration(m, max(period_s, 0.01)))
            return m.JointTrajectory(header=m.Header(), joint_names=joint, points=[point])
        header = m.Header(stamp=stamp(m, self.t.now()), frame_id="")
        if self.spec.type == "joint_angles":
            fraction = max(0.01, min(1.0, max(speeds) / self.joint_speed_rad))
            return m.JointAnglesWithSpeed(
                header=header, joint_names=joint, joint_angles=positions, speed=fraction, relative=0
            )
        return m.JointState(header=header, name=joint, position=positions, velocity=speeds, effort=[])

    def _publish(
        self,
        rad: float,
        speed_rad_s: float,
        period_s: float = 1.0 / CLOSE_RATE_HZ,
        pitch: tuple[float, float] | None = None,
    ) -> None:
        self.writer.write(self._message(rad, speed_rad_s, period_s, pitch))
        self._last_sent = rad
        if pitch is not None:
            self._last_pitch = pitch[0]
        self.sent += 1

    def _check_types(self) -> None:
        """One warning per other type found on our topic: its endpoints and ours never match."""
        for theirs in sorted(self.t.endpoint_types(self.spec.topic) - {self.type_name}):
            if theirs not in self._warned_types:
                self._warned_types.add(theirs)
                log.warning(
                    "ros2: %s has an endpoint of type %s, this robot publishes %s there: none of its "
                    "commands reach it (type=%s publishes that type)",
                    self.spec.topic,
                    theirs,
                    self.type_name,
                    TYPE_OF.get(theirs, "?"),
                )

    def _poll_links(self) -> None:
        now = time.monotonic()
        if now - self._types_checked >= TYPES_CHECK_S:  # a graph query: not every step
            self._types_checked = now
            self._check_types()
        matched = self.writer.subscribers()
        if matched and not self._matched:
            self.connections += 1
            log.info("ros2: %s on %s has a subscriber", self.type_name, self.spec.topic)
            self._activated()
        elif self._matched and not matched:
            log.warning("ros2: no subscriber on %s any more", self.spec.topic)
        self._matched = matched
        self.connected = matched > 0
        if self.state_reader is not None:
            for msg in self.state_reader.take(5):
                try:
                    k = list(msg.name).index(self.spec.joint)
                    rad = float(msg.position[k])
                except (ValueError, IndexError, AttributeError):
                    continue
                if math.isfinite(rad):
                    self._head = (time.monotonic(), rad)

    def _speed(self, rad: float, prev: float | None, period_s: float) -> float:
        """Fast enough to cover this step within one period, never faster than the speed limit."""
        speed = min(self.max_speed_rad, 1.2 * abs(rad - (rad if prev is None else prev)) / max(period_s, 1e-3))
        return max(speed, 0.01 * self.joint_speed_rad)

    def command(self, yaw_deg: float, t: float, period_s: float, pitch_deg: float | None = None) -> None:
        rad = clamp(viewer_to_robot_rad(yaw_deg), self.limit_rad)
        self._poll_links()
        if not self.t.active():  # lifecycle inactive: no head command (the head stays where it is)
            self.inactive_steps += 1
            return
        pitch = None
        if pitch_deg is not None and self.spec.pitch_joint:
            prad = clamp(viewer_to_robot_rad(pitch_deg), self.pitch_limit_rad)  # + = down, as NAO's HeadPitch
            pitch = (prad, self._speed(prad, self._last_pitch, period_s))
        self._publish(rad, self._speed(rad, self._last_sent, period_s), period_s, pitch)

    def look_at(self, entity: str | None, who: str | None, candidates: Sequence[tuple[str, float, float]] = ()) -> None:
        """The loop's attended entity this step, its sensor id (a person with an id is a Gaze message) and
        every candidate (name, attention, direction deg; the markers)."""
        if not self.t.active():
            return
        m = self.m
        if self.gaze_writer is not None and who:
            self.gaze_writer.write(m.Gaze(header=m.Header(stamp=stamp(m, self.t.now())), sender="", receiver=who))
            self.gazes += 1
        if self.marker_writer is not None and candidates:
            markers = candidate_markers(m, candidates, entity, who, self.spec.marker_frame, self.t.now())
            self.marker_writer.write(m.MarkerArray(markers=markers))

    def report(self, status: dict) -> None:
        """The loop's status (its status file's content) as one DiagnosticStatus (inactive too: it is
        how a lab sees that the node is inactive)."""
        if self.diag_writer is None:
            return
        m = self.m
        state, age = str(status.get("state", "")), status.get("perception_age_s")
        stale = state in STALE_STATES
        message = f"perception stale ({'never seen' if age is None else f'{age:.1f} s'}): {state}" if stale else state
        active = self.t.active()
        if not active:
            message = f"inactive (lifecycle): no head commands; {message}"
        values = [
            m.KeyValue(key="state", value=state),
            m.KeyValue(key="perception_age_s", value="" if age is None else f"{age:.3f}"),
            m.KeyValue(key="skipped_steps", value=str(status.get("skipped", 0))),
            m.KeyValue(key="head_subscribed", value=str(bool(self.connected)).lower()),
            m.KeyValue(key="commands_sent", value=str(self.sent)),
            m.KeyValue(key="active", value=str(active).lower()),
        ]
        item = m.DiagnosticStatus(
            level=m.level(WARN if stale or not active else OK),
            name="gazemimic: robot loop",
            message=message,
            hardware_id="gazemimic",
            values=values,
        )
        self.diag_writer.write(m.DiagnosticArray(header=m.Header(stamp=stamp(m, self.t.now())), status=[item]))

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
            "type": self.type_name.rsplit("/", 1)[-1],
            "other_types_on_topic": sorted(self._warned_types),
            "gazes": self.gazes,
            "transport": self.t.name,
            "inactive_steps": self.inactive_steps,
        }

    def close(self) -> None:
        """The head back ahead: rate limited steps to 0, then 0 (delivered, or 1 s given to it)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.writer is not None:
                rad, prad = self._last_sent or 0.0, self._last_pitch
                step = self.max_speed_rad / CLOSE_RATE_HZ
                while abs(rad) > step or (prad is not None and abs(prad) > step):
                    rad -= math.copysign(min(step, abs(rad)), rad)
                    if prad is not None:
                        prad -= math.copysign(min(step, abs(prad)), prad)
                    self._publish(rad, self.max_speed_rad, pitch=None if prad is None else (prad, self.max_speed_rad))
                    time.sleep(1.0 / CLOSE_RATE_HZ)
                self._publish(0.0, self.max_speed_rad, pitch=None if prad is None else (0.0, self.max_speed_rad))
                self.writer.flush(ACK_TIMEOUT_S)
                log.info("ros2: head ahead (%s on %s)", self.type_name, self.spec.topic)
        except Exception as exc:  # noqa: BLE001
            log.error("ros2: could not return the head ahead: %s", exc)
        finally:
            for w in self._writers:
                w.close()
            state_reader = getattr(self, "state_reader", None)
            if state_reader is not None:
                state_reader.close()
            self.t.release()
