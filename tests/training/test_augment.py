"""Augmentation: copies keep their source's label and key, and balance each fold's training part."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from gazemimic.data.frames import frames_window_index
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.training.augment import AugmentedPool, balance, is_balanced, make_pool, run_augment, window_keys
from gazemimic.training.splits import augmented_membership, make_folds


def _pool(small_study, repo, **kw):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    frames = pd.read_parquet(small_study / "processed/scenario2/frames.parquet")
    idx = frames_window_index(frames, 30, 10)
    scene = feature_matrix(scene_state(sc))
    args = dict(window=30, max_shift=3, noise_std=0.05, pool_factor=2.0, seed=3) | kw
    return scene, idx, make_pool(scene, idx, 7, **args)


def test_copies_carry_their_source_key_and_label(small_study, repo):
    scene, idx, pool = _pool(small_study, repo)
    keys = window_keys(idx)
    position = {k: i for i, k in enumerate(keys)}
    source = np.array([position[k] for k in pool.source_key])
    np.testing.assert_array_equal(pool.label, idx.label[source])
    assert np.abs(pool.shift).max() <= 3
    # the copy is the source's scene window, shifted and with small noise
    shifted = scene[idx.end_step[source[0]] + pool.shift[0] - 29 : idx.end_step[source[0]] + pool.shift[0] + 1]
    assert np.abs(pool.X[0] - shifted).max() < 0.4
    # rarer classes get more copies per window
    counts = np.bincount(idx.label, minlength=7)
    copies = np.bincount(pool.label, minlength=7) / counts
    assert copies[counts.argmin()] > copies[counts.argmax()] >= 1


def test_pool_is_deterministic_and_round_trips(small_study, repo, tmp_path):
    _, _, a = _pool(small_study, repo)
    _, _, b = _pool(small_study, repo)
    np.testing.assert_array_equal(a.X, b.X)
    a.save(tmp_path / "p.npz")
    c = AugmentedPool.load(tmp_path / "p.npz")
    np.testing.assert_array_equal(a.X, c.X)
    assert list(a.source_key) == list(c.source_key)


def test_each_fold_balances_from_its_own_training_sources(small_study, repo):
    _, idx, pool = _pool(small_study, repo)
    position = {k: i for i, k in enumerate(window_keys(idx))}
    source = np.array([position[k] for k in pool.source_key])
    for protocol in ("time_block", "participant", "window"):
        folds = make_folds(protocol, idx.participant, idx.end_step, idx.label, k=3, seed=1, n_steps=1200)
        for fold in folds:
            allowed = np.flatnonzero(augmented_membership(fold, source))
            assert set(source[allowed]) <= set(fold.train)
            picked = allowed[balance(idx.label[fold.train], pool.label[allowed], 7, seed=0)]
            counts = np.bincount(idx.label[fold.train], minlength=7) + np.bincount(pool.label[picked], minlength=7)
            assert is_balanced(counts, 0.05), (protocol, fold.index, counts)


def test_stage_writes_counts_and_plot(small_study, repo, params, tmp_path):
    counts = run_augment(
        repo / "data/scenarios/scenario1.yaml", small_study / "processed/scenario1/frames.parquet", tmp_path, params
    )
    saved = json.loads((tmp_path / "augment_counts.json").read_text())
    assert saved == counts
    assert saved["balanced"] and len(set(saved["after"])) == 1
    assert sum(saved["before"]) == saved["original_windows"]
    assert (tmp_path / "augment_classes.png").stat().st_size > 5_000
    assert (tmp_path / "augmented.npz").exists()
