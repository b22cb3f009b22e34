"""`--perception ros2:` and `--robot ros2:` over real DDS (issue #16), in a private network namespace.

A ROS4HRI stack in another process (tests/runtime/ros2_peer.py: a real rclpy node from the ros-*
wheels, Fast DDS, in the cached venv of ros2_env.py; or the same over Cyclone DDS) publishes tracked
bodies, /tf + /tf_static, voices' is_speaking flags and persons' body/voice ids, and records the head
commands it receives;
`gazemimic robot --perception ros2: --robot ros2:` runs the model between them. Skipped with a reason
where cyclonedds, unshare/ip or the rclpy venv's prerequisites are missing; GAZEMIMIC_ROS2_TESTS=require
(.ci/run) turns those skips into failures.
"""

from __future__ import annotations

import json
import math
import re
import statistics
import subprocess
import sys
from pathlib import Path

import pytest
from ros2_helpers import missing, require_cyclonedds, round_trip

from gazemimic.config import RuntimeParams
from gazemimic.errors import GazemimicError

pytestmark = pytest.mark.ros2

DEFAULTS = RuntimeParams()
HEAD_YAW_LIMIT_RAD = 2.0857
MAX_STEP_RAD = math.radians(DEFAULTS.max_speed_deg_s) * 0.1
TOL = 2e-6  # the log rounds head_yaw_rad to 6 decimals; JointAnglesWithSpeed carries float32
# two people 2 m ahead in the camera frame (REP-103: x ahead, y left): anna 30 deg left, ben 30 deg right
BODIES = {"anna": [1.73, 1.0, -0.3], "ben": [1.73, -1.0, -0.3]}
LEFT_BIN, RIGHT_BIN = -25.5, 25.5  # the model's class centres (viewer's frame, + = right) for +-30 deg
DOOR_BIN = 77.0  # scenario 2's door, at 72 deg


@pytest.fixture(scope="module")
def rclpy_python():
    require_cyclonedds()
    import ros2_env

    try:
        return str(ros2_env.ensure())
    except ros2_env.EnvError as exc:
        missing(f"the rclpy venv cannot be built here: {exc}")


@pytest.fixture
def cyclone():
    require_cyclonedds()
    return sys.executable


def commands(peer: dict, kind: str) -> list[float]:
    out = []
    for _t, k, names, angles, *_ in peer["received"]:
        assert k == kind and names == ["HeadYaw"] and len(angles) == 1, (k, names, angles)
        out.append(angles[0])
    return out


def assert_within_limits(sent: list[float], log: list[dict]) -> int:
    """Every HeadYaw received is one the loop commanded (in order; DDS may drop none here, but keep the
    check tolerant of skips), inside the joint range, no faster than the speed limit; then the closing
    ramp: rate limited steps back to exactly 0. Returns the number of loop commands received."""
    logged = [r["head_yaw_rad"] for r in log]
    j, prev, n = -1, 0.0, 0
    for a in sent:
        assert abs(a) <= HEAD_YAW_LIMIT_RAD + 1e-6
        k = j + 1
        while k < len(logged) and abs(logged[k] - a) > TOL:
            k += 1
        if k == len(logged):
            break  # past the loop's last step: the closing ramp
        assert abs(a - prev) <= MAX_STEP_RAD * (k - j) + 1e-5, f"HeadYaw jumped {math.degrees(abs(a - prev)):.2f} deg"
        j, prev, n = k, a, n + 1
    ramp = sent[n:]
    assert ramp and ramp[-1] == 0.0, "the head is sent back ahead on exit"
    for a, b in zip([prev, *ramp], ramp):
        assert abs(b - a) <= math.radians(DEFAULTS.max_speed_deg_s) / 20 + 1e-5
    return n


# --- pure parts ------------------------------------------------------------------------------------


def test_ros2_specs():
    from gazemimic.runtime.ros2.spec import parse_perception, parse_robot

    p = parse_perception("ros2:domain=3,frame=torso,bodies=/hri/bodies,hfov=70")
    assert (p.domain, p.frame, p.bodies, p.voices, p.hfov_deg) == (3, "torso", "/hri/bodies", "/humans/voices", 70.0)
    assert parse_perception("ros2:").frame == "base_link"
    assert parse_perception("ros2:").persons == "/humans/persons"
    assert parse_perception("ros2:persons=hri/persons").persons == "/hri/persons"
    assert (parse_perception("ros2:").objects, parse_perception("ros2:objects=tf").objects) == ("room", "tf")
    r = parse_robot("ros2:type=joint_state,topic=/head_controller/commands,joint=head_yaw_joint,state=none")
    assert (r.type, r.topic, r.joint, r.state) == ("joint_state", "/head_controller/commands", "head_yaw_joint", "")
    assert parse_robot("ros2:").topic == "/joint_angles"
    assert parse_robot("ros2:type=joint_trajectory").topic == "/head_controller/joint_trajectory"
    assert parse_robot("ros2:type=float64_array,topic=/head_controller/commands").type == "float64_array"
    assert parse_robot("ros2:").limit_deg == 119.5, "NAO's HeadYaw"
    assert parse_robot("ros2:type=joint_trajectory,joint=pan,limit=170").limit_deg == 170.0
    for bad in (
        "ros2:domain=999",
        "ros2:frame=a b",
        "ros2:nonsense=1",
        "ros2:bodies=//x",
        "ros2:hfov=0",
        "ros2:persons=/a b",
        "ros2:objects=camera",
    ):
        with pytest.raises(GazemimicError):
            parse_perception(bad)
    for bad in (
        "ros2:type=joint_state",
        "ros2:type=float64_array",
        "ros2:type=twist",
        "ros2:topic=/a b",
        "ros2:limit=150",  # past NAO's HeadYaw
        "ros2:type=joint_trajectory,limit=181",
        "ros2:type=joint_trajectory,limit=nan",
        "ros2:type=joint_trajectory,limit=0",
    ):
        with pytest.raises(GazemimicError):
            parse_robot(bad)


def test_ros_args_need_a_ros2_node(salience_model):
    """--ros-args are the ROS 2 node's: refused, with the reason, for a run without ros2: and for bare DDS
    (which has no node to take them), before anything starts."""
    from gazemimic.runtime.app import RobotOptions, run_robot
    from gazemimic.runtime.ros2 import transport

    with pytest.raises(GazemimicError, match="only a ros2: perception or robot takes them"):
        run_robot(RobotOptions(salience_model, "replay:", "sim", ros_args=("-p", "robot.limit:=90.0")))
    require_cyclonedds()
    with pytest.raises(GazemimicError, match="only a ROS 2 node takes them"):
        transport.acquire("cyclonedds", 0, "", ("-p", "robot.limit:=90.0"))


