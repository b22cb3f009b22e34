"""ONNX export of trained checkpoints: raw features in, probabilities out, parity with torch.

Checkpoints are written with the training code's own `final_checkpoint` from freshly initialised
networks and a deliberately non-trivial scaler (mean != 0, std != 1), so the folding is really tested.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from gazemimic.cli import main
from gazemimic.config import Params
from gazemimic.errors import GazemimicError
from gazemimic.export import onnx_model
from gazemimic.export.stage import run_export
from gazemimic.runtime.card import METADATA_KEY, ModelCard, sha256_file
from gazemimic.runtime.onnx_session import open_session

pytestmark = pytest.mark.filterwarnings("ignore")

SCENARIO_CLASSES = {"scenario1": 6, "scenario2": 7}
REPO = Path(__file__).resolve().parents[2]
SCENARIO_STEPS = {"scenario1": 2400, "scenario2": 1200}


# small models on 2 shared cores: one thread is faster and keeps the numbers stable
pytestmark = pytest.mark.usefixtures("torch_one_thread")


@pytest.fixture(scope="module")
def export_params(params, repo) -> Params:
    return params.model_copy(
        update={"data": params.data.model_copy(update={"scenarios_dir": str(repo / "data/scenarios")})}
    )


def make_checkpoint(
    model_dir: Path,
    model: str,
    scenario: str,
    params: Params,
    repo: Path,
    seed: int = 0,
    frames_md5: str = "0" * 32,
    fit: dict | None = None,
) -> Path:
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.module import GazeClassifier
    from gazemimic.training.train import final_checkpoint

    sc = load_scenario(repo / f"data/scenarios/{scenario}.yaml")
    spec = params.label_spec(sc)
    torch.manual_seed(seed)
    module = GazeClassifier(model, spec.n_classes)
    rng = np.random.default_rng(seed)
    scaler = Scaler(rng.uniform(-0.5, 0.5, 24).astype(np.float32), rng.uniform(0.2, 3.0, 24).astype(np.float32))
    model_dir.mkdir(parents=True, exist_ok=True)
    path = model_dir / "model.ckpt"
    final_checkpoint(
        module,
        scaler,
        sc,
        spec,
        params,
        model,
        fit or {"best_epoch": 0},
        {"git_commit": "f" * 40, "data.frames_md5": frames_md5, "data.augmented_md5": "a" * 32},
    ).save(path)
    return path


def synthetic_frames(path: Path, scenario: str, n_classes: int, participants: int = 4) -> Path:
    """A frames table (participant, step, label and the scenario's scene features) with a gap, like the
    frames stage writes."""
    import pandas as pd

    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import feature_matrix, scene_state

    sc = load_scenario(REPO / "data" / "scenarios" / f"{scenario}.yaml")
    scene = feature_matrix(scene_state(sc))
    rng = np.random.default_rng(3)
    rows = []
    for p in range(participants):
        steps = np.arange(sc.n_steps)
        if p == 1:
            steps = steps[(steps < 300) | (steps > 360)]  # a tracking gap: windows touching it are skipped
        rows.append(
            pd.DataFrame(
                {
                    "participant": f"P{p + 1:02d}",
                    "step": steps,
                    "label": rng.integers(0, n_classes, len(steps)).astype(np.int16),
                    **{name: scene[steps, j] for j, name in enumerate(sc.feature_names)},
                }
            )
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.concat(rows, ignore_index=True).to_parquet(path, index=False)
    return path


@pytest.mark.parametrize(
    ("model", "scenario"),
    [("lstm", "scenario1"), ("lstm", "scenario2"), ("transformer", "scenario1"), ("transformer", "scenario2")],
)
def test_export_parity_both_models_both_class_counts(tmp_path, export_params, repo, model, scenario):
    import onnx

    from gazemimic.tracking import file_md5

    n_classes = SCENARIO_CLASSES[scenario]
    frames = synthetic_frames(tmp_path / "frames.parquet", scenario, n_classes) if model == "lstm" else None
    fit = None
    if frames is not None:
        # the final fit's own validation windows, carved from the frames as gazemimic.training.train does
        import pandas as pd

        from gazemimic.data.frames import frames_window_index
        from gazemimic.training.splits import final_split

        cv, win = export_params.cv, export_params.windows
        idx = frames_window_index(pd.read_parquet(frames), win.length, win.stride)
        fold = final_split(
            cv.default,
            idx.participant,
            idx.end_step,
            idx.label,
            seed=cv.seed,
            window=win.length,
            val_fraction=cv.val_fraction,
            n_steps=SCENARIO_STEPS[scenario],
        )
        fit = {"best_epoch": 0, "val_windows": len(fold.val)}
    ckpt = make_checkpoint(
        tmp_path / "m",
        model,
        scenario,
        export_params,
        repo,
        frames_md5=file_md5(frames) if frames else "0" * 32,
        fit=fit,
    )
    result = run_export(ckpt, frames, tmp_path / "out", export_params)

    assert result["exporter"] == onnx_model.DEFAULT_EXPORTER[model]
    report = json.loads((tmp_path / "out/parity.json").read_text())
    assert report["passed"] and report["exporter"] == onnx_model.DEFAULT_EXPORTER[model]
    assert report["max_abs_diff"] <= 1e-5 and report["top1_mismatches"] == 0
    assert report["sets"]["random"]["windows"] == 1000
    stride = export_params.windows.stride
    assert (
        report["sets"]["scene"]["windows"] == len(range(29, SCENARIO_STEPS[scenario], stride))
        and report["scene_stride"] == stride
    )
    for s in report["sets"].values():
        assert s["passed"] and s["batch_sizes"] == [1, onnx_model.BATCH]
        assert s["single_windows"] == min(onnx_model.N_SINGLE, s["windows"])
        assert s["max_abs_diff_batch1"] <= 1e-5 and s["top1_checked"] > 0.9 * s["windows"]
    if frames is not None:
        assert report["sets"]["held_out"]["windows"] == fit["val_windows"] > 0
        assert report["held_out"]["same_frames_as_training"] is True and report["held_out"]["matches_final_fit"] is True
        assert 0 <= report["held_out"]["onnx_top1_accuracy"] <= 1

    path = tmp_path / "out/model.onnx"
    onnx.checker.check_model(str(path), full_check=True)
    proto = onnx.load(str(path))
    assert max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")) >= 17
    (inp,), (out,) = proto.graph.input, proto.graph.output
    assert inp.name == "x" and out.name == "proba"
    assert [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim][1:] == [30, 24]
    assert inp.type.tensor_type.shape.dim[0].dim_param and out.type.tensor_type.shape.dim[0].dim_param
    assert inp.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    card = ModelCard.load(tmp_path / "out/model.json")
    assert card.onnx_sha256 == sha256_file(path) == result["onnx_sha256"]
    assert card.exporter == result["exporter"] and card.opset == result["opset"] and card.n_classes == n_classes
    embedded = {p.key: p.value for p in proto.metadata_props}[METADATA_KEY]
    assert ModelCard.from_dict(json.loads(embedded)) == card.without_hash()


@pytest.mark.parametrize("model", ["lstm", "transformer"])
def test_graph_fed_raw_features_equals_torch_fed_scaled(tmp_path, export_params, repo, model):
    from gazemimic.models.checkpoint import Checkpoint

    ckpt = Checkpoint.load(make_checkpoint(tmp_path / "m", model, "scenario2", export_params, repo, seed=5))
    net, scaler = ckpt.network(), ckpt.scaler
    assert not np.allclose(scaler.mean, 0) and not np.allclose(scaler.std, 1)
    path = onnx_model.export_proba_model(
        net, scaler, tmp_path / "model.onnx", exporter="legacy", window=30, n_features=24
    )
    sess = open_session(path, batch=True)
    rng = np.random.default_rng(11)
    for batch in (1, 5, 300):
        raw = rng.uniform(-2, 2, (batch, 30, 24)).astype(np.float32)
        (got,) = sess.run(None, {"x": raw})
        with torch.no_grad():
            want = torch.softmax(net(torch.from_numpy(scaler.transform(raw))), dim=1).numpy()
            unscaled = torch.softmax(net(torch.from_numpy(raw)), dim=1).numpy()
        assert got.shape == (batch, 7)
        assert np.max(np.abs(got - want)) <= 1e-5
        np.testing.assert_allclose(got.sum(axis=1), 1.0, atol=1e-5)
        assert np.max(np.abs(got - unscaled)) > 1e-3  # the scaler really is inside the graph


def test_parity_failure_fails_the_stage(tmp_path, export_params, repo, monkeypatch, capsys):
    import yaml

    real_export = onnx_model.export_onnx

    def perturbed(model, path, *, exporter, **kw):  # an exporter that gets one weight wrong
        import copy

        bad = copy.deepcopy(model)
        with torch.no_grad():
            next(bad.net.parameters()).add_(0.5)
        return real_export(bad, path, exporter="legacy", **kw)

    monkeypatch.setattr(onnx_model, "export_onnx", perturbed)
    ckpt = make_checkpoint(tmp_path / "m", "lstm", "scenario2", export_params, repo)
    out = tmp_path / "out"
    out.mkdir()
    (out / "model.onnx").write_bytes(b"a previous export")
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["data"]["scenarios_dir"] = str(repo / "data/scenarios")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    rc = main(["--params", str(tmp_path / "params.yaml"), "export", "--checkpoint", str(ckpt), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "gazemimic export: error:" in err and "failed parity with every exporter" in err
    assert len(err.strip().splitlines()) == 1
    report = json.loads((out / "parity.json").read_text())
    assert report["passed"] is False and [a["exporter"] for a in report["attempts"]] == ["legacy", "dynamo"]
    assert all(a["max_abs_diff"] > 1e-5 for a in report["attempts"])
    assert not (out / "model.onnx").exists() and not (out / "model.json").exists()
    # (main prints 'gazemimic export: error:' and returns 2 only for a GazemimicError)


def test_checkpoint_of_another_scenario_layout_is_refused(tmp_path, export_params, repo):
    ckpt_path = make_checkpoint(tmp_path / "m", "lstm", "scenario1", export_params, repo)
    ckpt = torch.load(ckpt_path, weights_only=False)
    ckpt["feature_names"] = list(reversed(ckpt["feature_names"]))
    torch.save(ckpt, ckpt_path)
    with pytest.raises(GazemimicError, match="feature columns differ"):
        run_export(ckpt_path, None, tmp_path / "out", export_params)


def test_set_parity_top1_rule():
    want = np.array([[0.5, 0.5 - 1e-6, 1e-6], [0.7, 0.2, 0.1]], np.float32)
    # window 0 is a tie within 1e-5: its top-1 may flip; window 1 is decided and must not
    flipped_tie = want[:, [1, 0, 2]].copy()
    flipped_tie[1] = want[1]
    assert onnx_model.set_parity(flipped_tie, flipped_tie[:1], want)["passed"]
    flipped = want.copy()
    flipped[1] = [0.2, 0.7, 0.1]
    r = onnx_model.set_parity(flipped, flipped[:0], want)
    assert not r["passed"] and r["top1_mismatches"] == 1 and r["top1_checked"] == 1
