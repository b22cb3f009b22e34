"""The same training and evaluation against a real MLflow tracking server on loopback."""

from __future__ import annotations

import json

from gazemimic.evaluation.evaluate import run_evaluate
from gazemimic.training.augment import run_augment
from gazemimic.training.train import run_train


def test_train_and_evaluate_against_a_tracking_server(
    mlflow_server, small_study, tiny_params, repo, tmp_path, monkeypatch
):
    from mlflow.tracking import MlflowClient

    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    params = tiny_params.model_copy(
        update={
            "scenarios": ["scenario2"],
            "cv": tiny_params.cv.model_copy(update={"protocols": ["time_block", "participant"]}),
            # the server is shared by the session's tests: an experiment of our own keeps the count exact
            "mlflow": tiny_params.mlflow.model_copy(update={"experiment_prefix": "gazemimic-servertest-"}),
        }
    )
    scenario = repo / "data/scenarios/scenario2.yaml"
    frames = small_study / "processed/scenario2/frames.parquet"
    run_augment(scenario, frames, tmp_path / "aug", params)
    summary = run_train(
        scenario, frames, tmp_path / "aug/augmented.npz", tmp_path / "models/scenario2/lstm", params, "lstm"
    )
    assert summary["tracking_uri"] == mlflow_server
    run_evaluate(tmp_path / "models", tmp_path / "reports", params, models=("lstm",))

    client = MlflowClient(tracking_uri=mlflow_server)
    exp = client.get_experiment_by_name("gazemimic-servertest-scenario2")
    runs = client.search_runs([exp.experiment_id], max_results=100)
    # parents of both protocols and of the paper-leaky variant, the time_block folds once per training seed
    # (twice: honest and leaky), the participant folds, the final fit
    assert params.cv.runs_paper_leaky("lstm")
    assert len(runs) == 3 + 2 * params.cv.seeds * params.cv.k + params.cv.k + 1
    train = json.loads((tmp_path / "models/scenario2/lstm/train.json").read_text())
    parent = train["runs"]["participant"]["parent"]
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent]
    assert len(children) == params.cv.k
    assert all(len(client.get_metric_history(c.info.run_id, "train_loss")) >= 1 for c in children)
    assert "test_top1" in children[0].data.metrics
    # artifacts went through the server's proxied artifact store
    assert {"results.md", "confusion_participant.png"} <= {a.path for a in client.list_artifacts(parent)}
