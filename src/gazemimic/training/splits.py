"""Cross-validation folds over the windows of one scenario, under three protocols.

The models see the scene only: every participant watches the same scenario, so all windows ending at
the same step have identical inputs and differ only in their label. A random split over windows
therefore puts the *same input* in training and test (other participants' copies of it), which
measures memorisation of the timeline more than generalisation. The protocols differ in what a test
fold is new to:

- ``time_block`` (default; the paper's protocol as read from the predecessor code): new *situations*.
  The timeline of window end steps is cut into k contiguous blocks whose cut points are snapped to
  situation changes (event onsets), and a fold tests one block on all participants. Windows span
  ``window`` steps, so training and validation windows whose covered steps overlap any test window's
  covered steps are purged (dropped), and the same purge separates validation from training.
- ``participant``: new *people*, same situations (GroupKFold over participants).
- ``window``: stratified random k-fold over windows: the optimistic protocol, kept for comparison with
  numbers reported that way.

Every original window is tested exactly once per protocol (the test parts partition the windows);
train, validation and test are disjoint; the same inputs and seed give the same folds. Problems the
user can cause through params.yaml or the data (k too large, a timeline too short for the purge)
raise `GazemimicError` naming the setting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from gazemimic.data.scenario import Scenario
from gazemimic.errors import GazemimicError

Protocol = Literal["time_block", "participant", "window"]
PROTOCOLS: tuple[Protocol, ...] = get_args(Protocol)


@dataclass(frozen=True)
class Fold:
    """Sorted int indices into the original windows; `test` is empty for a final fit."""

    index: int
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


# --- public API ----------------------------------------------------------------------------------------


def make_folds(
    protocol: Protocol,
    participant: np.ndarray,
    end_step: np.ndarray,
    label: np.ndarray,
    *,
    k: int,
    seed: int,
    window: int = 30,
    val_fraction: float = 0.15,
    situation_changes: np.ndarray | None = None,
    n_steps: int | None = None,
) -> list[Fold]:
    """k folds whose test parts partition the windows; each fold carves its validation part per protocol.

    `situation_changes` (step indices, e.g. `situation_changes(scenario)`) and `n_steps` only matter
    for ``time_block``: without situation changes the cuts fall on the even positions; with `n_steps`
    the timeline is the scenario's full range of end steps (window-1 .. n_steps-1) rather than the
    observed one, so the folds do not move when some steps are missing for everyone. `seed` only
    matters for ``participant`` and ``window`` (``time_block`` is deterministic by construction).
    """
    participant, end_step, label = _check(protocol, participant, end_step, label, seed, window, val_fraction)
    if k < 2:
        raise GazemimicError(f"cross-validation needs k >= 2 folds, got k={k}")
    if protocol == "time_block":
        return _time_block_folds(end_step, k, window, val_fraction, situation_changes, n_steps)
    if protocol == "participant":
        return _participant_folds(participant, k, seed, val_fraction)
    return _window_folds(label, k, seed, val_fraction)


def final_split(
    protocol: Protocol,
    participant: np.ndarray,
    end_step: np.ndarray,
    label: np.ndarray,
    *,
    seed: int,
    window: int = 30,
    val_fraction: float = 0.15,
    n_steps: int | None = None,
) -> Fold:
    """The split of the final fit: everything trains except a validation part (for early stopping).

    The validation part is carved the way the protocol carves it inside a fold: under ``time_block``
    the last ``val_fraction`` of the timeline (the most recent situations; purged like a fold's), under
    ``participant`` about ``val_fraction`` of the participants held out whole, under ``window`` a
    stratified random ``val_fraction`` of the windows. Unlike a fold's, the final validation block is
    not snapped to a situation change (there is no test block to align with). Index -1 marks the final fit.
    """
    participant, end_step, label = _check(protocol, participant, end_step, label, seed, window, val_fraction)
    everything = np.arange(len(end_step))
    if protocol == "time_block":
        lo, hi = _timeline(end_step, window, n_steps)
        length = _val_length(val_fraction, hi - lo)
        val_block = (hi - length, hi)
        in_val = _in_interval(end_step, *val_block)
        purged = _in_interval(end_step, *_purge_zone(val_block, window))
        return _fold(-1, everything[~in_val & ~purged], everything[in_val], _EMPTY, final=True)
    if protocol == "participant":
        order = _shuffled_participants(participant, seed)
        n_val = _val_count(val_fraction, len(order))
        if n_val >= len(order):
            raise GazemimicError(
                f"the participant protocol needs at least 2 participants for a final fit, got {len(order)}"
            )
        in_val = np.isin(participant, order[:n_val])
        return _fold(-1, everything[~in_val], everything[in_val], _EMPTY, final=True)
    val = _stratified_sample(everything, label[everything], val_fraction, np.random.default_rng([seed, 0]))
    return _fold(-1, np.setdiff1d(everything, val), val, _EMPTY, final=True)


def augmented_membership(fold: Fold, source_index: np.ndarray) -> np.ndarray:
    """Bool mask over augmented windows: those whose source (an original-window index) is in `fold.train`.

    A jittered copy carries its source's label and nearly its source's inputs, so a copy of a
    validation or test window in training would leak that window. Only these copies may join the
    fold's *training* part; validation and test stay original windows. Under ``time_block`` also
    and-in `clear_of_held_out`, because a copy whose end step was shifted can reach into the purge gap.
    """
    return np.isin(np.asarray(source_index, dtype=np.int64), fold.train)


def clear_of_held_out(fold: Fold, end_step: np.ndarray, aug_end_step: np.ndarray, *, window: int = 30) -> np.ndarray:
    """Bool mask over augmented windows whose covered steps overlap no validation or test window's.

    For ``time_block`` only: there the original training windows are purged, but an augmented copy's
    end step is shifted (augment's `max_shift`), so a copy of a training window at the edge of the
    purge gap can cover a few test steps. Under ``participant`` and ``window`` held-out windows share
    steps with training windows by design, so this mask would reject nearly every copy: don't use it.
    """
    end_step = np.asarray(end_step, dtype=np.int64)
    aug_end_step = np.asarray(aug_end_step, dtype=np.int64)
    held_out = end_step[np.concatenate([fold.val, fold.test])]
    if len(held_out) == 0 or len(aug_end_step) == 0:
        return np.ones(len(aug_end_step), dtype=bool)
    # distance from each copy's end to the nearest held-out end; covered ranges overlap iff < window
    ends = np.unique(held_out)
    pos = np.searchsorted(ends, aug_end_step)
    before, after = ends[np.clip(pos - 1, 0, len(ends) - 1)], ends[np.clip(pos, 0, len(ends) - 1)]
    nearest = np.minimum(np.abs(aug_end_step - before), np.abs(aug_end_step - after))
    return nearest >= window


def snap_cuts(n_cuts: int, lo: int, hi: int, situation_changes: np.ndarray | None) -> np.ndarray:
    """`n_cuts` cut steps in (lo, hi), strictly increasing, each a situation change, near even spacing.

    Blocks that begin at a situation change test whole situations rather than the tail of one, so
    neither side of a cut sees half an event. The cuts are the distinct, ordered situation changes
    with the least total distance to the even positions lo + i*(hi-lo)/(n_cuts+1) (a small dynamic
    programme; plain per-cut rounding could pick the same change twice); among equally close choices
    the earlier step wins. A block is [cut_i, cut_{i+1}) of end steps, so a cut at an onset makes
    the window ending at the onset step the first of the new block. Without situation changes every
    step is a candidate, i.e. the cuts are the rounded even positions. Raises when (lo, hi) holds
    fewer than `n_cuts` candidates.
    """
    if n_cuts <= 0:
        return np.zeros(0, dtype=np.int64)
    if situation_changes is None:
        candidates = np.arange(lo + 1, hi, dtype=np.int64)
    else:
        changes = np.unique(np.asarray(situation_changes, dtype=np.int64))
        candidates = changes[(changes > lo) & (changes < hi)]
    if len(candidates) < n_cuts:
        raise GazemimicError(
            f"cannot cut end steps {lo}..{hi - 1} into {n_cuts + 1} blocks: only {len(candidates)} situation "
            f"change(s) inside; lower k or use another protocol"
        )
    targets = lo + (hi - lo) * np.arange(1, n_cuts + 1) / (n_cuts + 1)
    cost = np.abs(candidates[None, :] - targets[:, None])  # (n_cuts, n_candidates)
    # best[i, j]: least total distance of cuts 0..i with cut i at candidate j
    best = np.empty_like(cost)
    best[0] = cost[0]
    for i in range(1, n_cuts):
        before = np.minimum.accumulate(best[i - 1])
        best[i] = cost[i] + np.concatenate([[np.inf], before[:-1]])
    chosen = np.empty(n_cuts, dtype=np.int64)
    limit = len(candidates)
    for i in range(n_cuts - 1, -1, -1):
        chosen[i] = int(np.argmin(best[i, :limit]))  # argmin: first of equals, i.e. the earlier step
        limit = chosen[i]
    return candidates[chosen]


def situation_changes(scenario: Scenario) -> np.ndarray:
    """Sorted unique onset steps of the scenario's events: where a new situation begins.

    Rounded the way `scene_state` rounds onsets (a stimulus is on from the first step at or after t).
    """
    onsets = [int(np.ceil(ev.t / scenario.step_s - 1e-9)) for ev in scenario.events]
    return np.unique(np.asarray(onsets, dtype=np.int64))


# --- time_block ------------------------------------------------------------------------------------------


def _time_block_folds(
    end_step: np.ndarray, k: int, window: int, val_fraction: float, changes: np.ndarray | None, n_steps: int | None
) -> list[Fold]:
    lo, hi = _timeline(end_step, window, n_steps)
    bounds = np.concatenate([[lo], snap_cuts(k - 1, lo, hi, changes), [hi]])
    length = _val_length(val_fraction, hi - lo)
    everything = np.arange(len(end_step))
    folds = []
    for f in range(k):
        test_block = (int(bounds[f]), int(bounds[f + 1]))
        val_block = _val_block(test_block, lo, hi, length, window, k)
        in_test = _in_interval(end_step, *test_block)
        in_val = _in_interval(end_step, *val_block)
        purged = _in_interval(end_step, *_purge_zone(test_block, window)) | _in_interval(
            end_step, *_purge_zone(val_block, window)
        )
        folds.append(_fold(f, everything[~in_test & ~in_val & ~purged], everything[in_val], everything[in_test]))
    return folds


def _val_block(test_block: tuple[int, int], lo: int, hi: int, length: int, window: int, k: int) -> tuple[int, int]:
    """`length` contiguous end steps clear of the test block's purge zone: right after it, else from lo.

    Right after the test block (past its purge gap) is the nearest unseen stretch of the timeline; when
    it does not fit before the end, wrap to the timeline's start (no gap is needed there: the start is
    not adjacent in time to the end). Last resort: the stretch right before the test block's gap.
    """
    start, stop = test_block
    gap = window - 1
    for candidate in ((stop + gap, stop + gap + length), (lo, lo + length), (start - gap - length, start - gap)):
        clear = candidate[1] <= start - gap or candidate[0] >= stop + gap
        if candidate[0] >= lo and candidate[1] <= hi and clear:
            return candidate
    raise GazemimicError(
        f"end steps {lo}..{hi - 1} are too short for k={k} time blocks with a {length}-step validation block "
        f"and {gap}-step purge gaps (window {window}); lower k or val_fraction, or use another protocol"
    )


def _purge_zone(block: tuple[int, int], window: int) -> tuple[int, int]:
    # window ending at e covers e-window+1..e, so it overlaps a block window iff |e - e'| <= window-1
    return block[0] - (window - 1), block[1] + (window - 1)


def _timeline(end_step: np.ndarray, window: int, n_steps: int | None) -> tuple[int, int]:
    """[lo, hi) of window end steps: the scenario's full range with n_steps, else the observed one."""
    if n_steps is None:
        return int(end_step.min()), int(end_step.max()) + 1
    lo, hi = window - 1, int(n_steps)
    if end_step.min() < lo or end_step.max() >= hi:
        raise GazemimicError(
            f"window end steps {end_step.min()}..{end_step.max()} fall outside {lo}..{hi - 1} (n_steps={n_steps}, "
            f"window={window})"
        )
    return lo, hi


def _in_interval(values: np.ndarray, start: int, stop: int) -> np.ndarray:
    return (values >= start) & (values < stop)


def _val_length(val_fraction: float, span: int) -> int:
    return max(1, int(round(val_fraction * span)))


# --- participant -----------------------------------------------------------------------------------------


def _shuffled_participants(participant: np.ndarray, seed: int) -> np.ndarray:
    # sort first (np.unique) so the order does not depend on the row order of the frames table
    ids = np.unique(participant)
    return ids[np.random.default_rng(seed).permutation(len(ids))]


def _participant_folds(participant: np.ndarray, k: int, seed: int, val_fraction: float) -> list[Fold]:
    order = _shuffled_participants(participant, seed)
    groups = np.array_split(order, k)
    # every fold must keep one validation and one training participant besides its test group
    if len(order) < k or len(order) - len(groups[0]) < 2:
        raise GazemimicError(
            f"the participant protocol with k={k} needs more participants than {len(order)}: each fold holds "
            f"out a test group and still needs a validation and a training participant"
        )
    everything = np.arange(len(participant))
    folds = []
    for f in range(k):
        # the training participants in shuffled order, starting right after the test group, so the
        # validation people are the next group's first (the seed's shuffle decides, no second draw)
        rest = np.concatenate(groups[f + 1 :] + groups[:f])
        n_val = min(_val_count(val_fraction, len(rest)), len(rest) - 1)
        in_test = np.isin(participant, groups[f])
        in_val = np.isin(participant, rest[:n_val])
        folds.append(_fold(f, everything[~in_test & ~in_val], everything[in_val], everything[in_test]))
    return folds


def _val_count(val_fraction: float, n: int) -> int:
    return max(1, int(round(val_fraction * n)))


# --- window ----------------------------------------------------------------------------------------------


def _window_folds(label: np.ndarray, k: int, seed: int, val_fraction: float) -> list[Fold]:
    if len(label) < 2 * k:
        raise GazemimicError(f"the window protocol with k={k} needs at least {2 * k} windows, got {len(label)}")
    fold_of = _stratified_fold_ids(label, k, np.random.default_rng(seed))
    everything = np.arange(len(label))
    folds = []
    for f in range(k):
        rest = everything[fold_of != f]
        val = _stratified_sample(rest, label[rest], val_fraction, np.random.default_rng([seed, f + 1]))
        folds.append(_fold(f, np.setdiff1d(rest, val), val, everything[fold_of == f]))
    return folds


def _stratified_fold_ids(label: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Fold id per window: each class dealt round-robin over the folds after a shuffle.

    Like sklearn's StratifiedKFold(shuffle=True), but a class with fewer than k members is not an
    error or a warning: its windows simply land in fewer test folds. The deal continues where the
    previous class stopped, so fold sizes differ by at most one.
    """
    fold_of = np.empty(len(label), dtype=np.int64)
    offset = 0
    for c in np.unique(label):
        members = np.flatnonzero(label == c)
        members = members[rng.permutation(len(members))]
        fold_of[members] = (offset + np.arange(len(members))) % k
        offset = (offset + len(members)) % k
    return fold_of


def _stratified_sample(
    indices: np.ndarray, labels: np.ndarray, fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """Sorted sample of about `fraction` of `indices`, per class rounded, at least one and never all.

    Own code rather than train_test_split(stratify=...), which refuses classes with a single member.
    """
    picked = []
    for c in np.unique(labels):
        members = indices[labels == c]
        picked.append(rng.choice(members, size=int(round(fraction * len(members))), replace=False))
    sample = np.concatenate(picked) if picked else np.zeros(0, dtype=np.int64)
    if len(sample) == 0:  # every class too small to round up: take one window anyway
        sample = rng.choice(indices, size=1)
    if len(sample) == len(indices):  # keep at least one window to train on
        sample = sample[1:]
    return np.sort(sample)


# --- shared ----------------------------------------------------------------------------------------------

_EMPTY = np.zeros(0, dtype=np.int64)


def _check(
    protocol: str,
    participant: np.ndarray,
    end_step: np.ndarray,
    label: np.ndarray,
    seed: int,
    window: int,
    val_fraction: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if protocol not in PROTOCOLS:
        raise GazemimicError(f"unknown split protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
    participant, end_step, label = (
        np.asarray(participant),
        np.asarray(end_step, dtype=np.int64),
        np.asarray(label, dtype=np.int64),
    )
    if not (participant.ndim == end_step.ndim == label.ndim == 1) or not (
        len(participant) == len(end_step) == len(label)
    ):
        raise ValueError(
            f"participant, end_step and label must be 1-D of one length, got shapes {participant.shape}, "
            f"{end_step.shape}, {label.shape}"
        )
    if len(end_step) == 0:
        raise GazemimicError("no windows to split")
    if window < 1:
        raise GazemimicError(f"window must be at least 1 step, got {window}")
    if not 0.0 < val_fraction < 1.0:
        raise GazemimicError(f"val_fraction must lie strictly between 0 and 1, got {val_fraction}")
    if seed < 0:
        raise GazemimicError(f"seed must be non-negative (numpy's generators refuse negative seeds), got {seed}")
    return participant, end_step, label


def _fold(index: int, train: np.ndarray, val: np.ndarray, test: np.ndarray, *, final: bool = False) -> Fold:
    """A Fold of sorted int64 indices; an empty training or validation part (or test, in CV) is an error."""
    parts = {"train": train, "val": val, "test": test}
    for name, part in parts.items():
        if len(part) == 0 and not (final and name == "test"):
            what = "the final split" if final else f"fold {index}"
            raise GazemimicError(
                f"{what} has no {name} windows: too few windows for these split settings (k, window, val_fraction)"
            )
    return Fold(index, *(np.sort(np.asarray(p, dtype=np.int64)) for p in parts.values()))
