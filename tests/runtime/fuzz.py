"""Hypothesis strategies for Kinect bridge messages: valid ones, and malformed ones of every kind."""

from __future__ import annotations

import copy
import json

from hypothesis import strategies as st

from gazemimic.runtime.messages import JOINTS

coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
vec3 = st.lists(coord, min_size=3, max_size=3)


@st.composite
def bodies(draw, body_id=None):
    return {
        "id": body_id if body_id is not None else draw(st.integers(0, 2**63)),
        "tracked": True,
        "joints": {j: draw(vec3) for j in JOINTS},
        "hand_left_state": draw(st.sampled_from(["open", "closed", "lasso", "unknown", "not_tracked"])),
        "hand_right_state": draw(st.sampled_from(["open", "closed", "lasso", "unknown", "not_tracked"])),
    }


@st.composite
def valid_messages(draw) -> dict:
    n = draw(st.integers(0, 3))
    ids = draw(st.lists(st.integers(0, 2**63), min_size=n, max_size=n, unique=True))
    msg = {
        "v": 1,
        "t": draw(st.floats(0, 1e6, allow_nan=False)),
        "bodies": [draw(bodies(i)) for i in ids],
        "audio": draw(
            st.none() | st.fixed_dictionaries({"beam_angle_rad": st.floats(-0.87, 0.87), "confidence": st.floats(0, 1)})
        ),
    }
    if draw(st.booleans()):
        msg["objects"] = [
            {
                "object": draw(st.sampled_from(["door", "phone", "nothing"])),
                "event": draw(st.sampled_from(["open", "ring", "close", "x"])),
            }
        ]
    return msg


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)
not_a_number: st.SearchStrategy[object] = (
    st.none() | st.booleans() | st.text(max_size=5) | st.lists(st.integers(), max_size=2) | st.just({})
)


@st.composite
def broken_messages(draw) -> dict:
    """A valid message with one defect that v1 must refuse."""
    msg = copy.deepcopy(draw(valid_messages()))
    if not msg["bodies"]:
        msg["bodies"].append(draw(bodies(1)))
    body = draw(st.sampled_from(msg["bodies"]))
    kind = draw(
        st.sampled_from(
            [
                "drop_top",
                "version",
                "t",
                "nan",
                "inf",
                "joint_missing",
                "joint_type",
                "joint_len",
                "hand_state",
                "too_many",
                "dup_id",
                "id_type",
                "tracked_type",
                "bodies_type",
                "audio_range",
                "audio_type",
                "objects_type",
                "top_type",
            ]
        )
    )
    if kind == "drop_top":
        del msg[draw(st.sampled_from(["v", "t", "bodies"]))]
    elif kind == "version":
        msg["v"] = draw(st.integers().filter(lambda v: v != 1) | not_a_number | st.just(1.5))
    elif kind == "t":
        msg["t"] = draw(not_a_number)
    elif kind in ("nan", "inf"):
        joint = draw(st.sampled_from(JOINTS))
        body["joints"][joint][draw(st.integers(0, 2))] = float("nan") if kind == "nan" else float("inf")
    elif kind == "joint_missing":
        del body["joints"][draw(st.sampled_from(JOINTS))]
    elif kind == "joint_type":
        body["joints"][draw(st.sampled_from(JOINTS))][draw(st.integers(0, 2))] = draw(not_a_number)
    elif kind == "joint_len":
        joint = draw(st.sampled_from(JOINTS))
        body["joints"][joint] = body["joints"][joint][: draw(st.integers(0, 2))] or [1.0, 2.0, 3.0, 4.0]
    elif kind == "hand_state":
        body[draw(st.sampled_from(["hand_left_state", "hand_right_state"]))] = draw(
            st.text(max_size=8).filter(lambda s: s not in ("open", "closed", "lasso", "unknown", "not_tracked"))
            | st.none()
        )
    elif kind == "too_many":
        msg["bodies"] = [draw(bodies(i)) for i in range(7, 7 + draw(st.integers(7, 9)))]
    elif kind == "dup_id":
        msg["bodies"].append(copy.deepcopy(body))
    elif kind == "id_type":
        body["id"] = draw(
            st.none() | st.booleans() | st.floats() | st.lists(st.integers(), max_size=2) | st.just(-1) | st.just("")
        )
    elif kind == "tracked_type":
        body["tracked"] = draw(st.none() | st.integers() | st.text(max_size=3))
    elif kind == "bodies_type":
        msg["bodies"] = draw(
            st.none()
            | st.integers()
            | st.text(max_size=3)
            | st.dictionaries(st.text(max_size=3), st.integers(), max_size=2)
        )
    elif kind == "audio_range":
        msg["audio"] = {"beam_angle_rad": draw(st.floats(4, 100)), "confidence": 0.5}
    elif kind == "audio_type":
        msg["audio"] = draw(st.integers() | st.text(max_size=3) | st.just({"beam_angle_rad": 0.1}))
    elif kind == "objects_type":
        msg["objects"] = draw(st.integers() | st.just([1, 2]) | st.just([{"object": "door"}]))
    else:
        return draw(st.lists(json_values, max_size=3) | st.integers() | st.text(max_size=10))
    return msg


def encode(msg) -> bytes:
    return json.dumps(msg, allow_nan=True).encode()


malformed_packets = (
    broken_messages().map(encode)
    | st.binary(max_size=512)
    | json_values.map(lambda v: json.dumps(v, allow_nan=True).encode())
    | valid_messages()
    .map(encode)
    .flatmap(lambda b: st.integers(1, max(1, len(b) - 1)).map(lambda n: b[:n]))  # truncated
)
