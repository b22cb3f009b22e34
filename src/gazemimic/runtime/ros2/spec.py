"""`ros2:` specs: `ros2:` or `ros2:KEY=VALUE,KEY=VALUE` (pure, no cyclonedds, no rclpy).

Perception (`--perception ros2:...`): transport, domain, frame (alias head_frame), bodies, voices,
persons, stimuli, objects (room | tf), tf_timeout, skeleton_timeout, hfov, vfov, config. Robot
(`--robot ros2:...`): transport, domain, type (joint_angles | joint_state | joint_trajectory |
float64_array), topic, joint, state, gaze, diagnostics, markers, marker_frame, limit, pitch_joint,
pitch_limit, config.
docs/ros2.md explains each. With transport=rclpy the same keys are the node's ROS parameters
(`perception.<key>`, `robot.<key>`; `*_items` and `with_items` convert), checked by the same parsers.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, replace
from typing import Any

from gazemimic.errors import GazemimicError
from gazemimic.runtime.smoothing import NAO_HEAD_PITCH_LIMIT_DEG, NAO_HEAD_YAW_LIMIT_DEG

TRANSPORTS = ("auto", "rclpy", "cyclonedds")
TOPIC_RE = re.compile(r"^/?[A-Za-z_~][A-Za-z0-9_/]*$")
FRAME_RE = re.compile(r"^[A-Za-z0-9_./-]{1,128}$")


def is_ros2(spec: str) -> bool:
    return spec == "ros2" or spec.startswith("ros2:")


def _pairs(spec: str, flag: str, allowed: set[str]) -> dict[str, str]:
    rest = spec[len("ros2:") :] if spec.startswith("ros2:") else ""
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in allowed:
            raise GazemimicError(
                f"{flag} {spec}: '{item}' is not KEY=VALUE with KEY one of {', '.join(sorted(allowed))}"
            )
        out[key] = value.strip()
    return out


def _domain(value: str | None, flag: str) -> int:
    raw = value if value is not None else os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        d = int(raw)
    except ValueError:
        raise GazemimicError(f"{flag}: domain {raw!r} is not a number (ROS_DOMAIN_ID)") from None
    if not 0 <= d <= 232:  # rmw's range (the RTPS port mapping)
        raise GazemimicError(f"{flag}: domain {d} outside 0..232")
    return d


def _topic(value: str, flag: str, key: str) -> str:
    if not TOPIC_RE.match(value) or "//" in value or value.endswith("/"):
        raise GazemimicError(f"{flag}: {key}={value!r} is not a ROS topic name")
    return value if value.startswith("/") else "/" + value


def _transport(kv: dict[str, str], flag: str) -> str:
    transport = kv.get("transport", "auto")
    if transport not in TRANSPORTS:
        raise GazemimicError(f"{flag}: transport={transport!r}, expected one of {', '.join(TRANSPORTS)}")
    return transport


def _positive(value: str, flag: str, key: str, hi: float = math.inf) -> float:
    try:
        x = float(value)
    except ValueError:
        x = math.nan
    if not (0 < x <= hi):
        raise GazemimicError(f"{flag}: {key}={value!r} must be a number in (0, {hi:g}]")
    return x


@dataclass(frozen=True)
class PerceptionSpec:
    domain: int = 0
    frame: str = "base_link"  # body positions are taken in this frame: x ahead, y left, z up (REP-103)
    bodies: str = "/humans/bodies"
    voices: str = "/humans/voices"
    persons: str = "/humans/persons"
    stimuli: str = "/gazemimic/stimuli"
    tf_timeout_s: float = 0.5  # a body's TF older than this by its header stamp counts as missing
    skeleton_timeout_s: float = 0.5
    hfov_deg: float = 60.0  # the camera's field of view, to lift 2D skeletons (normalised) to metres
    vfov_deg: float = 45.0
    config: str = ""  # a Cyclone DDS config (file or XML), after CYCLONEDDS_URI
    # where the room's objects are: "room" (the model card's room file) or "tf" (the TF frame object_<id> of
    # each; an object whose frame is not seen is absent, and never attended)
    objects: str = "room"
    transport: str = "auto"  # rclpy (a ROS 2 node), cyclonedds (bare DDS), auto: rclpy where it imports


def parse_perception(spec: str) -> PerceptionSpec:
    flag = "--perception " + spec
    kv = _pairs(
        spec,
        "--perception",
        {
            "transport",
            "domain",
            "frame",
            "head_frame",
            "bodies",
            "voices",
            "persons",
            "stimuli",
            "objects",
            "tf_timeout",
            "skeleton_timeout",
            "hfov",
            "vfov",
            "config",
        },
    )
    frame = kv.get("frame", kv.get("head_frame", PerceptionSpec.frame)).lstrip("/")
    if not FRAME_RE.match(frame):
        raise GazemimicError(f"{flag}: frame={frame!r} is not a TF frame id")
    objects = kv.get("objects", PerceptionSpec.objects)
    if objects not in ("room", "tf"):
        raise GazemimicError(f"{flag}: objects={objects!r}: expected room (the room file's places) or tf (object_<id>)")
    return PerceptionSpec(
        transport=_transport(kv, flag),
        objects=objects,
        domain=_domain(kv.get("domain"), flag),
        frame=frame,
        bodies=_topic(kv.get("bodies", PerceptionSpec.bodies), flag, "bodies"),
        voices=_topic(kv.get("voices", PerceptionSpec.voices), flag, "voices"),
        persons=_topic(kv.get("persons", PerceptionSpec.persons), flag, "persons"),
        stimuli=_topic(kv.get("stimuli", PerceptionSpec.stimuli), flag, "stimuli"),
        tf_timeout_s=_positive(kv.get("tf_timeout", "0.5"), flag, "tf_timeout", 60),
        skeleton_timeout_s=_positive(kv.get("skeleton_timeout", "0.5"), flag, "skeleton_timeout", 60),
        hfov_deg=_positive(kv.get("hfov", "60"), flag, "hfov", 179),
        vfov_deg=_positive(kv.get("vfov", "45"), flag, "vfov", 179),
        config=kv.get("config", ""),
    )


ROBOT_TYPES = ("joint_angles", "joint_state", "joint_trajectory", "float64_array")
# where each type goes unless topic= says: naoqi_driver's, and a ros2_control joint_trajectory_controller's
# named head_controller; a JointState or Float64MultiArray command topic is the controller's own to name
DEFAULT_ROBOT_TOPIC = {"joint_angles": "/joint_angles", "joint_trajectory": "/head_controller/joint_trajectory"}


@dataclass(frozen=True)
class RobotSpec:
    domain: int = 0
    # naoqi_bridge_msgs/JointAnglesWithSpeed (naoqi_driver), sensor_msgs/JointState, trajectory_msgs/JointTrajectory
    # (joint_trajectory_controller) or std_msgs/Float64MultiArray (forward_command_controller)
    type: str = "joint_angles"
    topic: str = "/joint_angles"
    joint: str = "HeadYaw"
    state: str = "/joint_states"  # where the head's actual position is read (resync); "" for none
    gaze: str = "/humans/interactions/gazing"  # hri_msgs/Gaze: whom the robot looks at; "" for none
    diagnostics: str = "/diagnostics"  # diagnostic_msgs/DiagnosticArray, once a second; "" for none
    markers: str = "/gazemimic/markers"  # visualization_msgs/MarkerArray for RViz; "" for none
    marker_frame: str = "base_link"  # the frame the markers are drawn in (the perception's frame=)
    config: str = ""
    # the pan joint's range, +-deg: NAO's HeadYaw (type=joint_angles, naoqi_driver) has 119.5 and no more; another
    # robot's joint takes its own (its URDF's), up to 180, 119.5 unless said
    limit_deg: float = 119.5
    transport: str = "auto"
    # the tilt joint (NAO's HeadPitch; a pan-tilt unit's tilt joint), "" for none: then the head only pans;
    # with one, each command names both joints (pan first) and the head tilts to the attended entity's height
    pitch_joint: str = ""
    pitch_limit_deg: float = 29.5  # +-deg: NAO's HeadPitch has 29.5 down (38.5 up); another robot's its own


def parse_robot(spec: str) -> RobotSpec:
    flag = "--robot " + spec
    kv = _pairs(
        spec,
        "--robot",
        {
            "transport",
            "domain",
            "type",
            "topic",
            "joint",
            "state",
            "gaze",
            "diagnostics",
            "markers",
            "marker_frame",
            "limit",
            "pitch_joint",
            "pitch_limit",
            "config",
        },
    )
    kind = kv.get("type", "joint_angles")
    top = NAO_HEAD_YAW_LIMIT_DEG if kind == "joint_angles" else 180.0
    limit = _positive(kv.get("limit", str(NAO_HEAD_YAW_LIMIT_DEG)), flag, "limit", top)
    if kind not in ROBOT_TYPES:
        raise GazemimicError(f"{flag}: type={kind!r}, expected one of {', '.join(ROBOT_TYPES)}")
    if kind not in DEFAULT_ROBOT_TOPIC and "topic" not in kv:
        raise GazemimicError(f"{flag}: type={kind} needs topic=... (the head controller's command topic)")
    joint = kv.get("joint", "HeadYaw")
    if not re.match(r"^[A-Za-z0-9_./-]{1,64}$", joint):
        raise GazemimicError(f"{flag}: joint={joint!r} is not a joint name")
    pitch_joint = kv.get("pitch_joint", "")
    pitch_joint = "" if pitch_joint == "none" else pitch_joint
    if pitch_joint and (not re.match(r"^[A-Za-z0-9_./-]{1,64}$", pitch_joint) or pitch_joint == joint):
        raise GazemimicError(f"{flag}: pitch_joint={pitch_joint!r} is not a joint name other than joint=")
    pitch_top = NAO_HEAD_PITCH_LIMIT_DEG if kind == "joint_angles" else 90.0
    pitch_limit = _positive(kv.get("pitch_limit", str(NAO_HEAD_PITCH_LIMIT_DEG)), flag, "pitch_limit", pitch_top)
    state = kv.get("state", "/joint_states")
    gaze = kv.get("gaze", RobotSpec.gaze)
    diagnostics = kv.get("diagnostics", RobotSpec.diagnostics)
    markers = kv.get("markers", RobotSpec.markers)
    marker_frame = kv.get("marker_frame", RobotSpec.marker_frame)
    if not re.match(r"^[A-Za-z0-9_./-]{1,128}$", marker_frame):
        raise GazemimicError(f"{flag}: marker_frame={marker_frame!r} is not a frame name")
    return RobotSpec(
        transport=_transport(kv, flag),
        domain=_domain(kv.get("domain"), flag),
        type=kind,
        topic=_topic(kv.get("topic") or DEFAULT_ROBOT_TOPIC[kind], flag, "topic"),
        joint=joint,
        state="" if state in ("", "none") else _topic(state, flag, "state"),
        gaze="" if gaze in ("", "none") else _topic(gaze, flag, "gaze"),
        diagnostics="" if diagnostics in ("", "none") else _topic(diagnostics, flag, "diagnostics"),
        markers="" if markers in ("", "none") else _topic(markers, flag, "markers"),
        marker_frame=marker_frame,
        config=kv.get("config", ""),
        limit_deg=limit,
        pitch_joint=pitch_joint,
        pitch_limit_deg=pitch_limit,
    )


# the settings a running node takes from `ros2 param set` (read each step); the others are read-only
# parameters, set at start-up (--ros-args -p / --params-file): the topics and types make its endpoints,
# once, and the joints' limits bound the loop's smoothing, which a limit changed under a turned head would
# turn into a jump
PERCEPTION_LIVE = frozenset({"frame", "objects", "tf_timeout", "skeleton_timeout", "hfov", "vfov"})
ROBOT_LIVE = frozenset({"marker_frame"})


def perception_items(spec: PerceptionSpec) -> dict[str, Any]:
    """The spec as the node's `perception.*` parameters (domain, config and transport are not: the node
    is made with them)."""
    return {
        "frame": spec.frame,
        "bodies": spec.bodies,
        "voices": spec.voices,
        "persons": spec.persons,
        "stimuli": spec.stimuli,
        "objects": spec.objects,
        "tf_timeout": spec.tf_timeout_s,
        "skeleton_timeout": spec.skeleton_timeout_s,
        "hfov": spec.hfov_deg,
        "vfov": spec.vfov_deg,
    }


def robot_items(spec: RobotSpec) -> dict[str, Any]:
    """The spec as the node's `robot.*` parameters ("" for an output that is off)."""
    return {
        "type": spec.type,
        "topic": spec.topic,
        "joint": spec.joint,
        "state": spec.state,
        "gaze": spec.gaze,
        "diagnostics": spec.diagnostics,
        "markers": spec.markers,
        "marker_frame": spec.marker_frame,
        "limit": spec.limit_deg,
        "pitch_joint": spec.pitch_joint,
        "pitch_limit": spec.pitch_limit_deg,
    }


def with_items(spec, items: dict[str, str]):
    """`spec` with the parameters' values, each checked by the spec's own parser (GazemimicError names
    the parameter and why)."""
    robot = isinstance(spec, RobotSpec)
    parse, prefix = (parse_robot, "robot") if robot else (parse_perception, "perception")
    for key, value in items.items():
        if "," in value:
            raise GazemimicError(f"{prefix}.{key}={value!r}: no commas in a ros2: setting")
    text = "ros2:" + ",".join(f"{k}={v}" for k, v in items.items())
    try:
        parsed = parse(text)
    except GazemimicError as exc:
        raise GazemimicError(f"parameter {prefix}.{str(exc).split(': ', 1)[-1]}") from None
    return replace(parsed, domain=spec.domain, config=spec.config, transport=spec.transport)
