"""Aim (issue #26 §2): with the pointer the head goes to the attended entity's live direction, not to the
centre of the class's bin; the class stays the guard, and `aim: class` (or a model without attention) gives
the bin's centre as before."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gazemimic.config import RuntimeParams
from gazemimic.runtime.app import RobotOptions, build_loop, run_loop, run_robot
from gazemimic.runtime.card import verified_card

WALKER = Path(__file__).resolve().parents[1] / "fixtures/rooms/walker.yaml"
EDGES = [-90.0, -50.0, -10.0, 30.0, 70.0, 90.0]  # walker.yaml's: 40-deg classes
CENTRES = [-70.0, -30.0, 10.0, 50.0, 80.0]


@pytest.fixture(scope="module")
def walker_pointer(tmp_path_factory) -> Path:
    """An untrained pointer of the walker's room whose attention goes to the person ("ahead" pushed down)."""
    import pointer_model as pm

    return pm.build(tmp_path_factory.mktemp("walker"), WALKER, edges=EDGES, ahead_bias=-20.0)


def _replay(model: Path, tmp_path: Path, aim: str) -> list[dict]:
    log_path = tmp_path / f"{aim}.jsonl"
    run_loop(build_loop(model, f"replay:{WALKER}", "sim", RuntimeParams(aim=aim), log_path=log_path), paced=False)
    return [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines()]


def test_the_head_follows_a_walking_person_not_her_class(walker_pointer, tmp_path):
    recs = _replay(walker_pointer, tmp_path, "entity")
    decided = [r for r in recs if r["state"] == "model"]
    assert len(decided) > 100 and {r["attended"] for r in decided} == {"guest"}
    assert {r["aim"] for r in decided} == {"entity"}
    for r in decided:  # the target is where she is this step (azimuth column = deg / 90), whatever the class
        assert r["target_deg"] == pytest.approx(r["features"][1] * 90.0, abs=0.01)  # the log keeps 4 decimals
    walking = [r for r in decided if 4.0 < r["t"] < 12.0]
    targets = [r["target_deg"] for r in walking]
    assert len(set(targets)) > 60 and all(b > a for a, b in zip(targets, targets[1:]))  # continuous, not in steps
    for r in walking[10:]:  # the smoothed head is never a class step behind her: within the deadband + speed lag
        assert abs(r["yaw_deg"] - r["target_deg"]) < 5.0
    assert abs(decided[-1]["yaw_deg"] - 40.0) <= RuntimeParams().deadband_deg + 1e-6


def test_aim_class_and_a_model_without_attention_go_to_the_bins_centre(walker_pointer, salience_model, tmp_path):
    decided = [r for r in _replay(walker_pointer, tmp_path, "class") if r["state"] == "model"]
    assert {r["aim"] for r in decided} == {"class"} and {r["attended"] for r in decided} == {"guest"}
    assert all(r["target_deg"] == CENTRES[r["class"]] for r in decided)
    assert len({r["target_deg"] for r in decided}) <= 3
    # the paper's networks have no attention: `aim: entity` (the default) aims by class for them
    log_path = tmp_path / "salience.jsonl"
    run_loop(build_loop(salience_model, "replay:", "sim", RuntimeParams(), duration_s=5.0, log_path=log_path), False)
    recs = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines()]
    centres = verified_card(salience_model).class_centres_deg
    decided = [r for r in recs if r["state"] == "model"]
    assert decided and all(r["aim"] == "class" and r["target_deg"] == centres[r["class"]] for r in decided)


