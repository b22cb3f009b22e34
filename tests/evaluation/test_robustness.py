"""The robustness stages: the report's table and margins from known inputs, its errors, and a tiny
robustness study run for real, whose folds are the train stage's own."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from gazemimic.config import Params
from gazemimic.errors import GazemimicError
from gazemimic.evaluation.robustness import (
    behaviour_row,
    comparisons,
    conclusion,
    robustness_markdown,
    robustness_table,
    run_robustness,
    run_robustness_report,
    study_dir,
)


def _summary(top1: float, heuristic: float, ceiling: float, *, sd=0.05, seed_sd=0.01, seeds=3) -> dict:
    return {
        "folds": 4,
        "seeds": seeds,
        "test_top1": {"mean": top1, "sd": sd, "seed_sd": seed_sd},
        "heuristic_top1": {"mean": heuristic, "sd": 0.07},
        "ceiling_top1": {"mean": ceiling, "sd": 0.03},
    }


# test top-1 of (lstm, pointer), heuristic, ceiling; salience like the README's scenario 2, race made up so
# that one conclusion flips (the pointer falls below the heuristic) and one holds (it stays above the LSTM)
SALIENCE = {"lstm": 0.169, "pointer": 0.653, "heuristic": 0.450, "ceiling": 0.764}
RACE = {"lstm": 0.300, "pointer": 0.410, "heuristic": 0.430, "ceiling": 0.700}


def _write_inputs(root, scenario="scenario2"):
    scores, robust = root / "reports" / "scores", root / "models" / "robustness"
    scores.mkdir(parents=True)
    for m in ("lstm", "pointer"):
        (scores / f"{scenario}-{m}.json").write_text(
            json.dumps(
                {
                    "scenario": scenario,
                    "model": m,
                    "default_protocol": "time_block",
                    "protocols": {
                        "time_block": _summary(SALIENCE[m], SALIENCE["heuristic"], SALIENCE["ceiling"]),
                        "participant": _summary(0.7, 0.45, 0.77, seeds=1),
                    },
                }
            )
        )
    folder = study_dir(robust, scenario, "race")
    folder.mkdir(parents=True)
    (folder / "scores.json").write_text(
        json.dumps(
            {
                "scenario": scenario,
                "behaviour": "race",
                "seed": 11,
                "participants": 41,
                "participants_kept": 40,
                "protocol": "time_block",
                "consensus_ceiling": 0.7586,
                "class_shares": [0.053, 0.17, 0.167, 0.143, 0.177, 0.194, 0.096],
                "models": {m: _summary(RACE[m], RACE["heuristic"], RACE["ceiling"]) for m in ("lstm", "pointer")},
            }
        )
    )
    return scores, robust


@pytest.fixture
def one_scenario(params) -> Params:
    return params.model_copy(update={"scenarios": ["scenario2"]})


def test_report_puts_both_behaviours_side_by_side_with_the_margins(tmp_path, one_scenario):
    scores, robust = _write_inputs(tmp_path)
    out = run_robustness_report(
        robust, scores, tmp_path / "reports/robustness.md", tmp_path / "models/robustness.json", one_scenario
    )
    sal, race = out["scenario2"]["salience"], out["scenario2"]["race"]
    assert sal["pointer_top1"] == 0.653 and sal["lstm_top1"] == 0.169 and sal["heuristic_top1"] == 0.450
    assert sal["pointer_minus_heuristic"] == pytest.approx(0.203) and sal["pointer_minus_lstm"] == pytest.approx(0.484)
    assert race["pointer_minus_heuristic"] == pytest.approx(-0.020) and race["pointer_minus_lstm"] == pytest.approx(
        0.110
    )
    assert race["ceiling_top1"] == 0.700 and race["consensus_ceiling"] == 0.7586 and "consensus_ceiling" not in sal
    assert json.loads((tmp_path / "models/robustness.json").read_text()) == out

    md = (tmp_path / "reports/robustness.md").read_text()
    assert (
        "| scenario2 | `salience` | 16.9 ± 5.0 (seeds 1.0) | 65.3 ± 5.0 (seeds 1.0) | 45.0 ± 7.0 | 76.4 ± 3.0 | 0.85 "
        "| +20.3 | +48.4 |"
    ) in md
    assert (
        "| scenario2 | `race` | 30.0 ± 5.0 (seeds 1.0) | 41.0 ± 5.0 (seeds 1.0) | 43.0 ± 7.0 | 70.0 ± 3.0 | 0.59 | "
        "-2.0 | +11.0 |" in md
    )
    assert (
        "| scenario2 | pointer − heuristic | +20.3 | -2.0 | the pointer beats the stimulus heuristic | **no** |" in md
    )
    assert "| scenario2 | pointer − LSTM | +48.4 | +11.0 | the pointer beats the LSTM | yes |" in md
    assert "| scenario2 | LSTM − heuristic | -28.1 | -13.0 | the stimulus heuristic beats the LSTM | yes |" in md
    assert "consensus ceiling 0.759" in md


def test_margins_are_differences_of_the_means_and_the_pointer_is_optional():
    row = behaviour_row({"lstm": _summary(0.2, 0.4, 0.8), "pointer": _summary(0.5, 0.4, 0.8)})
    assert row["margins"] == {"pointer_minus_heuristic": pytest.approx(0.1), "pointer_minus_lstm": pytest.approx(0.3)}
    assert comparisons(row)["lstm_minus_heuristic"] == pytest.approx(-0.2)
    assert conclusion("pointer_minus_lstm", 0.3) == "the pointer beats the LSTM"
    assert conclusion("pointer_minus_heuristic", -0.01) == "the stimulus heuristic beats the pointer"
    alone = behaviour_row({"lstm": _summary(0.2, 0.4, 0.8)})
    assert alone["margins"] == {} and comparisons(alone) == {"lstm_minus_heuristic": pytest.approx(-0.2)}


def test_report_without_the_pointer_has_no_pointer_columns(tmp_path, one_scenario):
    scores, robust = _write_inputs(tmp_path)
    params = one_scenario.model_copy(
        update={"robustness": one_scenario.robustness.model_copy(update={"models": ["lstm"]})}
    )
    md = robustness_markdown(robustness_table(scores, robust, params), params)
    assert "Pointer" not in md and "pointer −" not in md and "| LSTM − heuristic |" in md


def test_missing_inputs_name_the_stage_to_run(tmp_path, one_scenario):
    scores, robust = _write_inputs(tmp_path)
    (study_dir(robust, "scenario2", "race") / "scores.json").unlink()
    with pytest.raises(GazemimicError, match=r"dvc repro robustness@scenario2-race"):
        robustness_table(scores, robust, one_scenario)
    (scores / "scenario2-pointer.json").unlink()
    with pytest.raises(
        GazemimicError, match=r"scenario2-pointer.json: not found \(run dvc repro evaluate@scenario2-pointer\)"
    ):
        robustness_table(scores, robust, one_scenario)


def test_no_other_behaviour_gives_a_report_that_says_so(tmp_path, one_scenario):
    params = one_scenario.model_copy(
        update={"robustness": one_scenario.robustness.model_copy(update={"behaviours": []})}
    )
    out = run_robustness_report(tmp_path / "none", tmp_path / "none", tmp_path / "r.md", tmp_path / "m.json", params)
    assert out == {} and "robustness.behaviours: []" in (tmp_path / "r.md").read_text()


def test_robustness_models_must_be_trained_by_the_main_pipeline(params):
    raw = params.model_dump()
    raw.update(models=["lstm", "transformer"], replay={"model": "lstm"}, transfer={"models": []})
    with pytest.raises(ValueError, match=r"robustness.models \['pointer'\] must also be in models"):
        Params.model_validate(raw)
    raw["robustness"]["models"] = ["lstm", "lstm"]
    with pytest.raises(ValueError, match="lists an entry twice"):
        Params.model_validate(raw)
    with pytest.raises(ValueError, match="at most 1 item"):
        Params.model_validate({**raw, "robustness": {"behaviours": ["race", "race"], "models": ["lstm"]}})


# --- a tiny robustness study, for real -------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_robustness(tmp_path_factory, tiny_params, repo):
    """scenario2 under race, 6 participants, the smoke profile (2 folds, 2 seeds), both models; one torch
    thread (the same results, and no spinning threads on a busy machine), restored afterwards."""
    import torch

    params = tiny_params.model_copy(
        update={
            "robustness": tiny_params.robustness.model_copy(update={"participants": 6, "seeds": None}),  # cv.seeds: 2
            "train": tiny_params.train.model_copy(
                update={"pointer": tiny_params.train.pointer.model_copy(update={"max_epochs": 3, "patience": 2})}
            ),
            "machine": tiny_params.machine.model_copy(update={"threads": 1}),
        }
    )
    from gazemimic.data.frames import run_frames
    from gazemimic.data.ingest import run_ingest
    from gazemimic.data.simulate import run_simulate
    from gazemimic.training.augment import run_augment

    root = tmp_path_factory.mktemp("robustness")
    scenario, data = repo / "data/scenarios/scenario2.yaml", root / "data"
    threads = torch.get_num_threads()
    try:
        # what the robustness-simulate, -ingest, -frames and -augment stages run
        run_simulate(
            scenario, data / "raw", participants=6, seed=params.robustness.seed, damaged_files=True, behaviour="race"
        )
        ing = params.ingest
        run_ingest(
            data / "raw",
            data / "interim",
            ing.profile(),
            max_bad_fraction=ing.max_bad_fraction,
            max_drop_fraction=ing.max_drop_fraction,
            max_file_mb=ing.max_file_mb,
        )
        run_frames(scenario, data / "interim/samples.parquet", data / "processed", params)
        run_augment(scenario, data / "processed/frames.parquet", data / "augment", params)
        result = run_robustness(scenario, "race", data, root / "models", params)
        yield {"root": root, "result": result, "params": params}
    finally:
        torch.set_num_threads(threads)


@pytest.mark.slow
def test_a_tiny_robustness_study_runs_and_scores_both_models(tiny_robustness):
    root, result = tiny_robustness["root"], tiny_robustness["result"]
    assert json.loads((root / "data/raw/study.json").read_text())["behaviour"] == "race"
    summary = json.loads((root / "data/processed/summary.json").read_text())
    assert result["consensus_ceiling"] == summary["consensus_ceiling"] and result["participants"] == 6
    assert sum(result["class_shares"]) == pytest.approx(1.0, abs=1e-3)
    assert (root / "data/augment/augmented.npz").is_file()
    assert json.loads((root / "models/scores.json").read_text()) == json.loads(json.dumps(result))
    for model in ("lstm", "pointer"):
        s = result["models"][model]
        assert (s["folds"], s["seeds"]) == (2, 2)
        assert 0 <= s["test_top1"]["mean"] <= 1 and s["test_top1"]["seed_sd"] is not None
        assert 0 < s["heuristic_top1"]["mean"] < s["ceiling_top1"]["mean"] <= 1
        preds = pd.read_parquet(root / "models" / model / "predictions.parquet")
        assert set(preds["protocol"]) == {"time_block"} and set(preds["seed"]) == {0, 1}
    # the folds are the same for every model: so are the heuristic and the ceiling
    assert result["models"]["lstm"]["ceiling_top1"] == result["models"]["pointer"]["ceiling_top1"]


@pytest.mark.slow
def test_the_robustness_folds_are_the_train_stages_own(tiny_robustness, tmp_path, repo, monkeypatch):
    """The train stage on the same study, time_block only, predicts the same test windows with the same
    probabilities: the robustness stage's loop is the train stage's, less MLflow and the final fit."""
    from gazemimic.evaluation.robustness import protocol_params
    from gazemimic.training.train import run_train

    root, params = tiny_robustness["root"], tiny_robustness["params"]
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    for model in ("lstm", "pointer"):
        run_train(
            repo / "data/scenarios/scenario2.yaml",
            root / "data/processed/frames.parquet",
            root / "data/augment/augmented.npz",
            tmp_path / model,
            protocol_params(params),
            model,
        )
        keys = ["seed", "fold", "split", "window"]
        ours = pd.read_parquet(root / "models" / model / "predictions.parquet").sort_values(keys).reset_index(drop=True)
        theirs = pd.read_parquet(tmp_path / model / "predictions.parquet").sort_values(keys).reset_index(drop=True)
        pd.testing.assert_frame_equal(ours, theirs, check_exact=False, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_robustness_seeds_cut_the_seeds_and_keep_the_first(tiny_robustness, repo):
    """robustness.seeds 1: one fit per fold, and it is seed 0 of the full run (seed 0 is the one-seed run's)."""
    from gazemimic.data.scenario import load_scenario
    from gazemimic.evaluation.robustness import cross_validate
    from gazemimic.training.train import write_predictions

    root, params = tiny_robustness["root"], tiny_robustness["params"]
    one = params.model_copy(update={"robustness": params.robustness.model_copy(update={"seeds": 1})})
    rows = cross_validate(
        load_scenario(repo / "data/scenarios/scenario2.yaml"),
        root / "data/processed/frames.parquet",
        root / "data/augment/augmented.npz",
        one,
        "lstm",
    )
    write_predictions(root / "one.parquet", rows, 7)
    keys = ["fold", "split", "window"]
    ours = pd.read_parquet(root / "one.parquet").sort_values(keys).reset_index(drop=True)
    full = pd.read_parquet(root / "models/lstm/predictions.parquet")
    first = full[full["seed"] == 0].sort_values(keys).reset_index(drop=True)
    assert set(ours["seed"]) == {0} and set(full["seed"]) == {0, 1}
    pd.testing.assert_frame_equal(ours, first, check_exact=False, rtol=1e-5, atol=1e-6)
