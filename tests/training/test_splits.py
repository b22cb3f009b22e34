"""Cross-validation folds: partitions, purge gaps, no participant leakage, determinism, augmentation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gazemimic.errors import GazemimicError
from gazemimic.training.splits import (
    PROTOCOLS,
    Fold,
    augmented_membership,
    clear_of_held_out,
    final_split,
    make_folds,
    snap_cuts,
)

WINDOW = 30
N_STEPS = 400
CHANGES = np.arange(0, N_STEPS, 37)  # 0, 37, 74, ..., 370


def _index(n_participants: int = 12, n_steps: int = N_STEPS, window: int = WINDOW):
    """Every participant's every window; labels from a pattern that differs per participant."""
    per = n_steps - window + 1
    participant = np.repeat([f"P{i:02d}" for i in range(n_participants)], per).astype(object)
    end_step = np.tile(np.arange(window - 1, n_steps), n_participants)
    who = np.repeat(np.arange(n_participants), per)
    label = (end_step // 50 + who) % 6
    return participant, end_step, label


def _folds(protocol, seed=3, k=5, **kw):
    participant, end_step, label = _index()
    return make_folds(
        protocol,
        participant,
        end_step,
        label,
        k=k,
        seed=seed,
        window=WINDOW,
        situation_changes=CHANGES,
        n_steps=N_STEPS,
        **kw,
    )


def _min_gap(a: np.ndarray, b: np.ndarray) -> int:
    """Smallest |x - y| over x in a, y in b (end steps); covered steps overlap iff it is < window."""
    if len(a) == 0 or len(b) == 0:
        return np.iinfo(np.int64).max
    b = np.unique(b)
    pos = np.searchsorted(b, a)
    left, right = b[np.clip(pos - 1, 0, len(b) - 1)], b[np.clip(pos, 0, len(b) - 1)]
    return int(np.minimum(np.abs(a - left), np.abs(a - right)).min())


def _check_partition(folds: list[Fold], n: int) -> None:
    tested = np.concatenate([f.test for f in folds])
    np.testing.assert_array_equal(np.sort(tested), np.arange(n))  # each window tested exactly once
    for f in folds:
        assert len(f.train) and len(f.val) and len(f.test)
        assert not set(f.train) & set(f.val)
        assert not set(f.train) & set(f.test)
        assert not set(f.val) & set(f.test)  # early stopping never sees a test window


def _check_purged(fold: Fold, end_step: np.ndarray, window: int) -> None:
    e = end_step
    assert _min_gap(e[fold.train], e[fold.test]) >= window
    assert _min_gap(e[fold.val], e[fold.test]) >= window
    assert _min_gap(e[fold.train], e[fold.val]) >= window


# --- every protocol -----------------------------------------------------------------------------------


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_test_parts_partition_the_windows_and_parts_are_disjoint(protocol):
    folds = _folds(protocol)
    assert [f.index for f in folds] == list(range(5))
    _check_partition(folds, len(_index()[1]))


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_same_seed_same_folds(protocol):
    a, b = _folds(protocol, seed=11), _folds(protocol, seed=11)
    for fa, fb in zip(a, b, strict=True):
        for part in ("train", "val", "test"):
            np.testing.assert_array_equal(getattr(fa, part), getattr(fb, part))


@pytest.mark.parametrize("protocol", ["participant", "window"])
def test_another_seed_another_split(protocol):
    a, b = _folds(protocol, seed=1), _folds(protocol, seed=2)
    assert any(not np.array_equal(fa.test, fb.test) for fa, fb in zip(a, b))


def test_time_block_does_not_depend_on_the_seed():
    # no randomness: the blocks follow the timeline and the situation changes only
    for fa, fb in zip(_folds("time_block", seed=1), _folds("time_block", seed=2)):
        np.testing.assert_array_equal(fa.test, fb.test)
        np.testing.assert_array_equal(fa.val, fb.val)


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_augmented_windows_join_only_the_training_part_of_their_source_fold(protocol):
    participant, end_step, label = _index()
    rng = np.random.default_rng(0)
    source = rng.integers(0, len(end_step), 2000)
    for fold in _folds(protocol):
        mask = augmented_membership(fold, source)
        np.testing.assert_array_equal(mask, np.isin(source, fold.train))
        assert not np.isin(source[mask], np.concatenate([fold.val, fold.test])).any()
        assert not np.isin(source[~mask], fold.train).any()  # the rest: val, test (or purged) sources


def test_clear_of_held_out_drops_shifted_copies_that_reach_into_the_purge_gap():
    participant, end_step, label = _index()
    rng = np.random.default_rng(1)
    source = rng.integers(0, len(end_step), 5000)
    aug_end = np.clip(end_step[source] + rng.choice([-3, -2, -1, 1, 2, 3], len(source)), WINDOW - 1, N_STEPS - 1)
    for fold in _folds("time_block"):
        keep = augmented_membership(fold, source) & clear_of_held_out(fold, end_step, aug_end, window=WINDOW)
        held_out = end_step[np.concatenate([fold.val, fold.test])]
        assert _min_gap(aug_end[keep], held_out) >= WINDOW
        # it only trims the edges: most copies of training windows survive
        assert keep.sum() > 0.8 * augmented_membership(fold, source).sum()


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_final_split_has_no_test_and_a_validation_part(protocol):
    participant, end_step, label = _index()
    fold = final_split(protocol, participant, end_step, label, seed=3, window=WINDOW, n_steps=N_STEPS)
    assert fold.index == -1 and len(fold.test) == 0
    assert len(fold.val) and len(fold.train)
    assert not set(fold.train) & set(fold.val)
    if protocol == "time_block":
        # the last ~15% of the timeline: end steps 399-56+1 .. 399 (round(0.15 * 371) = 56), purged
        val_steps = np.unique(end_step[fold.val])
        np.testing.assert_array_equal(val_steps, np.arange(344, 400))
        assert _min_gap(end_step[fold.train], end_step[fold.val]) >= WINDOW
        assert len(fold.train) + len(fold.val) == len(end_step) - 12 * (WINDOW - 1)
    elif protocol == "participant":
        # round(0.15 * 12) = 2 participants held out whole
        val_p, train_p = set(participant[fold.val]), set(participant[fold.train])
        assert len(val_p) == 2 and not val_p & train_p
        assert len(fold.train) + len(fold.val) == len(end_step)
    else:
        assert len(fold.train) + len(fold.val) == len(end_step)
        share = len(fold.val) / len(end_step)
        assert 0.13 < share < 0.17
        # stratified: every class is in validation at about the same share
        for c in range(6):
            assert abs(np.mean(label[fold.val] == c) - np.mean(label == c)) < 0.01


# --- participant ----------------------------------------------------------------------------------------


def test_participant_folds_never_share_a_person_between_parts():
    participant, _, _ = _index()
    seen_in_test = []
    for fold in _folds("participant"):
        tr, va, te = (set(participant[p]) for p in (fold.train, fold.val, fold.test))
        assert not tr & va and not tr & te and not va & te
        assert va  # at least one validation participant
        assert tr | va | te == set(participant)
        seen_in_test += sorted(te)
    # 12 participants over 5 folds: groups of 3, 3, 2, 2, 2, each person tested once
    assert sorted(seen_in_test) == sorted(set(participant))
    assert sorted(len(set(participant[f.test])) for f in _folds("participant")) == [2, 2, 2, 3, 3]


def test_participant_protocol_refuses_too_few_people():
    # 3 people, k=2: groups of 2 and 1; the fold testing 2 has one person left, not train + validation
    participant, end_step, label = _index(n_participants=3)
    with pytest.raises(GazemimicError, match="participant protocol"):
        make_folds("participant", participant, end_step, label, k=2, seed=0, window=WINDOW)
    # 3 people, k=3: one test, one validation, one training person per fold is enough
    assert len(make_folds("participant", participant, end_step, label, k=3, seed=0, window=WINDOW)) == 3


# --- time_block -----------------------------------------------------------------------------------------


def test_time_block_purges_training_and_validation_around_the_test_block():
    _, end_step, _ = _index()
    for fold in _folds("time_block"):
        _check_purged(fold, end_step, WINDOW)


def test_time_block_tests_contiguous_blocks_cut_at_situation_changes():
    _, end_step, _ = _index()
    folds = _folds("time_block")
    blocks = []
    for fold in folds:
        steps = np.unique(end_step[fold.test])
        np.testing.assert_array_equal(steps, np.arange(steps[0], steps[-1] + 1))  # contiguous
        # all participants' windows of the block are tested, none elsewhere
        assert set(fold.test) == set(np.flatnonzero((end_step >= steps[0]) & (end_step <= steps[-1])))
        blocks.append((steps[0], steps[-1]))
    assert blocks[0][0] == WINDOW - 1 and blocks[-1][1] == N_STEPS - 1
    for (_, prev_end), (start, _) in zip(blocks, blocks[1:]):
        assert start == prev_end + 1  # ordered, touching, no step left out
        assert start in CHANGES
    # even targets 29 + 371 * i / 5 = 103.2, 177.4, 251.6, 325.8 -> nearest changes 111, 185, 259, 333
    assert [b[0] for b in blocks[1:]] == [111, 185, 259, 333]


def test_time_block_validation_is_the_block_after_the_test_block_wrapping_around():
    _, end_step, _ = _index()
    folds = _folds("time_block")
    # validation: round(0.15 * 371) = 56 steps starting 29 steps past the test block, else from the start
    starts = [int(end_step[f.val].min()) for f in folds]
    # fold 0 tests 29..110 -> val 140..195; fold 3 tests 259..332 -> 362 + 56 > 400 -> wraps to 29..84
    assert starts == [140, 214, 288, 29, 29]
    for f in folds:
        steps = np.unique(end_step[f.val])
        np.testing.assert_array_equal(steps, np.arange(steps[0], steps[0] + 56))


def test_snap_cuts_are_distinct_ordered_situation_changes():
    # even targets 100 * i / 4 = 25, 50, 75. Nearest changes: 25 -> 10 (|15| beats 48's |23|),
    # 50 -> 48 (ties with 52 at |2|; the earlier step wins), 75 -> 90 (|15| beats 52's |23|)
    np.testing.assert_array_equal(snap_cuts(3, 0, 100, np.array([10, 48, 52, 90])), [10, 48, 90])
    # crowded: every target's nearest is 50, but cuts must be distinct and ordered -> 49, 50, 51
    np.testing.assert_array_equal(snap_cuts(3, 0, 100, np.array([49, 50, 51])), [49, 50, 51])
    # without situation changes every step is a candidate: 2.5 -> 2 (tie, earlier), 5, 7.5 -> 7 (tie)
    np.testing.assert_array_equal(snap_cuts(3, 0, 10, None), [2, 5, 7])
    with pytest.raises(GazemimicError, match="situation change"):
        snap_cuts(3, 0, 100, np.array([0, 50, 100]))  # only 50 lies strictly inside (0, 100)


def test_time_block_refuses_a_timeline_too_short_for_the_purge():
    participant, end_step, label = _index(n_participants=2, n_steps=80)
    with pytest.raises(GazemimicError, match="too short|no .* windows"):
        make_folds("time_block", participant, end_step, label, k=5, seed=0, window=WINDOW)


# --- property -------------------------------------------------------------------------------------------


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    protocol=st.sampled_from(PROTOCOLS),
    k=st.integers(2, 6),
    window=st.integers(1, 10),
    extra_people=st.integers(2, 5),
    extra_steps=st.integers(0, 200),
    spacing=st.integers(1, 10),
    seed=st.integers(0, 2**16),
    full_timeline=st.booleans(),
)
def test_folds_property(protocol, k, window, extra_people, extra_steps, spacing, seed, full_timeline):
    # sizes chosen so that every protocol is feasible: enough people for k groups plus validation,
    # a timeline long enough for k blocks with purge gaps, situation changes no sparser than a window
    n_steps = window - 1 + 15 * window * k + extra_steps
    participant, end_step, label = _index(k + extra_people, n_steps, window)
    rng = np.random.default_rng(seed)
    label = rng.integers(0, 6, len(label))
    keep = rng.random(len(label)) > 0.1  # missing windows here and there
    participant, end_step, label = participant[keep], end_step[keep], label[keep]
    changes = np.arange(0, n_steps, min(spacing, window))
    kw = dict(k=k, seed=seed, window=window, situation_changes=changes, n_steps=n_steps if full_timeline else None)
    folds = make_folds(protocol, participant, end_step, label, **kw)
    assert len(folds) == k
    _check_partition(folds, len(label))
    for fold in folds:
        if protocol == "time_block":
            _check_purged(fold, end_step, window)
        elif protocol == "participant":
            parts = [set(participant[p]) for p in (fold.train, fold.val, fold.test)]
            assert not parts[0] & parts[1] and not parts[0] & parts[2] and not parts[1] & parts[2]
    again = make_folds(protocol, participant, end_step, label, **kw)
    assert all(np.array_equal(a.test, b.test) and np.array_equal(a.val, b.val) for a, b in zip(folds, again))
