"""The Kinect v2 bridge: runs on the Windows PC next to the Kinect and sends what it perceives to the robot PC.

`gazemimic kinect-bridge --send udp://ROBOT_PC:5005` reads body frames and the audio beam with
pykinect2 (an optional extra, imported only when the bridge runs) and sends one JSON message per tick
(30 Hz by default) in one UDP datagram. The frame -> message conversion (`frame_to_message`) is a pure
function, tested without the SDK.

Message schema v1 (compact UTF-8 JSON, at most MAX_MESSAGE_BYTES; the schema's version and limits are
`gazemimic.runtime.messages`', the receiver's own):

    {"v": 1, "t": 12.345,
     "bodies": [{"id": 72057594037928001, "tracked": true,
                 "joints": {"head": [x, y, z], "spine_base": [...], "shoulder_left": [...], ...},
                 "hand_left_state": "open", "hand_right_state": "closed"}],
     "audio": {"beam_angle_rad": 0.31, "confidence": 0.82},
     "objects": [{"object": "door", "event": "open"}]}

Conventions (what the receiver may rely on):

* `t`: seconds on the sender's monotonic clock since the bridge started (3 decimals).
* Positions: metres in the ROBOT's frame: +x to the robot's right, +y up, +z forward (straight out of
  the robot's face), assuming the Kinect sits at the robot and faces the way the robot faces. The
  Kinect v2 SDK's camera space (CameraSpacePoint) has its origin at the depth (IR) sensor, +y up
  (tilted with the sensor), +z out of the sensor and +x growing to the *sensor's* left, i.e. to the
  robot's left: the bridge negates x, and nothing else. Rounded to 1 mm.
* Joint names keep the Kinect's meaning of left and right: the tracked *person's* own left and right
  (JointType_HandLeft is the person's left hand), so they do not flip with x.
* Bodies: the Kinect's empty (untracked) body slots are not sent. A tracked body always carries all 8
  joints (the receiver, gazemimic.runtime.messages, requires them): when any of its 8 joints is not
  tracked (TrackingState_NotTracked, handed to frame_to_message as NaN) or not finite, the body is sent
  as `{"id": ..., "tracked": false}` for that frame, so the receiver knows the person is still there
  but has no usable skeleton. (The SDK infers occluded joints, TrackingState_Inferred, and those are
  sent; NotTracked is rare for these upper-body joints.) At most MAX_BODIES bodies (the Kinect tracks
  6; from more, the nearest by head depth, usable skeletons first), ids unique (the first kept).
* Hand states: "unknown", "not_tracked", "open", "closed", "lasso" (HandState_* of the SDK).
* `audio`: null when there is no beam reading. `beam_angle_rad` is positive to the robot's RIGHT. The
  SDK's AudioBeam.BeamAngle is in radians, limited to about ±0.87 rad (±50 deg) in 5 deg steps; the v2
  reference does not state its sign, the v1 reference (KinectAudioSource) does: positive = the
  sensor's left (the right of a user facing the sensor), the same side as camera-space +x. The bridge
  therefore negates it, like x. Check it once on site (clap to the robot's right: the angle should be
  positive). `confidence` is BeamAngleConfidence in [0, 1].
* `objects`: non-human stimulus events from another source (a door sensor, an operator's key press);
  the Kinect itself reports none, so the Kinect source sends []. At most MAX_OBJECTS, names cut to
  MAX_NAME_CHARS, events with an empty name left out.

This module is part of the runtime package: standard library only (no torch, pandas or mlflow).
"""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import socket
import struct
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from gazemimic.errors import GazemimicError
from gazemimic.runtime.endpoints import parse_endpoint
from gazemimic.runtime.messages import MAX_BODIES, MAX_MESSAGE_BYTES, MAX_NAME_CHARS, SCHEMA_VERSION

log = logging.getLogger("gazemimic.kinect_bridge")

# the bridge's own cap on forwarded events, kept under the schema's MAX_OBJECT_EVENTS so that the
# receiver takes every message the bridge sends
MAX_OBJECTS = 16
COORD_DECIMALS = 3  # metres -> millimetres
STALE_BODIES_S = 1.0  # no new body frame for this long: send no bodies rather than old ones
INSTALL_HINT = "pip install gazemimic[kinect] on the Windows PC next to the Kinect"

# message joint name -> PyKinectV2 JointType_* value (JointType_SpineBase = 0, ..., JointType_HandRight = 11)
JOINTS: dict[str, int] = {
    "head": 3,  # JointType_Head
    "spine_base": 0,  # JointType_SpineBase
    "shoulder_left": 4,  # JointType_ShoulderLeft
    "shoulder_right": 8,  # JointType_ShoulderRight
    "elbow_left": 5,  # JointType_ElbowLeft
    "elbow_right": 9,  # JointType_ElbowRight
    "hand_left": 7,  # JointType_HandLeft
    "hand_right": 11,  # JointType_HandRight
}
_JOINT_BY_TYPE = {v: k for k, v in JOINTS.items()}