def test_candidate_markers_point_where_the_entities_are_in_rep_103():
    """RViz's frame: x ahead, y left; our azimuths are + to the right. An arrow per candidate of known
    direction, its length 0.3 m + attention, the attended one red and labelled with its ROS id."""
    require_cyclonedds()
    from gazemimic.runtime.ros2 import types
    from gazemimic.runtime.ros2.robot import candidate_markers

    markers = candidate_markers(
        types,
        [("w1", 0.7, 30.0), ("door", 0.2, -75.0), ("w2", 0.1, math.nan), ("ahead", 0.0, 0.0)],
        "w1",
        "p4",
        "base_link",
    )
    arrows = [m for m in markers if m.type == 0]
    texts = [m for m in markers if m.type == 9]
    assert len(arrows) == len(texts) == 3, "w2 (absent: no direction) is not drawn"
    w1, door, ahead = arrows
    assert w1.color.r > 0.8 > w1.color.g, "the attended one red"
    assert door.color.r == door.color.g == door.color.b, "the others grey"
    assert w1.header.frame_id == "base_link"
    assert w1.scale.x == pytest.approx(1.0) and ahead.scale.x == pytest.approx(0.3)
    yaw = lambda m: 2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w)  # noqa: E731
    assert math.degrees(yaw(w1)) == pytest.approx(-30.0) and math.degrees(yaw(door)) == pytest.approx(75.0)
    assert texts[0].text == "w1 (p4) 0.70" and texts[0].pose.position.y < 0 < texts[1].pose.position.y
    assert len({m.id for m in markers}) == len(markers)


def test_tf_buffer_chains_and_refusals():
    from gazemimic.runtime.ros2.tf import TfBuffer

    s = math.sin(math.pi / 4)
    b = TfBuffer(max_frames=4)
    assert b.set("map", "base_link", (1, 0, 0), (0, 0, s, s), 0.0)  # the robot at x=1, turned 90 deg left
    assert b.set("map", "cam", (0, 0, 1), (0, 0, 0, 1), 0.0, static=True)
    assert b.set("cam", "body_a", (1, 2, 0), (0, 0, 0, 1), 0.0)
    p = b.origin_in("base_link", "body_a", 0.1, 0.5)
    assert p == pytest.approx((2.0, 0.0, 1.0), abs=1e-9)
    assert b.origin_in("base_link", "body_a", 1.0, 0.5) is None, "a stale link"
    assert b.origin_in("base_link", "nowhere", 0.0, 0.5) is None
    assert not b.set("cam", "body_n", (math.nan, 0, 0), (0, 0, 0, 1), 0.0)
    assert not b.set("cam", "body_q", (0, 0, 0), (0, 0, 0, 0), 0.0)
    assert b.set("cam", "body_b", (1, 0, 0), (0, 0, 0, 1), 0.0)
    assert not b.set("cam", "body_c", (1, 0, 0), (0, 0, 0, 1), 0.0), "full"
    # of two transforms of a frame, the newer stamp holds, whichever arrives last (#26 §3)
    assert b.set("cam", "body_b", (3, 0, 0), (0, 0, 0, 1), 2.0)
    assert not b.set("cam", "body_b", (9, 0, 0), (0, 0, 0, 1), 1.0), "older"
    assert b.origin_in("cam", "body_b", 2.0, 0.5) == pytest.approx((3.0, 0.0, 0.0))
    assert b.counts == {"transforms": 5, "invalid": 2, "full": 1, "older": 1}


def test_persons_give_voices_their_bodies_while_tracked():
    """REP-155 association: a person's voice_id -> its body_id; a person who leaves the tracked list
    takes both along; bad ids, a cap on persons and a voice two persons claim are counted."""
    from collections import Counter

    from gazemimic.runtime.ros2.persons import Persons, valid_ids

    counts: Counter = Counter()
    persons = Persons(lambda reason, _detail: counts.update([reason]), max_persons=3)
    persons.track(valid_ids(["p1", "p2", "p1", "bad id"], 4096, persons._count, "person"))
    assert persons.tracked == ["p1", "p2"] and counts["bad_or_duplicate_person_ids"] == 1
    persons.associate("p1", "body_id", "ben")
    persons.associate("p1", "voice_id", "v7")
    persons.associate("p2", "voice_id", "v3")
    assert persons.voice_bodies() == {"v7": "ben"}, "p2 has no body yet"
    persons.associate("p2", "body_id", "anna")
    assert persons.voice_bodies() == {"v7": "ben", "v3": "anna"}
    persons.associate("p2", "body_id", "")  # REP-155: no body any more
    assert persons.voice_bodies() == {"v7": "ben"}
    persons.associate("p2", "body_id", "../x")
    assert counts["bad_person_association"] == 1 and persons.body_of("p2") is None
    persons.track(["p2", "p3", "p4", "p5"])
    assert persons.tracked == ["p2", "p3", "p4"] and counts["persons_over_limit"] == 1, "the ones already kept first"
    assert persons.voice_bodies() == {} and persons.body_of("p1") is None, "p1 left: its ids went with it"
    persons.associate("p1", "body_id", "ben")
    assert persons.body_of("p1") is None, "a late message of a person who left"
    for p, body in (("p3", "carl"), ("p4", "dora")):
        persons.associate(p, "voice_id", "v9")
        persons.associate(p, "body_id", body)
    assert persons.voice_bodies() == {"v9": "carl"} and counts["voice_of_two_persons"] == 1


