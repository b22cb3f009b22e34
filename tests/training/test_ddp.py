"""Distributed training that is safe to turn on: `train.strategy: ddp` with 2 CPU processes (gloo), started
the way a user starts it (the `gazemimic train` command; Lightning launches the second rank as a copy of
it), against a single-process run of the same profile. And MLflow runs end FAILED when a fit raises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

pytestmark = pytest.mark.slow

MODEL = "lstm"
# What DDP may change: each rank shuffles its own shard (DistributedSampler), so the batches differ from
# one process's; the global batch and everything else are the same. Measured here: the fold test top-1
# of the two runs differ by at most a few points on this tiny profile.
TOP1_TOLERANCE = 0.10


def _profile(repo: Path, tmp_path: Path, **train) -> Path:
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["windows"]["stride"] = 30
    raw["cv"].update(
        k=2, protocols=["time_block"], seeds=1, paper_leaky=False
    )  # DDP is the subject: one seed, no variant
    raw["train"].update(max_epochs=3, patience=2, batch_size=64, **train)
    raw["machine"]["progress_bar"] = False
    path = tmp_path / f"params-{train.get('strategy', 'auto')}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _train(repo: Path, tmp_path: Path, study: Path, augmented: Path, name: str, **train) -> tuple[Path, str]:
    out, uri = tmp_path / name, f"sqlite:///{tmp_path / (name + '.db')}"
    env = {
        **os.environ,
        "MLFLOW_TRACKING_URI": uri,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
    }
    for key in ("RANK", "LOCAL_RANK", "NODE_RANK", "WORLD_SIZE"):
        env.pop(key, None)
    cmd = [
        "gazemimic",
        "--params",
        str(_profile(repo, tmp_path, **train)),
        "train",
        "--scenario",
        str(repo / "data/scenarios/scenario2.yaml"),
        "--model",
        MODEL,
        "--frames",
        str(study / "processed/scenario2/frames.parquet"),
        "--augmented",
        str(augmented),
        "--out",
        str(out),
    ]
    done = subprocess.run(cmd, env=env, cwd=tmp_path / "work", capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, uri


def test_ddp_on_two_cpu_processes_tracks_and_writes_once(repo, small_study, tiny_params, tmp_path):
    from mlflow.tracking import MlflowClient

    from gazemimic.training.augment import run_augment

    run_augment(
        repo / "data/scenarios/scenario2.yaml",
        small_study / "processed/scenario2/frames.parquet",
        tmp_path / "augment",
        tiny_params,
    )
    augmented = tmp_path / "augment" / "augmented.npz"
    work = tmp_path / "work"  # a git repository: the runs' commit tag is its HEAD
    work.mkdir()
    git = {"cwd": work, "check": True, "capture_output": True}
    subprocess.run(["git", "init", "-q"], **git)
    subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "base"], **git
    )
    head = subprocess.run(["git", "rev-parse", "HEAD"], text=True, **git).stdout.strip()
    single, single_uri = _train(repo, tmp_path, small_study, augmented, "single")
    ddp, ddp_uri = _train(repo, tmp_path, small_study, augmented, "ddp", strategy="ddp", devices=2)

    # one set of runs: a parent, two folds and the final fit, all FINISHED (rank 1 created none)
    client = MlflowClient(tracking_uri=ddp_uri)
    exp = client.get_experiment_by_name("gazemimic-scenario2")
    runs = client.search_runs([exp.experiment_id])
    assert sorted(r.info.run_name for r in runs) == sorted(
        [f"{MODEL}-time_block", f"{MODEL}-time_block-fold0", f"{MODEL}-time_block-fold1", f"{MODEL}-final"]
    )
    assert {r.info.status for r in runs} == {"FINISHED"}
    assert {r.data.tags["mlflow.source.git.commit"] for r in runs} == {head}
    # one set of files, written by rank 0: its run ids are the store's (a rank without runs has None)
    summary = json.loads((ddp / "train.json").read_text())
    ids = {r.info.run_id for r in runs}
    assert summary["runs"]["final"]["run_id"] in ids
    assert {f["run_id"] for f in summary["runs"]["time_block"]["folds"]} <= ids
    assert sorted(p.name for p in ddp.iterdir()) == ["model.ckpt", "predictions.parquet", "train.json"]

    # the same learning as one process, within the stated tolerance
    one = json.loads((single / "train.json").read_text())["runs"]["time_block"]["folds"]
    two = summary["runs"]["time_block"]["folds"]
    assert [f["world_size"] for f in one] == [1, 1] and [f["world_size"] for f in two] == [2, 2]
    assert summary["runs"]["final"]["world_size"] == 2
    for a, b in zip(one, two):
        print(f"fold {a['fold']}: test top-1 one process {a['test_top1']:.3f}, ddp {b['test_top1']:.3f}")
        assert abs(a["test_top1"] - b["test_top1"]) <= TOP1_TOLERANCE, (a["test_top1"], b["test_top1"])
        assert a["train_windows"] == b["train_windows"] and a["test_windows"] == b["test_windows"]
    p1, p2 = (pd.read_parquet(d / "predictions.parquet") for d in (single, ddp))
    assert p1[["protocol", "fold", "split", "window"]].equals(p2[["protocol", "fold", "split", "window"]])
    proba = [p[[c for c in p.columns if c.startswith("p") and c[1:].isdigit()]].to_numpy() for p in (p1, p2)]
    np.testing.assert_allclose(proba[1].sum(axis=1), 1.0, atol=1e-5)


def test_a_fit_that_raises_ends_its_runs_failed(repo, small_study, tiny_params, tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from gazemimic.training import train
    from gazemimic.training.augment import run_augment

    uri = f"sqlite:///{tmp_path / 'failed.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    run_augment(
        repo / "data/scenarios/scenario2.yaml",
        small_study / "processed/scenario2/frames.parquet",
        tmp_path / "augment",
        tiny_params,
    )

    def broken(*args, **kwargs):
        raise RuntimeError("out of memory (a stand-in for any error inside a fit)")

    from gazemimic.training import fit

    monkeypatch.setattr(fit, "fit_one", broken)
    with pytest.raises(RuntimeError, match="out of memory"):
        train.run_train(
            repo / "data/scenarios/scenario2.yaml",
            small_study / "processed/scenario2/frames.parquet",
            tmp_path / "augment" / "augmented.npz",
            tmp_path / "out",
            tiny_params,
            MODEL,
        )
    client = MlflowClient(tracking_uri=uri)
    runs = client.search_runs([client.get_experiment_by_name("gazemimic-scenario2").experiment_id])
    assert {(r.info.run_name, r.info.status) for r in runs} == {
        (f"{MODEL}-time_block", "FAILED"),
        (f"{MODEL}-time_block-fold0", "FAILED"),
    }
    assert not (tmp_path / "out").exists()
