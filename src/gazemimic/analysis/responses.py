"""Stimulus-response shares of a runtime log: does the head turn toward a stimulus soon after it starts?

`gazemimic responses --log run.jsonl` reads the JSON lines `gazemimic robot --log` writes while it
replays a scenario (`--perception replay:`), and for every door opening and every speech onset finds
the delay until the commanded yaw came within `tol_deg` of the stimulus' azimuth (None if not within
`within_s`). The tolerance is 25 deg because a class centre lies up to 13-15 deg from any azimuth in
its 26- or 30-deg class (scenario 2, scenario 1), and the smoothed head may still be travelling.

A log of a model with attention (the pointer's `attended` field) adds to every event the delay until
the model attended to the stimulus' entity (`attention_delay_s`, None if not within `within_s`) and
the entity it attended to most over that time (`attended`); the summary then adds
`attention_responded` and `attention_share` per kind. Logs without attention give the same rows and
summary as before.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import write_json
from gazemimic.config import RuntimeParams
from gazemimic.data.frames import participant_steps, participant_yaw
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import SceneState, scene_state
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.responses")

TOLERANCE_DEG = 25.0  # see the module docstring
WITHIN_S = 1.5


def _first_response(
    yaw_by_step: dict[int, float], onset_s: float, azimuth_at, step_s: float, within_s: float, tol_deg: float
) -> float | None:
    k0 = int(round(onset_s / step_s))
    for k in range(k0, k0 + int(round(within_s / step_s)) + 1):
        if k in yaw_by_step and abs(yaw_by_step[k] - azimuth_at(k)) <= tol_deg:
            return round((k - k0) * step_s, 3)
    return None


def _attention_fields(
    attended: dict[int, str | None], entity: str, onset_s: float, step_s: float, within_s: float
) -> dict:
    """The model's attention after a stimulus onset: the delay until it attended to `entity` (None if
    not within `within_s`), and the entity it attended to most over those steps (None if none)."""
    k0 = int(round(onset_s / step_s))
    steps = range(k0, k0 + int(round(within_s / step_s)) + 1)
    delay = next((round((k - k0) * step_s, 3) for k in steps if attended.get(k) == entity), None)
    names = [attended[k] for k in steps if attended.get(k) not in (None, "unknown")]
    most = max(dict.fromkeys(names), key=names.count) if names else None  # ties: the earliest
    return {"attention_delay_s": delay, "attended": most}


def response_events(
    records: list[dict], state: SceneState, *, within_s: float = WITHIN_S, tol_deg: float = TOLERANCE_DEG
) -> dict[str, list[dict]]:
    """For every door opening and every speech onset (a person's talking switching on, speak events and
    conversation turns alike): the delay until the commanded yaw came within `tol_deg` of the stimulus'
    azimuth, or None if it did not within `within_s`. Records with an `attended` field (a model with
    attention) also give each event `attention_delay_s` and `attended` (see the module docstring)."""
    sc = state.scenario
    step_s = sc.step_s
    yaw = {int(r["step"]): float(r["yaw_deg"]) for r in records}
    attended = {int(r["step"]): r.get("attended") for r in records} if any("attended" in r for r in records) else None
    last = state.n_steps - 1
    door = state.index("door") if "door" in state.entity_ids else None
    out: dict[str, list[dict]] = {"door_open": [], "speech_onset": []}
    if door is not None:
        for ev in sc.events:
            if ev.entity == "door" and ev.stimulus == "open":
                delay = _first_response(
                    yaw, ev.t, lambda k: state.azimuth_deg[door, min(k, last)], step_s, within_s, tol_deg
                )
                row: dict[str, Any] = {"t": ev.t, "delay_s": delay}
                if attended is not None:
                    row.update(_attention_fields(attended, "door", ev.t, step_s, within_s))
                out["door_open"].append(row)
    for i, ent in enumerate(sc.entities):
        if ent.kind != "person":
            continue
        talk = state.talking[i]
        onsets = list(np.flatnonzero(talk[1:] & ~talk[:-1]) + 1) + ([0] if talk[0] else [])
        for k in sorted(onsets):
            delay = _first_response(
                yaw, k * step_s, lambda kk, i=i: state.azimuth_deg[i, min(kk, last)], step_s, within_s, tol_deg
            )
            row = {"t": round(float(k * step_s), 3), "entity": ent.id, "delay_s": delay}
            if attended is not None:
                row.update(_attention_fields(attended, ent.id, k * step_s, step_s, within_s))
            out["speech_onset"].append(row)
    return out


def share(events: list[dict]) -> float:
    return sum(e["delay_s"] is not None for e in events) / len(events) if events else float("nan")


def _record(rec: dict) -> dict:
    """The fields of a run-log record the scores read (`state`, `class` and `aim` where the log has them)."""
    record: dict[str, Any] = {"step": int(rec["step"]), "yaw_deg": float(rec["yaw_deg"])}
    if "attended" in rec:  # a model with attention (the pointer)
        record["attended"] = None if rec["attended"] is None else str(rec["attended"])
    for key in ("state", "aim"):
        if rec.get(key) is not None:
            record[key] = str(rec[key])
    if rec.get("class") is not None:
        record["class"] = int(rec["class"])
    return record


def read_run_log(path: Path) -> list[dict]:
    """The records of a `gazemimic robot --log` file; a bad line is one error naming the file and line."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise GazemimicError(f"{path}: no such run log") from None
    records = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append(_record(json.loads(line)))
        except (ValueError, TypeError) as exc:
            raise GazemimicError(f"{path}: line {n}: not a run-log record ({exc})") from None
        except KeyError as exc:
            raise GazemimicError(f"{path}: line {n}: field {exc.args[0]!r} missing") from None
    if not records:
        raise GazemimicError(f"{path}: the run log holds no steps")
    return records


