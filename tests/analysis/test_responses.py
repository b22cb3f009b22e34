"""`gazemimic responses`: how often, and how soon, a robot run turned toward door openings and speakers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gazemimic.analysis.responses import read_run_log, response_events, run_responses, share
from gazemimic.cli import main
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state
from gazemimic.errors import GazemimicError

SCENARIO2 = Path(__file__).resolve().parents[2] / "data" / "scenarios" / "scenario2.yaml"


@pytest.fixture(scope="module")
def state():
    return scene_state(load_scenario(SCENARIO2))


def _write(path: Path, yaws: list[float]) -> Path:
    path.write_text(
        "".join(json.dumps({"step": k, "yaw_deg": y, "state": "model"}) + "\n" for k, y in enumerate(yaws)),
        encoding="utf-8",
    )
    return path


def test_a_head_that_looks_at_the_door_a_second_late_answers_every_opening(state):
    door = state.index("door")
    openings = [ev.t for ev in state.scenario.events if ev.entity == "door" and ev.stimulus == "open"]
    yaws = [0.0] * state.n_steps
    for t in openings:
        k = int(round((t + 1.0) / state.scenario.step_s))
        for kk in range(k, min(k + 5, state.n_steps)):
            yaws[kk] = float(state.azimuth_deg[door, kk])
    events = response_events([{"step": k, "yaw_deg": y} for k, y in enumerate(yaws)], state)
    assert len(events["door_open"]) == len(openings) > 0
    assert share(events["door_open"]) == 1.0
    assert all(e["delay_s"] == pytest.approx(1.0) for e in events["door_open"])


def test_a_head_that_never_moves_answers_no_door_opening(state):
    events = response_events([{"step": k, "yaw_deg": 0.0} for k in range(state.n_steps)], state)
    # the door is at 72 deg, far outside the 25-deg tolerance of a head held ahead
    assert share(events["door_open"]) == 0.0


def test_late_turns_do_not_count(state):
    door = state.index("door")
    t = next(ev.t for ev in state.scenario.events if ev.entity == "door" and ev.stimulus == "open")
    yaws = [0.0] * state.n_steps
    k = int(round((t + 2.0) / state.scenario.step_s))
    yaws[k] = float(state.azimuth_deg[door, k])
    events = response_events([{"step": kk, "yaw_deg": y} for kk, y in enumerate(yaws)], state)
    assert events["door_open"][0]["delay_s"] is None
    assert response_events([{"step": kk, "yaw_deg": y} for kk, y in enumerate(yaws)], state, within_s=2.5)["door_open"][
        0
    ]["delay_s"] == pytest.approx(2.0)


def test_cli_prints_shares_and_writes_the_events(state, tmp_path, capsys):
    log = _write(tmp_path / "run.jsonl", [0.0] * state.n_steps)
    out = tmp_path / "shares.json"
    assert main(["responses", "--log", str(log), "--scenario", str(SCENARIO2), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "door_open: turned toward it within 1.5 s in 0 of 5 (0%)" in printed
    saved = json.loads(out.read_text())
    assert saved["summary"]["door_open"] == {
        "events": 5,
        "responded": 0,
        "share": 0.0,
        "median_delay_s": None,
        "within_s": 1.5,
    }
    events = json.loads((tmp_path / "shares_events.json").read_text())
    assert len(events["speech_onset"]) == saved["summary"]["speech_onset"]["events"] > 0


def test_a_bad_log_line_is_one_line_naming_file_and_line(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    log.write_text('{"step": 0, "yaw_deg": 0.0}\n{"step": 1}\n', encoding="utf-8")
    with pytest.raises(GazemimicError, match=r"run.jsonl: line 2: field 'yaw_deg' missing"):
        read_run_log(log)
    assert main(["responses", "--log", str(log), "--scenario", str(SCENARIO2)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 2" in err[0] and "Traceback" not in err[0]


def test_a_short_log_counts_later_events_as_missed(state, tmp_path):
    log = _write(tmp_path / "run.jsonl", [0.0] * 50)
    summary = run_responses(SCENARIO2, log_path=log)["summary"]
    assert summary["door_open"]["responded"] == 0 and summary["door_open"]["events"] == 5


def test_human_participants_are_scored_one_by_one(state, tmp_path):
    pd = pytest.importorskip("pandas")
    door = state.index("door")
    n = state.n_steps
    rows = []
    for pid, yaw in (("P01", state.azimuth_deg[door]), ("P02", np.zeros(n)), ("P03", state.azimuth_deg[door])):
        rows += [{"participant": pid, "step": k, "yaw_deg": float(yaw[k])} for k in range(n)]
    rows.append({"participant": "P02", "step": n - 1, "yaw_deg": float("nan")})  # a missing step is skipped
    frames = tmp_path / "frames.parquet"
    pd.DataFrame(rows).to_parquet(frames)
    log = _write(tmp_path / "run.jsonl", [0.0] * n)
    result = run_responses(SCENARIO2, log_path=log, frames=frames)
    assert result["humans"]["door_open"] == {
        "participants": 3,
        "share_mean": pytest.approx(2 / 3, abs=1e-4),
        "share_sd": pytest.approx(float(np.std([1, 0, 1], ddof=1)), abs=1e-4),
    }


def test_log_or_model_not_both(tmp_path):
    with pytest.raises(GazemimicError, match="either --log"):
        run_responses(SCENARIO2)


def test_a_log_with_attention_says_when_the_model_attended_to_the_stimulus(state):
    door = state.index("door")
    t = next(ev.t for ev in state.scenario.events if ev.entity == "door" and ev.stimulus == "open")
    k0 = int(round(t / state.scenario.step_s))
    records = []
    for k in range(state.n_steps):
        attended = "door" if k0 + 5 <= k < k0 + 30 else ("unknown" if k == k0 + 2 else "w1")
        records.append(
            {"step": k, "yaw_deg": float(state.azimuth_deg[door, k]) if k >= k0 + 8 else 0.0, "attended": attended}
        )
    first = response_events(records, state)["door_open"][0]
    assert first["delay_s"] == pytest.approx(0.8)
    assert first["attention_delay_s"] == pytest.approx(0.5)
    assert first["attended"] == "door"  # 11 of the 16 steps within 1.5 s
    # records without the field (the paper's models, the humans) give the rows as before
    plain = response_events([{"step": r["step"], "yaw_deg": r["yaw_deg"]} for r in records], state)
    assert set(plain["door_open"][0]) == {"t", "delay_s"}
    assert set(plain["speech_onset"][0]) == {"t", "entity", "delay_s"}


def test_read_run_log_keeps_the_attended_entity(tmp_path):
    log = tmp_path / "run.jsonl"
    log.write_text(
        '{"step": 0, "yaw_deg": 0.0, "attended": null}\n{"step": 1, "yaw_deg": 1.0, "attended": "door"}\n'
        '{"step": 2, "yaw_deg": 2.0}\n',
        encoding="utf-8",
    )
    assert read_run_log(log) == [
        {"step": 0, "yaw_deg": 0.0, "attended": None},
        {"step": 1, "yaw_deg": 1.0, "attended": "door"},
        {"step": 2, "yaw_deg": 2.0},
    ]


def test_responses_of_a_pointer_replayed_offline(pointer_model, tmp_path, capsys):
    from gazemimic.runtime.card import verified_card

    names = set(verified_card(pointer_model).attention_names)
    out = tmp_path / "shares.json"
    assert main(["responses", "--model", str(pointer_model), "--scenario", str(SCENARIO2), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "door_open: turned toward it within 1.5 s in" in printed and "the model attended to it in" in printed
    summary = json.loads(out.read_text())["summary"]
    for kind in ("door_open", "speech_onset"):
        s = summary[kind]
        assert s["events"] > 0 and 0 <= s["attention_responded"] <= s["events"]
        assert s["attention_share"] == pytest.approx(s["attention_responded"] / s["events"], abs=1e-4)
    events = json.loads((tmp_path / "shares_events.json").read_text())
    assert len(events["door_open"]) == 5
    for row in events["door_open"] + events["speech_onset"]:
        assert {"delay_s", "attention_delay_s", "attended"} <= set(row)
        assert row["attended"] is None or row["attended"] in names


def test_aim_entity_points_the_head_at_whom_people_look_at(tmp_path):
    """#26 §2 over a replay: everybody looks at the walking guest, whose head turns 70% of the way (as
    people's do): the pointer's head aimed at her (aim entity) has a smaller gaze error than the class
    centres; both runs, both metrics in the JSON."""
    pd = pytest.importorskip("pandas")
    import pointer_model

    walker = Path(__file__).resolve().parents[1] / "fixtures/rooms/walker.yaml"
    model = pointer_model.build(tmp_path / "m", walker, edges=[-90.0, -50.0, -10.0, 30.0, 70.0, 90.0], ahead_bias=-20.0)
    state = scene_state(load_scenario(walker))
    n, az = state.n_steps, state.azimuth_deg[0]
    truth, frames = tmp_path / "truth.parquet", tmp_path / "frames.parquet"
    pids = [f"P{i:02d}" for i in range(1, 6)]
    pd.DataFrame({"participant": np.repeat(pids, n), "step": np.tile(np.arange(n), 5), "target": "guest"}).to_parquet(
        truth
    )
    yaw = np.concatenate([0.7 * az + d for d in (-2.0, -1.0, 0.0, 1.0, 2.0)])
    pd.DataFrame({"participant": np.repeat(pids, n), "step": np.tile(np.arange(n), 5), "yaw_deg": yaw}).to_parquet(
        frames
    )
    out = tmp_path / "r.json"
    run_responses(walker, model=model, frames=frames, truth=truth, out=out)
    result = json.loads(out.read_text())
    assert result["aim"] == "entity"
    g, calm, y = result["gaze_error_deg"], result["gaze_error_settled_deg"], result["yaw_error_deg"]
    assert g["steps"] == calm["steps"] == sum(1 for k in range(n) if k >= 29)  # she is the target from step 0
    assert g["entity"] < 3.0 < 8.0 < g["class"]
    # her 40-deg classes are further from the people's heads (0.7 of her azimuth) than she is
    assert 0 < y["entity"] < y["class"] and y["human_spread"] == pytest.approx(1.2)
    assert result["target_changes_per_min"]["humans"] == 0.0
    assert result["target_changes_per_min"]["robot"] == 0.0  # she is the one target throughout


def test_without_truth_the_gaze_error_is_null_not_made_up(pointer_model, tmp_path):
    result = run_responses(SCENARIO2, model=pointer_model)
    assert result["gaze_error_deg"] == {"class": None, "entity": None, "steps": 0}
    assert result["target_changes_per_min"]["humans"] is None
    assert result["yaw_error_deg"]["human_spread"] is None
