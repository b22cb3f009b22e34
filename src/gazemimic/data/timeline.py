"""When a scenario's events are on, on its step grid: what `scene_state` builds the scene from, and what
the scenario loader's warnings (`event_warnings`) read. Below both, so that neither imports the other.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gazemimic.data.scenario import Entity, Event, Scenario

MOTION = ("enter", "walk", "exit")


def step_times(sc: Scenario) -> np.ndarray:
    return np.round(np.arange(sc.n_steps) * sc.step_s, 6)


def window_mask(times: np.ndarray, start: float, end: float) -> np.ndarray:
    # Half-open [start, end) on the step grid; the epsilon keeps 0.1-step float sums on the right side.
    return (times >= start - 1e-9) & (times < end - 1e-9)


def presence(times: np.ndarray, ent: Entity, motion: list[Event]) -> np.ndarray:
    """(n_steps,) bool for a person, from its initial `present` and its motion events (sorted by onset)."""
    present = np.full(len(times), ent.present, dtype=bool)
    for ev in motion:
        if ev.stimulus == "enter":
            present[times >= ev.t - 1e-9] = True
        elif ev.stimulus == "exit":
            present[times >= ev.end - 1e-9] = False
    return present


def motion_events(sc: Scenario, entity_id: str) -> list[Event]:
    return [ev for ev in sorted(sc.events, key=lambda e: e.t) if ev.entity == entity_id and ev.stimulus in MOTION]


def event_warnings(sc: Scenario) -> list[tuple[int, str]]:
    """(index, reason) for each event that is valid but likely a slip, in onset order: one that covers no
    step, one of a person while that person is absent (absent persons read zero), or an object showing
    two of its stimuli at once (a door that opens and closes)."""
    times = step_times(sc)
    present = {e.id: presence(times, e, motion_events(sc, e.id)) for e in sc.entities if e.kind == "person"}
    objects = {e.id for e in sc.entities if e.kind == "object"}
    on: dict[str, list[tuple[int, Event, np.ndarray]]] = {o: [] for o in objects}  # object events still on
    out = []
    for i, ev in sorted(enumerate(sc.events), key=lambda pair: pair[1].t):
        win = window_mask(times, ev.t, ev.end)
        if not win.any():
            # a motion still moves the person (a jump); anything else is simply never on
            if ev.stimulus not in MOTION:
                out.append((i, f"duration_s {ev.duration_s:g} covers no step of {sc.step_s:g} s: it is never on"))
            continue
        for who in (ev.entity, *ev.with_):
            absent = int(np.count_nonzero(~present[who][win])) if who in present else 0
            if absent:
                out.append(
                    (
                        i,
                        f"person '{who}' is absent for {absent} of its {int(win.sum())} steps "
                        "(see its enter/exit events): not shown there",
                    )
                )
        if ev.entity in objects:
            still_on = [(j, other, w) for j, other, w in on[ev.entity] if other.end > ev.t + 1e-9]
            for j, other, w in still_on:
                if other.stimulus != ev.stimulus and (w & win).any():
                    out.append(
                        (i, f"object '{ev.entity}' shows '{ev.stimulus}' while events[{j}] shows '{other.stimulus}'")
                    )
                    break
            on[ev.entity] = [*still_on, (i, ev, win)]
    return out
