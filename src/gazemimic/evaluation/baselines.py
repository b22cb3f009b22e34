"""Reference predictors: what a model has to beat, and what no scene-only model can beat.

Each returns an (N_test, C) score matrix for `metrics.topk_accuracy`, so top-2 and top-3 come for
free. All are pure and vectorised.

- majority: the training class frequencies, the same row for every window (the floor).
- lookup: per step, the training participants' class counts at the same step: a model that
  memorised the timeline. It needs the test step in training, so it is n/a under ``time_block``
  (every row NaN; the caller reports n/a when `lookup_available` is all False).
- heuristic: a hand rule in the spirit of NAO's built-in ALBasicAwareness (look at what just
  started, else at whoever is talking, else ahead): what a robot does without a learned model.
- ceiling: per step, the *test* participants' own modal class. Inputs are scene-only, so every
  window at a step gets the same prediction; the best any scene-only model can do on a test set is
  the modal class of each step, and its accuracy is the mean modal share: the consensus ceiling.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from gazemimic.config import LabelSpec
from gazemimic.data.frames import label_yaw
from gazemimic.data.scenario import ACTION_CODES
from gazemimic.data.scene import SceneState
from gazemimic.evaluation.metrics import topk_accuracy

# A rule class's neighbours get scores below this, so they rank right after it for top-2/3.
_NEIGHBOUR_SCORE = 0.5


def majority_scores(train_labels: np.ndarray, n_test: int, n_classes: int) -> np.ndarray:
    """(n_test, C): the training class frequencies, the same row for every test window."""
    train_labels = np.asarray(train_labels, dtype=np.int64)
    if len(train_labels) == 0:
        raise ValueError("majority_scores needs training labels")
    if train_labels.min() < 0 or train_labels.max() >= n_classes:
        raise ValueError(f"training labels must lie in 0..{n_classes - 1}")
    freq = np.bincount(train_labels, minlength=n_classes) / len(train_labels)
    return np.tile(freq, (n_test, 1))


def lookup_scores(
    train_end_step: np.ndarray, train_label: np.ndarray, test_end_step: np.ndarray, n_classes: int
) -> np.ndarray:
    """(N_test, C): class counts of the training windows ending at each test window's step.

    Top-1 is then the training participants' modal class at that step (ties: lower class). A row
    whose step has no training window is all NaN: there is nothing to look up, and a 0-row would
    silently predict class 0.
    """
    test_end_step = np.asarray(test_end_step, dtype=np.int64)
    table = _step_counts(train_end_step, train_label, n_classes, _n_rows(train_end_step, test_end_step))
    rows = table[test_end_step]
    rows[rows.sum(axis=1) == 0] = np.nan
    return rows


def lookup_available(scores: np.ndarray) -> np.ndarray:
    """(N,) bool: rows a predictor could score (no NaN); pass `scores[mask]` to topk_accuracy."""
    # any(axis=1) of a 2-D array is an array; numpy's stubs also allow a scalar
    return cast(np.ndarray, ~np.isnan(np.asarray(scores, dtype=np.float64)).any(axis=1))


def ceiling_scores(test_end_step: np.ndarray, test_label: np.ndarray, n_classes: int) -> np.ndarray:
    """(N_test, C): class counts of the *test* windows at each test window's step (its own cohort)."""
    return lookup_scores(test_end_step, test_label, test_end_step, n_classes)


def ceiling(test_end_step: np.ndarray, test_label: np.ndarray, n_classes: int, k: int = 1) -> float:
    """Top-k accuracy of the consensus ceiling on this test set (k=1: mean modal share per window).

    Weighted per window, so it matches `frames.consensus_shares` averaged over steps only when every
    step has the same number of valid participants.
    """
    return topk_accuracy(ceiling_scores(test_end_step, test_label, n_classes), test_label, k)


