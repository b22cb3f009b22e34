"""Stimulus-response shares of a runtime log: does the head turn toward a stimulus soon after it starts?"""

from __future__ import annotations

import numpy as np

from gazemimic.data.scene import SceneState

TOLERANCE_DEG = 25.0  # class bins are 26 deg wide: a class centre lies within 13 deg of any azimuth in it
WITHIN_S = 1.5


def _first_response(yaw_by_step: dict[int, float], onset_s: float, azimuth_at, step_s: float,
                    within_s: float, tol_deg: float) -> float | None:
    k0 = int(round(onset_s / step_s))
    for k in range(k0, k0 + int(round(within_s / step_s)) + 1):
        if k in yaw_by_step and abs(yaw_by_step[k] - azimuth_at(k)) <= tol_deg:
            return round((k - k0) * step_s, 3)
    return None


def response_events(records: list[dict], state: SceneState, *, within_s: float = WITHIN_S,
                    tol_deg: float = TOLERANCE_DEG) -> dict[str, list[dict]]:
    """For every door opening and every speech onset (a person's talking switching on, speak events and
    conversation turns alike): the delay until the commanded yaw came within `tol_deg` of the stimulus'
    azimuth, or None if it did not within `within_s`."""
    sc = state.scenario
    step_s = sc.step_s
    yaw = {int(r["step"]): float(r["yaw_deg"]) for r in records}
    last = state.n_steps - 1
    door = state.index("door") if "door" in state.entity_ids else None
    out: dict[str, list[dict]] = {"door_open": [], "speech_onset": []}
    if door is not None:
        for ev in sc.events:
            if ev.entity == "door" and ev.stimulus == "open":
                delay = _first_response(yaw, ev.t, lambda k: state.azimuth_deg[door, min(k, last)], step_s, within_s, tol_deg)
                out["door_open"].append({"t": ev.t, "delay_s": delay})
    for i, ent in enumerate(sc.entities):
        if ent.kind != "person":
            continue
        talk = state.talking[i]
        onsets = list(np.flatnonzero(talk[1:] & ~talk[:-1]) + 1) + ([0] if talk[0] else [])
        for k in sorted(onsets):
            delay = _first_response(yaw, k * step_s, lambda kk, i=i: state.azimuth_deg[i, min(kk, last)], step_s,
                                    within_s, tol_deg)
            out["speech_onset"].append({"t": round(float(k * step_s), 3), "entity": ent.id, "delay_s": delay})
    return out


def share(events: list[dict]) -> float:
    return sum(e["delay_s"] is not None for e in events) / len(events) if events else float("nan")
