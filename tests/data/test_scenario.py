"""Scenario files: the shipped scenarios are valid, and a bad file is refused with file, event and reason."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import yaml

from gazemimic.cli import main
from gazemimic.data.scenario import MAX_ENTITIES, MAX_FEATURES, MAX_STEPS, load_scenario
from gazemimic.errors import GazemimicError
from tests.conftest import refused_within_memory


def test_scenario1_matches_the_paper(repo):
    sc = load_scenario(repo / "data/scenarios/scenario1.yaml")
    persons = [e for e in sc.entities if e.kind == "person"]
    assert len(persons) == 3
    assert sc.duration_s == pytest.approx(240.0)
    assert sc.n_steps == 2400
    assert len(sc.features) == 24  # the paper's column count
    assert sum(f.entity in {p.id for p in persons} for f in sc.features) == 18  # 6 per character
    assert all(-90 <= p.azimuth_deg <= 90 for p in persons)
    # 48 segments of 5 s: every segment has a human stimulus starting in it
    human_onsets = {int(ev.t // 5) for ev in sc.events if sc.entity(ev.entity).kind == "person"}
    assert human_onsets == set(range(48))
    # non-human stimuli mostly at the corners
    objects = [e for e in sc.entities if e.kind == "object"]
    assert sum(abs(o.azimuth_deg) >= 50 for o in objects) >= len(objects) - 1


def test_scenario2_matches_the_paper(repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    persons = [e for e in sc.entities if e.kind == "person"]
    assert len(persons) == 4
    assert sc.duration_s == pytest.approx(120.0)
    assert len(sc.features) == 24  # the paper's column count
    assert sum(f.entity in {p.id for p in persons} for f in sc.features) == 16  # 4 per person
    stimuli = {ev.stimulus for ev in sc.events}
    assert {
        "enter",
        "exit",
        "walk",
        "converse",
        "wave",
        "point",
        "fall",
        "static",
        "news",
        "open",
        "close",
        "knock",
        "alert",
        "ring",
    } <= stimuli


def _write_bad(tmp_path: Path, repo: Path, mutate) -> Path:
    doc = yaml.safe_load((repo / "data/scenarios/scenario2.yaml").read_text())
    mutate(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (
            lambda d: d["events"].append({"t": 3.0, "entity": "ghost", "stimulus": "speak"}),
            ["events[", "ghost", "unknown entity"],
        ),
        (
            lambda d: d["events"].append({"t": 119.0, "entity": "w1", "stimulus": "speak", "duration_s": 5}),
            ["events[", "beyond", "duration_s"],
        ),
        (lambda d: d.update(entities=[], events=[]), ["entities: List should have at least 1 item"]),
        (lambda d: d.update(features=[]), ["features: List should have at least 1 item"]),
        (
            lambda d: d["entities"].extend(
                {"id": f"x{i}", "kind": "person", "azimuth_deg": 0.0, "distance_m": 2.0} for i in range(MAX_ENTITIES)
            ),
            [f"entities: List should have at most {MAX_ENTITIES} items"],
        ),
        (
            lambda d: d["features"].extend(
                {"name": f"c{i}", "entity": "w1", "kind": "talking"} for i in range(MAX_FEATURES)
            ),
            [f"features: List should have at most {MAX_FEATURES} items"],
        ),
        (lambda d: d["entities"].append(dict(d["entities"][0])), ["entities[", "duplicate entity id 'w1'"]),
        (
            lambda d: d["features"].append({"name": "ghost_talking", "entity": "ghost", "kind": "talking"}),
            ["features[24] (ghost_talking)", "unknown entity 'ghost'"],
        ),
        (
            lambda d: d["features"].append({"name": "w1_sings", "entity": "w1", "kind": "singing"}),
            ["features.24.kind", "'present'"],
        ),
        (
            lambda d: d["features"].append({"name": "door_talking", "entity": "door", "kind": "talking"}),
            ["features[24] (door_talking)", "applies to persons"],
        ),
        (
            lambda d: d["events"].append({"t": 3.0, "entity": "door", "stimulus": "explode"}),
            ["events[", "no stimulus 'explode'"],
        ),
        (
            lambda d: d["events"].append({"t": 3.0, "entity": "w1", "stimulus": "point", "target": "moon"}),
            ["unknown target entity 'moon'"],
        ),
        (
            lambda d: d["events"].append(
                {"t": 60.0, "entity": "w1", "stimulus": "converse", "with": ["m1"], "turn_s": 0.01}
            ),
            ["events[", "turn_s 0.01", "shorter than one step"],
        ),
    ],
    ids=[
        "unknown-entity",
        "beyond-duration",
        "no-entities",
        "no-features",
        "too-many-entities",
        "too-many-features",
        "duplicate-id",
        "feature-of-a-missing-entity",
        "unknown-feature-kind",
        "person-feature-on-an-object",
        "unknown-stimulus",
        "unknown-point-target",
        "turn-under-a-step",
    ],
)
def test_bad_scenario_is_refused_with_file_event_and_reason(tmp_path, repo, mutate, expected):
    path = _write_bad(tmp_path, repo, mutate)
    with pytest.raises(GazemimicError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message
    for part in expected:
        assert part in message


def test_cli_refuses_a_bad_scenario_in_one_line(tmp_path, repo, capsys):
    path = _write_bad(tmp_path, repo, lambda d: d["events"].append({"t": 3.0, "entity": "ghost", "stimulus": "speak"}))
    rc = main(["--params", str(repo / "params.yaml"), "scene", str(path), "--out", str(tmp_path / "s.parquet")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "bad.yaml" in err and "ghost" in err
    assert not (tmp_path / "s.parquet").exists()


def test_not_yaml_names_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nentities: [\n")
    with pytest.raises(GazemimicError, match=r"broken\.yaml:\d+: not valid YAML"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"step_s": 1e-7}, ["step_s", "greater than or equal to 0.001"]),
        ({"duration_s": 1e9}, ["duration_s 1e+09", "step_s 0.1", "1e+10 steps", f"{MAX_STEPS:,}"]),
        ({"duration_s": 200_000.0}, ["2e+06 steps"]),
    ],
    ids=["step-too-fine", "duration-too-long", "just-over-the-limit"],
)
def test_step_count_is_limited_at_load_in_one_line(tmp_path, repo, capsys, changes, expected):
    """#12 case 11: 1e-7 s steps grew to 11.9 GB, 1e9 s ended in ArrayMemoryError; now one line, before any array."""
    path = _write_bad(tmp_path, repo, lambda d: d.update(changes))
    error, peak = refused_within_memory(lambda: load_scenario(path))
    # refused before any (entities x steps) array: what was allocated is the file's own parse (#28 §2: memory,
    # not time, is what shows it)
    assert peak < 20e6, f"{peak / 1e6:.0f} MB allocated before the refusal"
    message = str(error)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for part in expected:
        assert part in message
    rc = main(["--params", str(repo / "params.yaml"), "scene", str(path), "--out", str(tmp_path / "s.parquet")])
    err_out = capsys.readouterr().err.strip()
    assert rc == 2 and len(err_out.splitlines()) == 1 and "Traceback" not in err_out
    assert not (tmp_path / "s.parquet").exists()


