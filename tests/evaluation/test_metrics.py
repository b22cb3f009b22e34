"""Metrics on tiny hand-made cases; the expected numbers are worked out in the comments."""

from __future__ import annotations

import numpy as np
import pytest

from gazemimic.evaluation.metrics import confusion_matrix, mean_sd, per_class_recall, topk_accuracy


def test_topk_accuracy_counts_hits_among_the_k_best():
    scores = np.array(
        [
            [0.1, 0.6, 0.3],  # order 1, 2, 0; label 2 -> rank 1: miss at k=1, hit at k=2
            [0.7, 0.2, 0.1],  # order 0, 1, 2; label 0 -> rank 0: hit
            [0.2, 0.3, 0.5],  # order 2, 1, 0; label 0 -> rank 2: hit only at k=3
            [0.2, 0.5, 0.3],  # order 1, 2, 0; label 1 -> rank 0: hit
        ]
    )
    labels = np.array([2, 0, 0, 1])
    assert topk_accuracy(scores, labels, 1) == pytest.approx(2 / 4)
    assert topk_accuracy(scores, labels, 2) == pytest.approx(3 / 4)
    assert topk_accuracy(scores, labels, 3) == pytest.approx(4 / 4)
    assert topk_accuracy(scores, labels, 10) == 1.0  # k beyond C: every label is in


def test_topk_ties_go_to_the_lower_class_index():
    # counts, as the lookup baselines emit: classes 1 and 2 tie at 5, class 0 has 1
    scores = np.array([[1.0, 5.0, 5.0, 0.0]] * 3)
    # label 1: nothing beats it (class 2 ties but has a higher index) -> rank 0, hit at k=1
    # label 2: class 1 ties at a lower index -> rank 1: miss at k=1, hit at k=2
    # label 0: classes 1 and 2 beat it -> rank 2: hit only at k=3
    labels = np.array([1, 2, 0])
    assert topk_accuracy(scores, labels, 1) == pytest.approx(1 / 3)
    assert topk_accuracy(scores, labels, 2) == pytest.approx(2 / 3)
    assert topk_accuracy(scores, labels, 3) == pytest.approx(3 / 3)
    # a row of equal scores ranks classes 0, 1, 2, ...: label 3 is 4th
    assert topk_accuracy(np.zeros((1, 4)), np.array([3]), 3) == 0.0
    assert topk_accuracy(np.zeros((1, 4)), np.array([3]), 4) == 1.0


def test_topk_accuracy_refuses_nan_and_is_nan_for_no_rows():
    with pytest.raises(ValueError, match="NaN"):
        topk_accuracy(np.array([[np.nan, np.nan]]), np.array([0]), 1)
    assert np.isnan(topk_accuracy(np.zeros((0, 3)), np.zeros(0, dtype=int), 1))
    with pytest.raises(ValueError):
        topk_accuracy(np.zeros((2, 3)), np.array([0, 1]), 0)


def test_confusion_matrix_rows_are_actual_and_recall_is_nan_for_absent_classes():
    y_true = np.array([0, 0, 0, 1, 1, 3])
    y_pred = np.array([0, 1, 0, 1, 3, 3])
    conf = confusion_matrix(y_true, y_pred, 4)
    # actual 0: predicted 0, 1, 0 -> [2, 1, 0, 0]; actual 1: 1, 3 -> [0, 1, 0, 1]; no actual 2; actual 3: 3
    np.testing.assert_array_equal(conf, [[2, 1, 0, 0], [0, 1, 0, 1], [0, 0, 0, 0], [0, 0, 0, 1]])
    assert conf.dtype.kind == "i"
    recall = per_class_recall(conf)
    # 2/3, 1/2, absent, 1/1
    np.testing.assert_allclose(recall, [2 / 3, 0.5, np.nan, 1.0])
    with pytest.raises(ValueError):
        confusion_matrix(np.array([0, 4]), np.array([0, 0]), 4)


def test_mean_sd_uses_the_sample_sd():
    # mean 2; squared deviations 1 + 0 + 1 = 2; ddof=1 -> variance 2 / 2 = 1 -> SD 1
    assert mean_sd([1.0, 2.0, 3.0]) == pytest.approx((2.0, 1.0))
    assert mean_sd([0.7]) == (0.7, 0.0)  # one fold: no spread to estimate
    with pytest.raises(ValueError):
        mean_sd([])
