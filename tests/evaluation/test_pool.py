"""One pointer fit on several rooms at once (issue #24 §2): tied weights, leave-one-room-out scores, the report."""

from __future__ import annotations

import json

import pytest
import torch

from gazemimic.errors import GazemimicError
from gazemimic.models.checkpoint import Checkpoint
from gazemimic.runtime.card import ModelCard
from tests.conftest import REPO

ROOMS = ("scenario1", "scenario2")


@pytest.fixture
def studies(trained_tiny, small_study, tmp_path, monkeypatch):
    """Params whose `studies` are the small study's two rooms, laid out as dvc.yaml lays out a study."""
    processed = tmp_path / "processed"
    for room in ROOMS:
        (processed / room / "augment").mkdir(parents=True)
        (processed / room / "frames.parquet").symlink_to(small_study / "processed" / room / "frames.parquet")
        (processed / room / "augment" / "augmented.npz").symlink_to(
            trained_tiny["root"] / "augment" / room / "augmented.npz"
        )
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    params = trained_tiny["params"]
    return params.model_copy(
        update={
            "scenarios": list(ROOMS),
            "studies": list(ROOMS),
            "data": params.data.model_copy(
                update={"scenarios_dir": str(REPO / "data" / "scenarios"), "processed_dir": str(processed)}
            ),
            "robustness": params.robustness.model_copy(update={"behaviours": []}),
        }
    )


def test_the_rooms_share_one_scorer_and_keep_their_own_layouts(studies):
    from gazemimic.training.pooled import SHARED_MODULES, SHARED_PARAMETERS, fit_rooms, room_part

    parts = [
        room_part(
            REPO / "data" / "scenarios" / f"{room}.yaml",
            *studies.study_files(room, "salience"),
            studies,
        )
        for room in ROOMS
    ]
    module, info = fit_rooms(parts, studies, seed=3)
    first, second = module.nets
    for name in SHARED_MODULES + SHARED_PARAMETERS:
        assert getattr(first, name) is getattr(second, name), name
    assert first.entity_bias is not second.entity_bias and first.entity_bias.shape != second.entity_bias.shape
    assert first.layout.n_classes == 6 and second.layout.n_classes == 7
    assert info["rooms"] == list(ROOMS) and info["epochs"] >= 1 and set(info["train_windows"]) == set(ROOMS)
    # every room's network maps its own windows to its own classes
    assert first(torch.zeros(2, 30, 24)).shape == (2, 6) and second(torch.zeros(2, 30, 24)).shape == (2, 7)
    # a fixed seed gives the same weights on CPU
    again, _ = fit_rooms(parts, studies, seed=3)
    for (k, a), b in zip(module.state_dict().items(), again.state_dict().values()):
        assert torch.equal(a, b), k


def test_leave_one_room_out_trains_on_the_others_and_scores_the_one_left_out(studies, tmp_path):
    from gazemimic.evaluation.pool import run_pool

    out = tmp_path / "pooled-scenario1"
    summary = run_pool(rooms=None, leave_out="scenario1", behaviour="salience", out_dir=out, params=studies)
    assert summary["trained_on"] == ["scenario2"]
    result = json.loads((out / "transfer.json").read_text())
    assert (result["trained_on"], result["targeted_to"], result["pooled"], result["in_sample"]) == (
        ["scenario2"],
        "scenario1",
        True,
        False,
    )
    assert 0 <= result["test_top1"] <= 1 and result["ceiling_top1"] > 0
    ckpt = Checkpoint.load(out / "model.ckpt")
    assert ckpt.trained_on == ["scenario2"]
    assert not ckpt.state_dict["entity_bias"].any(), "a pooled pointer carries no room's identity"
    assert ckpt.state_dict["memory_delta"].shape[0] == 0, "nor any room's memory"
    card = ModelCard.load(out / "model.json")
    assert card.trained_on == ["scenario2"] and card.targeted_to == "scenario1"
    with pytest.raises(GazemimicError, match="--leave-out kitchen: not one of"):
        run_pool(rooms=None, leave_out="kitchen", behaviour="salience", out_dir=tmp_path / "x", params=studies)


def test_one_study_has_no_room_to_pool_and_says_so(studies, tmp_path):
    from gazemimic.evaluation.pool import run_pool

    one = studies.model_copy(update={"scenarios": ["scenario2"], "studies": ["scenario2"]})
    summary = run_pool(rooms=None, leave_out="scenario2", behaviour="salience", out_dir=tmp_path / "p", params=one)
    assert summary["skipped"] and not (tmp_path / "p" / "model.ckpt").exists()