# PyKinectV2 HandState_* value -> message string
HAND_STATES: dict[int, str] = {0: "unknown", 1: "not_tracked", 2: "open", 3: "closed", 4: "lasso"}
TRACKING_STATE_NOT_TRACKED = 0  # TrackingState_NotTracked (Inferred = 1, Tracked = 2)

Frame = Mapping[str, Any]  # keyword arguments of frame_to_message


# --- the pure part -------------------------------------------------------------------------------------------


def kinect_to_robot(point: Sequence[float]) -> list[float] | None:
    """Kinect camera space (+x to the sensor's left) -> robot frame (+x right); None if not finite."""
    try:
        x, y, z = (float(v) for v in point)
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x, y, z)):
        return None
    return [round(-x, COORD_DECIMALS) + 0.0, round(y, COORD_DECIMALS) + 0.0, round(z, COORD_DECIMALS) + 0.0]


def hand_state(value: Any) -> str:
    if isinstance(value, str):
        name = value.strip().lower().removeprefix("handstate_").replace("nottracked", "not_tracked")
        return name if name in HAND_STATES.values() else "unknown"
    try:
        return HAND_STATES.get(int(value), "unknown")
    except (TypeError, ValueError):
        return "unknown"


def _body(body: Mapping[str, Any]) -> dict | None:
    """The message form of one body: None for an empty slot, tracked false without all 8 joints finite."""
    if not body.get("tracked", False):
        return None
    try:
        body_id = int(body["id"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"a body needs an integer 'id' (its TrackingId), got {body.get('id')!r}") from None
    if not 0 <= body_id < 2**64:
        raise ValueError(f"a body id (TrackingId) is an unsigned 64-bit integer, got {body_id}")
    joints: dict[str, list[float]] = {}
    for key, point in (body.get("joints") or {}).items():
        name = key if key in JOINTS else _JOINT_BY_TYPE.get(key) if isinstance(key, int) else None
        if name is None:
            continue  # a joint the message does not carry (neck, knees, ...)
        pos = kinect_to_robot(point)
        if pos is not None:
            joints[name] = pos
    if len(joints) < len(JOINTS):
        return {"id": body_id, "tracked": False}
    return {
        "id": body_id,
        "tracked": True,
        "joints": {name: joints[name] for name in JOINTS},
        "hand_left_state": hand_state(body.get("hand_left_state", 0)),
        "hand_right_state": hand_state(body.get("hand_right_state", 0)),
    }


def _depth(body: dict) -> tuple[int, float]:
    return (0, body["joints"]["head"][2]) if body["tracked"] else (1, 0.0)


def _name(value: Any) -> str:
    return str(value)[:MAX_NAME_CHARS]


def frame_to_message(
    t: float,
    bodies: list[dict],
    beam_angle_rad: float | None,
    beam_confidence: float | None,
    objects: Iterable[Mapping[str, Any]] = (),
) -> dict:
    """One Kinect reading -> a schema-v1 message (see the module docstring for every convention).

    `bodies`: dicts with `id` (TrackingId), `tracked`, `joints` ({name or JointType value: (x, y, z) in
    Kinect camera space, NaN where not tracked}) and `hand_left_state` / `hand_right_state` (HandState
    value or name). `beam_angle_rad` / `beam_confidence`: the AudioBeam reading as the SDK gives it
    (None when there is none). `objects`: ({"object": ..., "event": ...}, ...).
    """
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"t must be finite, got {t}")
    kept, seen = [], set()
    for b in (_body(body) for body in bodies):
        if b is not None and b["id"] not in seen:
            seen.add(b["id"])
            kept.append(b)
    if len(kept) > MAX_BODIES:
        kept = sorted(kept, key=_depth)[:MAX_BODIES]  # usable skeletons first, the nearest first
    audio = None
    if beam_angle_rad is not None and beam_confidence is not None:
        angle, conf = float(beam_angle_rad), float(beam_confidence)
        if math.isfinite(angle) and math.isfinite(conf) and abs(angle) <= math.pi:
            audio = {"beam_angle_rad": round(-angle, 4) + 0.0, "confidence": round(min(max(conf, 0.0), 1.0), 3)}
    events: list[dict[str, str]] = []
    for obj in objects:
        name, event = _name(obj.get("object") or ""), _name(obj.get("event") or "")
        if name and event and len(events) < MAX_OBJECTS:
            events.append({"object": name, "event": event})
    return {"v": SCHEMA_VERSION, "t": round(t, 3), "bodies": kept, "audio": audio, "objects": events}