def _set_first(key: str, value, section: str):
    def mutate(doc):
        doc[section][0][key] = value

    return mutate


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (_set_first("azimuth_deg", True, "entities"), "entities.0.azimuth_deg"),
        (_set_first("distance_m", True, "entities"), "entities.0.distance_m"),
        (_set_first("present", 1, "entities"), "entities.0.present"),
        (_set_first("t", True, "events"), "events.0.t"),
        (_set_first("duration_s", "6", "events"), "events.0.duration_s"),
        (_set_first("turn_s", True, "events"), "events.0.turn_s"),
        (_set_first("t", float("inf"), "events"), "events.0.t"),
        (_set_first("duration_s", float("nan"), "events"), "events.0.duration_s"),
        (lambda d: d["events"][3].update(to_deg=True), "events.3.to_deg"),
        (lambda d: d.update(step_s=True), "step_s"),
        (lambda d: d.update(near_m=float("inf")), "near_m"),
        (lambda d: d["class_edges_deg"].__setitem__(2, float("nan")), "class_edges_deg.2"),
        (lambda d: d["class_edges_deg"].__setitem__(0, True), "class_edges_deg.0"),
    ],
    ids=[
        "azimuth-true",
        "distance-true",
        "present-1",
        "t-true",
        "duration-string",
        "turn-true",
        "t-inf",
        "duration-nan",
        "to-deg-true",
        "step-true",
        "near-inf",
        "edge-nan",
        "edge-true",
    ],
)
def test_numbers_are_numbers(tmp_path, repo, mutate, field):
    """#12 case 12: `azimuth_deg: true` was read as 1 deg; a boolean, a string or a non-finite number is refused."""
    path = _write_bad(tmp_path, repo, mutate)
    with pytest.raises(GazemimicError, match=rf"^{path}: {field.replace('.', '[.]')}: "):
        load_scenario(path)


