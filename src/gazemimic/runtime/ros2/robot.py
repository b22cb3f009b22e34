"""`--robot ros2:`: the head yaw out to a ROS 2 robot over DDS.

* `type=joint_angles` (default): naoqi_bridge_msgs/JointAnglesWithSpeed on `/joint_angles`, what
  naoqi_driver (ROS 2) takes: joint_names [HeadYaw], joint_angles [rad], speed = fraction of the
  joint's maximum speed (the NAO path's fractionMaxSpeed), relative 0.
* `type=joint_state,topic=...`: sensor_msgs/JointState (name, position [rad], velocity [rad/s]) on a
  position controller's command topic.

The same clamp as `nao://` (+-min(max_yaw_deg, 119.5 deg), NAO's HeadYaw sign: + = left); the loop's
`HeadSmoother` rate limits and smooths every command before it gets here, for every robot. Writes
never block (reliable, keep last 10). `connected` is whether a subscriber matches; when one appears
and `state=` (/joint_states) reports the joint, the loop continues from where the head is. On close:
the head back ahead, rate limited (a ramp at 20 Hz no faster than max_speed_deg_s), last command 0.
"""

from __future__ import annotations

import logging
import math
import time

from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from gazemimic.config import RuntimeParams
from gazemimic.runtime.robots import DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S, HEAD_YAW_LIMIT_RAD
from gazemimic.runtime.ros2 import dds
from gazemimic.runtime.ros2.spec import RobotSpec
from gazemimic.runtime.ros2.types import Header, JointAnglesWithSpeed, JointState, stamp
from gazemimic.runtime.smoothing import clamp, robot_to_viewer_deg, viewer_to_robot_rad

log = logging.getLogger("gazemimic.robot")

CLOSE_RATE_HZ = 20.0
ACK_TIMEOUT_S = 1.0
STATE_MAX_AGE_S = 1.0


class Ros2Robot:
    name = "ros2"

    def __init__(self, spec: RobotSpec, params: RuntimeParams | None = None, *, max_speed_deg_s: float | None = None):
        self.spec = spec
        self.p = params or RuntimeParams()
        self.max_speed_rad = math.radians(max_speed_deg_s or self.p.max_speed_deg_s)
        self.limit_rad = min(math.radians(self.p.max_yaw_deg), HEAD_YAW_LIMIT_RAD)
        self.joint_speed_rad = DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
        self.kind = JointAnglesWithSpeed if spec.type == "joint_angles" else JointState
        self.dp = dds.acquire(spec.domain, spec.config)
        self._closed = False
        self.topic = Topic(self.dp, dds.ros_topic(spec.topic), self.kind)
        self.writer = DataWriter(self.dp, self.topic, qos=dds.writer_qos())
        self.state_reader = None
        if spec.state:
            self.state_topic = Topic(self.dp, dds.ros_topic(spec.state), JointState)
            self.state_reader = DataReader(self.dp, self.state_topic, qos=dds.reader_qos(5))
        self._last_sent: float | None = None
        self._matched = 0
        self._head: tuple[float, float] | None = None  # (received, rad) from state=
        self._resync: float | None = None
        self.sent = 0
        self.connected = False
        self.connections = 0

    def start(self) -> None:
        pass

    def _message(self, rad: float, speed_rad_s: float):
        header = Header(stamp(time.time()), "")
        if self.kind is JointAnglesWithSpeed:
            fraction = max(0.01, min(1.0, speed_rad_s / self.joint_speed_rad))
            return JointAnglesWithSpeed(header, [self.spec.joint], [rad], fraction, 0)
        return JointState(header, [self.spec.joint], [rad], [speed_rad_s], [])

    def _publish(self, rad: float, speed_rad_s: float) -> None:
        self.writer.write(self._message(rad, speed_rad_s))
        self._last_sent = rad
        self.sent += 1

    def _poll_links(self) -> None:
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
        self._publish(rad, max(speed, 0.01 * self.joint_speed_rad))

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
            for name in ("writer", "state_reader", "topic", "state_topic"):
                self.__dict__.pop(name, None)
            dds.release(self.spec.domain)
