"""Model behaviour: on a study where attention is easy, both networks learn it and beat the baselines."""

from __future__ import annotations

import numpy as np
import pytest

from gazemimic.config import LabelSpec
from gazemimic.data.frames import label_yaw, window_features
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.evaluation.baselines import heuristic_yaw, majority_scores
from gazemimic.evaluation.metrics import topk_accuracy
from gazemimic.training.datamodule import FoldArrays
from gazemimic.training.fit import fit_one
from gazemimic.training.module import predict_proba


@pytest.fixture(scope="module")
def easy_study(repo):
    """Eight 'participants' who all look where the newest stimulus is (label noise 10%)."""
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    state = scene_state(sc)
    spec = LabelSpec(edges=[-90, -64, -38, -13, 13, 38, 64, 90])
    ends = np.arange(29, sc.n_steps, 4)
    clean = label_yaw(heuristic_yaw(state, ends, window=30), spec).astype(np.int64)
    rng = np.random.default_rng(0)
    X = window_features(feature_matrix(state), ends, 30)
    per_person = []
    for _ in range(8):
        noisy = np.where(rng.random(len(clean)) < 0.1, rng.integers(0, 7, len(clean)), clean)
        per_person.append(noisy)
    return X, np.stack(per_person), spec


@pytest.mark.parametrize("model", ["lstm", "transformer"])
def test_model_learns_easy_attention_and_beats_majority(easy_study, tiny_params, model):
    X, labels, spec = easy_study
    train_people, test_people = labels[:5], labels[6:]
    arrays = FoldArrays(np.concatenate([X] * 5), train_people.ravel(), X, labels[5])
    params = tiny_params.model_copy(
        update={"train": tiny_params.train.model_copy(update={"max_epochs": 15, "patience": 15})}
    )
    module, scaler, info = fit_one(arrays, model, spec.n_classes, params, seed=3)
    proba = predict_proba(module, scaler.transform(X))
    model_acc = np.mean([topk_accuracy(proba, y, 1) for y in test_people])
    majority = np.mean([topk_accuracy(majority_scores(train_people.ravel(), len(y), 7), y, 1) for y in test_people])
    assert model_acc > majority + 0.3, (model_acc, majority)
    assert model_acc > 0.7
