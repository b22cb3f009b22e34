"""Frames: circular resampling, labels, windows, and the invariants of frames.parquet / summary.json."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from gazemimic.config import LabelSpec
from gazemimic.data.frames import (
    MISSING,
    consensus_shares,
    label_yaw,
    participant_yaw,
    resample_circular,
    window_features,
    window_index,
    windows,
)
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.errors import GazemimicError


def test_interpolation_crosses_180_not_0():
    yaw = resample_circular(np.array([0.0, 1.0]), np.array([179.0, -179.0]), np.array([0.5]), max_gap_s=2.0)
    assert abs(yaw[0]) == pytest.approx(180.0)
    yaw = resample_circular(np.array([0.0, 1.0]), np.array([-10.0, 10.0]), np.array([0.25]), max_gap_s=2.0)
    assert yaw[0] == pytest.approx(-5.0)


def test_long_gaps_and_the_ends_stay_missing():
    t = np.array([0.0, 0.1, 0.2, 1.5, 1.6])
    grid = np.array([0.0, 0.15, 0.5, 1.0, 1.55, 1.6, 1.7])
    yaw = resample_circular(t, np.zeros(5), grid, max_gap_s=0.5)
    assert np.isnan(yaw).tolist() == [False, False, True, True, False, False, True]


def test_labels_use_edges_and_outer_classes():
    spec = LabelSpec(edges=[-90, -30, 30, 90])
    labels = label_yaw(np.array([-120.0, -90.0, -30.0, -29.9, 0.0, 30.0, 89.0, 170.0, np.nan]), spec)
    assert labels.tolist() == [0, 0, 1, 1, 1, 2, 2, 2, MISSING]


def test_consensus_share_per_step():
    labels = np.array([[0, 1, MISSING], [0, 1, 2], [1, 1, 2], [0, 2, MISSING]])
    np.testing.assert_allclose(consensus_shares(labels, 3), [0.75, 0.75, 1.0])


def test_windows_skip_missing_steps():
    labels = np.array([0, 1, 1, MISSING, 2, 2, 2, 2])
    idx = window_index(np.array(["a"] * 8), np.arange(8), labels, window=3)
    assert idx.end_step.tolist() == [2, 6, 7]
    assert idx.label.tolist() == [1, 2, 2]


def test_window_features_end_at_each_step(repo):
    scene = feature_matrix(scene_state(load_scenario(repo / "data" / "scenarios" / "scenario2.yaml")))
    x = window_features(scene, np.arange(29, len(scene)), 30)
    assert x.shape == (len(scene) - 29, 30, 24) and x.dtype == scene.dtype
    np.testing.assert_array_equal(x[0], scene[:30])
    np.testing.assert_array_equal(x[71], scene[71:101])  # x[i] ends at step i + 29
    np.testing.assert_array_equal(x, np.lib.stride_tricks.sliding_window_view(scene, (30, 24))[:, 0])
    strided = window_features(scene, np.arange(29, len(scene), 7), 30)
    np.testing.assert_array_equal(strided, x[::7])


def test_participant_yaw_is_participants_by_steps(tmp_path):
    path = tmp_path / "frames.parquet"
    pd.DataFrame(
        {"participant": ["P02", "P01", "P01", "P02"], "step": [0, 0, 2, 9], "yaw_deg": [10.0, -20.0, 5.0, 99.0]}
    ).to_parquet(path)
    yaw = participant_yaw(path, 3)  # step 9 lies beyond the 3 steps: ignored
    np.testing.assert_array_equal(yaw, [[-20.0, np.nan, 5.0], [10.0, np.nan, np.nan]])
    with pytest.raises(GazemimicError, match="another scenario"):
        participant_yaw(path, 0)
    with pytest.raises(GazemimicError, match="not found"):
        participant_yaw(tmp_path / "nope.parquet", 3)


@pytest.fixture(scope="module")
def frames_s2(default_study):
    return pd.read_parquet(default_study / "processed/scenario2/frames.parquet")


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_frames_schema_and_invariants(default_study, repo, params, name):
    sc = load_scenario(repo / f"data/scenarios/{name}.yaml")
    frames = pd.read_parquet(default_study / f"processed/{name}/frames.parquet")
    assert list(frames.columns) == ["participant", "step", "time_s", "yaw_deg", "label", *sc.feature_names]
    assert frames["yaw_deg"].dtype == np.float64 and frames["label"].dtype == np.int8
    spec = params.label_spec(sc)
    valid = frames["label"] != MISSING
    assert frames.loc[valid, "label"].between(0, spec.n_classes - 1).all()
    assert (frames["yaw_deg"].isna() == ~valid).all()
    assert frames.loc[valid, "yaw_deg"].between(-180, 180, inclusive="right").all()
    # every kept participant has every step exactly once, with the scenario's own scene features
    counts = frames.groupby("participant")["step"].agg(["count", "nunique"])
    assert (counts["count"] == sc.n_steps).all() and (counts["nunique"] == sc.n_steps).all()
    scene = feature_matrix(scene_state(sc))
    one = frames[frames["participant"] == frames["participant"].iloc[0]].sort_values("step")
    np.testing.assert_array_equal(one[sc.feature_names].to_numpy(), scene)


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_default_study_consensus_ceiling_in_band(default_study, name):
    summary = json.loads((default_study / f"processed/{name}/summary.json").read_text())
    assert 0.70 <= summary["consensus_ceiling"] <= 0.85
    assert sum(summary["class_counts"]) > 0 and min(summary["class_counts"]) > 0
    assert len(summary["participants_kept"]) >= 38  # 41 minus the unusable file and any low-coverage one
    for png in ("yaw_mean_sd.png", "class_distribution.png"):
        assert (default_study / f"processed/{name}/{png}").stat().st_size > 10_000


def test_lost_tracking_leaves_missing_steps_not_invented(default_study):
    study = json.loads((default_study / "raw/scenario2/study.json").read_text())
    lost = next(pid for pid, kind in study["damaged"].items() if kind == "lost_tracking")
    frames = pd.read_parquet(default_study / "processed/scenario2/frames.parquet")
    mine = frames[frames["participant"] == lost]
    missing = (mine["label"] == MISSING).sum()
    assert 15 <= missing <= 30  # ~2.5 s of lost tracking at 0.1 s steps, nothing interpolated across it


def test_windows_for_training(frames_s2, repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    X, y, idx = windows(frames_s2, sc, window=30)
    assert X.shape[1:] == (30, 24) and X.dtype == np.float32
    assert len(X) == len(y) == len(idx.end_step)
    assert idx.end_step.min() >= 29
    scene = feature_matrix(scene_state(sc))
    k = len(X) // 2
    np.testing.assert_array_equal(X[k], scene[idx.end_step[k] - 29 : idx.end_step[k] + 1])
    row = frames_s2[(frames_s2["participant"] == idx.participant[k]) & (frames_s2["step"] == idx.end_step[k])]
    assert int(row["label"].iloc[0]) == y[k]


def test_frames_scene_is_the_scene_matrix_the_frames_stage_joined(small_study, repo):
    from gazemimic.data.frames import frames_scene

    s2 = load_scenario(repo / "data/scenarios/scenario2.yaml")
    path = small_study / "processed/scenario2/frames.parquet"
    scene = frames_scene(path, s2)
    assert scene.dtype == np.float32
    np.testing.assert_array_equal(scene, feature_matrix(scene_state(s2)))
    # another room's frames are one line naming the file, never a silent mix of two rooms
    with pytest.raises(GazemimicError, match="frames of another scenario|feature columns") as exc:
        frames_scene(small_study / "processed/scenario1/frames.parquet", s2)
    assert "scenario1/frames.parquet" in str(exc.value) and "\n" not in str(exc.value)


def test_a_window_longer_than_the_scenario_is_refused_before_anything_is_written(small_study, repo, params, tmp_path):
    """#27 case 10: windows.length beyond the scenario's steps exited 0 with 0 windows."""
    from gazemimic.data.frames import run_frames

    scenario = repo / "data/scenarios/scenario2.yaml"
    steps = load_scenario(scenario).n_steps
    long = params.model_copy(update={"windows": params.windows.model_copy(update={"length": steps + 1})})
    out = tmp_path / "frames"
    with pytest.raises(GazemimicError, match=rf"windows.length: {steps + 1} steps is longer than .*\({steps} steps"):
        run_frames(scenario, small_study / "interim/scenario2/samples.parquet", out, long)
    assert not out.exists()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"a": [1, 2], "b": ["x", "y"]},
            r"not a samples table \(gazemimic ingest's samples.parquet\): no column 'participant'",
        ),
        (
            {"participant": ["P1"], "time_s": ["zero"], "yaw_deg": [1.0], "tracked": [True]},
            r"column 'time_s' holds \w+ values, not numbers: not a samples table",
        ),
        (
            {
                "participant": ["P1", "P1"],
                "time_s": [0.0, 0.1],
                "yaw_deg": [1.0, float("inf")],
                "tracked": [True, True],
            },
            r"row index 1: yaw_deg: not finite \(inf\), in 1 rows",
        ),
    ],
    ids=["other-columns", "text-times", "inf-yaw"],
)
def test_frames_of_a_parquet_that_is_not_samples_is_one_line(repo, tmp_path, capsys, table, message):
    """#27 case 18: `frames --samples` of another Parquet file ended in a KeyError traceback."""
    from gazemimic.cli import main

    path = tmp_path / "other.parquet"
    pd.DataFrame(table).to_parquet(path)
    scenario = repo / "data/scenarios/scenario2.yaml"
    rc = main(["frames", "--scenario", str(scenario), "--samples", str(path), "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"gazemimic frames: error: {path}: ") and re.search(message, err), err
    assert not (tmp_path / "out").exists()
