"""Scene state and the scene-properties matrix of a scenario, one row per 0.1 s step.

`scene_state` is the single interpretation of a scenario's events: the scene matrix, the simulated
participants and the robot's replay perception all read it, so they cannot disagree about when a
stimulus is on. Pure numpy (the runtime imports it too).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gazemimic.artifacts import atomic_path
from gazemimic.data.scenario import ACTION_CODES, MAX_ACTION_CODE, Event, Scenario, load_scenario
from gazemimic.data.timeline import MOTION, presence, step_times, window_mask
from gazemimic.errors import GazemimicError

# When two actions overlap, the code shows the more conspicuous one (the runtime's rules use the same order,
# so that a live action code means what it meant in training).
ACTION_PRIORITY = ("pointing", "waving", "entering", "walking", "conversation", "arms_crossed")
_STIMULUS_ACTION = {
    "point": "pointing",
    "wave": "waving",
    "enter": "entering",
    "exit": "entering",
    "walk": "walking",
    "converse": "conversation",
    "arms_crossed": "arms_crossed",
}


@dataclass(frozen=True)
class SceneState:
    """Per-entity, per-step state. Arrays are (n_entities, n_steps) in `entity_ids` order."""

    scenario: Scenario
    time_s: np.ndarray
    entity_ids: list[str]
    is_person: np.ndarray  # (E,)
    present: np.ndarray
    azimuth_deg: np.ndarray
    distance_m: np.ndarray
    action: np.ndarray  # person action code, 0 (idle) for objects
    talking: np.ndarray
    pointed_at: np.ndarray
    moving: np.ndarray
    # (entity id, stimulus) -> (n_steps,) bool, objects only
    stimuli: dict[tuple[str, str], np.ndarray]

    @property
    def n_steps(self) -> int:
        return len(self.time_s)

    def index(self, entity_id: str) -> int:
        return self.entity_ids.index(entity_id)

    def object_active(self) -> np.ndarray:
        """(E, T) bool: an object is active while any of its stimuli is on."""
        out = np.zeros_like(self.present)
        for (ent, _), mask in self.stimuli.items():
            out[self.index(ent)] |= mask
        return out


def _motion_track(times: np.ndarray, initial: float, events: list[Event], value_of) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear position from motion events (sorted by onset); returns (track, moving)."""
    track = np.full(len(times), initial, dtype=np.float64)
    moving = np.zeros(len(times), dtype=bool)
    for ev in events:
        start_idx = int(np.searchsorted(times, ev.t - 1e-9))
        if start_idx >= len(times):
            continue
        src, dst = value_of(ev, track[start_idx])
        after = times >= ev.t - 1e-9
        frac = np.clip((times - ev.t) / ev.duration_s, 0.0, 1.0)
        track[after] = (src + (dst - src) * frac)[after]
        if dst != src:
            moving |= window_mask(times, ev.t, ev.end)
    return track, moving


def _azimuths(ev: Event, current: float) -> tuple[float, float]:
    src = ev.from_deg if ev.from_deg is not None else current
    return src, ev.to_deg if ev.to_deg is not None else src


def _distances(ev: Event, current: float) -> tuple[float, float]:
    return current, ev.to_distance_m if ev.to_distance_m is not None else current


