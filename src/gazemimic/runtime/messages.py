"""Kinect bridge messages, schema v1 (docs/kinect_messages.md): the wire's one definition, and
parsing and validating one datagram.

Pure: bytes in, a `KinectFrame` or a `MessageError` out. The listener (`perception.UdpSource`) counts
and drops what this refuses; `rules` reads the frames. The sender (`kinect_bridge`) takes its schema
version and limits from here, so that both ends of the wire agree.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

SCHEMA_VERSION = 1
# One message is one UDP datagram, and a UDP/IPv4 datagram carries at most 65,507 bytes (65,535 less
# the 8-byte UDP and 20-byte IP headers): a 64 KiB limit would let the receiver accept messages no
# sender could send. 65,000 stays under that with room for IP options; the bridge refuses to encode
# more and the listener drops more.
MAX_MESSAGE_BYTES = 65_000
MAX_BODIES = 6
JOINTS = (
    "head",
    "spine_base",
    "shoulder_left",
    "shoulder_right",
    "elbow_left",
    "elbow_right",
    "hand_left",
    "hand_right",
)
HAND_STATES = ("open", "closed", "lasso", "unknown", "not_tracked")
MAX_OBJECT_EVENTS = 32
MAX_NAME_CHARS = 64
# Plausibility, so that one absurd frame never reaches the rules: the Kinect v2 sees bodies to about 8 m,
# so a joint further than MAX_JOINT_M from the camera on any axis is no person; `t` is the bridge's clock
# in seconds (its own start, or the epoch: about 1.8e9 today), never beyond MAX_T_S.
MAX_JOINT_M = 10.0
MAX_T_S = 1e10

Vec3 = tuple[float, float, float]


class MessageError(ValueError):
    """A datagram that is not a valid v1 message; the text says which field and why."""


@dataclass(frozen=True)
class Body:
    id: int | str
    tracked: bool
    joints: dict[str, Vec3]  # camera-space metres in the robot's frame: x + = right, y up, z forward
    hand_left_state: str = "unknown"
    hand_right_state: str = "unknown"


@dataclass(frozen=True)
class Audio:
    beam_angle_rad: float  # + = to the robot's right
    confidence: float  # 0..1


@dataclass(frozen=True)
class KinectFrame:
    t: float  # the bridge's clock, seconds
    bodies: tuple[Body, ...]
    audio: Audio | None = None
    objects: tuple[tuple[str, str], ...] = ()  # (object entity id, stimulus name) events of other sensors


def _reject_constant(name: str):
    raise MessageError(f"non-finite number {name}")


def _number(value: object, where: str) -> float:
    # bool is an int in Python; a JSON true is not a coordinate
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MessageError(f"{where}: a number expected")
    out = float(value)
    if not math.isfinite(out):
        raise MessageError(f"{where}: not a finite number")
    return out


def _name(value: object, where: str) -> str:
    if not isinstance(value, str) or not value or len(value) > MAX_NAME_CHARS:
        raise MessageError(f"{where}: a non-empty string of at most {MAX_NAME_CHARS} characters expected")
    return value


def _vec3(value: object, where: str) -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise MessageError(f"{where}: [x, y, z] expected")
    return (_number(value[0], where), _number(value[1], where), _number(value[2], where))


def _body(raw: object, i: int) -> Body:
    where = f"bodies[{i}]"
    if not isinstance(raw, dict):
        raise MessageError(f"{where}: an object expected")
    if "id" not in raw or "tracked" not in raw:
        raise MessageError(f"{where}: 'id' and 'tracked' are required")
    body_id = raw["id"]
    if isinstance(body_id, bool) or not isinstance(body_id, int | str):
        raise MessageError(f"{where}.id: an integer or a string expected")
    if isinstance(body_id, int) and not 0 <= body_id < 2**64:
        raise MessageError(f"{where}.id: out of range")
    if isinstance(body_id, str):
        _name(body_id, f"{where}.id")
    tracked = raw["tracked"]
    if not isinstance(tracked, bool):
        raise MessageError(f"{where}.tracked: true or false expected")
    if not tracked:
        return Body(body_id, False, {})
    joints_raw = raw.get("joints")
    if not isinstance(joints_raw, dict):
        raise MessageError(f"{where}.joints: required for a tracked body")
    joints: dict[str, Vec3] = {}
    for name in JOINTS:
        if name not in joints_raw:
            raise MessageError(f"{where}.joints.{name}: missing")
        joint = joints[name] = _vec3(joints_raw[name], f"{where}.joints.{name}")
        if max(abs(v) for v in joint) > MAX_JOINT_M:
            raise MessageError(
                f"{where}.joints.{name}: outside the sensor's range (|x|, |y|, |z| <= {MAX_JOINT_M:g} m)"
            )
    states = []
    for key in ("hand_left_state", "hand_right_state"):
        state = raw.get(key)
        if state not in HAND_STATES:
            raise MessageError(f"{where}.{key}: one of {', '.join(HAND_STATES)} expected")
        states.append(state)
    return Body(body_id, True, joints, states[0], states[1])


def parse_message(data: bytes) -> KinectFrame:
    """One datagram -> a frame; raises `MessageError` naming the first problem."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError(f"{len(data)} bytes, over the {MAX_MESSAGE_BYTES} byte limit")
    try:
        raw = json.loads(data, parse_constant=_reject_constant)
    except MessageError:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise MessageError(f"not JSON: {type(exc).__name__}") from None
    if not isinstance(raw, dict):
        raise MessageError("a JSON object expected")
    version = raw.get("v")
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise MessageError(f"schema version {version!r}, expected {SCHEMA_VERSION}")
    if "t" not in raw or "bodies" not in raw:
        raise MessageError("'t' and 'bodies' are required")
    t = _number(raw["t"], "t")
    if abs(t) > MAX_T_S:
        raise MessageError(f"t: {t:g} s is no clock's (|t| <= {MAX_T_S:g} s)")
    bodies_raw = raw["bodies"]
    if not isinstance(bodies_raw, list):
        raise MessageError("bodies: a list expected")
    if len(bodies_raw) > MAX_BODIES:
        raise MessageError(f"bodies: {len(bodies_raw)} bodies, at most {MAX_BODIES}")
    bodies = tuple(_body(b, i) for i, b in enumerate(bodies_raw))
    ids = [b.id for b in bodies]
    if len(set(ids)) != len(ids):
        raise MessageError("bodies: duplicate id")
    audio = None
    audio_raw = raw.get("audio")
    if audio_raw is not None:
        if not isinstance(audio_raw, dict) or "beam_angle_rad" not in audio_raw or "confidence" not in audio_raw:
            raise MessageError("audio: {beam_angle_rad, confidence} or null expected")
        beam = _number(audio_raw["beam_angle_rad"], "audio.beam_angle_rad")
        conf = _number(audio_raw["confidence"], "audio.confidence")
        if not -math.pi <= beam <= math.pi or not 0.0 <= conf <= 1.0:
            raise MessageError("audio: beam_angle_rad in [-pi, pi] and confidence in [0, 1] expected")
        audio = Audio(beam, conf)
    objects: list[tuple[str, str]] = []
    objects_raw = raw.get("objects", [])
    if objects_raw is None:
        objects_raw = []
    if not isinstance(objects_raw, list) or len(objects_raw) > MAX_OBJECT_EVENTS:
        raise MessageError(f"objects: a list of at most {MAX_OBJECT_EVENTS} events expected")
    for i, ev in enumerate(objects_raw):
        if not isinstance(ev, dict):
            raise MessageError(f"objects[{i}]: an object expected")
        objects.append((_name(ev.get("object"), f"objects[{i}].object"), _name(ev.get("event"), f"objects[{i}].event")))
    return KinectFrame(t, bodies, audio, tuple(objects))