def test_the_report_puts_single_room_and_pooled_rows_side_by_side(studies, tmp_path):
    from gazemimic.evaluation.pool import run_pool
    from gazemimic.evaluation.transfer import run_transfer, run_transfer_report

    root = tmp_path / "transfer"
    for room in ROOMS:
        run_pool(rooms=[room], leave_out=None, behaviour="salience", out_dir=root / "fits" / room, params=studies)
        run_pool(
            rooms=None,
            leave_out=room,
            behaviour="salience",
            out_dir=root / "salience" / f"pooled-{room}",
            params=studies,
        )
    for source in ROOMS:
        for target in ROOMS:
            run_transfer(
                root / "fits" / source / "model.ckpt",
                REPO / "data" / "scenarios" / f"{target}.yaml",
                studies.study_files(target, "salience")[0],
                root / "salience" / f"{source}-{target}",
                studies,
            )
    metrics = run_transfer_report(root, tmp_path / "transfer.md", tmp_path / "transfer.json", studies)
    assert set(metrics) == {"salience"}
    assert set(metrics["salience"]) == {
        "scenario1-scenario1",
        "scenario1-scenario2",
        "scenario2-scenario1",
        "scenario2-scenario2",
        "pooled-scenario1",
        "pooled-scenario2",
    }
    pooled = metrics["salience"]["pooled-scenario1"]
    assert pooled["trained_on"] == ["scenario2"] and pooled["behaviour"] == "salience" and pooled["pooled"]
    assert {"test_top1", "heuristic_top1", "ceiling_top1", "in_sample", "targeted_to"} <= set(pooled)
    md = (tmp_path / "transfer.md").read_text()
    assert "| pooled: scenario2 | scenario1 |" in md and "| held out |" in md and "(in sample)" in md
    with pytest.raises(GazemimicError, match="transfer results not found"):
        run_transfer_report(tmp_path / "nothing", tmp_path / "t.md", tmp_path / "t.json", studies)


def test_the_pooled_pointer_is_laid_out_for_a_room_with_no_study_and_scored_leave_one_out(studies, tmp_path):
    """#24 §3: `pool --all` + `pooled-export`: the pointer fit on every study, laid out for data/rooms/lab.yaml,
    with the export manifest register reads and the leave-one-room-out mean it promotes on."""
    from gazemimic.evaluation.pool import run_pool
    from gazemimic.export.pooled import run_pooled_export
    from gazemimic.export.register import checked_export

    scores = tmp_path / "transfer" / "salience"
    for room in ROOMS:
        run_pool(rooms=None, leave_out=room, behaviour="salience", out_dir=scores / f"pooled-{room}", params=studies)
    out = tmp_path / "pooled" / "pointer"
    summary = run_pool(rooms=None, leave_out=None, behaviour="salience", out_dir=out, params=studies)
    assert summary["trained_on"] == list(ROOMS)
    manifests = tmp_path / "exports"
    result = run_pooled_export(
        out / "model.ckpt",
        REPO / "data/rooms/lab.yaml",
        scores,
        out,
        studies,
        manifest=manifests / "pooled-pointer.json",
    )
    card = ModelCard.load(out / "model.json")
    assert card.trained_on == list(ROOMS) and card.targeted_to == card.scenario == "lab"
    assert card.attention_names == ["a", "b", "c", "door", "phone", "ahead"]
    metrics = json.loads((out / "metrics.json").read_text())
    held = [json.loads((scores / f"pooled-{r}" / "transfer.json").read_text())["test_top1"] for r in ROOMS]
    assert metrics["test_top1"] == pytest.approx(sum(held) / 2, abs=1e-4) and metrics["held_out_rooms"] == 2
    assert result["metrics"]["targeted_to"] == "lab"
    export = checked_export(manifests, "pooled", "pointer")
    assert export.onnx == out / "model.onnx"
    one = Checkpoint.load(scores / "pooled-scenario1" / "model.ckpt")
    assert one.trained_on == ["scenario2"]
    with pytest.raises(GazemimicError, match=r"not on every study \['scenario1', 'scenario2'\]"):
        run_pooled_export(
            scores / "pooled-scenario1" / "model.ckpt", REPO / "data/rooms/lab.yaml", scores, tmp_path / "x", studies
        )
