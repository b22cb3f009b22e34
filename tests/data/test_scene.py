"""The scene-properties matrix: one row per 0.1 s step, 24 named features, on/off stimuli as 0/1."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from gazemimic.cli import main
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state

BINARY_KINDS = {"present", "near", "talking", "pointed_at", "moving", "stimulus"}


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_scene_matrix_schema_and_ranges(tmp_path, repo, name):
    out = tmp_path / "scene.parquet"
    assert (
        main(
            [
                "--params",
                str(repo / "params.yaml"),
                "scene",
                str(repo / f"data/scenarios/{name}.yaml"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    sc = load_scenario(repo / f"data/scenarios/{name}.yaml")
    df = pd.read_parquet(out)
    assert list(df.columns) == ["step", "time_s", *sc.feature_names]
    assert len(df) == sc.n_steps
    np.testing.assert_array_equal(df["step"], np.arange(sc.n_steps))
    np.testing.assert_allclose(df["time_s"], np.arange(sc.n_steps) * 0.1, atol=1e-9)
    for feat in sc.features:
        col = df[feat.name].to_numpy()
        if feat.kind in BINARY_KINDS:
            assert set(np.unique(col)) <= {0.0, 1.0}, feat.name
        elif feat.kind == "azimuth":
            assert col.min() >= -1 and col.max() <= 1
        elif feat.kind == "action":
            np.testing.assert_allclose(col * 6, np.round(col * 6), atol=1e-6)
        assert col.max() > 0, f"{feat.name} is never on: a dead column"


def _col(sc, matrix, name):
    return matrix[:, sc.feature_names.index(name)]


def test_speech_is_on_exactly_during_its_event(repo):
    sc = load_scenario(repo / "data/scenarios/scenario1.yaml")
    m = feature_matrix(scene_state(sc))
    first = sc.events[0]
    assert (first.entity, first.stimulus, first.t, first.duration_s) == ("c1", "speak", 0.5, 3.5)
    talking = _col(sc, m, "c1_talking")
    assert talking[4] == 0 and talking[5] == 1 and talking[39] == 1 and talking[40] == 0


def test_conversation_alternates_speakers_and_marks_both(repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    m = feature_matrix(scene_state(sc))
    # 0.5 s: w1 converses with m1 for 6 s in 2 s turns: w1, m1, w1
    w1, m1 = _col(sc, m, "w1_talking"), _col(sc, m, "m1_talking")
    assert w1[10] == 1 and m1[10] == 0
    assert w1[30] == 0 and m1[30] == 1
    assert w1[50] == 1 and m1[50] == 0
    assert _col(sc, m, "m1_action")[30] == pytest.approx(4 / 6)  # conversation code


def test_walking_person_moves_linearly_and_absent_person_reads_zero(repo):
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    state = scene_state(sc)
    w2 = state.index("w2")
    # w2 enters at 7.5 s from the door (72 deg) to 40 deg over 3 s
    assert not state.present[w2, 74] and state.present[w2, 75]
    assert state.azimuth_deg[w2, 75] == pytest.approx(72.0)
    assert state.azimuth_deg[w2, 90] == pytest.approx(56.0)
    assert state.azimuth_deg[w2, 110] == pytest.approx(40.0)
    m = feature_matrix(state)
    assert _col(sc, m, "w2_azimuth")[50] == 0 and _col(sc, m, "w2_present")[50] == 0
    assert _col(sc, m, "w2_azimuth")[110] == pytest.approx(40 / 90)


@pytest.mark.parametrize("spelling", ["same", "dot", "symlink", "missing-folder"])
def test_scene_refuses_to_overwrite_its_scenario(tmp_path, repo, capsys, monkeypatch, spelling):
    """#12 case 12: `gazemimic scene X.yaml --out X.yaml` replaced the scenario with Parquet; #27 case 19: so did
    `--out ./a/../X.yaml` while the folder `a` did not exist (it was made first)."""
    scenario = tmp_path / "X.yaml"
    shutil.copy(repo / "data/scenarios/scenario2.yaml", scenario)
    before = scenario.read_bytes()
    monkeypatch.chdir(tmp_path)
    out = {"same": "X.yaml", "dot": "./sub/../X.yaml", "symlink": "link.parquet", "missing-folder": "./a/../X.yaml"}[
        spelling
    ]  # dot: same file, other name
    (tmp_path / "sub").mkdir()
    if spelling == "symlink":
        (tmp_path / out).symlink_to(scenario)
    rc = main(["--params", str(repo / "params.yaml"), "scene", "X.yaml", "--out", out])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert "is the scenario file X.yaml itself" in err
    assert scenario.read_bytes() == before
    assert not (tmp_path / "a").exists()