def test_skeleton2d_arms_lifted_for_the_rules():
    """A Skeleton2D with the right arm raised and waved drives the skeleton's waving rule (the Kinect
    path's own); hanging arms give no gesture; a missing point gives no arms at all, and a body without
    a skeleton has unknown gestures, no action (#26 §1: no invented arms)."""
    require_cyclonedds()
    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import ACTION_CODES, load_scenario
    from gazemimic.runtime.people import SceneTracker
    from gazemimic.runtime.perception_frame import PerceptionFrame, Person, camera_to_base
    from gazemimic.runtime.ros2.source import lift_arms
    from gazemimic.runtime.ros2.types import NormalizedPointOfInterest2D as P
    from gazemimic.runtime.rules import SkeletonGestures, room_objects_xz

    def skeleton(wrist_r):
        pts = [P(0.0, 0.0, 0.0) for _ in range(18)]
        for k, xy in {
            1: (0.5, 0.3),
            2: (0.45, 0.32),
            3: (0.42, 0.45),
            4: (0.42, 0.55),
            5: (0.55, 0.32),
            6: (0.58, 0.45),
            7: (0.58, 0.55),
            8: (0.47, 0.6),
            11: (0.53, 0.6),
        }.items():
            pts[k] = P(*xy, 0.9)
        if wrist_r is not None:  # the right arm up (the person's right); else both hang
            pts[3], pts[4] = P(0.40, 0.2, 0.9), P(*wrist_r, 0.9)
        return pts

    hip = (0.0, -0.2, 2.0)  # 2 m ahead
    up = lift_arms(skeleton((0.40, 0.1)), hip, 60, 45)
    assert up["hand_right"][1] > up["shoulder_right"][1] + 0.3, "the raised hand is above the shoulder"
    assert up["hand_left"][1] < up["shoulder_left"][1], "the other hangs"
    assert up["shoulder_right"][0] < up["shoulder_left"][0], "the person's right is the viewer's left (facing)"
    broken = skeleton((0.40, 0.1))
    broken[6] = P(math.nan, 0.5, 0.9)
    assert lift_arms(broken, hip, 60, 45) is None
    sc = load_scenario(SCENARIO2)
    head, floor = (0.0, 0.4, 2.0), (hip[0], hip[2])
    gestures, scene = SkeletonGestures(DEFAULTS, room_objects_xz(sc)), SceneTracker(sc, DEFAULTS)
    for k in range(30):  # 1.5 s of waving at 20 Hz: the wrist left and right above the shoulder
        arms = lift_arms(skeleton((0.36 if k % 6 < 3 else 0.44, 0.1)), hip, 60, 45)
        cues = gestures.observe(k / 20, {"anna": {"head": head, "spine_base": hip, **arms}}, {"anna": floor})
        scene.update(PerceptionFrame(k / 20, (Person("anna", camera_to_base(head), **cues["anna"]),)))
    step = scene.step()
    slot = scene.slots()["anna"]
    assert cues["anna"]["waving"] and step.action[[e.id for e in sc.entities].index(slot)] == ACTION_CODES["waving"]
    hanging = {"head": head, "spine_base": hip, **lift_arms(skeleton(None), hip, 60, 45)}
    still = SkeletonGestures(DEFAULTS, room_objects_xz(sc))
    for k in range(30):
        cues = still.observe(k / 20, {"anna": hanging}, {"anna": floor})
    assert not any(cues["anna"].values()), cues
    # a body without a skeleton: its gestures are unknown (None), not those of invented arms, and give no action
    scene = SceneTracker(sc, DEFAULTS)
    for k in range(30):
        scene.update(PerceptionFrame(k / 20, (Person("anna", camera_to_base(head)),)))
    assert Person("anna", (2.0, 0.0, 0.4)).waving is None and scene.step().action.max() == ACTION_CODES["idle"]


def test_ros2_modules_import_no_training_stack():
    require_cyclonedds()
    code = (
        "import sys, gazemimic.runtime.ros2.source, gazemimic.runtime.ros2.robot; "
        "print([m for m in sys.modules if m.split('.')[0] in ('torch', 'lightning', 'mlflow', 'pandas', 'sklearn')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


# --- round trips -----------------------------------------------------------------------------------


SETTLE_S = 1.0  # the head's turn after the model's first decision (smoothing and the speed limit)


def turns(log: list[dict], t0: float, t1: float) -> float:
    """The median yaw (viewer's frame, deg) over loop time [t0, t1), from SETTLE_S after the model's first
    decision on: when the stack's first transforms arrive (DDS discovery, /tf_static) depends on the
    machine's load, and the head cannot turn before the model decides."""
    decided = [r["t"] for r in log if r.get("state") == "model"]
    assert decided, "the model never decided: no body was located"
    start = max(t0, decided[0] + SETTLE_S)
    yaws = [r["yaw_deg"] for r in log if start <= r["t"] < t1]
    assert len(yaws) >= 5, f"the model decided first at {decided[0]:.1f} s: too late for [{t0}, {t1})"
    return statistics.median(yaws)


def test_rclpy_stack_to_joint_angles_turns_toward_the_speaker(salience_model, rclpy_python, tmp_path):
    """The real thing: an rclpy node publishes ROS4HRI bodies, TF and speaking flags; the runtime runs
    the model and an rclpy subscriber on /joint_angles gets HeadYaw within the limits, toward ben
    (right, HeadYaw < 0) while he speaks, then toward anna (left, HeadYaw > 0), then ahead."""
    script = {
        "duration_s": 16,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[4.0, 10.0, "ben"], [10.5, 16.0, "anna"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script)
    log, peer = r["log"], r["peer"]
    print(
        f"\nrclpy peer ({peer['rmw']}) received {len(peer['received'])} JointAnglesWithSpeed; "
        f"first {peer['received'][:1]}, last {peer['received'][-1:]}"
    )
    assert [x["step"] for x in log] == list(range(len(log))) and log[-1]["skipped"] == 0
    sent = commands(peer, "JointAnglesWithSpeed")
    n = assert_within_limits(sent, log)
    assert n >= 0.8 * len(log), f"{n} of {len(log)} commands arrived"
    assert all(0.0 < m[4] <= 1.0 and m[5] == 0 for m in peer["received"]), "speed is a fraction, relative 0"
    assert turns(log, 6.0, 10.0) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben while he speaks"
    assert turns(log, 13.0, 15.5) == pytest.approx(LEFT_BIN, abs=1.0), "toward anna while she speaks"
    assert max(sent) > 0.4 and min(sent) < -0.4, "the robot got both turns (HeadYaw + = left)"
    assert r["status"]["perception"]["tracked"] == 2


def test_rclpy_runtime_is_a_lifecycle_node_with_parameters(salience_model, rclpy_python, tmp_path):
    """#26 §3, the runtime as a ROS 2 node (transport=rclpy, rclpy from the ros-* wheels as a sourced ROS
    install gives it): the peer sees it as /gazemimic in the graph, reads its parameters (a --params-file
    and a -p override in force), sets them as `ros2 param set` does (a value out of range and a read-only
    topic refused with the reason, a live one taken), and drives its lifecycle: deactivated, no head
    command arrives; activated, they resume toward the speaker; shut down, the run ends with the head
    brought back ahead."""
    params_file = tmp_path / "gazemimic.yaml"
    params_file.write_text(
        "gazemimic:\n  ros__parameters:\n    robot:\n      limit: 90.0\n    perception:\n      hfov: 70.0\n"
    )
    script = {
        "duration_s": 20,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[3.0, 20.0, "ben"]],
        "calls": [
            [1.0, "nodes"],
            [1.5, "state"],
            [2.0, "get", ["robot.limit", "perception.hfov", "perception.vfov", "robot.topic"]],
            [2.5, "set", {"perception.hfov": 500.0}],
            [2.6, "set", {"robot.topic": "/elsewhere"}],
            [2.7, "set", {"perception.tf_timeout": 1.0}],
            [10.0, "lifecycle", "deactivate"],
            [10.2, "state"],
            [13.0, "lifecycle", "activate"],
            [17.0, "lifecycle", "shutdown"],
        ],
    }
    r = round_trip(
        tmp_path,
        model=salience_model,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        perception="ros2:transport=rclpy",
        robot="ros2:transport=rclpy",
        robot_args=("--ros-args", "--params-file", str(params_file), "-p", "perception.vfov:=50.0")
        + ("-p", "robot.limt:=9.0"),  # a typo
        robot_rclpy=True,
    )
    peer = r["peer"]
    calls = {(kind, i): (sent, done, answer) for i, sent, done, kind, answer in peer["calls"]}
    assert len(calls) == len(script["calls"]), f"unanswered: {peer['calls']}\n{r['robot_out'][-3000:]}"
    assert "/gazemimic" in calls["nodes", 0][2], "ros2 node list names it"
    assert calls["state", 1][2] == "active", "it configures and activates itself (autostart)"
    assert calls["get", 2][2] == [90.0, 70.0, 50.0, "/joint_angles"], "the params file, -p and the spec"
    ((ok, why),) = calls["set", 3][2]
    assert not ok and "perception.hfov" in why and "179" in why, why
    ((ok, why),) = calls["set", 4][2]
    assert not ok and "read-only" in why, why
    assert calls["set", 5][2] == [[True, ""]]
    assert calls["lifecycle", 6][2] and calls["lifecycle", 8][2] and calls["lifecycle", 9][2]
    assert calls["state", 7][2] == "inactive"
    off, on = calls["lifecycle", 6][1], calls["lifecycle", 8][1]  # when the peer got each answer
    heads = [(t, angles[0]) for t, _k, _n, angles, *_ in peer["received"]]
    assert all(abs(a) <= math.radians(90.0) + 1e-6 for _t, a in heads), "robot.limit from the params file"
    assert not [t for t, _a in heads if off + 0.3 < t < on - 0.05], "inactive: no head command"
    before = [a for t, a in heads if 7.0 <= t < off]
    after = [a for t, a in heads if on + 1.0 <= t < 16.5]
    assert before and after, "commands before the deactivation and after the activation"
    assert math.degrees(statistics.median(before)) == pytest.approx(-RIGHT_BIN, abs=1.0), "toward ben (HeadYaw -)"
    assert math.degrees(statistics.median(after)) == pytest.approx(-RIGHT_BIN, abs=1.0), "and again, active"
    assert heads[-1][1] == 0.0 and heads[-1][0] < 19.5, "shut down: the head ahead, the run over before its end"
    assert "stopped by stop" in r["robot_out"]
    assert "robot.limt is not a parameter of this node (ignored)" in r["robot_out"], "a typo is said"
    stats = json.loads(r["robot_out"].split("; robot ", 1)[1].splitlines()[0])  # the run's last line
    assert stats["transport"] == "rclpy" and stats["inactive_steps"] >= 20, stats


def test_rclpy_node_with_use_sim_time_takes_a_rosbag_s_stamps(salience_model, rclpy_python, tmp_path):
    """A rosbag replay (`ros2 bag play --clock`): /clock runs from 5000 s and every transform is stamped on
    it, an hour and more from the wall clock. The node with `-p use_sim_time:=true` judges the stamps by
    that clock, as tf2 would: none is stale, and the head turns to the speaker."""
    script = {
        "duration_s": 11,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[1.0, 11.0, "ben"]],
        "sim_clock": 5000.0,
    }
    r = round_trip(
        tmp_path,
        model=salience_model,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        perception="ros2:transport=rclpy",
        robot="ros2:transport=rclpy",
        robot_args=("--ros-args", "-p", "use_sim_time:=true"),
        robot_rclpy=True,
    )
    stats = r["status"]["perception"]
    assert not stats.get("tf_stale_stamp") and not stats.get("tf_future_stamp"), stats
    assert stats["frames"] > 50, stats
    assert turns(r["log"], 7.0, 10.5) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben"


