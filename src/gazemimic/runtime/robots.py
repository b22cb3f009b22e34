"""Robot targets: `sim` (in process, records every command) and `nao://host:port` (a NAO over libqi).

The loop hands each robot one yaw per step in the viewer's frame (degrees, + = right), and to a robot
that tilts (`pitch_limit_deg`) a pitch (degrees, + = up) when the model aims at an entity whose height
perception knows; the robot maps them to NAO's HeadYaw (radians, + = left) and HeadPitch (radians, + =
down) and clamps each to its joint's range, whatever it is given.

`NaoRobot` owns its qi session in a worker thread, so the loop never waits on the network: the loop
drops the latest command in a one-slot mailbox and goes on; the worker sends it, notices a lost
connection, reconnects with exponential backoff (re-doing the setup: autonomous life and basic
awareness off, head stiff), reads where the head actually is and tells the loop to continue from
there (`take_resync`), so that the first command after a reconnect is rate limited from the head's
real position too.

Every command the loop hands over is accounted for in `stats()`: `commands` = `sent` + `superseded`
(a newer one took its slot before the worker sent it: the robot always gets the latest yaw, never a
backlog) + `stale` (computed before a reconnection) + `failed` (the connection broke while sending it).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

from gazemimic.config import RuntimeParams
from gazemimic.runtime.smoothing import (
    NAO_HEAD_PITCH_LIMIT_DEG,
    NAO_HEAD_YAW_LIMIT_DEG,
    clamp,
    robot_to_viewer_deg,
    viewer_to_robot_rad,
)

log = logging.getLogger("gazemimic.robot")

HEAD_YAW = "HeadYaw"
HEAD_PITCH = "HeadPitch"
HEAD_YAW_LIMIT_RAD = math.radians(NAO_HEAD_YAW_LIMIT_DEG)
DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S = 8.27  # used when ALMotion.getLimits does not answer
CONNECT_TIMEOUT_S = 3.0
DEFAULT_NAO_PORT = 9559


class SimRobot:
    """Records (loop time s, HeadYaw rad) for every command (`trajectory`); the offline replays read the
    loop's log instead, which also carries the target and the attention."""

    name = "sim"
    yaw_limit_deg = NAO_HEAD_YAW_LIMIT_DEG  # it stands in for a NAO
    pitch_limit_deg = NAO_HEAD_PITCH_LIMIT_DEG

    def __init__(self, max_yaw_deg: float = NAO_HEAD_YAW_LIMIT_DEG):
        self.limit_rad = math.radians(min(max_yaw_deg, NAO_HEAD_YAW_LIMIT_DEG))
        self.commands: list[tuple[float, float]] = []
        self.pitches: list[tuple[float, float]] = []  # (t, HeadPitch rad) where the loop tilted the head
        self.connected = True
        self.closed = False

    def start(self) -> None:
        pass

    def command(self, yaw_deg: float, t: float, period_s: float, pitch_deg: float | None = None) -> None:
        self.commands.append((t, clamp(viewer_to_robot_rad(yaw_deg), self.limit_rad)))
        if pitch_deg is not None:
            self.pitches.append((t, clamp(viewer_to_robot_rad(pitch_deg), math.radians(self.pitch_limit_deg))))

    def take_resync(self) -> float | None:
        return None

    @property
    def trajectory(self) -> list[tuple[float, float]]:
        """The recorded (t, HeadYaw rad) commands."""
        return list(self.commands)

    def trajectory_deg(self) -> list[tuple[float, float]]:
        """The same in the viewer's frame: (t, yaw deg, + = right)."""
        return [(t, robot_to_viewer_deg(r)) for t, r in self.commands]

    def stats(self) -> dict:
        return {"sent": len(self.commands)}

    def close(self) -> None:
        self.closed = True


