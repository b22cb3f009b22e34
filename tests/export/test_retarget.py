"""Re-targeting a trained pointer to a room (scenario file) without retraining, and the transfer score."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gazemimic.data.frames import window_features
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard
from gazemimic.runtime.onnx_session import open_session
from tests.conftest import REPO


def _outputs(onnx_path, X):
    sess = open_session(onnx_path, batch=True)
    return sess.run(["proba", "attention"], {"x": X})


def _scene_windows(name: str) -> np.ndarray:
    sc = load_scenario(REPO / "data" / "scenarios" / f"{name}.yaml")
    scene = feature_matrix(scene_state(sc))
    return window_features(scene, np.arange(29, len(scene), 7), 30).astype(np.float32)


def _params_here(trained_tiny):
    return trained_tiny["params"].model_copy(
        update={
            "data": trained_tiny["params"].data.model_copy(update={"scenarios_dir": str(REPO / "data" / "scenarios")})
        }
    )


def test_retarget_to_its_own_room_is_its_own_export(trained_tiny, tmp_path):
    from gazemimic.export.retarget import run_retarget
    from gazemimic.export.stage import run_export

    params = _params_here(trained_tiny)
    ckpt = trained_tiny["models"] / "scenario2" / "pointer" / "model.ckpt"
    own = run_export(ckpt, None, tmp_path / "own", params)
    again = run_retarget(ckpt, REPO / "data" / "scenarios" / "scenario2.yaml", tmp_path / "again", params)
    X = _scene_windows("scenario2")
    for a, b in zip(_outputs(own["onnx"], X), _outputs(again["onnx"], X)):
        np.testing.assert_allclose(b, a, atol=1e-6)
    card = ModelCard.load(tmp_path / "again" / "model.json")
    assert (card.trained_on, card.targeted_to, card.attention_output) == (["scenario2"], "scenario2", "attention")


def test_retarget_to_another_room_lays_the_model_out_on_its_entities(trained_tiny, tmp_path):
    from gazemimic.export.retarget import run_retarget

    params = _params_here(trained_tiny)
    ckpt = trained_tiny["models"] / "scenario2" / "pointer" / "model.ckpt"
    result = run_retarget(ckpt, REPO / "data" / "scenarios" / "scenario1.yaml", tmp_path / "s1", params)
    card = ModelCard.load(tmp_path / "s1" / "model.json")
    sc1 = load_scenario(REPO / "data" / "scenarios" / "scenario1.yaml")
    assert card.trained_on == ["scenario2"] and card.targeted_to == card.scenario == "scenario1"
    assert card.feature_names == sc1.feature_names
    assert card.attention_names == [e.id for e in sc1.entities] + ["ahead"]
    assert card.class_edges_deg == params.label_spec(sc1).edges
    proba, attention = _outputs(result["onnx"], _scene_windows("scenario1"))
    assert proba.shape[1] == 6 and attention.shape[1] == len(sc1.entities) + 1
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-5)
    assert json.loads((tmp_path / "s1" / "parity.json").read_text())["passed"]


def test_only_a_pointer_can_be_retargeted(trained_tiny, tmp_path):
    from gazemimic.export.retarget import run_retarget

    with pytest.raises(GazemimicError, match="pointer"):
        run_retarget(
            trained_tiny["models"] / "scenario2" / "lstm" / "model.ckpt",
            REPO / "data" / "scenarios" / "scenario1.yaml",
            tmp_path / "x",
            _params_here(trained_tiny),
        )


def test_transfer_scores_the_retargeted_model_on_the_other_study(trained_tiny, small_study, tmp_path):
    from gazemimic.evaluation.transfer import run_transfer

    params = _params_here(trained_tiny)
    for source, target in (
        ("scenario2", "scenario1"),
        ("scenario1", "scenario2"),
        ("scenario1", "scenario1"),
        ("scenario2", "scenario2"),
    ):
        summary = run_transfer(
            trained_tiny["models"] / source / "pointer" / "model.ckpt",
            REPO / "data" / "scenarios" / f"{target}.yaml",
            small_study / "processed" / target / "frames.parquet",
            tmp_path / "transfer" / f"{source}-{target}",
            params,
        )
        assert summary["trained_on"] == [source] and summary["targeted_to"] == target
        assert summary["in_sample"] == (source == target) and summary["behaviour"] == "salience"
        assert 0 <= summary["test_top1"] <= summary["test_top3"] <= 1 and summary["ceiling_top1"] > 0
        gap = summary["ceiling_top1"] - summary["heuristic_top1"]
        closed = (summary["test_top1"] - summary["heuristic_top1"]) / gap
        assert summary["gap_closed"] == pytest.approx(closed, abs=1e-3)


def test_a_corrupt_transfer_result_is_one_line(trained_tiny, tmp_path):
    from gazemimic.evaluation.transfer import run_transfer_report

    params = _params_here(trained_tiny).model_copy(update={"scenarios": ["scenario2"], "studies": ["scenario2"]})
    bad = tmp_path / "transfer" / "salience" / "scenario2-scenario2" / "transfer.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{ truncated")
    with pytest.raises(GazemimicError) as exc:
        run_transfer_report(tmp_path / "transfer", tmp_path / "t.md", tmp_path / "t.json", params)
    text = str(exc.value)
    assert text.startswith(f"{bad}: unreadable transfer result") and len(text.splitlines()) == 1


def test_a_pointer_retargeted_to_a_six_column_room_drives_the_robot(trained_tiny, tmp_path):
    """#24 §1: a lab's room of 1 person and 2 objects (6 columns, 3 classes), served by the scenario-2
    pointer without retraining: the ONNX takes 6 columns, and the replay loop runs on the room's entities."""
    from gazemimic.config import RuntimeParams
    from gazemimic.export.retarget import run_retarget
    from gazemimic.runtime.app import build_loop, run_loop

    room = REPO / "tests" / "fixtures" / "rooms" / "smallroom.yaml"
    ckpt = trained_tiny["models"] / "scenario2" / "pointer" / "model.ckpt"
    result = run_retarget(ckpt, room, tmp_path / "small", _params_here(trained_tiny))
    card = ModelCard.load(tmp_path / "small" / "model.json")
    assert len(card.feature_names) == 6 and card.attention_names == ["host", "kettle", "lamp", "ahead"]
    sess = open_session(result["onnx"], batch=True)
    assert [d if isinstance(d, int) else "batch" for d in sess.get_inputs()[0].shape] == ["batch", 30, 6]
    log_path = tmp_path / "run.jsonl"
    loop = build_loop(result["onnx"], "replay:", "sim", RuntimeParams(), duration_s=30.0, speed=500, log_path=log_path)
    summary = run_loop(loop)
    recs = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines()]
    assert summary.steps == len(recs) == 300
    decided = [r for r in recs if r["state"] == "model"]
    assert len(decided) >= 250
    assert {r["attended"] for r in decided} <= {"host", "kettle", "lamp", "ahead"}
    assert all(np.isfinite(r["yaw_deg"]) for r in recs)
    # the kettle boils at 8-11 s: the head turns toward it (-60 deg), the room's own left class
    boiling = [r for r in decided if 9.0 <= r["t"] <= 11.0]
    assert any(r["attended"] == "kettle" for r in boiling)
