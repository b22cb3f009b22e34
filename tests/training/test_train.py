"""Training: cross-validation under every protocol, the final checkpoint, MLflow runs nested by fold."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gazemimic.models.checkpoint import Checkpoint
from gazemimic.training.train import training_seeds


@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
@pytest.mark.parametrize("model", ["lstm", "transformer", "pointer"])
def test_every_original_window_is_tested_once_per_protocol(trained_tiny, scenario, model):
    preds = pd.read_parquet(trained_tiny["models"] / scenario / model / "predictions.parquet")
    n_classes = 6 if scenario == "scenario1" else 7
    proba = preds[[f"p{c}" for c in range(n_classes)]].to_numpy()
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-5)
    tested = preds[preds["split"] == "test"]
    windows = None
    for (protocol, seed), group in tested.groupby(["protocol", "seed"]):
        counts = group["window"].value_counts()
        assert (counts == 1).all(), (protocol, seed)  # once per training seed
        windows = set(group["window"]) if windows is None else windows
        assert set(group["window"]) == windows  # the same original windows under every protocol
    leaky = {"time_block_paper_leaky"} if model in ("lstm", "transformer") else set()
    assert set(tested["protocol"]) == {"time_block", "participant", "window"} | leaky
    # a fold never trains on what it tests
    for _, group in preds.groupby(["protocol", "seed", "fold"]):
        assert not set(group.loc[group["split"] == "train", "window"]) & set(
            group.loc[group["split"] == "test", "window"]
        )


def test_final_checkpoint_is_self_describing(trained_tiny, repo):
    import torch

    path = trained_tiny["models"] / "scenario2" / "lstm" / "model.ckpt"
    ckpt = Checkpoint.load(path)
    assert ckpt.model == "lstm" and ckpt.n_classes == 7 and ckpt.window == 30
    assert len(ckpt.feature_names) == 24 and len(ckpt.scaler.mean) == 24
    assert ckpt.class_edges_deg == [-90, -64, -38, -13, 13, 38, 64, 90]
    assert ckpt.provenance["data.frames_md5"]
    # on disk a plain dict (readable with weights_only=True), the same fields
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == "gazemimic-checkpoint/1" and raw["scaler"]["mean"] == ckpt.scaler.mean.tolist()
    net = ckpt.network()

    out = net(torch.zeros(3, 30, 24))
    assert out.shape == (3, 7)


def test_mlflow_runs_are_nested_by_fold_without_duplicates(trained_tiny):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=trained_tiny["uri"])
    exp = client.get_experiment_by_name("gazemimic-scenario1")
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    cv = trained_tiny["params"].cv
    k = cv.k
    # per model: a parent per protocol, k children each (under time_block k per training seed), one
    # final run, and for the paper's networks the paper-leaky variant's parent and time_block's children
    # once more — nothing else
    models = ("lstm", "transformer", "pointer")  # the smoke training fixture trains all three
    leaky = [m for m in models if cv.runs_paper_leaky(m)]
    assert leaky == ["lstm", "transformer"]
    n_children = sum((training_seeds(cv, "time_block", m) * (1 + (m in leaky)) + 2) * k for m in models)
    n_parents = 3 * len(models) + len(leaky)
    assert len(runs) == n_parents + len(models) + n_children
    parents = {r.info.run_id: r for r in runs if r.data.tags.get("kind") == "cv"}
    children = [r for r in runs if r.data.tags.get("kind") == "fold"]
    assert len(parents) == n_parents and len(children) == n_children
    seeded = [c for c in children if c.data.tags["model"] == "lstm" and c.data.tags["protocol"] == "time_block"]
    assert sorted(c.data.tags["seed"] for c in seeded) == sorted(str(s) for s in range(cv.seeds) for _ in range(k))
    for child in children:
        parent = parents[child.data.tags["mlflow.parentRunId"]]
        assert parent.data.tags["protocol"] == child.data.tags["protocol"]
        history = client.get_metric_history(child.info.run_id, "val_acc")
        assert len(history) >= 1  # Lightning's per-epoch curve went into the fold's own run
        assert "train_loss" in child.data.metrics
    some_parent = next(iter(parents.values()))
    assert some_parent.data.params["cv.k"] == str(k)
    assert some_parent.data.params["git_commit"]
    summary = json.loads((trained_tiny["models"] / "scenario1" / "lstm" / "train.json").read_text())
    assert summary["runs"]["final"]["run_id"] in {r.info.run_id for r in runs}


def test_same_seed_same_metrics(trained_tiny, small_study, repo, tmp_path, monkeypatch, capsys):
    """Rerun with one training seed: the same predictions as the fixture's first seed (adding seeds
    leaves the first one's scores as they were), and the other seed's are its own."""
    from gazemimic.training.train import run_train

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'again.db'}")
    scenario = repo / "data/scenarios/scenario2.yaml"
    frames = small_study / "processed/scenario2/frames.parquet"
    aug = trained_tiny["root"] / "augment" / "scenario2" / "augmented.npz"
    params = trained_tiny["params"]
    one_seed = params.model_copy(update={"cv": params.cv.model_copy(update={"seeds": 1})})
    run_train(scenario, frames, aug, tmp_path / "again", one_seed, "lstm")
    first = pd.read_parquet(trained_tiny["models"] / "scenario2" / "lstm" / "predictions.parquet")
    again = pd.read_parquet(tmp_path / "again" / "predictions.parquet")
    assert params.cv.seeds == 2 and set(first["seed"]) == {0, 1} and set(again["seed"]) == {0}
    pd.testing.assert_frame_equal(first[first["seed"] == 0].reset_index(drop=True), again)
    p = [f"p{c}" for c in range(7)]
    tb = first[(first["protocol"] == "time_block") & (first["split"] == "test")]
    assert not np.allclose(tb.loc[tb["seed"] == 0, p].to_numpy(), tb.loc[tb["seed"] == 1, p].to_numpy())
    # one line per fold with its scores, on stderr beside the progress bars (stdout is block-buffered
    # under dvc repro, so lines there would arrive only at the end)
    err = capsys.readouterr().err
    assert "scenario2/lstm time_block fold 0: test top-1 " in err and "best val_acc" in err


def test_a_fit_prints_no_dependency_deprecation_warnings(params, recwarn):
    """Lightning's own use of a deprecated torch API (`isinstance(treespec, LeafSpec)`) warned in every
    train log; it is filtered where it arises, and only there."""
    import warnings

    from gazemimic.training.datamodule import FoldArrays
    from gazemimic.training.fit import fit_one

    quick = params.model_copy(
        update={
            "train": params.train.model_copy(update={"max_epochs": 1}),
            "machine": params.machine.model_copy(update={"progress_bar": False}),
        }
    )
    rng = np.random.default_rng(0)
    arrays = FoldArrays(
        rng.normal(size=(256, 30, 24)).astype(np.float32),
        rng.integers(0, 7, 256),
        rng.normal(size=(64, 30, 24)).astype(np.float32),
        rng.integers(0, 7, 64),
    )
    warnings.simplefilter("always")
    fit_one(arrays, "lstm", 7, quick, seed=1)
    assert not [w for w in recwarn if "LeafSpec" in str(w.message)]
    warnings.warn(
        "a warning of our own still shows", UserWarning, stacklevel=1
    )  # the filter did not swallow everything
    assert any("of our own" in str(w.message) for w in recwarn)


@pytest.mark.parametrize("mode,best", [("max", 1), ("min", 2)])
def test_restore_best_follows_its_mode(mode, best):
    """The pointer's weights come back from its lowest validation loss, the paper networks' from their
    highest validation accuracy."""
    from types import SimpleNamespace

    import torch

    from gazemimic.training.module import RestoreBest

    net = torch.nn.Linear(1, 1, bias=False)
    cb = RestoreBest("score", mode=mode)
    for epoch, score in enumerate((0.5, 0.9, 0.1)):
        with torch.no_grad():
            net.weight.fill_(float(epoch))
        trainer = SimpleNamespace(
            sanity_checking=False, current_epoch=epoch, callback_metrics={"score": torch.tensor(score)}
        )
        cb.on_validation_end(trainer, net)
    cb.on_fit_end(None, net)
    assert cb.best_epoch == best and float(net.weight.detach()) == best
    with pytest.raises(ValueError, match="mode"):
        RestoreBest("score", mode="lowest")


@pytest.mark.parametrize("model", ["lstm", "transformer"])
def test_paper_leaky_is_time_block_with_its_leaks(trained_tiny, model):
    """The paper-leaky variant fits the same folds, training parts and seeds as the honest time_block, and
    its early stopping watched the test block: the restored weights score on the test block exactly
    the best accuracy early stopping saw (the honest rows watch a validation part instead)."""
    folder = trained_tiny["models"] / "scenario2" / model
    preds = pd.read_parquet(folder / "predictions.parquet")
    key = ["seed", "fold", "split", "window"]
    honest = preds[preds["protocol"] == "time_block"][key].reset_index(drop=True)
    leaky = preds[preds["protocol"] == "time_block_paper_leaky"][key].reset_index(drop=True)
    pd.testing.assert_frame_equal(honest, leaky)
    runs = json.loads((folder / "train.json").read_text())["runs"]
    for fold in runs["time_block_paper_leaky"]["folds"]:
        assert fold["monitor"] == "val_acc" and fold["val_windows"] == fold["test_windows"]
        assert fold["best_val_acc"] == pytest.approx(fold["test_top1"], abs=1e-4)
    honest_runs = {(f["seed"], f["fold"]): f for f in runs["time_block"]["folds"]}
    assert all(
        f["train_windows"] == honest_runs[f["seed"], f["fold"]]["train_windows"]
        for f in runs["time_block_paper_leaky"]["folds"]
    )


def test_the_pointer_gets_no_paper_leaky_variant(trained_tiny):
    preds = pd.read_parquet(
        trained_tiny["models"] / "scenario2" / "pointer" / "predictions.parquet", columns=["protocol"]
    )
    assert "time_block_paper_leaky" not in set(preds["protocol"])


def test_a_given_scaler_is_used_as_it_is():
    """The leaky variant's scaler (fitted on every window) is the one the fit uses, not one of its training part."""
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.datamodule import FoldArrays, FoldDataModule

    rng = np.random.default_rng(0)
    arrays = FoldArrays(
        rng.normal(size=(20, 30, 4)).astype(np.float32),
        np.zeros(20, np.int64),
        rng.normal(size=(5, 30, 4)).astype(np.float32),
        np.zeros(5, np.int64),
    )
    everything = Scaler.fit(np.concatenate([arrays.X_train, 10 + arrays.X_val]))
    dm = FoldDataModule(arrays, batch_size=4, seed=0, scaler=everything)
    assert dm.scaler is everything
    assert not np.allclose(FoldDataModule(arrays, batch_size=4, seed=0).scaler.mean, everything.mean)


