"""The simulated study: deterministic, Quest-2-like logs, and participants that behave like people."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state
from gazemimic.data.simulate import DAMAGE_KINDS, draw_traits, run_simulate, salience, simulate_participant


@pytest.fixture(scope="module")
def twin_studies(tmp_path_factory, repo):
    root = tmp_path_factory.mktemp("twins")
    scenario = repo / "data/scenarios/scenario2.yaml"
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        run_simulate(scenario, root / name, participants=9, seed=seed)
    return root


def test_same_seed_same_bytes(twin_studies):
    a, b = twin_studies / "a", twin_studies / "b"
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert len([n for n in names if n.endswith(".csv")]) == 9
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_other_seed_other_study(twin_studies):
    assert (twin_studies / "a/P01.csv").read_bytes() != (twin_studies / "c/P01.csv").read_bytes()


def test_participant_does_not_depend_on_study_size(tmp_path, repo):
    scenario = repo / "data/scenarios/scenario2.yaml"
    run_simulate(scenario, tmp_path / "small", participants=3, seed=7, damaged_files=False)
    run_simulate(scenario, tmp_path / "big", participants=5, seed=7, damaged_files=False)
    assert (tmp_path / "small/P02.csv").read_bytes() == (tmp_path / "big/P02.csv").read_bytes()


def test_logs_look_like_a_quest2(twin_studies):
    study = json.loads((twin_studies / "a/study.json").read_text())
    assert sorted(study["damaged"].values()) == sorted(DAMAGE_KINDS)
    damaged = set(study["damaged"])
    for i in range(1, 10):
        pid = f"P{i:02d}"
        meta = json.loads((twin_studies / f"a/{pid}.json").read_text())
        assert meta["headset"] == "Quest 2" and 19 <= meta["age"] <= 23 and meta["sex"] in {"female", "male"}
        if pid in damaged:
            continue
        log = pd.read_csv(twin_studies / f"a/{pid}.csv")
        assert list(log.columns) == ["time_s", "yaw_deg", "pitch_deg", "roll_deg", "tracked"]
        assert log["yaw_deg"].between(0, 360, inclusive="left").all()
        dt = np.diff(log["time_s"].to_numpy())
        assert 1 / np.median(dt) == pytest.approx(meta["refresh_rate_hz"], rel=0.03)
        assert dt.std() > 0  # timing jitter
        assert log["time_s"].iloc[0] > 1.0  # Unity's Time.time: the app ran before the scenario
        # looking left wraps through 360 in Unity's euler angles
        assert (log["yaw_deg"] > 270).any() or (log["yaw_deg"] < 90).any()


def test_damaged_files_are_damaged_as_announced(twin_studies):
    study = json.loads((twin_studies / "a/study.json").read_text())
    by_kind = {kind: pid for pid, kind in study["damaged"].items()}
    truncated = (twin_studies / f"a/{by_kind['truncated_last_line']}.csv").read_bytes()
    assert not truncated.endswith(b"\n")
    assert truncated.rsplit(b"\n", 1)[1].count(b",") < 4
    header = (twin_studies / f"a/{by_kind['missing_yaw_column']}.csv").read_text().splitlines()[0]
    assert "yaw_deg" not in header.split(",")
    dup = pd.read_csv(twin_studies / f"a/{by_kind['duplicated_timestamps']}.csv")
    assert dup["time_s"].duplicated().sum() >= 20
    lost = pd.read_csv(twin_studies / f"a/{by_kind['lost_tracking']}.csv")
    assert (lost["tracked"] == 0).sum() > 100


@pytest.fixture(scope="module")
def scenario2_people(repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    state = scene_state(sc)
    sal = salience(state)
    out = []
    for i in range(24):
        rng = np.random.default_rng([11, i])
        tr = draw_traits(rng, i)
        target, yaw, _ = simulate_participant(state, sal, tr, rng)
        out.append((tr, target, yaw))
    return state, out


def test_attention_follows_a_pointing_gesture(scenario2_people):
    state, people = scenario2_people
    screen = state.index("screen")
    # w1 points at the screen from 18.0 s; by 19.5 s most people look at the screen
    share = np.mean([target[195] == screen for _, target, _ in people])
    assert share > 0.5


def test_head_turns_after_a_latency_and_undershoots(scenario2_people):
    state, people = scenario2_people
    door = state.index("door")
    door_deg = state.azimuth_deg[door, 0]
    # the knock at 6.0 s (step 60): attention turns to the door only after a personal latency of
    # 150-500 ms, and heads that went to the door stop short of it (the eyes cover the rest)
    delays = []
    for tr, target, _ in people:
        hits = np.flatnonzero(target[60:70] == door)  # within 1 s, before the door opens
        if len(hits) and target[59] != door:
            delays.append(hits[0] * 0.1)
            assert hits[0] * 0.1 >= tr.latency_s - 0.051
    assert len(delays) >= len(people) // 3
    assert 0.15 <= np.median(delays) <= 0.6
    reached = [
        yaw[t]
        for _, target, yaw in people
        for t in range(60, 120)
        if target[t] == door and target[t - 8 : t].min() == door
    ]
    assert reached, "someone must look at the door after the knock"
    assert np.median(reached) < door_deg - 3.0


def test_boredom_grows_over_the_session(repo):
    sc = load_scenario(repo / "data/scenarios/scenario1.yaml")
    state = scene_state(sc)
    sal = salience(state)
    first, last = [], []
    for i in range(30):
        rng = np.random.default_rng([5, i])
        tr = draw_traits(rng, i)
        target, _, _ = simulate_participant(state, sal, tr, rng)
        third = len(target) // 3
        first.append(np.mean(target[:third] == -1))
        last.append(np.mean(target[-third:] == -1))
    assert np.mean(last) > np.mean(first)


def test_simulate_out_a_file_is_one_line_and_the_file_stays(repo, tmp_path, capsys):
    """#27 case 18: `simulate --out FILE` ended in a FileExistsError traceback."""
    from gazemimic.cli import main

    target = tmp_path / "notes.txt"
    target.write_text("mine")
    scenario = repo / "data/scenarios/scenario2.yaml"
    rc = main(["simulate", "--scenario", str(scenario), "--participants", "1", "--out", str(target)])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"gazemimic simulate: error: {target}: is a file, not a folder: give an output folder\n"
    assert target.read_text() == "mine"