def heuristic_yaw(
    state: SceneState, test_end_step: np.ndarray, *, window: int = 30, onset_horizon_s: float = 2.0
) -> np.ndarray:
    """(N,) the azimuth (deg) the hand rule looks at, at each test window's last step.

    The rule, in order:
    1. the entity with the newest onset in the last `onset_horizon_s` seconds whose cue is still on:
       an object stimulus turning on, a person starting to talk, wave, point, walk / enter / exit
       (moving, or the entering action), or an entity starting to be pointed at (rising edges);
    2. else the person talking now; if several, the one whose current turn started last;
    3. else straight ahead (0 deg).
    The horizon is capped at `window` steps: a model sees only its window, and the rule should not
    know more. Equal onsets go to the entity listed first in the scenario (deterministic). Absent
    persons are never looked at.
    """
    steps = np.asarray(test_end_step, dtype=np.int64)
    step_s = state.scenario.step_s
    horizon = min(int(round(onset_horizon_s / step_s)), window)
    cue_onset = _episode_onset(_cues(state))  # (Q, E, T)
    newest = cue_onset.max(axis=0)[:, steps]  # (E, N): newest still-on onset per entity, -1 if none
    age = steps[None, :] - newest
    recent = np.where((newest >= 0) & (age < horizon), newest, -1)
    talk = _episode_onset(state.talking[None])[0][:, steps]  # (E, N)

    yaw = np.zeros(len(steps))
    has_recent, has_talker = recent.max(axis=0) >= 0, talk.max(axis=0) >= 0
    # argmax returns the first of equal maxima: the entity listed first wins a tie
    who_recent, who_talker = recent.argmax(axis=0), talk.argmax(axis=0)
    yaw = np.where(has_talker, state.azimuth_deg[who_talker, steps], yaw)
    return np.where(has_recent, state.azimuth_deg[who_recent, steps], yaw)


def heuristic_scores(
    state: SceneState, test_end_step: np.ndarray, spec: LabelSpec, *, window: int = 30, onset_horizon_s: float = 2.0
) -> np.ndarray:
    """(N_test, C): 1 for the rule's class (`heuristic_yaw` -> `label_yaw`), smaller scores elsewhere.

    The other classes get _NEIGHBOUR_SCORE / (1 + |yaw - class centre| / 90), below 1 and falling with
    angular distance, so top-2/3 mean "the rule's class and its nearest neighbours": top-2 adds the
    neighbour on the side of the looked-at azimuth (equal distances: the lower class), top-3 both
    neighbours for an inner class.
    """
    yaw = heuristic_yaw(state, test_end_step, window=window, onset_horizon_s=onset_horizon_s)
    cls = label_yaw(yaw, spec).astype(np.int64)
    centres = np.asarray(spec.centres, dtype=np.float64)
    scores = _NEIGHBOUR_SCORE / (1.0 + np.abs(yaw[:, None] - centres[None, :]) / 90.0)
    scores[np.arange(len(cls)), cls] = 1.0
    return scores


# --- helpers ---------------------------------------------------------------------------------------------


def _n_rows(*step_arrays: np.ndarray) -> int:
    return 1 + max((int(np.max(s)) for s in step_arrays if len(s)), default=0)


def _step_counts(end_step: np.ndarray, label: np.ndarray, n_classes: int, n_rows: int) -> np.ndarray:
    """(n_rows, C) float: windows per (end step, class)."""
    end_step, label = np.asarray(end_step, dtype=np.int64), np.asarray(label, dtype=np.int64)
    if len(label) and (label.min() < 0 or label.max() >= n_classes):
        # out of range, a label would be counted as the next step's class
        raise ValueError(f"labels must lie in 0..{n_classes - 1}, got {label.min()}..{label.max()}")
    flat = np.bincount(end_step * n_classes + label, minlength=n_rows * n_classes)
    return flat.reshape(n_rows, n_classes).astype(np.float64)


def _cues(state: SceneState) -> np.ndarray:
    """(Q, E, T) bool: every on/off cue that can draw the rule's attention, masked by presence."""
    none = np.zeros_like(state.present)
    cues = [
        state.talking,
        state.action == ACTION_CODES["waving"],
        state.action == ACTION_CODES["pointing"],
        state.action == ACTION_CODES["entering"],  # an enter without a path does not move
        state.moving,
        state.pointed_at,
    ]
    for (entity, _), mask in state.stimuli.items():
        cue = none.copy()
        cue[state.index(entity)] = mask
        cues.append(cue)
    return np.stack(cues) & state.present[None]


def _episode_onset(cues: np.ndarray) -> np.ndarray:
    """Same shape as `cues` (..., T), int: the step the current on-episode began, -1 where off.

    A cue already on at step 0 began at step 0 (nothing came before the scenario).
    """
    t = np.arange(cues.shape[-1])
    previous = np.concatenate([np.zeros_like(cues[..., :1]), cues[..., :-1]], axis=-1)
    rising = cues & ~previous
    last_rise = np.maximum.accumulate(np.where(rising, t, -1), axis=-1)
    return np.where(cues, last_rise, -1)