def encode(message: Mapping[str, Any]) -> bytes:
    """Compact UTF-8 JSON; raises ValueError for NaN/inf or a message over MAX_MESSAGE_BYTES."""
    data = json.dumps(message, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode("utf-8")
    if len(data) > MAX_MESSAGE_BYTES:
        raise ValueError(f"message of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES} (one UDP datagram)")
    return data


# --- the Kinect (Windows, pykinect2) ---------------------------------------------------------------------------


def _install_shims() -> None:
    """Let pykinect2 import on today's numpy: its PyKinectV2 (GitHub version) reads the pointer size from
    numpy.distutils.system_info.platform_bits, and numpy.distutils is gone since numpy 2.0."""
    import types

    try:
        import numpy.distutils.system_info  # noqa: F401

        return
    except ImportError:
        pass
    if "numpy.distutils.system_info" not in sys.modules:
        distutils = types.ModuleType("numpy.distutils")
        system_info = types.ModuleType("numpy.distutils.system_info")
        # a stand-in module: ModuleType declares none of the attributes we give it
        system_info.platform_bits = struct.calcsize("P") * 8  # type: ignore[attr-defined]
        distutils.system_info = system_info  # type: ignore[attr-defined]
        sys.modules["numpy.distutils"] = distutils
        sys.modules["numpy.distutils.system_info"] = system_info


def _import_pykinect():
    """PyKinectV2 (COM interface definitions), or one GazemimicError line saying what to do."""
    if importlib.util.find_spec("pykinect2") is None or importlib.util.find_spec("comtypes") is None:
        raise GazemimicError(f"pykinect2 is not installed: {INSTALL_HINT}")
    if sys.platform != "win32":
        raise GazemimicError(f"the Kinect bridge runs on Windows with the Kinect for Windows SDK 2.0: {INSTALL_HINT}")
    _install_shims()
    import comtypes

    # PyKinectV2 calls comtypes._check_version(''), which newer comtypes answer with ImportError("Wrong version")
    saved = getattr(comtypes, "_check_version", None)
    comtypes._check_version = lambda *args, **kwargs: None
    try:
        from pykinect2 import PyKinectV2
    except AssertionError as exc:
        raise GazemimicError(
            f"pykinect2 failed its struct-size check ({exc}): the PyPI release 0.1.0 does not import on "
            "64-bit Python; install pykinect2 from its GitHub repository (docs/kinect_bridge.md)"
        ) from None
    except OSError as exc:
        raise GazemimicError(f"Kinect20.dll not loadable ({exc}): install the Kinect for Windows SDK 2.0") from None
    except ImportError as exc:
        raise GazemimicError(f"pykinect2 failed to import ({exc}); see docs/kinect_bridge.md") from None
    finally:
        if saved is not None:
            comtypes._check_version = saved
    return PyKinectV2


class KinectSource:
    """Polls the Kinect's body frames and audio beam through pykinect2's COM interfaces.

    PyKinectRuntime is not used: it has no audio, and in both its PyPI and GitHub versions it calls
    numpy.object (gone since numpy 1.24) inside a thread whose errors it swallows, so bodies would
    silently never arrive; the PyPI version also calls time.clock (gone since Python 3.8).
    """

    def __init__(self) -> None:
        import ctypes

        self._k = k = _import_pykinect()
        self._ctypes = ctypes
        sensor = ctypes.POINTER(k.IKinectSensor)()
        # ctypes.windll exists on Windows only, which mypy's platform is not
        hr = ctypes.windll.kinect20.GetDefaultKinectSensor(ctypes.byref(sensor))  # type: ignore[attr-defined]
        if hr != 0 or not sensor:
            raise GazemimicError(
                f"no Kinect sensor (GetDefaultKinectSensor returned {hr:#x}): is the Kinect v2 "
                "plugged in (USB 3) and does the SDK's Kinect Configuration Verifier pass?"
            )
        sensor.Open()
        self._sensor = sensor
        source = sensor.BodyFrameSource
        self._body_count = int(source.BodyCount)
        self._body_reader = source.OpenReader()
        self._beam = None
        try:
            audio = sensor.AudioSource
            self._audio_reader = audio.OpenReader()  # an open reader keeps the audio pipeline (and the beam) running
            self._beam = audio.AudioBeams.OpenAudioBeam(0)
        except Exception as exc:  # noqa: BLE001 - comtypes.COMError and friends: run on without audio
            log.warning("no Kinect audio beam (%s): sending audio null", exc)
        self._bodies: list[dict] = []
        self._bodies_at = float("-inf")
        self._start = time.monotonic()

    def _read_bodies(self) -> list[dict] | None:
        k, ctypes = self._k, self._ctypes
        try:
            frame = self._body_reader.AcquireLatestFrame()
        except Exception:  # noqa: BLE001 - COMError E_PENDING: no body frame since the last call
            return None
        if not frame:
            return None
        data = (ctypes.POINTER(k.IBody) * self._body_count)()
        frame.GetAndRefreshBodyData(self._body_count, ctypes.cast(data, ctypes.POINTER(ctypes.POINTER(k.IBody))))
        bodies = []
        for i in range(self._body_count):
            body = data[i]
            if not body or not body.IsTracked:
                continue
            joints = (k._Joint * k.JointType_Count)()
            body.GetJoints(k.JointType_Count, ctypes.cast(joints, ctypes.POINTER(k._Joint)))
            points = {}
            for name, jt in JOINTS.items():
                j = joints[jt]
                tracked = j.TrackingState != TRACKING_STATE_NOT_TRACKED
                points[name] = (j.Position.x, j.Position.y, j.Position.z) if tracked else (math.nan,) * 3
            bodies.append(
                {
                    "id": int(body.TrackingId),
                    "tracked": True,
                    "joints": points,
                    "hand_left_state": int(body.HandLeftState),
                    "hand_right_state": int(body.HandRightState),
                }
            )
        return bodies

    def read(self) -> dict:
        now = time.monotonic()
        bodies = self._read_bodies()
        if bodies is not None:
            self._bodies, self._bodies_at = bodies, now
        elif now - self._bodies_at > STALE_BODIES_S:
            self._bodies = []
        angle = confidence = None
        if self._beam is not None:
            try:
                angle, confidence = float(self._beam.BeamAngle), float(self._beam.BeamAngleConfidence)
            except Exception:  # noqa: BLE001 - COMError: no beam reading this time
                angle = confidence = None
        return {
            "t": now - self._start,
            "bodies": self._bodies,
            "beam_angle_rad": angle,
            "beam_confidence": confidence,
            "objects": [],
        }

    def close(self) -> None:
        try:
            self._sensor.Close()
        except Exception:  # noqa: BLE001 - closing a sensor that is already gone
            pass


# --- the loop ------------------------------------------------------------------------------------------------


def _reader(source: Any) -> tuple[Callable[[], Frame | None], Callable[[], None]]:
    """(read, close) for "kinect", an object with read(), a callable, or an iterable of frames (None = skip)."""
    if source == "kinect":
        source = KinectSource()
    if hasattr(source, "read"):
        return source.read, getattr(source, "close", lambda: None)
    if callable(source):
        return source, lambda: None
    it = iter(source)
    done = object()

    def read():
        frame = next(it, done)
        if frame is done:
            raise StopIteration
        return frame

    return read, lambda: None


def send_loop(url: str, source: Any = "kinect", hz: float = 30.0, *, max_messages: int | None = None) -> int:
    """Send one message per tick to `url` (udp://HOST:PORT) until the source ends or Ctrl-C; return the count.

    `source`: "kinect" (pykinect2, imported here and only here), or for tests and replays an object with
    read(), a callable, or an iterable yielding frame dicts (frame_to_message's keyword arguments) or
    None (nothing new this tick).
    """
    host, port = parse_endpoint(url, "udp", example="udp://ROBOT_PC:5005")
    if not hz > 0:
        raise GazemimicError(f"--hz must be > 0, got {hz}")
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
    except OSError as exc:
        raise GazemimicError(f"{url}: cannot resolve {host}: {exc}") from None
    read, close = _reader(source)
    period = 1.0 / hz
    sent, last_error_log = 0, float("-inf")
    log.info("kinect-bridge: sending schema v%d at %g Hz to %s:%d", SCHEMA_VERSION, hz, host, port)
    with socket.socket(family, kind, proto) as sock:
        next_tick = time.monotonic()
        try:
            while max_messages is None or sent < max_messages:
                try:
                    frame = read()
                except StopIteration:
                    break
                if frame is not None:
                    data = encode(frame_to_message(**frame))
                    try:
                        sock.sendto(data, address)
                        sent += 1
                    except OSError as exc:  # the robot PC rebooting, a cable out: keep going, say so now and then
                        if time.monotonic() - last_error_log > 5.0:
                            log.warning("kinect-bridge: sending to %s:%d failed: %s", host, port, exc)
                            last_error_log = time.monotonic()
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = time.monotonic()  # fell behind: do not burst to catch up
        finally:
            close()
    log.info("kinect-bridge: %d messages sent", sent)
    return sent
