"""A model with attention (the pointer): its second output is fetched in the same session run as
`proba`, the run log names the attended entity and its probability each step, a non-finite attention
is logged as "unknown" and never reaches the head; models without attention log as before."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from rt_helpers import SCENARIO2, paced_loop, read_log
from test_imports import CODE, HEAVY, ROS2_ONLY

from gazemimic.errors import GazemimicError
from gazemimic.runtime.app import run_loop
from gazemimic.runtime.card import ModelCard, card_path_for, verified_card
from gazemimic.runtime.loop import UNKNOWN, Decider, attended_entity

ATTENTION_KEYS = {"attended", "attention_p"}


def _strict(line: str) -> dict:
    """A JSON line that must not hold NaN or Infinity (json.loads accepts them by default)."""

    def bad(token):
        raise ValueError(f"non-standard JSON constant {token}")

    return json.loads(line, parse_constant=bad)


class RunCounter:
    """A stand-in for the decider's session: counts run() calls, optionally spoils the attention."""

    def __init__(self, session, spoil=None):
        self.session, self.spoil, self.calls = session, spoil, []

    def run(self, names, feeds):
        self.calls.append(list(names))
        outs = self.session.run(names, feeds)
        if self.spoil is not None and len(outs) > 1:
            outs[1] = self.spoil(outs[1])
        return outs

    def __getattr__(self, name):
        return getattr(self.session, name)


def _run(model, tmp_path, duration_s=4.0, spoil=None):
    log_path = tmp_path / "run.jsonl"
    loop = paced_loop(model, tmp_path, duration_s)
    counter = RunCounter(loop.decider.session, spoil)
    loop.decider.session = counter
    summary = run_loop(loop)
    lines = log_path.read_text(encoding="utf-8").splitlines()
    return summary, [_strict(line) for line in lines], counter


