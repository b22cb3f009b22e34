"""Scenario files: the shipped scenarios are valid, and a bad file is refused with file, event and reason."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gazemimic.cli import main
from gazemimic.data.scenario import N_FEATURES, load_scenario
from gazemimic.errors import GazemimicError


def test_scenario1_matches_the_paper(repo):
    sc = load_scenario(repo / "data/scenarios/scenario1.yaml")
    persons = [e for e in sc.entities if e.kind == "person"]
    assert len(persons) == 3
    assert sc.duration_s == pytest.approx(240.0)
    assert sc.n_steps == 2400
    assert len(sc.features) == N_FEATURES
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
    assert len(sc.features) == N_FEATURES
    assert sum(f.entity in {p.id for p in persons} for f in sc.features) == 16  # 4 per person
    stimuli = {ev.stimulus for ev in sc.events}
    assert {"enter", "exit", "walk", "converse", "wave", "point", "fall", "static", "news", "open", "close", "knock",
            "alert", "ring"} <= stimuli


def _write_bad(tmp_path: Path, repo: Path, mutate) -> Path:
    doc = yaml.safe_load((repo / "data/scenarios/scenario2.yaml").read_text())
    mutate(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["events"].append({"t": 3.0, "entity": "ghost", "stimulus": "speak"}), ["events[", "ghost", "unknown entity"]),
        (lambda d: d["events"].append({"t": 119.0, "entity": "w1", "stimulus": "speak", "duration_s": 5}), ["events[", "beyond", "duration_s"]),
        (lambda d: d["features"].pop(), ["features", "23 feature columns", "24"]),
        (lambda d: d["events"].append({"t": 3.0, "entity": "door", "stimulus": "explode"}), ["events[", "no stimulus 'explode'"]),
        (lambda d: d["events"].append({"t": 3.0, "entity": "w1", "stimulus": "point", "target": "moon"}), ["unknown target entity 'moon'"]),
    ],
    ids=["unknown-entity", "beyond-duration", "feature-count", "unknown-stimulus", "unknown-point-target"],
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