def summarise(events: dict[str, list[dict]], within_s: float = WITHIN_S) -> dict:
    out = {}
    for kind, evs in events.items():
        delays = [e["delay_s"] for e in evs if e["delay_s"] is not None]
        out[kind] = {
            "events": len(evs),
            "responded": len(delays),
            "share": round(share(evs), 4) if evs else None,
            "median_delay_s": float(np.median(delays)) if delays else None,
            "within_s": within_s,
        }
        if evs and "attention_delay_s" in evs[0]:  # a model with attention: did it attend to the stimulus?
            attended = sum(e["attention_delay_s"] is not None for e in evs)
            out[kind].update({"attention_responded": attended, "attention_share": round(attended / len(evs), 4)})
    return out


def replay_log(model: Path, scenario: Path | None, params: RuntimeParams) -> list[dict]:
    """Replay `scenario` (None: the scenario `model`'s card carries) through the runtime loop (the code a
    robot runs) with `model` on the sim robot, unpaced: every step, no wall clock, so the same model gives
    the same records. Returns the loop's log, one record per step, as `gazemimic robot --log` writes it.
    The one offline driver of the loop: the responses stage scores it, the replay video draws it."""
    import tempfile

    from gazemimic.runtime.app import build_loop, run_loop

    with tempfile.TemporaryDirectory(prefix="gazemimic-replay-") as tmp:
        run_log = Path(tmp) / "run.jsonl"
        loop = build_loop(
            model, "replay:" if scenario is None else f"replay:{scenario}", "sim", params, log_path=run_log
        )
        summary = run_loop(loop, paced=False)
        log.info(
            "%s on %s: %d steps, %d decisions",
            model,
            scenario or "its card's scenario",
            summary.steps,
            summary.decisions,
        )
        return [json.loads(line) for line in run_log.read_text(encoding="utf-8").splitlines() if line.strip()]


def robot_records(model: Path, scenario: Path, params_path: Path | None = None) -> list[dict]:
    """The scored records of `replay_log` with the `runtime:` section of `params_path`."""
    from gazemimic.runtime.app import load_runtime_params

    return [_record(r) for r in replay_log(model, scenario, load_runtime_params(params_path))]


def robot_runs(model: Path, scenario: Path, params_path: Path | None = None) -> tuple[str, dict[str, list[dict]]]:
    """(the configured `runtime.aim`, {aim: scored records}): the replay under both aims, `class` and
    `entity`; a model without attention aims by class under both, so it is replayed once, as `class`."""
    from gazemimic.runtime.app import load_runtime_params

    params = load_runtime_params(params_path)
    runs = {"class": [_record(r) for r in replay_log(model, scenario, params.model_copy(update={"aim": "class"}))]}
    if any("attended" in r for r in runs["class"]):
        runs["entity"] = [_record(r) for r in replay_log(model, scenario, params.model_copy(update={"aim": "entity"}))]
    return params.aim, runs


