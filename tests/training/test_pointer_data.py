"""Data leakage of the pointer's soft-target training part, under each protocol."""

from __future__ import annotations

import numpy as np
import pytest

from gazemimic.data.frames import window_index
from gazemimic.training.splits import Protocol, make_folds
from gazemimic.training.train import TrainingData, pointer_fold_arrays, soft_targets

WINDOW, STRIDE, N_STEPS, C = 10, 5, 400, 4
PARTICIPANTS = [f"P{i:02d}" for i in range(8)]


def _data(labels: np.ndarray) -> TrainingData:
    """labels (P, N_STEPS): every participant's class per step; the scene is random (inputs are scene-only)."""
    rng = np.random.default_rng(0)
    scene = rng.random((N_STEPS, 24)).astype(np.float32)
    participant = np.repeat(PARTICIPANTS, N_STEPS)
    step = np.tile(np.arange(N_STEPS), len(PARTICIPANTS))
    idx = window_index(participant, step, labels.ravel(), WINDOW, STRIDE)
    dense = window_index(participant, step, labels.ravel(), WINDOW, 1)
    X = scene[idx.end_step[:, None] + np.arange(-WINDOW + 1, 1)[None, :]]
    empty = np.zeros(0, np.int64)
    return TrainingData(
        X,
        idx.label,
        idx.participant,
        idx.end_step,
        X[:0],
        empty,
        empty,
        empty,
        np.array([100, 200, 300]),
        N_STEPS,
        scene,
        dense.participant,
        dense.end_step,
        dense.label,
    )


@pytest.fixture
def labels():
    return np.random.default_rng(1).integers(0, C, size=(len(PARTICIPANTS), N_STEPS))


def _folds(data: TrainingData, protocol: Protocol):
    return make_folds(
        protocol,
        data.participant,
        data.end_step,
        data.label,
        k=3,
        seed=7,
        window=WINDOW,
        situation_changes=data.situation_changes,
        n_steps=N_STEPS,
    )


def _rows(data: TrainingData, arrays) -> np.ndarray:
    """The end step of each training row, found from its input (the scene is random, so inputs are unique)."""
    return np.array([int(np.flatnonzero((data.scene == x[-1]).all(axis=1))[0]) for x in arrays.X_train])


def test_soft_targets_are_the_class_shares_per_step():
    steps, target = soft_targets(np.array([5, 5, 5, 9]), np.array([0, 1, 1, 2]), 3)
    assert steps.tolist() == [5, 9]
    np.testing.assert_allclose(target, [[1 / 3, 2 / 3, 0], [0, 0, 1]])


def test_time_block_rows_cover_no_held_out_step(labels):
    data = _data(labels)
    for fold in _folds(data, "time_block"):
        arrays, _ = pointer_fold_arrays(data, fold, C, protocol="time_block", window=WINDOW)
        rows = _rows(data, arrays)
        held = data.end_step[np.concatenate([fold.val, fold.test])]
        # a row's window and a held-out window share no step
        assert np.abs(rows[:, None] - held[None, :]).min() >= WINDOW
        # but the training part is used at every step, not only at the stride
        assert len(rows) > len(np.unique(data.end_step[fold.train]))
        assert np.array_equal(arrays.X_val, data.X[fold.val]) and np.array_equal(arrays.y_val, data.label[fold.val])


def test_participant_targets_ignore_held_out_participants(labels):
    data = _data(labels)
    for fold in _folds(data, "participant"):
        arrays, _ = pointer_fold_arrays(data, fold, C, protocol="participant", window=WINDOW)
        held = np.unique(data.participant[np.concatenate([fold.val, fold.test])])
        changed = labels.copy()
        changed[[PARTICIPANTS.index(p) for p in held]] = (changed[[PARTICIPANTS.index(p) for p in held]] + 1) % C
        again, _ = pointer_fold_arrays(_data(changed), fold, C, protocol="participant", window=WINDOW)
        np.testing.assert_array_equal(again.y_train, arrays.y_train)
        # and the training participants' labels do count
        trained = np.unique(data.participant[fold.train])
        changed = labels.copy()
        changed[PARTICIPANTS.index(trained[0])] = (changed[PARTICIPANTS.index(trained[0])] + 1) % C
        assert not np.array_equal(
            pointer_fold_arrays(_data(changed), fold, C, protocol="participant", window=WINDOW)[0].y_train,
            arrays.y_train,
        )


def test_window_rows_are_the_folds_own_training_windows(labels):
    data = _data(labels)
    for fold in _folds(data, "window"):
        arrays, _ = pointer_fold_arrays(data, fold, C, protocol="window", window=WINDOW)
        rows = _rows(data, arrays)
        assert rows.tolist() == np.unique(data.end_step[fold.train]).tolist()
        steps, target = soft_targets(data.end_step[fold.train], data.label[fold.train], C)
        np.testing.assert_allclose(arrays.y_train, target, atol=1e-6)
