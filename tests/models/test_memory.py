"""The pointer's memory kept as stretches of scene: every stored window is still there, and the recall is
the kernel over the stored windows, whatever their order, gaps or repeats."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gazemimic.models import memory


def _timeline(rng, steps: int, features: int = 5) -> np.ndarray:
    # scene-like: 0/1 cues that hold for a while, and a slowly moving direction
    cues = (np.cumsum(rng.random((steps, features - 1)) < 0.08, axis=0) % 2).astype(np.float32)
    direction = np.cumsum(rng.normal(0, 0.02, (steps, 1)), axis=0).astype(np.float32)
    return np.concatenate([cues, direction], axis=1)


def _windows(line: np.ndarray, T: int, starts) -> np.ndarray:
    return np.stack([line[p : p + T] for p in starts])


def _direct_recall(x: np.ndarray, windows: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The kernel over the stored windows, from explicit differences in float64."""
    d2 = ((x[:, None].astype(np.float64) - windows[None].astype(np.float64)) ** 2).sum(axis=(2, 3))
    k = np.exp(-d2 / memory.MEMORY_BANDWIDTH)
    return (k / (memory.MEMORY_FLOOR + k.sum(1, keepdims=True))) @ delta.astype(np.float64)


def _stored(rng, T: int):
    """Windows as training stores them, shuffled: two stretches of one scene (a held-out gap between
    them), one window repeated, and one window of another scene that chains to nothing."""
    line = _timeline(rng, 160)
    starts = [*range(0, 60), *range(90, 160 - T + 1)]
    windows = _windows(line, T, starts)
    lone = _timeline(rng, T)[None]
    windows = np.concatenate([windows, windows[5:6], lone])
    return windows[rng.permutation(len(windows))]


@pytest.mark.parametrize("T", [30, 7, 12])
def test_every_stored_window_is_a_stretch_of_steps_at_its_start(T):
    rng = np.random.default_rng(T)
    windows = _stored(rng, T)
    steps, starts = memory.stretches(windows)
    assert sorted(starts[starts >= 0].tolist()) == list(range(len(windows)))  # each window once
    for p in np.flatnonzero(starts >= 0):
        np.testing.assert_array_equal(steps[p : p + T], windows[starts[p]])
    # consecutive windows share their steps: far fewer steps than windows x T
    assert len(steps) < 3 * len(windows)


@pytest.mark.parametrize("T", [30, 7, 12])
def test_the_recall_is_the_kernel_over_the_stored_windows(T):
    rng = np.random.default_rng(100 + T)
    windows = _stored(rng, T)
    delta = rng.normal(0, 3, (len(windows), 4)).astype(np.float32)
    steps, starts = memory.stretches(windows)
    tables = memory.tables(torch.from_numpy(steps), torch.from_numpy(starts), torch.from_numpy(delta), T)
    assert T % memory.block(T) == 0
    seen = windows[:40]
    near = seen + rng.normal(0, 0.1, seen.shape).astype(np.float32)
    far = rng.normal(0, 1, seen.shape).astype(np.float32)
    for x in (seen, near, far):
        got = memory.recall_blocks(torch.from_numpy(x), tables, T).numpy()
        # float32 against float64: corrections of a few units, to 1e-4 of their size
        np.testing.assert_allclose(got, _direct_recall(x, windows, delta), rtol=1e-4, atol=1e-5)
    # a stored window recalls its own correction (its repeat aside), an unseen one recalls nothing
    got = memory.recall_blocks(torch.from_numpy(far), tables, T).numpy()
    assert np.abs(got).max() < 1e-6


def test_a_large_batch_is_recalled_in_blocks_as_in_one(monkeypatch):
    rng = np.random.default_rng(7)
    windows = _stored(rng, 30)
    delta = rng.normal(0, 3, (len(windows), 3)).astype(np.float32)
    steps, starts = memory.stretches(windows)
    tables = memory.tables(torch.from_numpy(steps), torch.from_numpy(starts), torch.from_numpy(delta), 30)
    x = torch.from_numpy(windows)
    whole = memory.recall(x, tables, 30).reshape(len(x), -1)
    monkeypatch.setattr(memory, "_BLOCK", 1)  # one window a block
    np.testing.assert_allclose(memory.recall_blocks(x, tables, 30).numpy(), whole.numpy(), rtol=1e-5, atol=1e-6)
    assert memory.recall_blocks(x[:0], tables, 30).shape == (0, 3)
