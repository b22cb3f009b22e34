"""A stage's fits in worker processes: the same results, MLflow runs and checkpoint as in one process."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from gazemimic.models.checkpoint import Checkpoint
from gazemimic.training.fits import processes_for, threads_per_process


def _fold_record(fold: dict) -> dict:
    """What a fold's fit decided, without where and when it ran."""
    return {k: v for k, v in fold.items() if k not in ("seconds", "samples_per_s", "run_id")}


@pytest.mark.parametrize("model", ["lstm", "pointer"])
def test_two_worker_processes_give_the_one_process_run_bit_for_bit(
    trained_tiny, small_study, repo, tmp_path, monkeypatch, model
):
    from mlflow.tracking import MlflowClient

    from gazemimic.training import fits
    from gazemimic.training.train import run_train

    submitted: list[str] = []
    submit = fits.FitPool.submit

    def recording(self, job):
        submitted.append(job.label)
        return submit(self, job)

    monkeypatch.setattr(fits.FitPool, "submit", recording)
    uri = f"sqlite:///{tmp_path / 'workers.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    params = trained_tiny["params"]
    assert params.machine.processes == 1  # the fixture's run: every fit in the test's process
    two = params.model_copy(update={"machine": params.machine.model_copy(update={"processes": 2})})
    assert processes_for(two, jobs=10) == 2
    scenario = repo / "data/scenarios/scenario2.yaml"
    frames = small_study / "processed/scenario2/frames.parquet"
    aug = trained_tiny["root"] / "augment" / "scenario2" / "augmented.npz"
    out = tmp_path / model
    run_train(scenario, frames, aug, out, two, model)

    # the final fit, the longest, goes to a worker first rather than alone at the end (bench/train_order.py
    # times both orders), and every fold follows in the order it is recorded
    assert submitted[0] == f"scenario2 {model} final fit" and len(submitted) == len(set(submitted))
    assert not any(label.endswith("final fit") for label in submitted[1:])
    before = trained_tiny["models"] / "scenario2" / model
    pd.testing.assert_frame_equal(
        pd.read_parquet(before / "predictions.parquet"), pd.read_parquet(out / "predictions.parquet")
    )
    old, new = (json.loads((d / "train.json").read_text())["runs"] for d in (before, out))
    assert old.keys() == new.keys()
    for name in old:
        if name == "final":
            assert _fold_record(old[name]) == _fold_record(new[name])
        else:
            assert [_fold_record(f) for f in old[name]["folds"]] == [_fold_record(f) for f in new[name]["folds"]]
    a, b = Checkpoint.load(before / "model.ckpt"), Checkpoint.load(out / "model.ckpt")
    assert a.state_dict.keys() == b.state_dict.keys()
    assert all(a.state_dict[k].equal(b.state_dict[k]) for k in a.state_dict)

    # each fold's run holds the epoch curves the worker's Lightning logged, one point an epoch
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("gazemimic-scenario2")
    runs = {r.info.run_id: r for r in client.search_runs([exp.experiment_id], max_results=1000)}
    for record in new["time_block"]["folds"]:
        run = runs[record["run_id"]]
        assert run.info.status == "FINISHED" and run.data.tags["kind"] == "fold"
        history = client.get_metric_history(record["run_id"], "val_loss")
        assert len(history) == record["epochs"]
        assert [m.step for m in history] == sorted(m.step for m in history)
        assert run.data.params["model"] == model  # the module's hyperparameters, as MLFlowLogger logs them


def test_distributed_or_accelerated_fits_stay_in_the_stage_process(params):
    def with_train(**update):
        return params.model_copy(update={"train": params.train.model_copy(update=update)})

    many = params.model_copy(update={"machine": params.machine.model_copy(update={"processes": 4})})
    assert processes_for(many, jobs=13) == 4
    assert processes_for(many, jobs=3) == 3  # never more workers than fits
    for update in ({"strategy": "ddp"}, {"accelerator": "gpu"}, {"devices": 2}, {"num_nodes": 2}):
        assert processes_for(with_train(**update), jobs=13) == 1, update


def test_a_fit_started_ahead_in_the_stage_process_is_cut_only_when_taken(params):
    """In one process a fit started ahead of the folds (the final fit) runs last anyway, so its training
    part is not cut (and held beside every fold's) until its result is taken."""
    from gazemimic.training.fits import FitPool

    made: list[str] = []

    def make():
        made.append("final")
        raise RuntimeError("cut")

    with FitPool(params, 1) as pool:
        handle = pool.start(make)
        assert made == []
        with pytest.raises(RuntimeError, match="cut"):
            handle.result()
    assert made == ["final"]


def test_workers_share_the_cores_when_torch_would_take_them_all(params, monkeypatch):
    from gazemimic.training import fits

    monkeypatch.setattr(fits, "cores", lambda: 8)
    default = params.model_copy(update={"machine": params.machine.model_copy(update={"threads": 0})})
    assert threads_per_process(default, 2) == 4 and threads_per_process(default, 8) == 1
    assert threads_per_process(params, 2) == params.machine.threads == 1  # set by the user: kept


def test_a_fit_that_diverges_fails_in_one_line_naming_it_and_writes_nothing(
    trained_tiny, small_study, repo, tmp_path, monkeypatch
):
    """#27 case 9: a learning rate that diverged once wrote a model of NaN weights as a success. The third
    fit's weights turn NaN here: the stage stops with the fit named, and leaves no model behind."""
    import torch

    from gazemimic.errors import GazemimicError
    from gazemimic.training import fit
    from gazemimic.training.train import run_train

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'nan.db'}")
    real, calls = fit.fit_one, []

    def diverging(*args, **kwargs):
        module, scaler, info = real(*args, **kwargs)
        calls.append(1)
        if len(calls) == 3:
            with torch.no_grad():
                next(module.parameters()).fill_(float("nan"))
        return module, scaler, info

    monkeypatch.setattr(fit, "fit_one", diverging)
    out = tmp_path / "lstm"
    with pytest.raises(GazemimicError) as exc:
        run_train(
            repo / "data/scenarios/scenario2.yaml",
            small_study / "processed/scenario2/frames.parquet",
            trained_tiny["root"] / "augment/scenario2/augmented.npz",
            out,
            trained_tiny["params"],
            "lstm",
        )
    text = str(exc.value)
    assert len(text.splitlines()) == 1 and text.startswith("scenario2 lstm "), text
    assert "fold" in text and "diverged" in text and "lower train.lr" in text, text
    assert not (out / "model.ckpt").exists() and not (out / "train.json").exists()