def scene_state(sc: Scenario) -> SceneState:
    times = step_times(sc)
    ids = [e.id for e in sc.entities]
    n_e, n_t = len(ids), len(times)
    by_entity: dict[str, list[Event]] = {i: [] for i in ids}
    for ev in sorted(sc.events, key=lambda e: e.t):
        by_entity[ev.entity].append(ev)

    present = np.zeros((n_e, n_t), dtype=bool)
    azimuth = np.zeros((n_e, n_t))
    distance = np.zeros((n_e, n_t))
    action = np.zeros((n_e, n_t), dtype=np.int8)
    talking = np.zeros((n_e, n_t), dtype=bool)
    pointed = np.zeros((n_e, n_t), dtype=bool)
    moving = np.zeros((n_e, n_t), dtype=bool)
    stimuli: dict[tuple[str, str], np.ndarray] = {}

    masks = {ent.id: {name: np.zeros(n_t, dtype=bool) for name in ACTION_PRIORITY} for ent in sc.entities}
    for i, ent in enumerate(sc.entities):
        events = by_entity[ent.id]
        if ent.kind == "object":
            present[i] = True
            azimuth[i] = ent.azimuth_deg
            distance[i] = ent.distance_m
            for stim in ent.stimuli:
                stimuli[(ent.id, stim)] = np.zeros(n_t, dtype=bool)
            for ev in events:
                stimuli[(ent.id, ev.stimulus)] |= window_mask(times, ev.t, ev.end)
            continue
        motion = [ev for ev in events if ev.stimulus in MOTION]
        azimuth[i], moving[i] = _motion_track(times, ent.azimuth_deg, motion, _azimuths)
        distance[i], moving_d = _motion_track(times, ent.distance_m, motion, _distances)
        moving[i] |= moving_d
        present[i] = presence(times, ent, motion)
        for ev in events:
            win = window_mask(times, ev.t, ev.end)
            if ev.stimulus in _STIMULUS_ACTION:
                masks[ent.id][_STIMULUS_ACTION[ev.stimulus]] |= win
            if ev.stimulus == "speak":
                talking[i] |= win
            elif ev.stimulus == "converse":
                members = [ent.id, *ev.with_]
                for other in ev.with_:
                    masks[other]["conversation"] |= win
                # turn k is [t + k turn_s, t + (k+1) turn_s) with window_mask's epsilon; one pass, not one per
                # turn, so a long conversation of short turns stays linear in the steps
                speaker = np.floor((times - ev.t + 1e-9) / ev.turn_s).astype(np.int64) % len(members)
                for k, member in enumerate(members):
                    talking[ids.index(member)] |= win & (speaker == k)
            elif ev.stimulus == "point":
                assert ev.target is not None  # a point event has one (checked when the scenario is loaded)
                pointed[ids.index(ev.target)] |= win
    for i, ent in enumerate(sc.entities):
        # lowest priority first, so the more conspicuous action overwrites
        for name in reversed(ACTION_PRIORITY):
            action[i] = np.where(masks[ent.id][name], ACTION_CODES[name], action[i])

    talking &= present
    return SceneState(
        sc,
        times,
        ids,
        np.array([e.kind == "person" for e in sc.entities]),
        present,
        azimuth,
        distance,
        action,
        talking,
        pointed,
        moving,
        stimuli,
    )


def _rising(mask: np.ndarray) -> np.ndarray:
    prev = np.concatenate([np.zeros_like(mask[..., :1]), mask[..., :-1]], axis=-1)
    return mask & ~prev


def onsets(state: SceneState) -> np.ndarray:
    """(E, T) bool: something about the entity started at this step (a person talks, is pointed at,
    appears, starts an action or moving; an object stimulus comes on). Both accounts of attention
    (the salience in simulate.py, the race in race.py) react to the same onsets."""
    person = state.is_person[:, None]
    starts = _rising(state.talking) | _rising(state.pointed_at) | _rising(state.present & person)
    starts |= _rising(state.action != 0) | _rising(state.moving)
    for (ent, _stim), mask in state.stimuli.items():
        starts[state.index(ent)] |= _rising(mask)
    return starts


def feature_matrix(state: SceneState) -> np.ndarray:
    """(n_steps, F) float32 in the scenario's feature order (meanings: the scenario file's header)."""
    sc = state.scenario
    cols = []
    for feat in sc.features:
        i = state.index(feat.entity)
        here = state.present[i]
        if feat.kind == "present":
            col = here.astype(float)
        elif feat.kind == "azimuth":
            col = np.clip(state.azimuth_deg[i] / 90.0, -1.0, 1.0) * here
        elif feat.kind == "near":
            col = (state.distance_m[i] < sc.near_m) & here
        elif feat.kind == "action":
            col = state.action[i] / MAX_ACTION_CODE * here
        elif feat.kind == "talking":
            col = state.talking[i]
        elif feat.kind == "pointed_at":
            col = state.pointed_at[i]
        elif feat.kind == "moving":
            col = state.moving[i] & here
        else:  # stimulus
            col = np.zeros(state.n_steps, dtype=bool)
            for stim in feat.stimuli:
                col = col | state.stimuli[(feat.entity, stim)]
        cols.append(np.asarray(col, dtype=np.float32))
    return np.stack(cols, axis=1)


def scene_columns(sc: Scenario) -> dict[str, np.ndarray]:
    state = scene_state(sc)
    matrix = feature_matrix(state)
    out: dict[str, np.ndarray] = {"step": np.arange(state.n_steps, dtype=np.int32), "time_s": state.time_s}
    for j, name in enumerate(sc.feature_names):
        out[name] = matrix[:, j]
    return out


def write_scene(scenario_path: Path, out: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    if out.exists() and scenario_path.exists() and out.samefile(scenario_path):
        raise GazemimicError(f"{out}: is the scenario file {scenario_path} itself; write the scene to another --out")
    sc = load_scenario(scenario_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        pq.write_table(pa.table(scene_columns(sc)), tmp)
    return out
