"""Head yaw smoothing and the viewer-to-robot frame mapping.

Angles here are degrees in the viewer's frame (0 = ahead, + = right), as the model card's class
centres are. The robot classes map them to NAO's HeadYaw (radians, + = left) at the last moment.

`HeadSmoother` moves toward the latest target along a minimum-jerk (quintic) path that starts from
the head's current position and velocity, lasting long enough that its peak speed stays under the
speed limit, and then clamps every step to `max_speed_deg_s * dt` and the yaw limit: whatever the
model does, no command moves the head faster than the limit or past it.
"""

from __future__ import annotations

import math

NAO_HEAD_YAW_LIMIT_DEG = 119.5  # NAO's HeadYaw range: +-119.5 deg (+-2.0857 rad)
# NAO's HeadPitch runs from 38.5 deg up to 29.5 deg down: the symmetric range the loop keeps within
NAO_HEAD_PITCH_LIMIT_DEG = 29.5
MIN_JERK_PEAK = 1.875  # peak speed of a rest-to-rest minimum-jerk move = 1.875 * distance / duration


def viewer_to_robot_rad(yaw_deg: float) -> float:
    """Viewer's frame (deg, + = right) -> NAO HeadYaw (rad, + = left, counter-clockwise seen from above)."""
    return -math.radians(yaw_deg)


def robot_to_viewer_deg(head_yaw_rad: float) -> float:
    return -math.degrees(head_yaw_rad)


def clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class HeadSmoother:
    def __init__(
        self,
        max_speed_deg_s: float,
        max_yaw_deg: float = NAO_HEAD_YAW_LIMIT_DEG,
        *,
        min_move_s: float = 0.3,
        deadband_deg: float = 2.0,
        yaw_deg: float = 0.0,
    ):
        if max_speed_deg_s <= 0:
            raise ValueError("max_speed_deg_s must be positive")
        self.max_speed = float(max_speed_deg_s)
        self.limit = float(max_yaw_deg)  # the robot's own range, already applied by the caller (RobotLoop)
        self.min_move_s = float(min_move_s)
        self.deadband = float(deadband_deg)
        self.reset(yaw_deg)

    def reset(self, yaw_deg: float = 0.0) -> None:
        """Put the head at `yaw_deg`, at rest (e.g. after reading the robot's actual position)."""
        self.yaw = clamp(float(yaw_deg), self.limit)
        self.velocity = 0.0
        self.goal = self.yaw
        self._coef = (self.yaw, 0.0, 0.0, 0.0, 0.0)
        self._duration = 0.0
        self._elapsed = 0.0

    def _plan(self, goal: float) -> None:
        x0 = self.yaw
        d = goal - x0
        duration = max(self.min_move_s, MIN_JERK_PEAK * abs(d) / self.max_speed)
        T = duration
        # Carry the current velocity into the new path only where it already heads for the goal, and
        # only so much that the path cannot overshoot: a reversal starts from rest, never swinging on.
        v0 = self.velocity if self.velocity * d > 0 else 0.0
        v0 = clamp(v0, 1.5 * abs(d) / T)
        # quintic from (x0, v0, a=0) to (goal, 0, 0) in time T
        a3 = (10 * d - 6 * v0 * T) / T**3
        a4 = (-15 * d + 8 * v0 * T) / T**4
        a5 = (6 * d - 3 * v0 * T) / T**5
        self._coef = (x0, v0, a3, a4, a5)
        self._duration, self._elapsed = duration, 0.0
        self.goal = goal

    def _path(self, t: float) -> float:
        x0, v0, a3, a4, a5 = self._coef
        if t >= self._duration:
            return self.goal
        return x0 + v0 * t + a3 * t**3 + a4 * t**4 + a5 * t**5

    def step(self, target_deg: float, dt: float) -> float:
        """Advance by `dt` seconds toward `target_deg`; returns the yaw to command now."""
        target = clamp(float(target_deg), self.limit)
        if abs(target - self.goal) > self.deadband:
            self._plan(target)
        self._elapsed += dt
        desired = self._path(self._elapsed)
        max_step = self.max_speed * dt
        new = clamp(self.yaw + clamp(desired - self.yaw, max_step), self.limit)
        self.velocity = (new - self.yaw) / dt if dt > 0 else 0.0
        self.yaw = new
        return new

    @property
    def moving(self) -> bool:
        return self._elapsed < self._duration or abs(self.goal - self.yaw) > 1e-6
