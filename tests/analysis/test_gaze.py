"""The gaze metrics of the responses stage (issue #26 §1-2): pure numerics on hand-made arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gazemimic.analysis import gaze
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state

SCENARIO2 = Path(__file__).resolve().parents[2] / "data" / "scenarios" / "scenario2.yaml"


def test_the_modal_entity_needs_more_than_half_and_rest_is_no_entity():
    targets = np.array(
        [
            ["a", "a", "b", "rest", "a", ""],
            ["a", "b", "b", "rest", "b", ""],
            ["b", "b", "a", "rest", "", "a"],
            ["a", "c", "b", "a", "", ""],
        ],
        dtype=object,
    )
    # 3 of 4; 2 of 4 is no majority; 3 of 4; rest is nobody; 1 of 2 recorded; 1 of 1 recorded
    assert gaze.modal_entity(targets, ["a", "b", "c"]).tolist() == [0, -1, 1, -1, -1, 0]


def test_gaze_error_is_the_angle_to_the_modal_entity_where_the_robot_decided():
    azimuth = np.array([[10.0, 10.0, 10.0, 10.0], [-30.0, -30.0, -30.0, -30.0]])
    modal = np.array([0, 1, -1, 1])
    yaw = np.array([12.0, -20.0, 50.0, np.nan])  # step 2: nobody's majority; step 3: not decided
    assert gaze.gaze_error_deg(yaw, modal, azimuth) == (pytest.approx(6.0), 2)
    assert gaze.gaze_error_deg(yaw, modal, azimuth, np.array([False, True, True, True])) == (pytest.approx(10.0), 1)
    assert gaze.gaze_error_deg(np.full(4, np.nan), modal, azimuth) == (None, 0)


def test_settled_steps_follow_a_change_of_the_modal_entity_by_the_given_count():
    modal = np.array([0, 0, 0, 1, 1, 1, 1, -1, -1])
    assert gaze.settled(modal, 2).tolist() == [False, False, True, False, False, True, True, False, False]


def test_yaw_error_is_against_the_median_head_beside_the_people_s_own_spread():
    humans = np.array([[0.0, 10.0, np.nan], [10.0, 20.0, np.nan], [20.0, 60.0, np.nan]])
    yaw = np.array([10.0, 30.0, 5.0])  # step 2: nobody recorded
    err, spread = gaze.yaw_error_deg(yaw, humans)
    assert err == pytest.approx((0.0 + 10.0) / 2)
    assert spread == pytest.approx(np.mean([10, 0, 10, 10, 0, 40]))


def test_quiet_steps_keep_clear_of_every_event_start_and_end():
    state = scene_state(load_scenario(SCENARIO2))
    quiet = gaze.quiet_steps(state)
    step = state.scenario.step_s
    assert 0 < quiet.sum() < state.n_steps
    for ev in state.scenario.events:
        for t in (ev.t, ev.end):
            k = int(round(t / step))
            lo, hi = (
                max(0, k - int(gaze.QUIET_BEFORE_S / step)),
                min(state.n_steps, k + int(gaze.QUIET_AFTER_S / step) + 1),
            )
            assert not quiet[lo:hi].any()


def test_changes_a_minute_count_only_quiet_steps_with_a_target_before_and_after():
    quiet = np.array([True] * 6 + [False] * 4 + [True] * 2)
    a = ["x", "y", "y", None, "z", "z", "q", "r", "s", "t", "t", "u"]
    # counted steps: 1, 2, 5 (3 and 4 touch a None), 11 -> 4 steps of 0.1 s; changes at 1 and 11
    assert gaze.changes_per_min([a], quiet, 0.1) == pytest.approx(2 / (4 * 0.1 / 60))
    assert gaze.changes_per_min([[None] * 12], quiet, 0.1) is None
    # pooled over gazers: one restless, one still
    assert gaze.changes_per_min([["a", "b"] * 3, ["a"] * 6], quiet[:6], 0.1) == pytest.approx(5 / (10 * 0.1 / 60))
