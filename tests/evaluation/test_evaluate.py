"""The evaluate stage: tables, DVC metrics and plots, and metrics logged back into the MLflow runs."""

from __future__ import annotations

import json

import pandas as pd

from gazemimic.evaluation.evaluate import run_evaluate


def test_evaluate_writes_results_metrics_and_plots(trained_tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    params = trained_tiny["params"]
    results = run_evaluate(trained_tiny["models"], tmp_path / "reports", params)
    md = (tmp_path / "reports" / "results.md").read_text()
    assert "## scenario1" in md and "## scenario2" in md
    for model in ("LSTM", "Transformer"):
        assert md.count(f"| {model} |") == 2 * 3  # 3 protocols, both scenarios
    for scenario in ("scenario1", "scenario2"):
        for model in ("lstm", "transformer"):
            folder = trained_tiny["models"] / scenario / model
            metrics = json.loads((folder / "metrics.json").read_text())
            assert 0 <= metrics["test_top1"] <= metrics["test_top2"] <= metrics["test_top3"] <= 1
            tb = metrics["protocols"]["time_block"]
            assert tb["lookup_top1"]["mean"] is None  # n/a: test steps are never seen in training
            assert metrics["protocols"]["participant"]["lookup_top1"]["mean"] is not None
            assert tb["ceiling_top1"]["mean"] >= tb["majority_top1"]["mean"]
            folds = pd.read_csv(folder / "folds.csv")
            assert len(folds) == 3 * params.cv.k and {"protocol", "fold", "test_top1"} <= set(folds.columns)
            conf = pd.read_csv(folder / "confusion.csv")
            assert list(conf.columns) == ["actual", "predicted"]
            assert (folder / "confusion_time_block.png").stat().st_size > 5_000
    assert set(results) == {"scenario1", "scenario2"}

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=trained_tiny["uri"])
    train = json.loads((trained_tiny["models"] / "scenario2" / "transformer" / "train.json").read_text())
    fold_run = client.get_run(train["runs"]["participant"]["folds"][0]["run_id"])
    assert {"test_top1", "test_top3", "ceiling_top1", "heuristic_top1"} <= set(fold_run.data.metrics)
    parent = train["runs"]["participant"]["parent"]
    assert "test_top1_mean" in client.get_run(parent).data.metrics
    artifacts = {a.path for a in client.list_artifacts(parent)}
    assert {"results.md", "confusion_participant.png"} <= artifacts


def test_models_pulled_without_their_runs_still_evaluate(trained_tiny, tmp_path, caplog):
    """A fresh clone gets the models by `dvc pull`, but its own mlflow.db has none of their runs: the
    stage's outputs are written all the same, with one warning per model, and no traceback."""
    import shutil

    models = tmp_path / "models"
    shutil.copytree(trained_tiny["models"], models)
    for train_json in models.glob("*/*/train.json"):
        train = json.loads(train_json.read_text())
        train["tracking_uri"] = f"sqlite:///{tmp_path / 'fresh.db'}"
        train_json.write_text(json.dumps(train))
    with caplog.at_level("WARNING", logger="gazemimic.evaluate"):
        run_evaluate(models, tmp_path / "reports", trained_tiny["params"])
    assert (tmp_path / "reports" / "results.md").exists()
    assert all((models / s / m / "metrics.json").exists() for s in ("scenario1", "scenario2") for m in ("lstm", "transformer"))
    missing = [r for r in caplog.records if "training runs are not in" in r.getMessage()]
    assert len(missing) == 4