def test_training_batches_are_the_seeded_shuffle_of_the_training_part():
    """Batches cut in one indexing each are the ones torch's shuffling loader gives for the same seed
    (so the seeded fits, and every score, stay as they were), every window once an epoch; validation
    batches keep the windows' order."""
    import torch
    from torch.utils.data import DataLoader

    from gazemimic.training.datamodule import FoldArrays, FoldDataModule

    rng = np.random.default_rng(1)
    X, y = rng.normal(size=(300, 30, 4)).astype(np.float32), rng.integers(0, 5, 300)
    dm = FoldDataModule(FoldArrays(X, y, X[:200], y[:200]), batch_size=64, seed=3)
    dm.setup()
    ours = list(dm.train_dataloader())
    torchs = list(DataLoader(dm.train_set, batch_size=64, shuffle=True, generator=torch.Generator().manual_seed(3)))
    assert [len(b[1]) for b in ours] == [64, 64, 64, 64, 44]
    assert all(torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]) for a, b in zip(ours, torchs, strict=True))
    assert sorted(torch.cat([b[1] for b in ours]).tolist()) == sorted(y.tolist())
    other = FoldDataModule(FoldArrays(X, y, X[:200], y[:200]), batch_size=64, seed=4)
    other.setup()
    assert not torch.equal(next(iter(other.train_dataloader()))[1], ours[0][1])
    val = list(dm.val_dataloader())
    assert torch.equal(torch.cat([b[1] for b in val]), torch.from_numpy(y[:200]))
