"""The race account of attention (`simulate.behaviour: race`, gazemimic.data.race) and the default it
must leave alone: deterministic, latency that emerges from the race, one winner at a time, and a study
whose consensus ceiling and class shares are in the band issue #11 asks for."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from gazemimic.data import race
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state
from gazemimic.data.simulate import REST, _scenario_key, draw_traits, race_stream, run_simulate
from gazemimic.errors import GazemimicError

# sha256 over (name, bytes) of every file of a 9-participant scenario2 study at seed 7 (damaged files
# included), written by the simulator before the race account existed (commit fb98bb9, the CPU-independent
# one) in the locked environment (constraints.txt): the default behaviour's bytes must not move.
SALIENCE_STUDY_SHA256 = "4055721b1b98bf10349fd2d39bd303123fef0cf9cc1906f2b95d17d9e7ad3c0a"


def _study_sha256(folder) -> str:
    h = hashlib.sha256()
    for f in sorted(folder.iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def studies(tmp_path_factory, repo):
    root = tmp_path_factory.mktemp("race_studies")
    scenario = repo / "data/scenarios/scenario2.yaml"
    for name, seed, behaviour in (
        ("salience", 7, "salience"),
        ("race_a", 7, "race"),
        ("race_b", 7, "race"),
        ("race_c", 8, "race"),
    ):
        run_simulate(scenario, root / name, participants=9, seed=seed, behaviour=behaviour)
    return root


def test_the_default_behaviour_writes_the_same_bytes_as_before(studies):
    assert _study_sha256(studies / "salience") == SALIENCE_STUDY_SHA256
    assert "behaviour" not in json.loads((studies / "salience/study.json").read_text())


def test_race_same_seed_same_bytes_other_seed_other_study(studies):
    a, b = studies / "race_a", studies / "race_b"
    assert _study_sha256(a) == _study_sha256(b)
    assert (a / "P01.csv").read_bytes() != (studies / "race_c/P01.csv").read_bytes()
    assert (a / "P01.csv").read_bytes() != (studies / "salience/P01.csv").read_bytes()


def test_race_keeps_the_people_their_headsets_and_the_damage(studies):
    """Same participants (age, sex, refresh rate), same damaged files: only the attention differs."""
    sal, rac = studies / "salience", studies / "race_a"
    sal_study, race_study = (json.loads((d / "study.json").read_text()) for d in (sal, rac))
    assert race_study["behaviour"] == "race"
    assert race_study["damaged"] == sal_study["damaged"]
    for i in range(1, 10):
        assert (sal / f"P{i:02d}.json").read_text() == (rac / f"P{i:02d}.json").read_text()


def test_race_participant_does_not_depend_on_study_size(tmp_path, repo):
    scenario = repo / "data/scenarios/scenario2.yaml"
    run_simulate(scenario, tmp_path / "small", participants=2, seed=7, damaged_files=False, behaviour="race")
    run_simulate(scenario, tmp_path / "big", participants=4, seed=7, damaged_files=False, behaviour="race")
    assert (tmp_path / "small/P02.csv").read_bytes() == (tmp_path / "big/P02.csv").read_bytes()


def test_an_unknown_behaviour_is_one_clear_error(tmp_path, repo):
    with pytest.raises(GazemimicError, match="behaviour 'softmax': must be one of salience, race"):
        run_simulate(
            repo / "data/scenarios/scenario2.yaml", tmp_path / "x", participants=1, seed=7, behaviour="softmax"
        )
    assert not (tmp_path / "x").exists()


def test_lateral_inhibition_leaves_one_winner():
    """Two accumulators with the same evidence: with inhibition above the leak one wins and silences the
    other; without inhibition both settle at rho / leak."""
    gain, steps = 0.2, 400
    for seed in range(5):
        noise = np.random.default_rng(seed).standard_normal((steps, 2)) * 0.3 * np.sqrt(gain)
        rho = np.array([0.6, 0.6])
        x = np.zeros(2)
        for k in range(steps):
            race.lca_step(x, rho, 0.4, 0.9, gain, noise[k])
        assert x.max() > 0.8 and x.min() < 0.1 * x.max(), x
        free = np.zeros(2)
        for k in range(steps):
            race.lca_step(free, rho, 0.4, 0.0, gain, noise[k])
        assert free.min() > 0.5 * free.max(), free


@pytest.fixture(scope="module")
def scenario2_race(repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    state = scene_state(sc)
    ev = race.evidence(state)
    key = _scenario_key(sc.name)
    people = []
    for i in range(30):
        tr = draw_traits(np.random.default_rng([11, key, i]), i)
        own = race_stream(11, key, i)
        rt = race.draw_race_traits(own, tr)
        target, gaze = race.attend(state, ev, rt, own)
        people.append((rt, target, gaze))
    return state, people


def test_race_latency_emerges_from_the_race(scenario2_race):
    """The knock at 6.0 s (step 60): nobody's gaze lands on the door at the onset step; it lands after
    the race is won plus the participant's non-decision time, and the delay varies across participants
    (nothing draws a latency)."""
    state, people = scenario2_race
    door = state.index("door")
    delays, early = [], 0
    for rt, target, _ in people:
        if target[59] == door:
            continue
        hits = np.flatnonzero(target[60:80] == door)
        if not len(hits):
            continue
        delays.append(hits[0] * 0.1)
        # the last sub-step of step t is at t*0.1 + 0.08 s: the gaze cannot land before onset + non-decision
        early += hits[0] * 0.1 + 0.08 < rt.non_decision_s - 1e-9
    assert len(delays) >= 2 * len(people) // 3
    assert min(delays) > 0.0 and early == 0
    assert 0.15 <= np.median(delays) <= 0.8
    assert np.std(delays) > 0.1 and len(set(np.round(delays, 1))) >= 4


def test_race_attends_to_the_speaker_and_the_pointed_at(scenario2_race):
    state, people = scenario2_race
    targets = np.stack([t for _, t, _ in people])
    screen, w2 = state.index("screen"), state.index("w2")
    # w1 points at the screen from 18.0 s and the screen shows static: by 19.5 s most look at the screen
    assert np.mean(targets[:, 195] == screen) > 0.5
    # w2 enters, waves and speaks (11.0-14.0 s): the modal target there
    assert np.mean(targets[:, 120] == w2) > 0.5
    # gaze shifts happen at a human-like rate: a few per ten seconds, not every step, not never
    shifts = np.mean(np.sum(np.diff(targets, axis=1) != 0, axis=1)) / (targets.shape[1] * 0.1)
    assert 0.1 < shifts < 1.5
    assert 0.0 < np.mean(targets == REST) < 0.3


def test_race_traits_are_drawn_in_their_documented_ranges(scenario2_race):
    _, people = scenario2_race
    for rt, _, _ in people:
        assert 0.3 <= rt.leak <= 0.6 and 0.6 <= rt.inhibition <= 1.1 and rt.inhibition > rt.leak
        assert 0.10 <= rt.non_decision_s <= 0.25 and 0.25 <= rt.dwell_s <= 0.8
        assert rt.refresh_rate_hz in (72, 90, 120) and rt.rest_deg == rt.body.rest_deg  # the body's traits


@pytest.mark.slow
def test_race_study_ceiling_and_classes_are_in_the_band(tmp_path, repo, params):
    """The contract of #11: a race study of the default size has a consensus ceiling in 0.60-0.85 in both
    scenarios and no class under 2% or over 50% of the labelled steps (the frames stage's summary.json)."""
    from gazemimic.data.frames import run_frames
    from gazemimic.data.ingest import run_ingest

    for name in ("scenario1", "scenario2"):
        scenario = repo / "data" / "scenarios" / f"{name}.yaml"
        run_simulate(
            scenario, tmp_path / "raw" / name, participants=params.simulate.participants, seed=11, behaviour="race"
        )
        run_ingest(tmp_path / "raw" / name, tmp_path / "interim" / name, params.ingest.profile(), max_bad_fraction=0.25)
        summary = run_frames(
            scenario, tmp_path / "interim" / name / "samples.parquet", tmp_path / "processed" / name, params
        )
        counts = np.array(summary["class_counts"])
        shares = counts / counts.sum()
        assert 0.60 <= summary["consensus_ceiling"] <= 0.85, (name, summary["consensus_ceiling"])
        assert shares.min() >= 0.02 and shares.max() <= 0.50, (name, shares.round(3).tolist())


def test_the_cli_takes_the_behaviour_from_params_or_the_flag(tmp_path, repo, capsys):
    import yaml

    from gazemimic.cli import main

    scenario = str(repo / "data/scenarios/scenario2.yaml")
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    assert raw["simulate"]["behaviour"] == "salience"  # the default: every published score's simulator
    raw["simulate"]["behaviour"] = "race"
    (tmp_path / "race.yaml").write_text(yaml.safe_dump(raw))
    assert (
        main(
            [
                "--params",
                str(tmp_path / "race.yaml"),
                "simulate",
                "--scenario",
                scenario,
                "--participants",
                "1",
                "--out",
                str(tmp_path / "a"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "a/study.json").read_text())["behaviour"] == "race"
    assert (
        main(
            [
                "--params",
                str(tmp_path / "race.yaml"),
                "simulate",
                "--scenario",
                scenario,
                "--participants",
                "1",
                "--behaviour",
                "salience",
                "--out",
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    assert "behaviour" not in json.loads((tmp_path / "b/study.json").read_text())
    raw["simulate"]["behaviour"] = "softmax"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(raw))
    capsys.readouterr()
    assert (
        main(["--params", str(tmp_path / "bad.yaml"), "simulate", "--scenario", scenario, "--out", str(tmp_path / "c")])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "simulate.behaviour" in err and "'salience' or 'race'" in err


def test_the_behaviour_lists_agree():
    from typing import get_args

    from gazemimic.config import SimulateParams
    from gazemimic.data.simulate import BEHAVIOURS
    from gazemimic.stages.options import BEHAVIOUR_CHOICES

    assert BEHAVIOURS == BEHAVIOUR_CHOICES == get_args(SimulateParams.model_fields["behaviour"].annotation)
