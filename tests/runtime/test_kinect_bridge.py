"""The Kinect bridge's frame -> message conversion, without the SDK (pykinect2 is Windows-only)."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import pytest
from rt_helpers import SCENARIO2

from gazemimic.cli import main
from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import load_scenario
from gazemimic.errors import GazemimicError
from gazemimic.runtime import kinect_bridge as kb
from gazemimic.runtime import messages
from gazemimic.runtime.perception import UdpSource

NAN = float("nan")


def body(body_id=72057594037928001, tracked=True, head=(0.5, 0.3, 2.0), **over):
    joints = {
        "head": head,
        "spine_base": (0.5, -0.4, 2.1),
        "shoulder_left": (0.7, 0.1, 2.0),
        "shoulder_right": (0.3, 0.1, 2.0),
        "elbow_left": (0.8, -0.1, 2.0),
        "elbow_right": (0.2, -0.1, 2.0),
        "hand_left": (0.85, -0.3, 1.9),
        "hand_right": (0.15, -0.3, 1.9),
    }
    joints.update(over.pop("joints", {}))
    return {"id": body_id, "tracked": tracked, "joints": joints, "hand_left_state": 2, "hand_right_state": 3, **over}


def test_schema_and_axis_flip():
    m = kb.frame_to_message(12.3456, [body()], 0.31, 0.82, [{"object": "door", "event": "open"}])
    assert m["v"] == 1 and m["t"] == 12.346
    (b,) = m["bodies"]
    assert b["id"] == 72057594037928001 and b["tracked"] is True
    assert list(b["joints"]) == list(kb.JOINTS)  # the 8 joints, in schema order
    # Kinect +x is the sensor's left; the robot's +x is its right: x negated, y and z kept
    assert b["joints"]["head"] == [-0.5, 0.3, 2.0]
    # the person's own left/right are kept: their left hand (Kinect x 0.85, the sensor's left) is at robot x -0.85
    assert b["joints"]["hand_left"] == [-0.85, -0.3, 1.9]
    assert b["hand_left_state"] == "open" and b["hand_right_state"] == "closed"
    # the beam angle: + = the sensor's left in the SDK, + = the robot's right in the message
    assert m["audio"] == {"beam_angle_rad": -0.31, "confidence": 0.82}
    assert m["objects"] == [{"object": "door", "event": "open"}]


def test_coordinates_round_to_millimetres_and_zero_is_not_negative():
    m = kb.frame_to_message(0.0, [body(head=(0.0, 1.23456, 2.98765))], None, None)
    head = m["bodies"][0]["joints"]["head"]
    assert head == [0.0, 1.235, 2.988] and math.copysign(1.0, head[0]) == 1.0


@pytest.mark.parametrize(
    ("state", "name"),
    [
        (0, "unknown"),
        (1, "not_tracked"),
        (2, "open"),
        (3, "closed"),
        (4, "lasso"),
        (7, "unknown"),
        ("HandState_Lasso", "lasso"),
        ("HandState_NotTracked", "not_tracked"),
        ("open", "open"),
        (None, "unknown"),
    ],
)
def test_hand_states(state, name):
    assert kb.hand_state(state) == name


def test_untracked_bodies_and_untracked_joints():
    lost_hand = body(2, joints={"hand_right": (NAN, NAN, NAN)})
    inf_elbow = body(3, joints={"elbow_left": (0.1, math.inf, 2.0)})
    no_head = body(5, head=(NAN, NAN, NAN))
    m = kb.frame_to_message(1.0, [body(1, tracked=False), lost_hand, inf_elbow, no_head, body(4)], None, None)
    # empty slots are dropped; a body without all 8 joints finite is sent as untracked, id kept
    assert m["bodies"][:3] == [{"id": 2, "tracked": False}, {"id": 3, "tracked": False}, {"id": 5, "tracked": False}]
    assert m["bodies"][3]["id"] == 4 and m["bodies"][3]["tracked"] is True and len(m["bodies"][3]["joints"]) == 8


def test_joints_by_jointtype_value_and_extra_joints_ignored():
    by_type = {kb.JOINTS[name]: point for name, point in body()["joints"].items()}
    b = {"id": 9, "tracked": True, "joints": {**by_type, 2: (0.1, 0.0, 1.5), "knee_left": (0, 0, 1)}}
    (out,) = kb.frame_to_message(0.0, [b], None, None)["bodies"]
    assert out["joints"] == kb.frame_to_message(0.0, [body(9)], None, None)["bodies"][0]["joints"]
    assert out["hand_left_state"] == "unknown"  # no hand states given
    (partial,) = kb.frame_to_message(0.0, [{"id": 9, "tracked": True, "joints": {3: (0, 0, 1)}}], None, None)["bodies"]
    assert partial == {"id": 9, "tracked": False}


def test_duplicate_ids_and_empty_object_names():
    m = kb.frame_to_message(
        0.0,
        [body(1), body(1, head=(0, 0, 3.0))],
        None,
        None,
        [{"object": "", "event": "open"}, {"object": "door"}, {"object": "door", "event": "open"}],
    )
    assert [b["joints"]["head"][2] for b in m["bodies"]] == [2.0]
    assert m["objects"] == [{"object": "door", "event": "open"}]


def test_audio_is_null_without_a_full_reading():
    assert kb.frame_to_message(0, [], None, 0.5)["audio"] is None
    assert kb.frame_to_message(0, [], 0.2, None)["audio"] is None
    assert kb.frame_to_message(0, [], NAN, 0.5)["audio"] is None
    assert kb.frame_to_message(0, [], -0.87, 1.7)["audio"] == {"beam_angle_rad": 0.87, "confidence": 1.0}
    assert kb.frame_to_message(0, [], 4.0, 0.5)["audio"] is None  # not an angle


def test_size_bound():
    many = [body(i, head=(0.0, 0.0, 1.0 + i / 10)) for i in range(40)] + [body(99, head=(NAN, 0, 0))]
    objects = [{"object": "o" * 500, "event": "e" * 500} for _ in range(100)]
    m = kb.frame_to_message(1e9, many, 0.1, 0.5, objects)
    assert [b["id"] for b in m["bodies"]] == list(range(6))  # at most 6: usable skeletons, the nearest
    assert len(m["objects"]) == kb.MAX_OBJECTS and len(m["objects"][0]["object"]) == kb.MAX_NAME_CHARS
    data = kb.encode(m)
    assert len(data) < kb.MAX_MESSAGE_BYTES < 64 * 1024
    # worst case by construction: 6 bodies with long ids and coordinates, every object at full length
    worst = kb.frame_to_message(
        1e15,
        [body(2**64 - 1 - i, head=(-123456.789, -123456.789, i)) for i in range(6)],
        -0.123456,
        0.123456,
        [{"object": "ü" * 99, "event": "ü" * 99}] * 99,
    )
    assert len(kb.encode(worst)) < kb.MAX_MESSAGE_BYTES
    with pytest.raises(ValueError, match="exceeds"):
        kb.encode({**m, "objects": [{"object": "x" * 70_000, "event": ""}]})
    with pytest.raises(ValueError):
        kb.encode({**m, "t": NAN})
    with pytest.raises(ValueError):
        kb.frame_to_message(math.inf, [], None, None)


def test_json_round_trip():
    m = kb.frame_to_message(
        3.25, [body(), body(5, head=(-1.0, 0.2, 3.0))], 0.5, 0.25, [{"object": "phone", "event": "ring"}]
    )
    data = kb.encode(m)
    assert isinstance(data, bytes) and b" " not in data  # compact
    assert json.loads(data.decode("utf-8")) == m
    frame = messages.parse_message(data)
    assert [b.id for b in frame.bodies] == [72057594037928001, 5] and frame.objects == (("phone", "ring"),)
    with pytest.raises(messages.MessageError, match="version"):
        messages.parse_message(kb.encode({**m, "v": 2}))


def test_the_bridge_speaks_the_receivers_vocabulary():
    assert (kb.SCHEMA_VERSION, kb.MAX_MESSAGE_BYTES, kb.MAX_BODIES, kb.MAX_NAME_CHARS) == (
        messages.SCHEMA_VERSION,
        messages.MAX_MESSAGE_BYTES,
        messages.MAX_BODIES,
        messages.MAX_NAME_CHARS,
    )
    assert tuple(kb.JOINTS) == messages.JOINTS  # the wire's joint names, in its order
    assert set(kb.HAND_STATES.values()) == set(messages.HAND_STATES)
    assert kb.MAX_OBJECTS <= messages.MAX_OBJECT_EVENTS


def _padded(size: int) -> dict:
    """A bridge message whose encoding is `size` bytes (the receiver ignores the extra key)."""
    m = {**kb.frame_to_message(0.0, [], None, None), "pad": ""}
    m["pad"] = "x" * (size - len(kb.encode(m)))
    return m


def test_one_size_limit_on_both_ends_of_the_wire():
    """What the bridge sends at the limit, the listener takes; one byte more, neither does."""
    limit = messages.MAX_MESSAGE_BYTES
    assert limit <= 65_507  # one UDP/IPv4 datagram's payload
    at_limit = kb.encode(_padded(limit))
    assert len(at_limit) == limit
    over = _padded(limit)
    over["pad"] += "x"
    with pytest.raises(ValueError, match="exceeds"):
        kb.encode(over)
    source = UdpSource("127.0.0.1", 0, load_scenario(SCENARIO2), RuntimeParams())
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(at_limit, source.address)
            tx.sendto(at_limit + b" ", source.address)  # another sender's: valid JSON, one byte over
        time.sleep(0.2)
        source.poll(0.0)
        assert (source.valid, source.invalid) == (1, 1) and list(source.reasons) == ["size"]
    finally:
        source.close()


def test_send_loop_over_udp_loopback():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(5)
        port = rx.getsockname()[1]
        frames = [{"t": i * 0.01, "bodies": [body(i)], "beam_angle_rad": 0.1, "beam_confidence": 0.9} for i in range(3)]
        sent = kb.send_loop(f"udp://127.0.0.1:{port}", [frames[0], None, frames[1], frames[2]], hz=200)
        assert sent == 3
        got = [json.loads(rx.recv(65536)) for _ in range(3)]
    assert [m["bodies"][0]["id"] for m in got] == [0, 1, 2]
    assert got[0]["audio"]["beam_angle_rad"] == -0.1


@pytest.mark.parametrize(
    "url", ["tcp://robot:5005", "udp://robot", "udp://:5005", "robot:5005", "udp://robot:99999", "udp://robot:0"]
)
def test_bad_urls(url):
    with pytest.raises(GazemimicError, match="udp://HOST:PORT"):
        kb.send_loop(url, [])


def test_without_pykinect2_the_cli_says_how_to_install(capsys, monkeypatch):
    monkeypatch.setattr(kb.importlib.util, "find_spec", lambda name, *a: None)
    rc = main(["kinect-bridge", "--send", "udp://127.0.0.1:5005"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "pip install gazemimic[kinect] on the Windows PC next to the Kinect" in err


def test_importing_the_bridge_pulls_in_no_training_stack():
    code = (
        "import sys, gazemimic.runtime.kinect_bridge\n"
        "bad = sorted(m for m in ('torch', 'pandas', 'mlflow', 'lightning', 'pykinect2', 'comtypes') if m in "
        "sys.modules)\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == ""


def test_the_robot_side_parser_accepts_every_message():
    """The receiver (gazemimic.runtime.messages, a colleague's module) must take what the bridge sends."""
    messages = pytest.importorskip("gazemimic.runtime.messages")
    frames = [
        kb.frame_to_message(
            1.5,
            [body(1), body(2, joints={"hand_left": (NAN, NAN, NAN)}), body(3, tracked=False)],
            0.31,
            0.82,
            [{"object": "door", "event": "open"}],
        ),
        kb.frame_to_message(0.0, [], None, None),
        kb.frame_to_message(
            2.0,
            [body(i, head=(0.0, 0.0, 1.0 + i)) for i in range(9)],
            -0.87,
            1.0,
            [{"object": "o" * 99, "event": "e"}] * 40,
        ),
    ]
    for m in frames:
        parsed = messages.parse_message(kb.encode(m))
        assert len(parsed.bodies) == len(m["bodies"])
    parsed = messages.parse_message(kb.encode(frames[0]))
    assert parsed.bodies[0].joints["head"] == (-0.5, 0.3, 2.0)
    assert parsed.bodies[1].tracked is False
    assert parsed.audio.beam_angle_rad == -0.31