def read_truth(path: Path, n_steps: int) -> np.ndarray:
    """(participants, n_steps) what each participant of a simulated study looked at (truth.parquet's
    `target`), "" where a step is missing."""
    return participant_steps(path, n_steps, "target", fill="", kind="truth", written_by="simulate", dtype=object)


def _decided_yaw(records: list[dict], n_steps: int) -> np.ndarray:
    """(n_steps,) the commanded yaw where the model decided (a log without `state`: every step), else NaN."""
    yaw = np.full(n_steps, np.nan)
    for r in records:
        if 0 <= r["step"] < n_steps and r.get("state", "model") == "model":
            yaw[r["step"]] = r["yaw_deg"]
    return yaw


def robot_targets(records: list[dict], n_steps: int) -> list[str | None]:
    """The robot's target each step: the attended entity where it set the head's target (aim entity), else
    its class; None before a decision."""
    out: list[str | None] = [None] * n_steps
    for r in records:
        if 0 <= r["step"] < n_steps and r.get("state", "model") == "model":
            out[r["step"]] = r["attended"] if r.get("aim") == "entity" else f"class {r.get('class')}"
    return out


def gaze_metrics(
    runs: dict[str, list[dict]], aim: str, state: SceneState, truth: np.ndarray | None, humans: np.ndarray | None
) -> dict:
    """`gaze_error_deg`, `yaw_error_deg` and `target_changes_per_min` (gazemimic.analysis.gaze) of each run
    (`runs`: aim -> records), the restlessness of the `aim` run's; None where the data is missing (no
    truth: a study that was not simulated)."""
    from gazemimic.analysis import gaze

    n = state.n_steps
    yaw = {name: _decided_yaw(recs, n) for name, recs in runs.items()}
    out: dict[str, Any] = {}
    modal = gaze.modal_entity(truth, state.entity_ids) if truth is not None else None
    calm = gaze.settled(modal, int(round(gaze.SETTLED_S / state.scenario.step_s))) if modal is not None else None
    for key, among in (("gaze_error_deg", None), ("gaze_error_settled_deg", calm)):
        errors: dict[str, Any] = {"class": None, "entity": None, "steps": 0}
        for name in ("class", "entity"):
            if name in yaw and modal is not None:
                value, errors["steps"] = gaze.gaze_error_deg(yaw[name], modal, state.azimuth_deg, among)
                errors[name] = None if value is None else round(value, 3)
        out[key] = errors
    yaw_err: dict[str, Any] = {"class": None, "entity": None, "human_spread": None}
    for name in ("class", "entity"):
        if name in yaw and humans is not None:
            value, spread = gaze.yaw_error_deg(yaw[name], humans)
            yaw_err[name] = None if value is None else round(value, 3)
            yaw_err["human_spread"] = None if spread is None else round(spread, 3)
    out["yaw_error_deg"] = yaw_err
    quiet = gaze.quiet_steps(state)
    mine = runs.get(aim) or runs["class"]
    robot = gaze.changes_per_min([robot_targets(mine, n)], quiet, state.scenario.step_s)
    people = gaze.changes_per_min(list(truth), quiet, state.scenario.step_s) if truth is not None else None
    out["target_changes_per_min"] = {
        "robot": None if robot is None else round(robot, 3),
        "humans": None if people is None else round(people, 3),
        "quiet_share": round(float(quiet.mean()), 4),
    }
    return out


def human_shares(frames: Path, state: SceneState, within_s: float, tol_deg: float) -> dict:
    """The same shares for every human participant of the frames table (their own yaw, not a class
    centre), then mean and SD over participants: the reference a robot's shares are read against."""
    yaw = participant_yaw(frames, state.n_steps)
    per: dict[str, list[float]] = {}
    for row in yaw:
        records = [{"step": int(k), "yaw_deg": float(row[k])} for k in np.flatnonzero(~np.isnan(row))]
        for kind, evs in response_events(records, state, within_s=within_s, tol_deg=tol_deg).items():
            if evs:
                per.setdefault(kind, []).append(share(evs))
    return {
        kind: {
            "participants": len(v),
            "share_mean": round(float(np.mean(v)), 4),
            "share_sd": round(float(np.std(v, ddof=1)), 4) if len(v) > 1 else 0.0,
        }
        for kind, v in per.items()
    }


