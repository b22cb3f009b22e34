"""Reference predictors on tiny hand-made cases; the expected numbers are worked out in the comments."""

from __future__ import annotations

import numpy as np
import pytest

from gazemimic.config import LabelSpec
from gazemimic.data.scenario import Scenario, check_scenario
from gazemimic.data.scene import scene_state
from gazemimic.evaluation.baselines import (
    ceiling,
    ceiling_scores,
    heuristic_scores,
    heuristic_yaw,
    lookup_available,
    lookup_scores,
    majority_scores,
)
from gazemimic.evaluation.metrics import topk_accuracy

SPEC = LabelSpec(edges=[-90, -60, -30, 0, 30, 60, 90])  # classes 0..5; 0 deg falls in class 3 [0, 30)


def test_majority_is_the_training_class_frequencies_for_every_row():
    scores = majority_scores(np.array([2, 2, 1, 2, 0]), n_test=3, n_classes=4)
    # counts 1, 1, 3, 0 of 5
    np.testing.assert_allclose(scores, [[0.2, 0.2, 0.6, 0.0]] * 3)
    # test labels 2, 1, 3: only the first is the majority class 2 -> top-1 1/3; top-2 adds class 0
    # (0.2 ties class 1, the lower index wins) -> still 1/3; top-3 adds class 1 -> 2/3
    labels = np.array([2, 1, 3])
    assert [topk_accuracy(scores, labels, k) for k in (1, 2, 3)] == pytest.approx([1 / 3, 1 / 3, 2 / 3])


def test_lookup_counts_training_windows_at_the_same_step_and_is_nan_elsewhere():
    # step 5: training labels 1, 1, 0; step 6: 2; step 7: nothing
    train_step, train_label = np.array([5, 5, 5, 6]), np.array([1, 1, 0, 2])
    test_step = np.array([5, 6, 7, 5, 12])
    scores = lookup_scores(train_step, train_label, test_step, 3)
    np.testing.assert_array_equal(scores[0], [1, 2, 0])
    np.testing.assert_array_equal(scores[1], [0, 0, 1])
    assert np.isnan(scores[2]).all() and np.isnan(scores[4]).all()  # 7 and 12: nothing to look up
    available = lookup_available(scores)
    np.testing.assert_array_equal(available, [True, True, False, True, False])
    # on the available rows, labels 1, 2, 0: modal classes 1, 2, 1 -> 2 of 3 hits
    assert topk_accuracy(scores[available], np.array([1, 2, 0]), 1) == pytest.approx(2 / 3)


def test_lookup_is_na_when_no_test_step_is_in_training():
    # what time_block gives: disjoint steps, nothing available, the caller reports n/a
    scores = lookup_scores(np.array([1, 2, 3]), np.array([0, 1, 0]), np.array([50, 51]), 2)
    assert not lookup_available(scores).any()


def test_ceiling_is_the_mean_modal_share_of_the_test_windows():
    # 4 participants at step 10 with labels 0, 0, 1, 0: modal class 0 holds 3 of 4 -> 0.75
    steps, labels = np.array([10, 10, 10, 10]), np.array([0, 0, 1, 0])
    assert ceiling(steps, labels, 2) == pytest.approx(0.75)
    np.testing.assert_array_equal(ceiling_scores(steps, labels, 2), [[3, 1]] * 4)
    # add step 11 with 2 windows labelled 1, 0 (a 1-1 tie: share 1/2 whichever class the argmax picks)
    # per window: (3 hits of 4) + (1 of 2) = 4 of 6
    steps2, labels2 = np.array([10, 10, 10, 10, 11, 11]), np.array([0, 0, 1, 0, 1, 0])
    assert ceiling(steps2, labels2, 2) == pytest.approx(4 / 6)
    assert ceiling(steps2, labels2, 2, k=2) == 1.0  # two classes: top-2 holds everything


# --- heuristic ------------------------------------------------------------------------------------------


