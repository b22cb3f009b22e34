"""Where the robot's head points, against where the study's people looked (issue #26 §1-2): pure numerics
for the `responses` stage.

* `gaze_error_deg`: the mean angle between the robot's head and the entity most participants were
  looking at, over the steps where more than half of them look at one entity. What each participant
  looked at is known only for a simulated study (`truth.parquet`, its `target` per participant and
  step); a real study records heads, not targets. Most of it is reaction: just after the people's
  target changes, the robot has yet to see the cue and turn. `settled` keeps the steps at least
  SETTLED_S after the last change, where what is left is where the head points.
* `yaw_error_deg`: the mean absolute difference from the participants' median head yaw, beside their
  own spread (mean absolute deviation from that median). A head that points at the entity is expected
  to differ more here: human heads cover only part of a gaze shift, the eyes do the rest.
* `changes_per_min`: how restless a gaze is, as target changes a minute on the quiet steps of the
  scenario (no event starts or ends within QUIET_AFTER_S before or QUIET_BEFORE_S after).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gazemimic.data.scene import SceneState

REST = "rest"  # a participant looking at nothing in particular (the simulator's target name)
QUIET_AFTER_S = 2.0  # a cue's change excuses a turn this long after it (the reaction)...
QUIET_BEFORE_S = 0.5  # ... and this long before it (an anticipated one)
SETTLED_S = 1.0  # the people's target unchanged this long: the robot has had time to turn


def modal_entity(targets: np.ndarray, entity_ids: Sequence[str]) -> np.ndarray:
    """(n_steps,) the index in `entity_ids` of the entity more than half of the participants look at in
    each step, -1 where none is (no majority, or the majority rests). `targets`: (participants, n_steps)
    names, "" where a participant has no record."""
    index = {name: i for i, name in enumerate(entity_ids)}
    codes = np.vectorize(lambda name: index.get(name, -1), otypes=[np.int64])(targets) if targets.size else targets
    n_e = len(entity_ids)
    out = np.full(targets.shape[1], -1, dtype=np.int64)
    if not targets.size or not n_e:
        return out
    counts = np.stack([(codes == e).sum(axis=0) for e in range(n_e)])  # (E, n_steps)
    recorded = (targets != "").sum(axis=0)
    best = counts.argmax(axis=0)
    majority = counts[best, np.arange(targets.shape[1])] * 2 > recorded
    out[majority] = best[majority]
    return out


def settled(modal: np.ndarray, steps: int) -> np.ndarray:
    """(n_steps,) True where the modal entity has been the same one for at least `steps` steps before."""
    run = np.zeros(len(modal), dtype=np.int64)
    for k in range(1, len(modal)):
        run[k] = run[k - 1] + 1 if modal[k] == modal[k - 1] else 0
    return (modal >= 0) & (run >= steps)


def gaze_error_deg(
    yaw: np.ndarray, modal: np.ndarray, azimuth_deg: np.ndarray, among: np.ndarray | None = None
) -> tuple[float | None, int]:
    """(mean |yaw - azimuth of the modal entity| in deg, steps) over the steps with a modal entity and a
    finite robot yaw (and `among`, where given); (None, 0) when there is none. `yaw`: (n_steps,) NaN
    where the robot did not decide; `azimuth_deg`: (E, n_steps) the entities' directions."""
    use = (modal >= 0) & np.isfinite(yaw)
    if among is not None:
        use &= among
    steps = np.flatnonzero(use)
    if not len(steps):
        return None, 0
    err = np.abs(yaw[steps] - azimuth_deg[modal[steps], steps])
    return float(err.mean()), int(len(steps))


def yaw_error_deg(yaw: np.ndarray, humans: np.ndarray) -> tuple[float | None, float | None]:
    """(mean |yaw - the participants' median yaw|, the participants' mean absolute deviation from that
    median), both over the steps where the robot decided and someone was recorded; `humans`:
    (participants, n_steps) deg, NaN where missing."""
    recorded = np.isfinite(humans).any(axis=0)
    steps = np.flatnonzero(recorded & np.isfinite(yaw))
    if not len(steps):
        return None, None
    median = np.nanmedian(humans[:, steps], axis=0)
    spread = np.nanmean(np.abs(humans[:, steps] - median))
    return float(np.abs(yaw[steps] - median).mean()), float(spread)


def quiet_steps(state: SceneState) -> np.ndarray:
    """(n_steps,) True where no event of the scenario starts or ends within QUIET_AFTER_S before or
    QUIET_BEFORE_S after the step (a conversation is one event: its turns are part of the stretch)."""
    sc = state.scenario
    n, step_s = state.n_steps, sc.step_s
    after, before = int(round(QUIET_AFTER_S / step_s)), int(round(QUIET_BEFORE_S / step_s))
    quiet = np.ones(n, dtype=bool)
    for ev in sc.events:
        for t in (ev.t, ev.end):
            k = int(round(t / step_s))
            quiet[max(0, k - before) : max(0, k + after + 1)] = False
    return quiet


def changes_per_min(targets: Sequence[Sequence[str | None]], quiet: np.ndarray, step_s: float) -> float | None:
    """Target changes a minute over the quiet steps, pooled over the sequences (one per gazer, the robot's
    or each participant's): a step counts where it and the one before are quiet and both have a target
    (None: no target, e.g. the robot before its first window); a change is a step whose target differs
    from the previous step's. None when no step counts."""
    changes = counted = 0
    for seq in targets:
        a = np.asarray(["" if t is None else str(t) for t in seq], dtype=object)
        n = min(len(a), len(quiet))
        if n < 2:
            continue
        ok = quiet[1:n] & quiet[: n - 1] & (a[1:n] != "") & (a[: n - 1] != "")
        counted += int(ok.sum())
        changes += int((ok & (a[1:n] != a[: n - 1])).sum())
    if not counted:
        return None
    return changes / (counted * step_s / 60.0)
