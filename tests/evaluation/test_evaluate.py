"""The evaluate stages: tables, DVC metrics and plots, and metrics logged back into the MLflow runs.

`gazemimic evaluate` in one go (every scenario and model of params) and the DVC form, one
`evaluate --scenario S --model M` per model and then `gazemimic report` over reports/scores, must
give the same results.md."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml

from gazemimic.cli import main
from gazemimic.config import load_params
from gazemimic.errors import GazemimicError
from gazemimic.evaluation.evaluate import evaluate_one, run_evaluate, summarise_seeds
from gazemimic.evaluation.report import run_report, scores_path
from gazemimic.training.train import training_seeds
from tests.conftest import with_models

NAMES = {"lstm": "LSTM", "transformer": "Transformer", "pointer": "Pointer"}


def _trained(trained_tiny) -> list[str]:
    """The models the session's trained_tiny fixture trained, in params.models order."""
    return [
        m
        for m in trained_tiny["params"].models
        if (trained_tiny["models"] / "scenario1" / m / "predictions.parquet").exists()
    ]


def _params_file(tmp_path: Path, repo: Path, **top) -> Path:
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["data"]["scenarios_dir"] = str(repo / "data/scenarios")
    if "models" in top:
        raw = with_models(raw, top.pop("models"))
    raw.update(top)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def test_evaluate_writes_results_metrics_and_plots(trained_tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    models = _trained(trained_tiny)
    assert {"lstm", "transformer"} <= set(models)
    params = trained_tiny["params"].model_copy(update={"models": models})
    results = run_evaluate(trained_tiny["models"], tmp_path / "reports", params)
    md = (tmp_path / "reports" / "results.md").read_text()
    assert "## scenario1" in md and "## scenario2" in md
    for model in models:
        leaky = params.cv.runs_paper_leaky(model)  # its own row in the paper-leaky table
        assert md.count(f"| {NAMES[model]} |") == 2 * (3 + leaky)  # 3 protocols, both scenarios
    for scenario in ("scenario1", "scenario2"):
        for model in models:
            folder = trained_tiny["models"] / scenario / model
            metrics = json.loads((folder / "metrics.json").read_text())
            assert 0 <= metrics["test_top1"] <= metrics["test_top2"] <= metrics["test_top3"] <= 1
            tb = metrics["protocols"]["time_block"]
            assert tb["lookup_top1"]["mean"] is None  # n/a: test steps are never seen in training
            assert metrics["protocols"]["participant"]["lookup_top1"]["mean"] is not None
            assert tb["ceiling_top1"]["mean"] >= tb["majority_top1"]["mean"]
            folds = pd.read_csv(folder / "folds.csv")
            seeds = training_seeds(params.cv, "time_block", model)
            leaky_rows = seeds * params.cv.k if params.cv.runs_paper_leaky(model) else 0
            assert len(folds) == (seeds + 2) * params.cv.k + leaky_rows
            assert {"protocol", "seed", "fold", "test_top1"} <= set(folds.columns)
            assert tb["seeds"] == metrics["seeds"] == seeds and ("seed_sd" in tb["test_top1"]) == (seeds > 1)
            conf = pd.read_csv(folder / "confusion.csv")
            assert list(conf.columns) == ["actual", "predicted"]
            assert (folder / "confusion_time_block.png").stat().st_size > 5_000
            # the handoff of the `results` stage: the same summaries as metrics.json
            scores = json.loads(scores_path(tmp_path / "reports", scenario, model).read_text())
            assert (scores["scenario"], scores["model"]) == (scenario, model)
            assert scores["protocols"] == metrics["protocols"] and scores["mlflow"]["logged"] is True
    assert set(results) == {"scenario1", "scenario2"}
    assert sorted(p.name for p in (tmp_path / "reports" / "scores").iterdir()) == sorted(
        f"{s}-{m}.json" for s in ("scenario1", "scenario2") for m in models
    )

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=trained_tiny["uri"])
    train = json.loads((trained_tiny["models"] / "scenario2" / "transformer" / "train.json").read_text())
    fold_run = client.get_run(train["runs"]["participant"]["folds"][0]["run_id"])
    assert {"test_top1", "test_top3", "ceiling_top1", "heuristic_top1"} <= set(fold_run.data.metrics)
    parent = train["runs"]["participant"]["parent"]
    assert "test_top1_mean" in client.get_run(parent).data.metrics
    artifacts = {a.path for a in client.list_artifacts(parent)}
    assert {"results.md", "confusion_participant.png"} <= artifacts