@pytest.mark.parametrize(
    ("edges", "why"),
    [
        ([-90, 0], "at least 3 angles"),
        ([-90, 0, 0, 90], "increase strictly"),
        ([90, 0, -90], "increase strictly"),
        ([-200, 0, 90], r"\[-180, 180\]"),
    ],
    ids=["two", "repeated", "decreasing", "beyond-180"],
)
def test_class_edges_are_increasing_angles(tmp_path, repo, edges, why):
    """A room's gaze classes are a scenario file's `class_edges_deg`: one line naming the file and the field."""
    path = _write_bad(tmp_path, repo, lambda d: d.update(class_edges_deg=edges))
    with pytest.raises(GazemimicError, match=rf"^{path}: class_edges_deg: .*{why}"):
        load_scenario(path)


def test_integers_stand_for_floats(tmp_path, repo):
    path = _write_bad(tmp_path, repo, _set_first("azimuth_deg", -30, "entities"))
    assert load_scenario(path).entities[0].azimuth_deg == -30.0


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_shipped_scenarios_warn_nothing(repo, caplog, name):
    with caplog.at_level(logging.WARNING):
        load_scenario(repo / f"data/scenarios/{name}.yaml")
    assert caplog.records == []


@pytest.mark.parametrize(
    ("event", "expected"),
    [
        ({"t": 60.03, "entity": "door", "stimulus": "open", "duration_s": 0.04}, ["duration_s 0.04", "never on"]),
        (
            {"t": 7.5, "entity": "door", "stimulus": "close", "duration_s": 1.0},
            ["shows 'close' while events[2] shows 'open'"],
        ),
        (
            {"t": 2.0, "entity": "w2", "stimulus": "speak", "duration_s": 2.0},
            ["person 'w2' is absent for 20 of its 20 steps"],
        ),
        (
            {"t": 0.5, "entity": "w1", "stimulus": "converse", "duration_s": 4.0, "with": ["m2"], "turn_s": 2.0},
            ["person 'm2' is absent"],
        ),
    ],
    ids=[
        "event-between-two-steps",
        "door-opens-and-closes-at-once",
        "speech-of-an-absent-person",
        "conversation-with-an-absent-person",
    ],
)
def test_suspicious_event_is_a_warning_naming_the_event(tmp_path, repo, caplog, event, expected):
    """#12 case 12: valid but lost on the step grid, so it loads, with one WARNING naming file and events[i]."""
    path = _write_bad(tmp_path, repo, lambda d: d["events"].append(event))
    n = len(yaml.safe_load(path.read_text())["events"]) - 1
    with caplog.at_level(logging.WARNING, logger="gazemimic.scenario"):
        load_scenario(path)
    assert [r.levelno for r in caplog.records] == [logging.WARNING]
    message = caplog.records[0].getMessage()
    assert message.startswith(f"{path}: events[{n}] (t={event['t']:g} s, entity '{event['entity']}'")
    for part in expected:
        assert part in message