def test_rclpy_person_voice_speaks_for_its_body(salience_model, rclpy_python, tmp_path):
    """REP-155 persons from a real rclpy node: p1 = body ben + voice v7, p2 = body anna + voice v3, their
    body_id/voice_id latched (published once, before the runtime joins). The head turns toward ben
    while v7 speaks, toward anna while v3 speaks; once p2 leaves /humans/persons/tracked, v3 speaks
    for nobody and the head goes back ahead."""
    script = {
        "duration_s": 18.5,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "persons": {"p1": {"body": "ben", "voice": "v7"}, "p2": {"body": "anna", "voice": "v3", "until": 15.5}},
        # the window fills from the first located body (/tf_static takes ~3 s to arrive): v7 from 5 s
        "speaking": [[5.0, 11.0, "v7"], [11.5, 18.5, "v3"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script)
    log, stats = r["log"], r["status"]["perception"]
    print(f"\nperception stats: {json.dumps(stats)}")
    assert_within_limits(commands(r["peer"], "JointAnglesWithSpeed"), log)
    assert turns(log, 7.0, 11.0) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben while v7 (p1's voice) speaks"
    assert turns(log, 13.5, 15.5) == pytest.approx(LEFT_BIN, abs=1.0), "toward anna while v3 (p2's voice) speaks"
    late = [x["target_deg"] for x in log if x["t"] >= 16.5]
    assert late and all(t == 0.0 for t in late), "p2 left: v3 speaks for no body"
    assert stats["persons"] == 1 and stats["voice_bodies"] == {"v7": "ben"}
    assert stats["speaking_unplaced"] > 0, "v3 after p2 left"


def present_azimuths(rec: dict, names: list[str]) -> list[float]:
    """The azimuths (deg, viewer's frame) of the person slots present in one log record's features."""
    f = dict(zip(names, rec["features"]))
    return sorted(f[n.replace("_present", "_azimuth")] * 90 for n in names if n.endswith("_present") and f[n] == 1)


def test_cyclone_head_frame_gives_the_azimuth(salience_model, cyclone, tmp_path):
    """ben's body_<id> is straight ahead, his head_<id> 30 deg right: the head frame is where he is
    (his azimuth feature, and where his voice is heard), so the head turns right while he speaks."""
    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import load_scenario

    bodies = {"anna": BODIES["anna"], "ben": [2.0, 0.0, -0.3]}
    script = {
        "duration_s": 12,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": bodies,
        "heads": {"ben": [1.73, -1.0, 0.3]},
        "speaking": [[3.0, 12.0, "ben"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="cyclone", peer_python=cyclone, script=script)
    log, names = r["log"], load_scenario(SCENARIO2).feature_names
    assert_within_limits(commands(r["peer"], "JointAnglesWithSpeed"), log)
    seen = [present_azimuths(x, names) for x in log if x["t"] >= 2.0 and x["features"] is not None]
    assert seen and all(a == pytest.approx([-29.3, 29.3], abs=1.0) for a in seen), seen[-1:]
    assert turns(log, 5.0, 10.5) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben's head while he speaks"


def test_cyclone_voice_frame_without_a_body_is_a_sound(salience_model, cyclone, tmp_path):
    """v9 has no body but a voice_v9 frame at the door's azimuth (72 deg right, far from anna and ben):
    its speech is a non-human sound there, the door's; v8 speaks with neither and is counted."""
    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import load_scenario

    script = {
        "duration_s": 12,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "voice_frames": {"v9": [1.34, -4.28, 0.0]},
        "speaking": [[3.0, 12.0, "v9"], [3.0, 12.0, "v8"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="cyclone", peer_python=cyclone, script=script)
    log, stats, names = r["log"], r["status"]["perception"], load_scenario(SCENARIO2).feature_names
    assert_within_limits(commands(r["peer"], "JointAnglesWithSpeed"), log)
    during = [dict(zip(names, x["features"])) for x in log if 5.0 <= x["t"] < 10.5]
    assert during and all(f["door_open"] == 1 for f in during), "the door's first sound stimulus"
    assert all(f[n] == 0 for f in during for n in names if n.endswith("_talking")), "no person speaks"
    assert turns(log, 5.0, 10.5) == pytest.approx(DOOR_BIN, abs=1.0), "toward the sound"
    assert stats["speaking_unplaced"] > 0, "v8: no body, no frame"


def test_rclpy_joint_state_and_a_vanishing_stack(salience_model, rclpy_python, tmp_path):
    """sensor_msgs/JointState on a controller topic; the whole ROS4HRI stack stops at 10 s: the head
    holds for silence_timeout_s + silence_hold_s, then eases back ahead, as for UDP."""
    script = {
        "duration_s": 16,
        "rate_hz": 10,
        "robot": "joint_state",
        "topic": "/head_controller/commands",
        "bodies": BODIES,
        "speaking": [[2.0, 16.0, "ben"]],
        # late enough for a loaded machine: the robot starts after the peer, /tf_static and the window follow
        "stop_at": 10.0,
    }
    r = round_trip(
        tmp_path,
        model=salience_model,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        robot="ros2:type=joint_state,topic=/head_controller/commands",
    )
    log, peer = r["log"], r["peer"]
    sent = commands(peer, "JointState")
    assert_within_limits(sent, log)
    assert all(m[4] and 0 <= m[4][0] <= math.radians(DEFAULTS.max_speed_deg_s) + 1e-6 for m in peer["received"]), (
        "velocity: what the step needs, at most the speed limit"
    )
    assert turns(log, 8.0, 10.0) == pytest.approx(RIGHT_BIN, abs=1.0)
    states = [x["state"] for x in log if x["t"] >= 10.0]
    assert "hold" in states and "ease" in states, states
    held = [x for x in log if x["state"] == "hold"]
    assert all(abs(x["target_deg"] - RIGHT_BIN) < 1e-6 for x in held), "the head holds its target"
    assert abs(log[-1]["yaw_deg"]) < 1.0, "then eases back ahead"
    assert "perception silent" in r["robot_out"]
    # /diagnostics (#26 §3): OK while it decides, WARN naming the stale perception once the stack stopped
    diagnostics = r["peer"]["diagnostics"]
    assert {name for _t, _level, name, _m, _v in diagnostics} == {"gazemimic: robot loop"}
    levels = [(level, values["state"], message) for _t, level, _n, message, values in diagnostics]
    assert (0, "model", "model") in levels
    stale = [x for x in levels if x[1] in ("hold", "ease")]
    assert stale and all(level == 1 and message.startswith("perception stale") for level, _s, message in stale)
    assert levels.index(stale[0]) > levels.index((0, "model", "model")), "stale after deciding"


def test_rclpy_joint_trajectory_reaches_a_trajectory_controller(salience_model, rclpy_python, tmp_path):
    """#26 §3: trajectory_msgs/JointTrajectory on /head_controller/joint_trajectory (the default topic of
    type=joint_trajectory), as a ros2_control joint_trajectory_controller takes it: one point per command,
    reached one loop period after it arrives (stamp 0: start now); the head turns toward the speaker."""
    script = {
        "duration_s": 11,
        "rate_hz": 10,
        "robot": "joint_trajectory",
        "topic": "/head_controller/joint_trajectory",
        "bodies": BODIES,
        "speaking": [[1.0, 11.0, "ben"]],
    }
    r = round_trip(
        tmp_path,
        model=salience_model,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        robot="ros2:type=joint_trajectory",
    )
    log, received = r["log"], r["peer"]["received"]
    assert received and all(m[1] == "JointTrajectory" for m in received)
    # one loop period (0.1 s); the closing ramp to ahead runs at 20 Hz
    assert {round(reach, 6) for *_, reach, _ in received} == {0.1, 0.05} and all(m[-1] == 0 for m in received)
    assert_within_limits(commands(r["peer"], "JointTrajectory"), log)
    assert turns(log, 7.0, 9.0) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben"


@pytest.mark.parametrize(
    "robot_type, transport", [("float64_array", "cyclonedds"), ("joint_state", "cyclonedds"), ("joint_state", "rclpy")]
)
def test_rclpy_forward_command_controller_and_a_type_that_does_not_match(
    salience_model, rclpy_python, tmp_path, robot_type, transport
):
    """std_msgs/Float64MultiArray for a forward_command_controller's /head_controller/commands; and the
    collision of docs/ros2.md's old example (a JointState command on that topic): nothing is delivered,
    which DDS never says, so the robot says it, in one warning naming both types; the node (transport
    rclpy) finds it in the ROS graph."""
    script = {
        "duration_s": 6,
        "rate_hz": 10,
        "robot": "float64_array",
        "topic": "/head_controller/commands",
        "bodies": BODIES,
        "speaking": [[1.0, 6.0, "ben"]],
    }
    robot = f"ros2:type={robot_type},topic=/head_controller/commands,transport={transport}"
    r = round_trip(
        tmp_path,
        model=salience_model,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        robot=robot,
        robot_rclpy=transport == "rclpy",
    )
    received, out = r["peer"]["received"], r["robot_out"]
    warning = "has an endpoint of type std_msgs/msg/Float64MultiArray, this robot publishes sensor_msgs/msg/JointState"
    if robot_type == "float64_array":
        assert received and all(m[1] == "Float64MultiArray" and len(m[3]) == 1 for m in received)
        assert received[-1][3] == [0.0], "the head is sent back ahead on exit"
        assert "has an endpoint of type" not in out
    else:
        assert not received
        assert out.count(warning) == 1, out[-3000:]
        assert "type=float64_array publishes that type" in out


@pytest.fixture(scope="module")
def walker_pointer(tmp_path_factory):
    """An untrained pointer of tests/fixtures/rooms/walker.yaml (one person, `guest`) attending to her."""
    import pointer_model

    walker = Path(__file__).resolve().parents[1] / "fixtures/rooms/walker.yaml"
    edges = [-90.0, -50.0, -10.0, 30.0, 70.0, 90.0]
    return pointer_model.build(tmp_path_factory.mktemp("walker"), walker, edges=edges, ahead_bias=-20.0)


def test_rclpy_a_walking_person_is_followed_and_named_in_gaze(walker_pointer, rclpy_python, tmp_path):
    """#26 §2-3 over real DDS: ben (person p1) walks from 30 deg right to 30 deg left; with the pointer
    (aim entity) the head follows his live azimuth step by step, not in 40-deg class steps, and the robot
    says whom it looks at: hri_msgs/Gaze, sender the robot (empty), receiver p1."""
    script = {
        "duration_s": 14,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": {"ben": BODIES["ben"]},
        "walks": {"ben": [7.0, 12.0, BODIES["anna"]]},
        "persons": {"p1": {"body": "ben", "voice": "v7"}},
        "speaking": [[1.0, 14.0, "v7"]],
    }
    r = round_trip(tmp_path, model=walker_pointer, backend="rclpy", peer_python=rclpy_python, script=script)
    log, gazes = r["log"], r["peer"]["gazes"]
    assert_within_limits(commands(r["peer"], "JointAnglesWithSpeed"), log)
    decided = [x for x in log if x["state"] == "model"]
    assert decided and {x["attended"] for x in decided} == {"guest"} and {x["attended_id"] for x in decided} == {"p1"}
    walking = [x for x in decided if 7.5 <= x["t"] < 11.5]
    targets = [x["target_deg"] for x in walking]
    assert len(walking) > 30 and len(set(targets)) > 20, "his azimuth, step by step"
    assert all(x["aim"] == "entity" and abs(x["target_deg"] - x["features"][1] * 90.0) < 0.01 for x in walking)
    assert targets[0] > 0.0 > targets[-1] and targets[0] - targets[-1] > 25.0, "right to left"
    assert gazes and all(g == ["", "p1"] for g in gazes), gazes[:5]
    # visualization_msgs/MarkerArray for RViz: an arrow and a label per candidate, the attended one red
    markers = r["peer"]["markers"]
    assert markers and all(m[4] == "base_link" for array in markers for m in array)
    last = markers[-1]
    assert sorted(m[0] for m in last) == [0, 0, 9, 9], last  # guest and "ahead"
    (red,) = [m for m in last if m[0] == 9 and m[2] == 0.9]
    assert re.fullmatch(r"guest \(p1\) (0\.\d\d|1\.00)", red[1]) and red[1] != "guest (p1) 0.00", red
    assert '"gazes": ' in r["robot_out"], "the robot's stats count them"


def test_rclpy_the_head_tilts_to_the_attended_person_s_head(walker_pointer, rclpy_python, tmp_path):
    """#26 §2 pitch over real DDS: ben's head_<id> frame stands 0.55 m above base_link at 2.04 m, 15.1 deg
    up from a head at the frame's height (runtime.head_height_m 0). With pitch_joint= each
    JointTrajectory names the pan and the tilt joint, the tilt going to -15.1 deg (+ = down, as NAO's
    HeadPitch) while the pointer attends to him; at the end both come back to 0."""
    script = {
        "duration_s": 11,
        "rate_hz": 10,
        "robot": "joint_trajectory",
        "topic": "/head_controller/joint_trajectory",
        "bodies": {"ben": BODIES["ben"]},
        "heads": {"ben": [1.73, -1.0, 0.1]},  # the camera frame sits 0.45 m above base_link
        "persons": {"p1": {"body": "ben", "voice": "v7"}},
        "speaking": [[1.0, 11.0, "v7"]],
    }
    robot = "ros2:type=joint_trajectory,joint=head_pan_joint,pitch_joint=head_tilt_joint,pitch_limit=40"
    r = round_trip(
        tmp_path, model=walker_pointer, backend="rclpy", peer_python=rclpy_python, script=script, robot=robot
    )
    log, received = r["log"], r["peer"]["received"]
    up = math.degrees(math.atan2(0.55, math.hypot(1.78, 1.0)))
    assert received and all(m[2] == ["head_pan_joint", "head_tilt_joint"] and len(m[3]) == 2 for m in received)
    decided = [x for x in log if x["state"] == "model" and x["attended"] == "guest"]
    assert len(decided) > 20 and all(x["pitch_target_deg"] == pytest.approx(up, abs=0.01) for x in decided)
    tilts = [m[3][1] for m in received if m[0] >= decided[0]["t"] + 2.0 and m[0] < script["duration_s"] - 1.5]
    assert tilts and statistics.median(tilts) == pytest.approx(-math.radians(up), abs=math.radians(0.5))
    assert received[-1][3] == [0.0, 0.0], "ahead and level at the end"


@pytest.fixture(scope="module")
def object_pointer(tmp_path_factory):
    """An untrained pointer of scenario 2 whose attention goes to the room's entities, its objects among
    them (seed 1: on the replay it attends the screen, the mobile, the door, the phone and the shelf)."""
    import pointer_model

    return pointer_model.build(tmp_path_factory.mktemp("objects"), seed=1, ahead_bias=-20.0)


def test_rclpy_objects_from_tf_and_one_not_seen_is_never_attended(object_pointer, rclpy_python, tmp_path):
    """#26 §1 over real DDS: `objects=tf` takes the room's objects from their `object_<id>` frames. Only the
    door is published, at 40 deg right (the room file has it at 72): the head aims at it where it is, and
    the screen, the phones and the shelf, which are not in this scene, are never attended. The same
    perception read through the room file's places attends them (checked on the logged windows)."""
    from collections import Counter

    import numpy as np

    from gazemimic.runtime.card import verified_card
    from gazemimic.runtime.loop import Decider

    door_cam = at(40.0, 3.0)
    script = {
        "duration_s": 12,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[1.0, 12.0, "ben"]],
        "object_frames": {"door": door_cam},
        "stimuli": [[8.5, 12.0, "door", "open"]],
    }
    # the untrained model's classes are arbitrary: no class guard (runtime.aim_margin_deg 180), so that an
    # attended entity is aimed at, wherever the class is: the params.yaml of the robot's working folder
    (tmp_path / "rt").mkdir()
    (tmp_path / "rt" / "params.yaml").write_text("runtime: {aim_margin_deg: 180}\n")
    r = round_trip(
        tmp_path,
        model=object_pointer,
        backend="rclpy",
        peer_python=rclpy_python,
        script=script,
        perception="ros2:objects=tf",
    )
    log, stats = r["log"], r["status"]["perception"]
    unseen = {"screen", "phone", "mobile", "shelf"}
    decided = [x for x in log if x["state"] == "model"]
    assert len(decided) >= 20 and not unseen & {x["attended"] for x in decided}, {x["attended"] for x in decided}
    assert stats["objects_unseen"] > 0
    print(f"\nattended: {Counter(x['attended'] for x in decided)}")
    door_deg = math.degrees(math.atan2(-door_cam[1], door_cam[0] + 0.05))  # base_link: the camera 5 cm ahead
    at_door = [x for x in decided if x["attended"] == "door" and x["aim"] == "entity"]
    assert at_door, "the door is attended once it opens (8.5 s)"
    assert all(x["target_deg"] == pytest.approx(door_deg, abs=0.01) for x in at_door), "where it is, not at 72 deg"
    # the same windows through the card's places: the unseen objects would have been attended
    decider = Decider(object_pointer, verified_card(object_pointer))
    rows = [x["features"] for x in log if x["features"] is not None]
    card_attended = set()
    for k in range(30, len(rows) + 1):
        _, attention = decider.infer(np.asarray([rows[k - 30 : k]], dtype=np.float32))
        card_attended.add(decider.attended(attention, decider.directions(np.asarray(rows[k - 1])))[0])
    assert unseen & card_attended, card_attended


def test_rclpy_transforms_stamped_an_hour_away_are_refused(salience_model, rclpy_python, tmp_path):
    """#26 §3: stamps, not arrival. anna's transforms are stamped an hour ago, ben's an hour ahead: neither
    is located (both counted), so the ids without positions are silence and the head never leaves ahead;
    carl, stamped now, is the one the loop sees."""
    script = {
        "duration_s": 9,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": {**BODIES, "carl": [2.0, 0.0, -0.3]},
        "tf_stamp_offsets": {"body_anna": -3600.0, "body_ben": 3600.0},
        "speaking": [[1.0, 9.0, "ben"], [1.0, 9.0, "anna"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script)
    log, stats = r["log"], r["status"]["perception"]
    assert stats["tf_stale_stamp"] > 0 and stats["tf_future_stamp"] > 0
    assert stats["kept"] == ["carl"], "only the body stamped now is located"
    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import load_scenario

    names = load_scenario(SCENARIO2).feature_names
    seen = [present_azimuths(x, names) for x in log if x["features"] is not None]
    assert seen and all(len(a) == 1 and abs(a[0]) < 5.0 for a in seen), "one person, ahead: carl"


def test_rclpy_a_body_with_no_skeleton_yields_no_gesture(salience_model, rclpy_python, tmp_path):
    """#26 done-when: ben publishes a Skeleton2D with his arms crossed, anna none. Ben's person slot gets
    the arms-crossed action (code 3) from his skeleton, and the salience model turns the head to him;
    anna's gestures are unknown (counted), never guessed from invented arms, so her slot stays idle."""
    script = {
        "duration_s": 13,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "skeletons": {"ben": [1.0, "arms_crossed"]},
    }
    r = round_trip(tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script)
    log, stats = r["log"], r["status"]["perception"]
    names = json.loads(salience_model.with_name("model.json").read_text())["feature_names"]
    actions = [k for k, name in enumerate(names) if name.endswith("_action")]
    feats = [rec["features"] for rec in log if rec.get("features")]
    # both are "entering" (code 5) for a while after they are first seen, which is later on a loaded machine
    entering = [j for j, f in enumerate(feats) if any(f[k] == pytest.approx(5 / 6, abs=1e-3) for k in actions)]
    late = feats[(entering[-1] + 1 if entering else 0) :]
    assert len(late) >= 20, f"{len(late)} steps after the entering phase"
    crossed = {k for feats in late for k in actions if feats[k] == pytest.approx(3 / 6, abs=1e-3)}
    assert len(crossed) == 1, f"one person slot (ben's) has arms crossed: {crossed}"
    idle = [[f[k] for k in actions if k not in crossed] for f in late]
    assert all(v == 0.0 for row in idle for v in row), f"anna's slot stays idle: {idle}"
    assert stats["gestures_unknown"] > 0 and stats["gestures_from_skeleton"] > 0, stats
    assert turns(log, 10.0, 12.5) == pytest.approx(RIGHT_BIN, abs=1.0), "the head goes to the one who gestures"


def test_rclpy_two_people_speaking_at_once_are_both_speaking(salience_model, rclpy_python, tmp_path):
    """#26 §1: is_speaking per voice. anna and ben speak at the same time from 2 s: from when both bodies
    are located, both of their person slots are talking in every step, not one beam taking turns."""
    script = {
        "duration_s": 8,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[2.0, 8.0, "anna"], [2.0, 8.0, "ben"]],
    }
    r = round_trip(tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script)
    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import load_scenario

    names = load_scenario(SCENARIO2).feature_names
    both = []
    for x in r["log"]:
        if x["features"] is None or x["t"] < 5.0:
            continue
        f = dict(zip(names, x["features"]))
        present = [n[: -len("_present")] for n in names if n.endswith("_present") and f[n] == 1]
        both.append((len(present), sum(f[f"{who}_talking"] for who in present)))
    assert both and all(b == (2, 2) for b in both), both[:10]


def at(az_deg: float, dist_m: float = 2.0) -> list[float]:
    """A body's place in the camera frame (REP-103: x ahead, y left) at `az_deg` (viewer's frame, + = right)."""
    a = math.radians(az_deg)
    return [round(dist_m * math.cos(a), 4), round(-dist_m * math.sin(a), 4), -0.3]


def test_rclpy_a_seventh_person_who_walks_in_and_speaks_is_looked_at(salience_model, rclpy_python, tmp_path):
    """#26 done-when: sixteen people stand silent (more than scenario 2's four person slots, as many as
    one frame keeps, runtime.max_people); cleo walks in at 30 deg right and speaks. Her voice puts her among the
    people kept and in a person slot (a silent one gives way), and the head turns to her: nobody else is
    near that bin."""
    max_people = RuntimeParams().max_people

    azimuths = [-80.0 + 8.0 * k for k in range(12)] + [52.0, 62.0, 71.0, 80.0]  # -80..8, then past her bin
    assert len(azimuths) == max_people
    crowd = {f"p{k}": at(az) for k, az in enumerate(azimuths)}
    script = {
        # the peer outlives the robot by 2 s, not 1: seventeen bodies' discovery and TF take longer to start
        "duration_s": 14,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": {**crowd, "cleo": at(30.0)},
        "appears": {"cleo": 6.0},
        "speaking": [[7.0, 14.0, "cleo"]],
    }
    r = round_trip(
        tmp_path, model=salience_model, backend="rclpy", peer_python=rclpy_python, script=script, robot_duration_s=12
    )
    log, stats = r["log"], r["status"]["perception"]
    print(f"\nperception stats: {json.dumps(stats)}")
    assert_within_limits(commands(r["peer"], "JointAnglesWithSpeed"), log)
    assert turns(log, 9.5, 12.5) == pytest.approx(RIGHT_BIN, abs=1.0), "toward cleo while she speaks"
    assert stats["tracked"] == max_people + 1 and "cleo" in stats["kept"] and len(stats["kept"]) == max_people
    assert stats["bodies_over_limit"] > 0, "one of the seventeen was not kept in every step"


def test_cyclone_ids_listed_without_positions_are_silence(salience_model, cyclone, tmp_path):
    """#26 §1: /humans/bodies/tracked goes on, TF stops at 9 s. Perception that stops in part is silence:
    the head holds its target, then eases back ahead, and the model never steers it on an empty room."""
    script = {
        "duration_s": 14,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[2.0, 14.0, "ben"]],
        "tf_stop_at": 9.0,
    }
    r = round_trip(tmp_path, model=salience_model, backend="cyclone", peer_python=cyclone, script=script)
    log, stats = r["log"], r["status"]["perception"]
    assert turns(log, 5.0, 9.0) == pytest.approx(RIGHT_BIN, abs=1.0)
    after = [x for x in log if x["t"] >= 9.0]
    states = [x["state"] for x in after]
    assert "hold" in states and "ease" in states, states
    silent = states.index("hold")
    assert not {"model", "filling", "refilling"} & set(states[silent:]), "once silent, no decision on an empty room"
    assert all(abs(x["target_deg"] - RIGHT_BIN) < 1e-6 for x in after if x["state"] == "hold")
    assert abs(log[-1]["yaw_deg"]) < 1.0, "then eases back ahead"
    assert stats["ids_without_positions"] > 0


def test_cyclone_a_busy_tf_is_read_whole(salience_model, cyclone, tmp_path):
    """#26 §3: a busy /tf is not dropped. After each scene's transforms the peer sends 100 /tf messages of
    other frames (1,010 a second): every message is read, the oldest of each step too, so the bodies
    are located and the head turns to the speaker. (A reader of the newest 32 a step lost each step's
    body transforms, the oldest, and saw nobody.)"""
    script = {
        "duration_s": 10,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": BODIES,
        "speaking": [[1.0, 10.0, "ben"]],
        "tf_after": 100,
    }
    r = round_trip(tmp_path, model=salience_model, backend="cyclone", peer_python=cyclone, script=script)
    log, peer, stats = r["log"], r["peer"], r["status"]["perception"]
    print(f"\nperception stats: {json.dumps(stats)}; peer sent {peer['published']} scenes + {peer['tf_noise']} /tf")
    assert turns(log, 7.0, 9.0) == pytest.approx(RIGHT_BIN, abs=1.0), "toward ben"
    # the peer sends 101 /tf messages for each of the loop's steps (it starts before the robot, ends after it)
    assert stats["tf_messages"] >= 0.8 * 101 * len(log), "the tree read whole (32 a step was 0.32 of it)"
    assert [x["step"] for x in log] == list(range(len(log))) and log[-1]["skipped"] == 0, "every step ran"


def test_cyclone_stack_faults_nan_missing_tf_1000_ids_and_a_flood(salience_model, cyclone, tmp_path):
    """Bodies with NaN TF and with no TF, 1,000 tracked ids, and a flood of tracked lists and TF
    (200 extra of each per 0.1 s for 4 s): every step runs, none skipped, and the head turns toward the one speaker;
    then the door opens (/gazemimic/stimuli) and the head turns to it, and back when it is off."""
    bodies = {**BODIES, "carl": [3.0, 0.0, -0.3], "dora": [2.0, 0.5, -0.3]}
    script = {
        "duration_s": 16,
        "rate_hz": 10,
        "robot": "joint_angles",
        "topic": "/joint_angles",
        "bodies": bodies,
        "speaking": [[3.0, 16.0, "anna"]],
        "nan_body": "carl",
        "missing_tf": ["dora"],
        "extra_ids": 1000,
        "flood": {"from": 5.0, "to": 9.0, "burst": 200},
        "stimuli": [[10.0, 11.5, "door", "open"], [12.0, 13.0, "door", "nonsense"]],  # the robot is up by then
    }
    r = round_trip(tmp_path, model=salience_model, backend="cyclone", peer_python=cyclone, script=script)
    log, peer, stats = r["log"], r["peer"], r["status"]["perception"]
    print(f"\nperception stats: {json.dumps(stats)}")
    assert [x["step"] for x in log] == list(range(len(log))) and log[-1]["skipped"] == 0, "every step ran"
    sent = commands(peer, "JointAnglesWithSpeed")
    assert_within_limits(sent, log)
    assert turns(log, 6.0, 10.0) == pytest.approx(LEFT_BIN, abs=1.0), "toward anna, through the flood"
    # the peer's script clock and the loop's start a few tenths apart (process start-up), so the door's
    # 1.5 s is looked for in a window that covers either offset: the head gets there and holds it
    at_door = [x for x in log if 10.0 <= x["t"] < 12.5 and abs(x["yaw_deg"] - DOOR_BIN) <= 1.0]
    assert len(at_door) >= 4, "toward the door while it opens (held for at least 0.4 s)"
    assert turns(log, 13.5, 15.0) == pytest.approx(LEFT_BIN, abs=1.0), "back to anna once it is off"
    assert stats["unknown_stimulus"] > 0
    assert stats["tf_invalid"] > 0, "the NaN body's transforms were refused"
    assert stats["bodies_without_tf"] > 1000, "carl, dora and the 1,000 ids without TF are not seen"
    assert sorted(stats["kept"]) == ["anna", "ben"] and stats["tracked"] == 1004
    # the peer publishes as fast as its CPU lets it, which the rest of the test suite shares: 1,200 on a
    # 2-core machine with half its time stolen, 800 in CI beside pytest's other work. The floor is what
    # makes it a flood for the loop: at least 10 extra scenes (tracked list + TF) for each of its 40 steps
    assert peer["flooded"] >= 400, f"the flood: {peer['flooded']} extra scenes (tracked list + TF each)"


def test_ros2_spec_errors_name_the_extra(monkeypatch):
    """Without a middleware (rclpy or cyclonedds), a ros2: spec says what to install (the plain runtime
    never imports one; the source module itself imports none, so only the middlewares are hidden)."""
    import builtins

    from rt_helpers import SCENARIO2

    from gazemimic.data.scenario import load_scenario
    from gazemimic.runtime.sources import open_perception

    real = builtins.__import__

    def no_dds(name, *a, **k):
        if name.split(".")[0] in ("cyclonedds", "rclpy"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *a, **k)

    for name in [m for m in sys.modules if m.split(".")[0] in ("cyclonedds", "rclpy")] + [
        "gazemimic.runtime.ros2.dds",
        "gazemimic.runtime.ros2.types",
        "gazemimic.runtime.ros2.node",
    ]:  # as if never installed: an earlier test in this process may have imported them
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.setattr(builtins, "__import__", no_dds)
    sc = load_scenario(SCENARIO2)
    with pytest.raises(GazemimicError, match=r"gazemimic\[ros2\]"):
        open_perception("ros2:", sc, sc.feature_names, DEFAULTS)
