"""Kinect bridge messages, schema v1: what is accepted, and that everything else is refused cleanly."""

from __future__ import annotations

import json
import math

import pytest
from fuzz import broken_messages, encode, malformed_packets, valid_messages
from hypothesis import given, settings
from hypothesis import strategies as st
from kinect_synth import frame_message, skeleton

from gazemimic.runtime.messages import JOINTS, MAX_MESSAGE_BYTES, Body, KinectFrame, MessageError, parse_message

EXAMPLE = {
    "v": 1,
    "t": 12.345,
    "bodies": [
        {
            "id": 72057594037928001,
            "tracked": True,
            "joints": {j: [0.1 * i, 0.2, 2.0] for i, j in enumerate(JOINTS)},
            "hand_left_state": "open",
            "hand_right_state": "closed",
        },
        {"id": 72057594037928002, "tracked": False},
    ],
    "audio": {"beam_angle_rad": 0.31, "confidence": 0.82},
    "objects": [{"object": "door", "event": "open"}],
}


def test_the_documented_example_parses():
    frame = parse_message(json.dumps(EXAMPLE).encode())
    assert isinstance(frame, KinectFrame)
    assert frame.t == 12.345
    assert [b.id for b in frame.bodies] == [72057594037928001, 72057594037928002]
    assert frame.bodies[0].tracked and not frame.bodies[1].tracked
    assert frame.bodies[0].joints["hand_left"] == (0.6000000000000001, 0.2, 2.0)
    assert frame.bodies[0].hand_right_state == "closed"
    assert frame.audio.beam_angle_rad == 0.31 and frame.audio.confidence == 0.82
    assert frame.objects == (("door", "open"),)
    assert parse_message(json.dumps(frame_message(frame)).encode()) == frame


def test_optional_parts_may_be_left_out():
    frame = parse_message(b'{"v": 1, "t": 0, "bodies": []}')
    assert frame.bodies == () and frame.audio is None and frame.objects == ()
    assert parse_message(b'{"v": 1, "t": 0, "bodies": [], "audio": null, "objects": null, "extra": 1}').audio is None


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"", "not JSON"),
        (b"{not json", "not JSON"),
        (b"\xff\xfe\x00garbage", "not JSON"),
        (b"[1, 2]", "object expected"),
        (b'{"v": 2, "t": 0, "bodies": []}', "version"),
        (b'{"v": true, "t": 0, "bodies": []}', "version"),
        (b'{"v": 1, "bodies": []}', "required"),
        (b'{"v": 1, "t": NaN, "bodies": []}', "non-finite"),
        (b'{"v": 1, "t": 1e999, "bodies": []}', "finite"),
        (b'{"v": 1, "t": 0, "bodies": [{"id": 1}]}', "required"),
        (b'{"v": 1, "t": 0, "bodies": [{"id": 1, "tracked": true}]}', "joints"),
        (b'{"v": 1, "t": 0, "bodies": [], "audio": {"beam_angle_rad": 0.1}}', "audio"),
        (b"[" * 100000 + b"]" * 100000, "bytes"),
        (b'{"v": 1, "t": 1e308, "bodies": []}', "no clock"),
        (b'{"v": 1, "t": -2e10, "bodies": []}', "no clock"),
    ],
)
def test_invalid_messages_name_their_problem(data, reason):
    with pytest.raises(MessageError, match=reason):
        parse_message(data)


def test_size_limit():
    assert MAX_MESSAGE_BYTES <= 65_507  # the payload of one UDP/IPv4 datagram: a larger limit admits the unsendable
    head = b'{"v": 1, "t": 0, "bodies": []'
    ok = head + b" " * (MAX_MESSAGE_BYTES - len(head) - 1) + b"}"
    assert len(ok) == MAX_MESSAGE_BYTES
    parse_message(ok)
    with pytest.raises(MessageError, match="byte limit"):
        parse_message(ok + b" ")


def test_deep_nesting_is_refused_not_crashed():
    with pytest.raises(MessageError):
        parse_message(b"[" * 20000 + b"]" * 20000)


@settings(max_examples=50, deadline=None)
@given(valid_messages())
def test_valid_messages_parse_and_round_trip(msg):
    frame = parse_message(encode(msg))
    assert len(frame.bodies) == len(msg["bodies"])
    assert parse_message(encode(frame_message(frame))) == frame


@settings(max_examples=150, deadline=None)
@given(broken_messages())
def test_every_defect_is_refused(msg):
    with pytest.raises(MessageError):
        parse_message(encode(msg))


@settings(max_examples=150, deadline=None)
@given(malformed_packets)
def test_nothing_but_message_error_escapes(packet):
    try:
        frame = parse_message(packet)
    except MessageError:
        return
    # the rare random packet that happens to be a valid message must really be one
    assert isinstance(frame, KinectFrame) and math.isfinite(frame.t)


@given(st.binary(max_size=2048))
def test_random_bytes(packet):
    try:
        parse_message(packet)
    except MessageError:
        pass


@pytest.mark.parametrize("joint", ["head", "spine_base", "hand_right"])
@pytest.mark.parametrize("value", [1e308, -10.5, 25.0])
def test_a_joint_out_of_the_sensors_range_is_refused(joint, value):
    """#27 case 3: a body with a joint at 1e308 m read as 45 deg and walking; 10 m is the bound."""
    msg = json.loads(json.dumps(frame_message(KinectFrame(1.0, (Body(7, True, skeleton(20.0, 2.0)),)))))
    msg["bodies"][0]["joints"][joint][2 if value > 0 else 0] = value
    with pytest.raises(MessageError, match=f"joints.{joint}: outside the sensor's range"):
        parse_message(json.dumps(msg).encode())
    msg["bodies"][0]["joints"][joint] = [9.9, -9.9, 9.9]
    assert parse_message(json.dumps(msg).encode()).bodies[0].joints[joint] == (9.9, -9.9, 9.9)
