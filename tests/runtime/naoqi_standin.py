"""A stand-in NAOqi on loopback: real libqi, stand-in ALMotion, ALAutonomousLife and ALBasicAwareness.

    python tests/runtime/naoqi_standin.py PORT

Listens standalone on tcp://127.0.0.1:PORT (its own service directory, as a robot's naoqi does),
registers the three services plus `GazemimicStandin`, prints `ready PORT` and serves until killed.
Every call is recorded as [wall time, service, method, args]; tests read the records back over qi with
`GazemimicStandin.getCalls()` (or each service's own `getCalls()`). The services answer as NAOqi 2.x
does: angles in radians, HeadYaw clamped to +-2.0857 rad, "Head" expanding to HeadYaw and HeadPitch,
autonomous life starting "solitary" and basic awareness enabled (so that restoring them can be checked).
"""

from __future__ import annotations

import sys
import threading
import time

import qi

HEAD_YAW_LIMIT = 2.0857
HEAD_YAW_MAX_SPEED = 8.26797
CHAINS = {"Head": ["HeadYaw", "HeadPitch"], "Body": ["HeadYaw", "HeadPitch"]}


class Recorder:
    def __init__(self):
        self.lock = threading.Lock()
        self.calls: list = []

    def add(self, service: str, method: str, *args) -> None:
        with self.lock:
            self.calls.append([time.time(), service, method, list(args)])

    def get(self, service: str | None = None) -> list:
        with self.lock:
            return [c for c in self.calls if service is None or c[1] == service]


def _names(names) -> list[str]:
    out = []
    for n in [names] if isinstance(names, str) else list(names):
        out.extend(CHAINS.get(n, [n]))
    return out


def _values(values, n: int) -> list[float]:
    if isinstance(values, int | float):
        return [float(values)] * n
    values = [float(v) for v in values]
    return values if len(values) == n else (values * n)[:n]


class ALMotion:
    def __init__(self, rec: Recorder):
        self._rec = rec
        self._angles = {"HeadYaw": 0.0, "HeadPitch": 0.0}
        self._stiffness = {"HeadYaw": 0.0, "HeadPitch": 0.0}
        self._awake = False

    def setAngles(self, names, angles, fractionMaxSpeed):
        self._rec.add("ALMotion", "setAngles", names, angles, fractionMaxSpeed)
        joints = _names(names)
        for joint, angle in zip(joints, _values(angles, len(joints))):
            if joint == "HeadYaw":
                angle = max(-HEAD_YAW_LIMIT, min(HEAD_YAW_LIMIT, angle))
            if self._stiffness.get(joint, 0.0) > 0:  # a joint without stiffness does not move
                self._angles[joint] = angle

    def getAngles(self, names, useSensors):
        self._rec.add("ALMotion", "getAngles", names, useSensors)
        return [self._angles.get(j, 0.0) for j in _names(names)]

    def setStiffnesses(self, names, stiffnesses):
        self._rec.add("ALMotion", "setStiffnesses", names, stiffnesses)
        joints = _names(names)
        for joint, s in zip(joints, _values(stiffnesses, len(joints))):
            self._stiffness[joint] = s

    def getStiffnesses(self, names):
        self._rec.add("ALMotion", "getStiffnesses", names)
        return [self._stiffness.get(j, 0.0) for j in _names(names)]

    def getLimits(self, name):
        self._rec.add("ALMotion", "getLimits", name)
        return [[-HEAD_YAW_LIMIT, HEAD_YAW_LIMIT, HEAD_YAW_MAX_SPEED, 0.14] for _ in _names(name)]

    def wakeUp(self):
        self._rec.add("ALMotion", "wakeUp")
        self._awake = True
        for j in self._stiffness:
            self._stiffness[j] = 1.0

    def rest(self):
        self._rec.add("ALMotion", "rest")
        self._awake = False
        for j in self._stiffness:
            self._stiffness[j] = 0.0

    def robotIsWakeUp(self):
        return self._awake

    def getCalls(self):
        return self._rec.get("ALMotion")


class ALAutonomousLife:
    def __init__(self, rec: Recorder, state: str = "solitary"):
        self._rec = rec
        self._state = state

    def getState(self):
        self._rec.add("ALAutonomousLife", "getState")
        return self._state

    def setState(self, state):
        self._rec.add("ALAutonomousLife", "setState", state)
        if state not in ("solitary", "interactive", "disabled", "safeguard"):
            raise RuntimeError(f"ALAutonomousLife::setState: unknown state {state}")
        self._state = state

    def getCalls(self):
        return self._rec.get("ALAutonomousLife")


class ALBasicAwareness:
    def __init__(self, rec: Recorder):
        self._rec = rec
        self._enabled = True
        self._paused = False

    def isEnabled(self):
        self._rec.add("ALBasicAwareness", "isEnabled")
        return self._enabled

    def setEnabled(self, enabled):
        self._rec.add("ALBasicAwareness", "setEnabled", bool(enabled))
        self._enabled = bool(enabled)

    def pauseAwareness(self):
        self._rec.add("ALBasicAwareness", "pauseAwareness")
        self._paused = True

    def resumeAwareness(self):
        self._rec.add("ALBasicAwareness", "resumeAwareness")
        self._paused = False

    def isAwarenessPaused(self):
        return self._paused

    def getCalls(self):
        return self._rec.get("ALBasicAwareness")


class GazemimicStandin:
    def __init__(self, rec: Recorder, motion: ALMotion, life: ALAutonomousLife, awareness: ALBasicAwareness):
        self._rec, self._motion, self._life, self._awareness = rec, motion, life, awareness

    def getCalls(self):
        return self._rec.get()

    def getState(self):
        """[head yaw rad, head stiffness, autonomous life state, basic awareness enabled]"""
        return [
            self._motion._angles["HeadYaw"],
            self._motion._stiffness["HeadYaw"],
            self._life._state,
            self._awareness._enabled,
        ]


def main(argv: list[str]) -> int:
    port = int(argv[1])
    rec = Recorder()
    motion, life, awareness = ALMotion(rec), ALAutonomousLife(rec), ALBasicAwareness(rec)
    session = qi.Session()
    session.listenStandalone(f"tcp://127.0.0.1:{port}")
    session.registerService("ALMotion", motion)
    session.registerService("ALAutonomousLife", life)
    session.registerService("ALBasicAwareness", awareness)
    session.registerService("GazemimicStandin", GazemimicStandin(rec, motion, life, awareness))
    print(f"ready {port}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