def test_the_class_guards_the_entity(walker_pointer):
    """An attended entity more than aim_margin_deg outside the class's bin, an absent person and an unknown
    attention give the bin's centre."""
    decider = build_loop(walker_pointer, f"replay:{WALKER}", "sim", RuntimeParams(), duration_s=0.1).decider
    attention = np.array([0.9, 0.1])  # guest, ahead
    # this step's directions, from a feature row of the walker's columns
    at = lambda deg, present=1.0: decider.directions(np.array([present, deg / 90.0, 1.0, 0.0]))  # noqa: E731
    assert decider.aim(3, attention, at(60.0), 20.0) == (pytest.approx(60.0), "guest", pytest.approx(0.9), "entity")
    assert decider.aim(2, attention, at(45.0), 20.0)[::3] == (pytest.approx(45.0), "entity")  # 15 deg out: trusted
    assert decider.aim(1, attention, at(60.0), 20.0)[::3] == (-30.0, "class")  # 70 deg out of (-50, -10)
    assert decider.aim(2, attention, at(45.0), 10.0)[::3] == (10.0, "class")
    assert decider.aim(3, attention, at(60.0, present=0.0), 20.0)[::3] == (50.0, "class")
    assert decider.aim(3, np.array([np.nan, np.nan]), at(60.0), 20.0)[1:] == ("unknown", None, "class")
    assert decider.aim(2, np.array([0.1, 0.9]), at(60.0), 20.0)[:2] == (0.0, "ahead")  # ahead is 0 deg


def test_the_robot_command_takes_aim_class(walker_pointer, tmp_path):
    log_path = tmp_path / "run.jsonl"
    options = RobotOptions(walker_pointer, f"replay:{WALKER}", "sim", aim="class", speed=1000.0, log_path=log_path)
    assert run_robot(options) == 0
    decided = [r for r in map(json.loads, log_path.read_text(encoding="utf-8").splitlines()) if r["state"] == "model"]
    assert decided and all(r["aim"] == "class" and r["target_deg"] in CENTRES for r in decided)


def test_the_head_tilts_to_the_attended_person_s_height_where_perception_knows_it(
    walker_pointer, tmp_path, monkeypatch
):
    """#26 §2 pitch: a source that knows heights (here the replay given one: the guest's head 10 deg up,
    then 40 deg down), a robot with a tilt joint (the sim NAO): the head tilts to her, within max_pitch_deg,
    + = up in the log and HeadPitch + = down on the robot; `aim: class`, or a source without heights (the
    plain replay), never tilts."""
    from gazemimic.runtime.perception import ReplaySource

    def elevation(self, entity):
        return (10.0 if self.t < 8.0 else -40.0) if entity == "guest" else None

    real_poll = ReplaySource.poll

    def poll(self, t):
        self.t = t
        real_poll(self, t)

    monkeypatch.setattr(ReplaySource, "poll", poll)
    monkeypatch.setattr(ReplaySource, "elevation_deg", elevation, raising=False)
    log_path = tmp_path / "tilt.jsonl"
    loop = build_loop(walker_pointer, f"replay:{WALKER}", "sim", RuntimeParams(max_pitch_deg=25.0), log_path=log_path)
    run_loop(loop, paced=False)
    recs = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines()]
    decided = [r for r in recs if r["state"] == "model" and r["attended"] == "guest"]
    assert decided and all("pitch_deg" in r for r in recs)
    up = [r for r in decided if 5.0 < r["t"] < 8.0]
    down = [r for r in decided if r["t"] > 11.0]
    assert up and all(r["pitch_target_deg"] == 10.0 for r in up) and up[-1]["pitch_deg"] == pytest.approx(10.0, abs=2.5)
    assert down and all(r["pitch_target_deg"] == -40.0 for r in down)
    assert min(r["pitch_deg"] for r in recs) == pytest.approx(-25.0), "within max_pitch_deg"
    speeds = [abs(b["pitch_deg"] - a["pitch_deg"]) / 0.1 for a, b in zip(recs, recs[1:])]
    assert max(speeds) <= RuntimeParams().max_speed_deg_s + 1e-6, "the tilt is rate limited as the pan is"
    pitches = dict(loop.robot.pitches)
    assert pitches[up[-1]["t"]] == pytest.approx(-np.radians(up[-1]["pitch_deg"]), abs=1e-6), "HeadPitch + = down"
    for aim, spec in (("class", f"replay:{WALKER}"),):
        log_path = tmp_path / f"{aim}.jsonl"
        run_loop(build_loop(walker_pointer, spec, "sim", RuntimeParams(aim=aim), log_path=log_path), paced=False)
        assert not any("pitch_deg" in json.loads(line) for line in log_path.read_text().splitlines())
    monkeypatch.delattr(ReplaySource, "elevation_deg")
    assert not any("pitch_deg" in r for r in _replay(walker_pointer, tmp_path, "entity")), "no heights: level"