class NaoRobot:
    name = "nao"
    yaw_limit_deg = NAO_HEAD_YAW_LIMIT_DEG
    pitch_limit_deg = NAO_HEAD_PITCH_LIMIT_DEG

    def __init__(
        self, host: str, port: int, params: RuntimeParams | None = None, *, max_speed_deg_s: float | None = None
    ):
        import qi  # the runtime extra; imported here so that `sim` runs without libqi

        qi.logging.setLevel(qi.logging.ERROR)  # libqi's own info/warning chatter (ours goes through `logging`)
        self._qi = qi
        self.url = f"tcp://{host}:{port}"
        self.p = params or RuntimeParams()
        self.max_speed_rad = math.radians(max_speed_deg_s or self.p.max_speed_deg_s)
        self.limit_rad = min(math.radians(self.p.max_yaw_deg), HEAD_YAW_LIMIT_RAD)
        self.joint_speed_rad = DEFAULT_HEAD_YAW_MAX_SPEED_RAD_S
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._mail: tuple | None = None
        self._gen = 0  # bumped on every (re)connection; commands of an older generation are stale
        self._loop_gen = 0
        self._resync: float | None = None
        # qi session and service proxies: untyped, their methods resolved at run time
        self._session: Any = None
        self._motion: Any = None
        self._life: Any = None
        self._awareness: Any = None
        self._saved: dict = {}  # autonomous life state and basic awareness as found on the first connection
        self.connected = False
        self.connections = 0
        self.commands = 0
        self.sent = 0
        self.superseded = 0
        self.stale = 0
        self.failed = 0
        self._last_pitch = 0.0  # HeadPitch rad, as read at connection and last sent
        self.tilted = False  # whether a HeadPitch was ever sent (then the close levels the head too)
        self.last_error = ""
        self._thread = threading.Thread(target=self._run, name="nao-robot", daemon=True)

    # --- the loop's side ---

    def start(self) -> None:
        self._thread.start()

    def command(self, yaw_deg: float, t: float, period_s: float, pitch_deg: float | None = None) -> None:
        rad = clamp(viewer_to_robot_rad(yaw_deg), self.limit_rad)
        pitch = None
        if pitch_deg is not None:
            pitch = clamp(viewer_to_robot_rad(pitch_deg), math.radians(min(self.p.max_pitch_deg, self.pitch_limit_deg)))
        with self._lock:
            if self._mail is not None:
                self.superseded += 1
            self._mail = (rad, t, period_s, self._loop_gen, pitch)
            self.commands += 1
        self._wake.set()

    def take_resync(self) -> float | None:
        """After a (re)connection: the head's actual yaw (viewer's frame, deg) for the loop to continue from."""
        with self._lock:
            yaw, self._resync = self._resync, None
            if yaw is not None:
                self._loop_gen = self._gen
        return yaw

    def stats(self) -> dict:
        return {
            "commands": self.commands,
            "sent": self.sent,
            "superseded": self.superseded,
            "stale": self.stale,
            "failed": self.failed,
            "connections": self.connections,
            "connected": self.connected,
            "last_error": self.last_error,
        }

    # --- the worker ---

    def _fraction(self, delta_rad: float, period_s: float) -> float:
        """fractionMaxSpeed for setAngles: fast enough to cover this step within one period, never
        faster than the speed limit."""
        cap = min(1.0, self.max_speed_rad / self.joint_speed_rad)
        need = 1.2 * abs(delta_rad) / max(period_s, 1e-3) / self.joint_speed_rad
        return max(0.01, min(cap, need))

    @staticmethod
    def _call_optional(service, *names_args):
        """Call the first of (method, args) that the service has: NAOqi 2.4+ names some methods
        differently from 2.1 (ALBasicAwareness.setEnabled / isEnabled vs startAwareness / stopAwareness)."""
        for name, args in names_args:
            method = getattr(service, name, None)
            if method is not None:
                return True, method(*args)
        return False, None

    def _connect(self) -> None:
        session = self._qi.Session()
        fut = session.connect(self.url, _async=True)
        fut.wait(int(CONNECT_TIMEOUT_S * 1000))
        if not fut.isFinished() or fut.hasError():
            error = fut.error() if fut.isFinished() else "timed out"
            try:
                session.close()
            except Exception:  # noqa: BLE001
                pass
            raise ConnectionError(f"cannot connect to {self.url}: {error}")
        self._session = session
        motion = session.service("ALMotion")
        try:
            life = session.service("ALAutonomousLife")
        except Exception:  # noqa: BLE001 - a NAOqi without it (e.g. a bare naoqi-bin)
            life = None
        try:
            awareness = session.service("ALBasicAwareness")
        except Exception:  # noqa: BLE001
            awareness = None
        first = not self._saved
        if life is not None:
            state = life.getState()
            if first:
                self._saved["life"] = state
            if state != "disabled":
                life.setState("disabled")  # autonomous life fights for the head
        if awareness is not None:
            ok, enabled = self._call_optional(awareness, ("isEnabled", ()), ("isAwarenessRunning", ()))
            if first and ok:
                self._saved["awareness"] = bool(enabled)
            self._call_optional(awareness, ("setEnabled", (False,)), ("stopAwareness", ()))
        # head only: waking the whole robot (ALMotion.wakeUp) would stand a sitting NAO up
        motion.setStiffnesses("Head", 1.0)
        try:
            limits = motion.getLimits(HEAD_YAW)[0]
            self.limit_rad = min(self.limit_rad, abs(float(limits[0])), abs(float(limits[1])))
            if float(limits[2]) > 0:
                self.joint_speed_rad = float(limits[2])
        except Exception:  # noqa: BLE001 - keep the documented defaults
            pass
        yaw = float(motion.getAngles(HEAD_YAW, True)[0])
        self._motion, self._life, self._awareness = motion, life, awareness
        self._last_sent = yaw
        try:
            self._last_pitch = float(motion.getAngles(HEAD_PITCH, True)[0])
        except Exception:  # noqa: BLE001 - a robot without the joint's sensor: assume level
            self._last_pitch = 0.0
        with self._lock:
            self._gen += 1
            self._resync = robot_to_viewer_deg(yaw)
            if self._mail is not None:  # computed before the loop knew where this head is
                self.stale += 1
            self._mail = None
        self.connections += 1
        self.connected = True
        log.info(
            "connected to NAO at %s (autonomous life was %s); head yaw %.1f deg",
            self.url,
            self._saved.get("life", "n/a"),
            math.degrees(yaw),
        )

    def _drop(self, reason: str) -> None:
        if self.connected:
            log.warning("NAO connection lost (%s); reconnecting", reason)
        self.connected = False
        self.last_error = reason
        self._motion = None
        session, self._session = self._session, None
        if session is not None:
            try:
                session.close()
            except Exception:  # noqa: BLE001
                pass

    def _run(self) -> None:
        backoff = self.p.reconnect_initial_s
        failures = 0
        while not self._stop.is_set():
            if self._motion is None:
                try:
                    self._connect()
                    backoff, failures = self.p.reconnect_initial_s, 0
                except Exception as exc:  # noqa: BLE001 - any failure: try again later
                    self._drop(str(exc))
                    failures += 1
                    if failures == 1 or failures % 10 == 0:
                        log.warning(
                            "NAO at %s: %s (attempt %d; retrying every <= %.1f s)",
                            self.url,
                            exc,
                            failures,
                            self.p.reconnect_max_s,
                        )
                    self._stop.wait(backoff)
                    backoff = min(backoff * 2, self.p.reconnect_max_s)
                continue
            self._wake.wait(0.5)
            self._wake.clear()
            with self._lock:
                mail, self._mail = self._mail, None
                gen = self._gen
            try:
                if mail is None:
                    if not self._session.isConnected():
                        self._drop("session disconnected")
                    continue
                rad, _t, period_s, cmd_gen, pitch = mail
                if cmd_gen != gen:  # computed before the loop knew where the head really is
                    self.stale += 1
                    continue
                if pitch is None:
                    self._motion.setAngles(HEAD_YAW, rad, self._fraction(rad - self._last_sent, period_s))
                else:  # one call for both joints, at the speed the larger move needs
                    delta = max(abs(rad - self._last_sent), abs(pitch - self._last_pitch))
                    self._motion.setAngles([HEAD_YAW, HEAD_PITCH], [rad, pitch], self._fraction(delta, period_s))
                    self._last_pitch, self.tilted = pitch, True
                self._last_sent = rad
                self.sent += 1
            except Exception as exc:  # noqa: BLE001
                if mail is not None:
                    self.failed += 1
                self._drop(str(exc))

    # --- shutdown ---

    def close(self, timeout_s: float = 5.0) -> None:
        """Head ahead, head stiffness off, autonomous life and basic awareness as they were."""
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=CONNECT_TIMEOUT_S + 1.0)
        with self._lock:
            if self._mail is not None:  # the head-ahead below takes its place
                self.superseded += 1
                self._mail = None
        if self._motion is None:
            try:  # one quick try, so that the head is not left turned
                self._connect()
            except Exception as exc:  # noqa: BLE001
                log.error("NAO at %s unreachable at shutdown (%s): head left where it was", self.url, exc)
                return
        motion = self._motion
        released = restored = False
        try:
            yaw = float(motion.getAngles(HEAD_YAW, True)[0])
            if self.tilted:  # level again with the turn ahead
                motion.setAngles([HEAD_YAW, HEAD_PITCH], [0.0, 0.0], self._fraction(HEAD_YAW_LIMIT_RAD, 1.0))
            else:
                motion.setAngles(HEAD_YAW, 0.0, self._fraction(HEAD_YAW_LIMIT_RAD, 1.0))
            deadline = time.monotonic() + min(timeout_s, abs(yaw) / self.max_speed_rad + 1.0)
            while time.monotonic() < deadline:
                if abs(float(motion.getAngles(HEAD_YAW, True)[0])) < 0.02:
                    break
                time.sleep(0.05)
            motion.setStiffnesses("Head", 0.0)
            released = True
        except Exception as exc:  # noqa: BLE001
            log.error("NAO: could not return the head ahead / release it: %s", exc)
        try:
            if self._awareness is not None and self._saved.get("awareness"):
                self._call_optional(self._awareness, ("setEnabled", (True,)), ("startAwareness", ()))
            if self._life is not None and self._saved.get("life", "disabled") != "disabled":
                self._life.setState(self._saved["life"])
            restored = True
        except Exception as exc:  # noqa: BLE001
            log.error("NAO: could not restore autonomous life / basic awareness: %s", exc)
        if released and restored:
            log.info("NAO: head ahead, stiffness released, autonomous life %s", self._saved.get("life", "n/a"))
        self.connected = False
        self._drop("closed")
