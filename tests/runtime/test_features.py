"""Live features are the scene matrix's own: one-step SceneStates through feature_matrix."""

from __future__ import annotations

import numpy as np
import pytest
from rt_helpers import REPO, SCENARIO2

from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.errors import GazemimicError
from gazemimic.runtime.features import FeatureBuilder, RingBuffer
from gazemimic.runtime.people import EntityStep
from gazemimic.runtime.perception import ReplaySource


def entity_step(state, k: int) -> EntityStep:
    """Step k of a scenario's scene state as the perception rules hand it to the feature builder."""
    return EntityStep(
        float(state.time_s[k]),
        state.present[:, k],
        state.azimuth_deg[:, k],
        state.distance_m[:, k],
        state.action[:, k],
        state.talking[:, k],
        state.pointed_at[:, k],
        state.moving[:, k],
        {key: bool(mask[k]) for key, mask in state.stimuli.items()},
    )


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_one_step_states_give_the_scene_matrix_rows(name):
    sc = load_scenario(REPO / "data" / "scenarios" / f"{name}.yaml")
    state = scene_state(sc)
    matrix = feature_matrix(state)
    builder = FeatureBuilder(sc)
    for k in range(0, state.n_steps, 7):
        step = entity_step(state, k)
        row = builder.build(step)
        assert row.dtype == np.float32 and row.shape == (24,)
        np.testing.assert_array_equal(row, matrix[k])


def test_replay_source_is_the_scene_matrix():
    sc = load_scenario(SCENARIO2)
    matrix = feature_matrix(scene_state(sc))
    src = ReplaySource(SCENARIO2, sc.feature_names)
    for k in (0, 1, 71, 599, 1199):
        src.poll(k * 0.1)
        np.testing.assert_array_equal(src.features(), matrix[k])
        assert src.last_update == k * 0.1 and not src.finished
    src.poll(120.0)
    assert src.features() is None and src.finished


def test_replay_refuses_a_scenario_with_other_features():
    names = load_scenario(SCENARIO2).feature_names
    with pytest.raises(GazemimicError, match="differ from the model card's at column 3"):
        ReplaySource(SCENARIO2, names[:3] + ["other"] + names[4:])


def test_ring_buffer_keeps_the_last_window_oldest_first():
    ring = RingBuffer(3, 2)
    for i in range(5):
        ring.push(np.array([i, -i], dtype=np.float32))
    assert ring.full
    np.testing.assert_array_equal(ring.batch()[0], [[2, -2], [3, -3], [4, -4]])
    assert ring.batch().shape == (1, 3, 2) and ring.batch().dtype == np.float32
    ring.clear()
    assert not ring.full and ring.count == 0


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_live_features_are_those_the_frames_stage_wrote(small_study, name):
    """What the robot builds step by step is what the models were trained on: the scene frames.parquet
    carries (the one source the stages after `frames` read)."""
    from gazemimic.data.frames import frames_scene

    sc = load_scenario(REPO / "data" / "scenarios" / f"{name}.yaml")
    written = frames_scene(small_study / "processed" / name / "frames.parquet", sc)
    state = scene_state(sc)
    builder = FeatureBuilder(sc)
    for k in range(0, state.n_steps, 5):
        step = entity_step(state, k)
        np.testing.assert_array_equal(builder.build(step), written[k])
