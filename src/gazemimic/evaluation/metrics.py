"""Metrics over (N, C) score matrices: top-k accuracy, confusion matrix, per-class recall, mean ± SD.

Scores may be probabilities, logits or class counts: only their order within a row matters. Ties
are broken by class index (the lower index ranks first), the same rule as ``np.argmax``, so a
predictor that emits counts (several classes often tie) gets the same answer on every run and
platform.
"""

from __future__ import annotations

import numpy as np


def topk_accuracy(scores: np.ndarray, labels: np.ndarray, k: int) -> float:
    """Share of rows whose label is among the k highest-scoring classes; NaN for no rows.

    The label's rank is the number of classes that beat it: strictly higher scores, plus equal
    scores at a lower class index. Counting rather than argsorting keeps ties exact and deterministic.
    A row containing NaN is refused (a baseline that cannot predict a row, e.g. the per-step lookup,
    must be masked by the caller first).
    """
    scores = np.asarray(scores, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.int64)
    if scores.ndim != 2 or labels.shape != (scores.shape[0],):
        raise ValueError(f"scores must be (N, C) and labels (N,), got {scores.shape} and {labels.shape}")
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    if np.isnan(scores).any():
        raise ValueError(
            "scores contain NaN: drop the rows the predictor cannot score (see baselines.lookup_available)"
        )
    n, c = scores.shape
    if n == 0:
        return float("nan")
    if labels.min() < 0 or labels.max() >= c:
        raise ValueError(f"labels must lie in 0..{c - 1}, got {labels.min()}..{labels.max()}")
    own = scores[np.arange(n), labels][:, None]
    classes = np.arange(c)[None, :]
    rank = ((scores > own) | ((scores == own) & (classes < labels[:, None]))).sum(axis=1)
    return float(np.mean(rank < k))


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, n_classes: int) -> np.ndarray:
    """(C, C) int counts, rows = actual class, columns = predicted class."""
    y_true, y_pred = np.asarray(y_true, dtype=np.int64), np.asarray(y_pred, dtype=np.int64)
    if y_true.shape != y_pred.shape or y_true.ndim != 1:
        raise ValueError(f"y_true and y_pred must be 1-D of one length, got {y_true.shape} and {y_pred.shape}")
    for name, y in (("y_true", y_true), ("y_pred", y_pred)):
        if len(y) and (y.min() < 0 or y.max() >= n_classes):
            raise ValueError(f"{name} must lie in 0..{n_classes - 1}, got {y.min()}..{y.max()}")
    flat = np.bincount(y_true * n_classes + y_pred, minlength=n_classes * n_classes)
    return flat.reshape(n_classes, n_classes)


def per_class_recall(conf: np.ndarray) -> np.ndarray:
    """(C,) recall per actual class (diagonal / row sum); NaN for a class absent from the test set.

    NaN, not 0: a class nobody looked at in this fold says nothing about the model, and a 0 would
    drag down a mean over folds (use np.nanmean).
    """
    conf = np.asarray(conf)
    support = conf.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(support > 0, np.diag(conf) / support, np.nan)


def mean_sd(values) -> tuple[float, float]:
    """(mean, sample SD with ddof=1) of per-fold values; SD 0.0 for a single value (no spread to estimate)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if len(v) == 0:
        raise ValueError("mean_sd needs at least one value")
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else 0.0)