def run_responses(
    scenario: Path,
    *,
    log_path: Path | None = None,
    model: Path | None = None,
    frames: Path | None = None,
    truth: Path | None = None,
    out: Path | None = None,
    params_path: Path | None = None,
    within_s: float = WITHIN_S,
    tol_deg: float = TOLERANCE_DEG,
) -> dict:
    """Score a run log (`log_path`) or a model replayed offline (`model`, under both aims) against
    `scenario`'s door openings and speech onsets; with `frames`, the human participants' shares and head
    yaw beside them; with `truth` (a simulated study's), the gaze error against what they looked at."""
    if (log_path is None) == (model is None):
        raise GazemimicError("responses: give either --log (a robot run log) or --model (replayed offline)")
    state = scene_state(load_scenario(scenario))
    if model is not None:
        aim, runs = robot_runs(model, scenario, params_path)
        records, source = runs.get(aim) or runs["class"], str(model)
    else:
        assert log_path is not None  # exactly one of log_path and model, checked above
        records, source = read_run_log(log_path), str(log_path)
        aim = "entity" if any(r.get("aim") == "entity" for r in records) else "class"
        runs = {aim: records}
    last = max(r["step"] for r in records)
    if last < state.n_steps - 1:
        log.warning("%s: the log covers steps 0-%d of %d; events after it count as missed", source, last, state.n_steps)
    events = response_events(records, state, within_s=within_s, tol_deg=tol_deg)
    summary = summarise(events, within_s)
    humans = human_shares(frames, state, within_s, tol_deg) if frames is not None else {}
    metrics = gaze_metrics(
        runs,
        aim,
        state,
        read_truth(truth, state.n_steps) if truth is not None else None,
        participant_yaw(frames, state.n_steps) if frames is not None else None,
    )
    for kind, s in summary.items():
        if not s["events"]:
            print(f"{kind}: no such events in {state.scenario.name}")
            continue
        delay = f", median delay {s['median_delay_s']:.1f} s" if s["median_delay_s"] is not None else ""
        line = (
            f"{kind}: turned toward it within {within_s:g} s in {s['responded']} of {s['events']} "
            f"({s['share']:.0%}){delay}"
        )
        if kind in humans:
            h = humans[kind]
            line += f"; humans {h['share_mean']:.0%} ± {h['share_sd']:.0%} (n={h['participants']})"
        if "attention_share" in s:
            line += (
                f"; the model attended to it in {s['attention_responded']} of {s['events']} "
                f"({s['attention_share']:.0%})"
            )
        print(line)
    _print_gaze(metrics)
    result = {
        "source": source,
        "scenario": state.scenario.name,
        "tolerance_deg": tol_deg,
        "aim": aim,
        "summary": summary,
        "humans": humans,
        **metrics,
    }
    if out is not None:  # figures only (a DVC metrics file); every event with its delay beside it
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(out, result, indent=1)
        write_json(events_path(out), events, indent=1)
    return result


def _print_gaze(metrics: dict) -> None:
    fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    g, y, c = metrics["gaze_error_deg"], metrics["yaw_error_deg"], metrics["target_changes_per_min"]
    if g["class"] is not None or g["entity"] is not None:
        calm = metrics["gaze_error_settled_deg"]
        print(
            f"gaze error (head to the entity most people looked at, {g['steps']} steps): "
            f"aim class {fmt(g['class'])} deg, aim entity {fmt(g['entity'])} deg; settled ({calm['steps']} steps): "
            f"class {fmt(calm['class'])} deg, entity {fmt(calm['entity'])} deg"
        )
    if y["human_spread"] is not None:
        print(
            f"yaw error (head to the people's median head yaw): aim class {fmt(y['class'])} deg, "
            f"aim entity {fmt(y['entity'])} deg; the people's own spread {fmt(y['human_spread'])} deg"
        )
    print(f"target changes a minute on quiet stretches: robot {fmt(c['robot'])}, humans {fmt(c['humans'])}")


def events_path(out: Path) -> Path:
    return out.with_name(f"{out.stem}_events.json")