def _tiny_state():
    """12 s: a talker at +40 deg speaks 0.5-8.5 s, a door at -70 deg opens 4.0-5.5 s, another person
    at -20 deg speaks 6.0-9.0 s. Steps are 0.1 s, so the talker talks on steps 5..84, the door is on
    40..54, the other speaks 60..89."""
    sc = Scenario.model_validate(
        {
            "name": "tiny",
            "duration_s": 12.0,
            "entities": [
                {"id": "talker", "kind": "person", "azimuth_deg": 40.0, "distance_m": 1.5},
                {"id": "other", "kind": "person", "azimuth_deg": -20.0, "distance_m": 1.5},
                {
                    "id": "door",
                    "kind": "object",
                    "azimuth_deg": -70.0,
                    "distance_m": 3.0,
                    "stimuli": {"open": ["visual", "sound"]},
                },
            ],
            "events": [
                {"t": 0.5, "entity": "talker", "stimulus": "speak", "duration_s": 8.0},
                {"t": 4.0, "entity": "door", "stimulus": "open", "duration_s": 1.5},
                {"t": 6.0, "entity": "other", "stimulus": "speak", "duration_s": 3.0},
            ],
            "features": [{"name": "talker_talking", "entity": "talker", "kind": "talking"}],
        }
    )
    check_scenario(sc, "tiny")  # a room of any size: one feature column is a room
    return scene_state(sc)


def test_heuristic_looks_at_the_newest_onset_then_the_speaker_then_ahead():
    state = _tiny_state()
    # horizon 2.0 s = 20 steps: an onset counts while its age (step - onset) is 0..19
    cases = {
        6: 40.0,  # talk onset at 5, age 1: the talker
        30: 40.0,  # talk onset 25 steps ago, too old, but the talker still speaks (rule 2)
        39: 40.0,  # just before the door
        40: -70.0,  # door onset: newest onset wins
        54: -70.0,  # last step the door is open, age 14
        55: 40.0,  # door off: back to the speaker
        60: -20.0,  # the other starts talking: newest onset
        79: -20.0,  # age 19, still recent
        82: -20.0,  # both speak, onsets too old: the one who started most recently (60 > 5)
        86: -20.0,  # the talker stopped at 84, the other still speaks
        95: 0.0,  # nothing going on: straight ahead
    }
    steps = np.array(list(cases))
    np.testing.assert_array_equal(heuristic_yaw(state, steps), list(cases.values()))
    # classes: +40 -> 4 [30, 60); -70 -> 0 [-90, -60); -20 -> 2 [-30, 0); 0 -> 3 [0, 30)
    scores = heuristic_scores(state, steps, SPEC)
    np.testing.assert_array_equal(scores.argmax(axis=1), [4, 4, 4, 0, 0, 4, 2, 2, 2, 2, 3])


def test_heuristic_horizon_is_capped_by_the_window():
    state = _tiny_state()
    # a 10-step window: the talk onset at step 5 is 15 steps old at step 20; the rule must not use it
    # as an onset, but the talker still speaks, so rule 2 gives the same answer
    assert heuristic_yaw(state, np.array([20]), window=10)[0] == 40.0
    # door onset at 40 seen at 52 (age 12): recent with a 30-step window, too old with a 10-step one,
    # so the rule falls back to the talker
    assert heuristic_yaw(state, np.array([52]))[0] == -70.0
    assert heuristic_yaw(state, np.array([52]), window=10)[0] == 40.0


def test_heuristic_neighbours_rank_after_the_rule_class():
    state = _tiny_state()
    scores = heuristic_scores(state, np.array([30]), SPEC)[0]  # the talker at +40 deg, class 4
    centres = np.array(SPEC.centres)  # -75, -45, -15, 15, 45, 75
    # neighbours: class 3 (centre 15, 25 deg away) -> 0.5 / (1 + 25/90) = 0.3913;
    #             class 5 (centre 75, 35 deg away) -> 0.5 / (1 + 35/90) = 0.3600
    np.testing.assert_allclose(scores[[3, 5]], [0.5 / (1 + 25 / 90), 0.5 / (1 + 35 / 90)])
    assert scores[4] == 1.0
    assert list(np.argsort(-scores, kind="stable")[:3]) == [4, 3, 5]
    np.testing.assert_allclose(scores[:3], 0.5 / (1 + np.abs(40 - centres[:3]) / 90))
    # top-k: label 3 is the rule class's nearer neighbour: miss at k=1, hit at k=2
    assert topk_accuracy(scores[None], np.array([3]), 1) == 0.0
    assert topk_accuracy(scores[None], np.array([3]), 2) == 1.0
    assert topk_accuracy(scores[None], np.array([5]), 3) == 1.0