def test_per_model_evaluate_then_report_is_the_one_go_table(trained_tiny, tmp_path, monkeypatch):
    """The DVC form (evaluate@<scenario>-<model> stages, then `results`) writes the same results.md as the
    one-go form, for the scenarios and models of params in params order, and logs it into the runs."""
    import mlflow

    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    models = shutil.copytree(trained_tiny["models"] / "scenario2", tmp_path / "models" / "scenario2")
    # not the default order: the tables follow params
    params = trained_tiny["params"].model_copy(update={"scenarios": ["scenario2"], "models": ["transformer", "lstm"]})

    per_model = tmp_path / "per_model"
    for model in params.models:
        evaluate_one(models.parent, per_model, params, "scenario2", model)
        assert scores_path(per_model, "scenario2", model).is_file()
    assert not (per_model / "results.md").exists()  # one model's stage does not write the table
    md = run_report(per_model, params)
    assert (per_model / "results.md").read_text() == md
    assert "## scenario1" not in md
    rows = [line for line in md.splitlines() if line.startswith("| LSTM |") or line.startswith("| Transformer |")]
    assert [r.split("|")[1].strip() for r in rows] == ["Transformer"] * 3 + ["LSTM"] * 3
    assert "Pointer" not in md

    run_evaluate(models.parent, tmp_path / "one_go", params)
    assert (tmp_path / "one_go" / "results.md").read_text() == md

    # the table went into the parent runs of the models' training (this content: params order above)
    train = json.loads((models / "lstm" / "train.json").read_text())
    got = mlflow.artifacts.download_artifacts(
        run_id=train["runs"]["time_block"]["parent"],
        artifact_path="results.md",
        dst_path=str(tmp_path / "dl"),
        tracking_uri=trained_tiny["uri"],
    )
    assert Path(got).read_text() == md