def test_robot_cli_logs_the_attended_entity_each_step(pointer_model, tmp_path):
    card = verified_card(pointer_model)
    names = card.attention_names
    assert card.attention_output == "attention" and names[-1] == "ahead"
    log_path = tmp_path / "run.jsonl"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gazemimic.cli",
            "robot",
            "--model",
            str(pointer_model),
            "--perception",
            "replay:",
            "--robot",
            "sim",
            "--duration",
            "3",
            "--speed",
            "5",
            "--log",
            str(log_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    recs = [_strict(line) for line in log_path.read_text(encoding="utf-8").splitlines()]
    assert len(recs) == 30
    decided = [r for r in recs if r["state"] == "model"]
    assert decided, "a 3 s replay has at least one full window"
    for r in recs:
        assert ATTENTION_KEYS <= set(r)
        if r["state"] == "model":
            assert r["attended"] in names
            assert 0.0 <= r["attention_p"] <= 1.0
            assert r["attention_p"] >= 1.0 / len(names) - 1e-5  # the argmax of a distribution
        else:
            assert r["attended"] is None and r["attention_p"] is None


def test_both_outputs_come_from_one_session_run(pointer_model, tmp_path):
    summary, recs, counter = _run(pointer_model, tmp_path)
    assert summary.decisions == sum(r["state"] == "model" for r in recs) > 0
    assert len(counter.calls) == summary.decisions  # one run per decision, no second run for the attention
    assert all(names == ["proba", "attention"] for names in counter.calls)
    base = {
        "step",
        "t",
        "wall",
        "late_ms",
        "state",
        "features",
        "proba",
        "class",
        "aim",
        "target_deg",
        "yaw_deg",
        "head_yaw_rad",
        "perception_age_s",
        "robot_connected",
        "skipped",
        "latency_ms",
    }
    assert all(set(r) == base | ATTENTION_KEYS for r in recs)


def test_a_model_without_attention_logs_as_before(salience_model, tmp_path):
    summary, recs, counter = _run(salience_model, tmp_path)
    assert summary.decisions > 0 and recs
    assert not any(ATTENTION_KEYS & set(r) for r in recs)
    assert all(names == ["proba"] for names in counter.calls)


@pytest.mark.parametrize(
    "spoil",
    [lambda a: np.full_like(a, np.nan), lambda a: np.where(np.arange(a.shape[-1]) == 0, np.inf, a).astype(a.dtype)],
    ids=["nan", "inf"],
)
def test_non_finite_attention_is_unknown_and_never_reaches_the_head(pointer_model, tmp_path, spoil):
    (tmp_path / "clean").mkdir()
    _, clean, _ = _run(pointer_model, tmp_path / "clean")
    summary, recs, _ = _run(pointer_model, tmp_path, spoil=spoil)
    assert summary.steps == len(recs) == len(clean) == 40
    decided = [r for r in recs if r["state"] == "model"]
    assert decided and all(r["attended"] == UNKNOWN and r["attention_p"] is None for r in decided)
    # the head follows proba alone: the same classes and yaw as with a sound attention
    assert [r["class"] for r in recs] == [r["class"] for r in clean]
    assert [r["yaw_deg"] for r in recs] == [r["yaw_deg"] for r in clean]
    assert all(math.isfinite(r["yaw_deg"]) for r in recs)


def test_attended_entity():
    names = ["w1", "door", "ahead"]
    assert attended_entity(None, names) == (None, None)
    assert attended_entity(np.array([0.2, 0.7, 0.1], np.float32), names) == ("door", pytest.approx(0.7))
    assert attended_entity(np.array([0.2, np.nan, 0.1]), names) == (UNKNOWN, None)
    assert attended_entity(np.array([np.inf, 0.0, 0.0]), names) == (UNKNOWN, None)
    assert attended_entity(np.array([0.5, 0.5]), names) == (UNKNOWN, None)  # not one per name
    assert attended_entity(np.array([3.0, 0.1, 0.1]), names) == (UNKNOWN, None)  # not a probability
    assert attended_entity(np.array([0.1, 0.3, 0.6]), names) == ("ahead", pytest.approx(0.6))


def test_an_object_perception_does_not_see_is_never_attended(pointer_model):
    """#26 §1: with a source that sees objects (ROS 2 `objects=tf`), a room object it does not see has no
    direction and is never the attended entity, however much attention it gets; the seen ones take
    their live direction. Without object perception the card's places hold."""
    decider = Decider(pointer_model, verified_card(pointer_model))
    names = decider.attention_names
    feats = np.zeros(len(verified_card(pointer_model).feature_names), dtype=np.float32)
    card_dirs = decider.directions(feats)
    assert card_dirs[names.index("shelf")] == -80.0 and card_dirs[names.index("door")] == 72.0
    live = decider.directions(feats, {"door": 35.0})
    assert live[names.index("door")] == 35.0
    assert all(math.isnan(live[names.index(o)]) for o in ("shelf", "phone", "screen", "mobile"))
    attention = np.full(len(names), 0.01)
    attention[names.index("shelf")], attention[names.index("door")] = 0.6, 0.3
    assert decider.attended(attention, card_dirs)[0] == "shelf"
    name, p = decider.attended(attention, live)
    assert (name, p) == ("door", pytest.approx(0.3)), "the unseen shelf is never attended"
    target, name, _p, aimed = decider.aim(5, attention, live, 20.0)  # class 5: 38..64 deg
    assert (name, aimed, target) == ("door", "entity", 35.0)
    assert attended_entity(attention, names, live, never=np.array([n != "ahead" for n in names]))[0] == "ahead"


def test_a_tie_goes_to_the_entity_nearest_the_head_whatever_the_list_order():
    """#27 case 14: the attended entity of a tie was the one listed first."""
    names = ["p0", "p1", "p2", "ahead"]
    att = np.array([0.3, 0.1, 0.3 + 1e-7, 0.3 - 2e-4])
    directions = np.array([-75.0, 0.0, 75.0, 0.0])
    for order in ([0, 1, 2, 3], [2, 1, 0, 3], [3, 2, 1, 0]):
        picked = [
            attended_entity(att[order], [names[i] for i in order], directions[order], toward)[0]
            for toward in (-50.0, 40.0, 0.0)
        ]
        assert picked == ["p0", "p2", "ahead"], order
    assert attended_entity(att[[2, 1, 0, 3]], ["p2", "p1", "p0", "ahead"])[0] == "ahead"  # no directions: by name
    assert attended_entity(np.array([0.5, 0.4, 0.1]), ["b", "a", "ahead"], np.zeros(3), 0.0)[0] == "b"  # no tie


def _six_idle_people(reverse: bool) -> dict:
    az = [-75.0, -45.0, -15.0, 15.0, 45.0, 75.0]
    ents = [
        {"id": f"p{i}", "kind": "person", "label": f"person {i}", "azimuth_deg": a, "distance_m": 1.5, "present": True}
        for i, a in enumerate(az)
    ]
    kinds = ("present", "azimuth", "action", "talking")
    feats = [{"name": f"{e['id']}_{k}", "entity": e["id"], "kind": k} for e in ents for k in kinds]
    if reverse:
        ents, feats = ents[::-1], feats[::-1]
    return {
        "name": "six",
        "description": "six idle people",
        "duration_s": 12.0,
        "step_s": 0.1,
        "near_m": 1.6,
        "class_edges_deg": [-90, -60, -30, 0, 30, 60, 90],
        "entities": ents,
        "events": [],
        "features": feats,
    }


def test_a_room_listed_in_reverse_gives_the_same_head_and_the_same_attended_entity(tmp_path):
    """#27 case 14: six idle people, and the same room with its entities and features listed in reverse
    (each its own pointer, the same weights): the head did the same, `attended` named p0 in one and p5
    in the other. The attention goes to the people (ahead_bias), where the model cannot tell them apart."""
    import yaml
    from pointer_model import build

    logs = {}
    for reverse in (False, True):
        folder = tmp_path / ("reversed" if reverse else "listed")
        folder.mkdir()
        room = folder / "six.yaml"
        room.write_text(yaml.safe_dump(_six_idle_people(reverse), sort_keys=False))
        model = build(folder / "model", room, [-90, -60, -30, 0, 30, 60, 90], ahead_bias=-20.0)
        paced_loop(model, folder, 12.0, scenario=room).run()
        logs[reverse] = [r for r in read_log(folder / "run.jsonl") if r["state"] == "model"]
    listed, reversed_ = logs[False], logs[True]
    assert len(listed) == len(reversed_) > 50
    assert [r["yaw_deg"] for r in listed] == [r["yaw_deg"] for r in reversed_]
    assert [r["attended"] for r in listed] == [r["attended"] for r in reversed_]
    assert {r["attended"] for r in listed} <= {f"p{i}" for i in range(6)}  # the people, not "ahead"


def _recarded(model, tmp_path, **changes):
    """A copy of `model` whose card differs in `changes`, sealed (embedded and beside it) as an export
    that made such a card would: what the runtime's own checks of the card then say."""
    from dataclasses import replace

    from gazemimic.runtime.card import seal

    tmp_path.mkdir(parents=True, exist_ok=True)
    onnx = shutil.copy(model, tmp_path / "model.onnx")
    seal(onnx, replace(ModelCard.load(card_path_for(model)), **changes))
    return onnx


def test_a_card_that_does_not_match_the_attention_output_is_refused(pointer_model, salience_model, tmp_path):
    names = verified_card(pointer_model).attention_names
    bad = _recarded(salience_model, tmp_path / "a", attention_output="attention", attention_names=names)
    with pytest.raises(GazemimicError, match="attention output 'attention'"):
        Decider(bad, verified_card(bad))
    short = _recarded(pointer_model, tmp_path / "b", attention_names=names[:-1])
    with pytest.raises(GazemimicError, match="attention of shape"):
        Decider(short, verified_card(short))
    nameless = _recarded(pointer_model, tmp_path / "c", attention_names=[])
    with pytest.raises(GazemimicError, match="attention_output and attention_names go together"):
        verified_card(nameless)  # the card check refuses it before the Decider sees it
    # a pointer carded without attention is run like the paper's models: proba only
    plain = _recarded(pointer_model, tmp_path / "d", attention_output="", attention_names=[])
    d = Decider(plain, verified_card(plain))
    assert not d.has_attention and d.infer(np.zeros((1, 30, 24), np.float32))[1] is None


def test_the_pointer_path_never_imports_the_training_stack(pointer_model, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            f"HEAVY = {HEAVY!r}\nROS2_ONLY = {ROS2_ONLY!r}\n" + CODE,
            str(pointer_model),
            str(SCENARIO2),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["rcs"] == [0, 1]  # sim runs; a NAO that is never reached is a failure (issue #27, 5)
    assert result["loaded"] == [], f"the runtime imported {result['loaded']}"
    assert result["dds"] == [], f"the runtime imported {result['dds']} without ros2:"


def test_the_exported_pointer_reads_nothing_of_its_input_shape_but_the_batch(pointer_model):
    """#28 §4: the pointer's sizes come from its layout, not from `x.shape`, so its graph has no Shape
    plumbing (21 Shape nodes and 178 optimized nodes before, 0 and 120 after); the batch stays dynamic."""
    import onnx
    import onnxruntime as ort

    graph = onnx.load(str(pointer_model)).graph
    assert [n.op_type for n in graph.node].count("Shape") == 0
    sess = ort.InferenceSession(str(pointer_model), providers=["CPUExecutionProvider"])
    for batch in (1, 64):
        proba, attention = sess.run(["proba", "attention"], {"x": np.zeros((batch, 30, 24), np.float32)})
        assert proba.shape[0] == attention.shape[0] == batch
        assert np.allclose(proba.sum(axis=1), 1.0, atol=1e-5) and np.allclose(attention.sum(axis=1), 1.0, atol=1e-5)
