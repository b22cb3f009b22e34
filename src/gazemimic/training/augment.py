"""Class-balancing augmentation: jittered copies of the windows of the rarer classes.

The stage writes a *pool* of augmented windows, each carrying the key of the original window it came
from. Balancing happens per CV fold (`balance`), drawing only on copies whose source lies in that
fold's training part, so an augmented window never crosses into validation or test data.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gazemimic.artifacts import atomic_path, write_json
from gazemimic.data.frames import WindowIndex, window_features

log = logging.getLogger("gazemimic.augment")


@dataclass(frozen=True)
class AugmentedPool:
    X: np.ndarray  # (M, window, F) float32
    label: np.ndarray  # (M,)
    source_key: np.ndarray  # (M,) str: "participant:end_step" of the original window
    shift: np.ndarray  # (M,) the onset jitter in steps

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, tmp.open("wb") as fh:  # a file object: numpy appends no ".npz"
            np.savez(fh, X=self.X, label=self.label, source_key=self.source_key.astype(str), shift=self.shift)

    @classmethod
    def load(cls, path: Path) -> AugmentedPool:
        with np.load(path) as z:
            return cls(z["X"], z["label"], z["source_key"].astype(object), z["shift"])


def window_keys(idx: WindowIndex) -> np.ndarray:
    return np.array([f"{p}:{s}" for p, s in zip(idx.participant, idx.end_step)], dtype=object)


def _nonzero_shifts(rng: np.random.Generator, n: int, max_shift: int) -> np.ndarray:
    if max_shift == 0:
        return np.zeros(n, dtype=np.int64)
    magnitude = rng.integers(1, max_shift + 1, n)
    return np.where(rng.random(n) < 0.5, -magnitude, magnitude)


def make_pool(
    scene: np.ndarray,
    idx: WindowIndex,
    n_classes: int,
    *,
    window: int,
    max_shift: int,
    noise_std: float,
    pool_factor: float,
    seed: int,
) -> AugmentedPool:
    """Copies of every window, about `pool_factor` times as many as balancing the whole data set needs."""
    rng = np.random.default_rng(seed)
    counts = np.bincount(idx.label, minlength=n_classes)
    target = counts.max()
    keys = window_keys(idx)
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    for c in range(n_classes):
        if counts[c] == 0:
            continue
        # even the largest class gets copies: in some fold's training part another class is larger
        per_source = max(1, int(np.ceil(pool_factor * target / counts[c])) - 1)
        sources = np.repeat(np.flatnonzero(idx.label == c), per_source)
        parts.append((sources, _nonzero_shifts(rng, len(sources), max_shift)))
    if not parts:
        return AugmentedPool(
            np.zeros((0, window, scene.shape[1]), np.float32),
            np.zeros(0, np.int64),
            np.array([], dtype=object),
            np.zeros(0, np.int64),
        )
    sources = np.concatenate([p[0] for p in parts])
    shifts = np.concatenate([p[1] for p in parts])
    # a shifted window must still lie inside the scenario
    ends = np.clip(idx.end_step[sources] + shifts, window - 1, scene.shape[0] - 1)
    X = window_features(scene, ends, window).astype(np.float32)
    if noise_std > 0:
        X += rng.normal(0.0, noise_std, X.shape).astype(np.float32)
    return AugmentedPool(X, idx.label[sources], keys[sources], (ends - idx.end_step[sources]).astype(np.int64))


def balance(train_labels: np.ndarray, pool_labels: np.ndarray, n_classes: int, seed: int) -> np.ndarray:
    """Indices into the pool (already restricted to the fold's training sources) that balance the classes."""
    rng = np.random.default_rng(seed)
    counts = np.bincount(train_labels, minlength=n_classes)
    target = counts.max()
    chosen = []
    for c in range(n_classes):
        candidates = np.flatnonzero(pool_labels == c)
        need = int(target - counts[c])
        if need <= 0 or len(candidates) == 0:
            continue
        # distinct copies first; a fold whose training part is far rarer in a class than the whole data
        # set (a time block that holds most of it) repeats some copies rather than stay unbalanced
        take = rng.choice(candidates, size=min(need, len(candidates)), replace=False)
        if need > len(candidates):
            take = np.concatenate([take, rng.choice(candidates, size=need - len(candidates), replace=True)])
        chosen.append(take)
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, dtype=np.int64)


def is_balanced(counts: np.ndarray, tolerance: float) -> bool:
    """Every class that has data is within `tolerance` of the largest class."""
    present = counts[counts > 0]
    return bool(len(present) and present.min() >= (1.0 - tolerance) * present.max())


def _plot_counts(path: Path, before: np.ndarray, after: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(before))
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=110)
    ax.bar(x - 0.2, before, width=0.4, label="original windows")
    ax.bar(x + 0.2, after, width=0.4, label="after augmentation")
    ax.set(xticks=x, xlabel="gaze class", ylabel="windows", title=title)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def run_augment(scenario_path: Path, frames_path: Path, output: Path, params) -> dict:
    import pandas as pd

    from gazemimic.data.frames import frames_scene, frames_window_index
    from gazemimic.data.scenario import load_scenario

    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    aug = params.augment
    win = params.windows
    frames = pd.read_parquet(frames_path, columns=["participant", "step", "label"])
    idx = frames_window_index(frames, win.length, win.stride)
    scene = frames_scene(frames_path, sc)
    pool = make_pool(
        scene,
        idx,
        spec.n_classes,
        window=win.length,
        max_shift=aug.max_shift,
        noise_std=aug.noise_std,
        pool_factor=aug.pool_factor,
        seed=aug.seed,
    )
    before = np.bincount(idx.label, minlength=spec.n_classes)
    picked = balance(idx.label, pool.label, spec.n_classes, aug.seed)
    after = before + np.bincount(pool.label[picked], minlength=spec.n_classes)
    output.mkdir(parents=True, exist_ok=True)
    pool.save(output / "augmented.npz")
    counts = {
        "scenario": sc.name,
        "original_windows": int(len(idx.label)),
        "pool_windows": int(len(pool.label)),
        "before": before.tolist(),
        "after": after.tolist(),
        "balanced": is_balanced(after, aug.tolerance),
        "tolerance": aug.tolerance,
        "absent_classes": [int(c) for c in np.flatnonzero(before == 0)],
    }
    write_json(output / "augment_counts.json", counts)
    _plot_counts(
        output / "augment_classes.png", before, after, f"{sc.name}: class counts before and after augmentation"
    )
    log.info(
        "%s: %d original windows, %d augmented in the pool; class counts %s -> %s",
        sc.name,
        len(idx.label),
        len(pool.label),
        before.tolist(),
        after.tolist(),
    )
    if counts["absent_classes"]:
        log.warning("%s: classes %s have no windows and cannot be augmented", sc.name, counts["absent_classes"])
    return counts