def test_report_refuses_a_missing_or_stale_scores_file(trained_tiny, tmp_path, repo, capsys, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    models = shutil.copytree(trained_tiny["models"] / "scenario2" / "lstm", tmp_path / "models" / "scenario2" / "lstm")
    params_path = _params_file(tmp_path, repo, scenarios=["scenario2"], models=["lstm", "transformer"])
    reports = tmp_path / "reports"

    # the per-model CLI form: that model's scores file, no results.md
    assert (
        main(
            [
                "--params",
                str(params_path),
                "evaluate",
                "--scenario",
                "scenario2",
                "--model",
                "lstm",
                "--models",
                str(models.parent.parent),
                "--reports",
                str(reports),
            ]
        )
        == 0
    )
    assert scores_path(reports, "scenario2", "lstm").is_file() and not (reports / "results.md").exists()
    assert (models / "metrics.json").is_file()

    def one_line_error(argv) -> str:
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        return err

    # transformer is in params but was never evaluated
    err = one_line_error(["--params", str(params_path), "report", "--reports", str(reports)])
    assert "scenario2-transformer.json: not found" in err and "dvc repro evaluate@scenario2-transformer" in err
    assert not (reports / "results.md").exists()

    # a scores file from before cv.protocols grew
    params_path = _params_file(tmp_path, repo, scenarios=["scenario2"], models=["lstm"])
    handoff = scores_path(reports, "scenario2", "lstm")
    scores = json.loads(handoff.read_text())
    del scores["protocols"]["window"]
    handoff.write_text(json.dumps(scores))
    err = one_line_error(["--params", str(params_path), "report", "--reports", str(reports)])
    assert "no scores for protocol 'window'" in err and "evaluate@scenario2-lstm" in err

    # another model's file under this name
    scores["protocols"] = json.loads((models / "metrics.json").read_text())["protocols"]
    scores["model"] = "transformer"
    handoff.write_text(json.dumps(scores))
    with pytest.raises(GazemimicError, match="scenario2/transformer, not scenario2/lstm"):
        run_report(reports, trained_tiny["params"].model_copy(update={"scenarios": ["scenario2"], "models": ["lstm"]}))

    err = one_line_error(
        ["--params", str(params_path), "evaluate", "--scenario", "scenario2", "--models", str(tmp_path)]
    )
    assert "--scenario and --model go together" in err


def test_models_pulled_without_their_runs_still_evaluate(trained_tiny, tmp_path, caplog):
    """A fresh clone gets the models by `dvc pull`, but its own mlflow.db has none of their runs: the
    stage's outputs are written all the same, with one warning per model, and no traceback."""
    models = tmp_path / "models"
    shutil.copytree(trained_tiny["models"], models)
    for train_json in models.glob("*/*/train.json"):
        train = json.loads(train_json.read_text())
        train["tracking_uri"] = f"sqlite:///{tmp_path / 'fresh.db'}"
        train_json.write_text(json.dumps(train))
    names = _trained(trained_tiny)
    params = trained_tiny["params"].model_copy(update={"models": names})
    with caplog.at_level("WARNING", logger="gazemimic.evaluate"):
        run_evaluate(models, tmp_path / "reports", params)
    assert (tmp_path / "reports" / "results.md").exists()
    assert all((models / s / m / "metrics.json").exists() for s in ("scenario1", "scenario2") for m in names)
    missing = [r for r in caplog.records if "training runs are not in" in r.getMessage()]
    assert len(missing) == 2 * len(names)
    assert not json.loads(scores_path(tmp_path / "reports", "scenario2", "lstm").read_text())["mlflow"]["logged"]


def test_seeds_are_averaged_per_fold_first_and_their_spread_reported_apart():
    """Two seeds x two folds: the mean is over all four, `sd` the spread of the folds (each averaged
    over the seeds), `seed_sd` the spread of the seeds (each averaged over the folds)."""

    def m(top1):
        return {
            "test_top1": top1,
            "test_top2": top1,
            "test_top3": top1,
            "top1_of_ceiling": top1 / 0.8,
            "lookup_top1": float("nan"),
            "ceiling_top1": 0.8,
        }

    per_run = {(0, 0): m(0.50), (0, 1): m(0.70), (1, 0): m(0.60), (1, 1): m(0.80)}
    out = summarise_seeds(per_run)
    assert (out["folds"], out["seeds"]) == (2, 2)
    assert out["test_top1"]["mean"] == pytest.approx(0.65)
    assert out["test_top1"]["sd"] == pytest.approx(0.1414, abs=1e-4)  # folds 0.55 and 0.75
    assert out["test_top1"]["seed_sd"] == pytest.approx(0.0707, abs=1e-4)  # seeds 0.60 and 0.70
    assert out["lookup_top1"] == {"mean": None, "sd": None} and "seed_sd" not in out["ceiling_top1"]
    one = summarise_seeds({(0, 0): m(0.5), (0, 1): m(0.7)})
    assert one["seeds"] == 1 and "seed_sd" not in one["test_top1"] and one["test_top1"]["mean"] == pytest.approx(0.6)
    with pytest.raises(GazemimicError, match="miss"):
        summarise_seeds({(0, 0): m(0.5), (0, 1): m(0.7), (1, 0): m(0.6)})


def test_results_md_names_the_seeds_of_each_row(trained_tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    params = trained_tiny["params"]
    run_evaluate(trained_tiny["models"], tmp_path / "reports", params)
    md = (tmp_path / "reports" / "results.md").read_text()
    assert "| Top 1 | Top 1 seed SD |" in md
    rows = [line for line in md.splitlines() if line.startswith("| | | Test |")]
    assert sum("(2 seeds)" in r for r in rows) == 2 * 2  # LSTM and Pointer time_block, both scenarios
    assert sum("(1 seed)" in r for r in rows) == len(rows) - 4
    assert "except Transformer (one seed: the training budget, `cv.one_seed`)" in md


def test_paper_leaky_scores_stay_apart_from_the_honest_ones(trained_tiny, tmp_path, monkeypatch):
    """metrics.json keeps the paper-leaky variant under its own key (never among `protocols`, never the
    top-level score the registry reads); results.md shows it in its own table with what the leaks add."""
    monkeypatch.setenv("MLFLOW_TRACKING_URI", trained_tiny["uri"])
    params = trained_tiny["params"]
    run_evaluate(trained_tiny["models"], tmp_path / "reports", params)
    md = (tmp_path / "reports" / "results.md").read_text()
    honest_part, leaky_part = md.split("## The paper's protocol, leaks included")
    assert "paper-leaky" not in honest_part  # never a row of the honest tables
    gains = {}
    for scenario in ("scenario1", "scenario2"):
        for model in ("lstm", "transformer", "pointer"):
            metrics = json.loads((trained_tiny["models"] / scenario / model / "metrics.json").read_text())
            assert set(metrics["protocols"]) == {"time_block", "participant", "window"}
            assert metrics["test_top1"] == metrics["protocols"]["time_block"]["test_top1"]["mean"]
            if model == "pointer":
                assert "paper_leaky" not in metrics
                continue
            leaky = metrics["paper_leaky"]
            assert leaky["protocol"] == "time_block" and leaky["folds"] == params.cv.k
            assert leaky["seeds"] == metrics["seeds"]  # the same seeds as the honest rows
            assert leaky["ceiling_top1"] == metrics["protocols"]["time_block"]["ceiling_top1"]  # the same test windows
            row = (
                f"| {scenario} | {NAMES[model]} | time_block (paper-leaky) | {100 * leaky['test_top1']['mean']:.1f} ± "
            )
            assert row in leaky_part
            gains[scenario, model] = 100 * (leaky["test_top1"]["mean"] - metrics["test_top1"])
    sentence = next(line for line in leaky_part.splitlines() if line.startswith("The two leaks add"))
    for (scenario, model), gain in gains.items():
        assert f"{scenario} {NAMES[model]} {gain:+.1f} (" in sentence


def test_the_registry_never_promotes_on_a_paper_leaky_score(repo, tmp_path, capsys):
    """A params file that asks the registry to promote on the leaky variant is refused in one line."""
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["registry"]["promote_metric"] = "paper_leaky.test_top1"
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    with pytest.raises(GazemimicError, match="registry.promote_metric.*paper-leaky score.*never promotes"):
        load_params(path)
    raw["registry"]["promote_metric"] = "protocols.participant.test_top1"  # an honest nested key still goes
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    assert load_params(path).registry.promote_metric == "protocols.participant.test_top1"
