"""The hostile sweep of #27 ("make the next round find nothing"), property-based: every number a user can
type in params.yaml, a format profile, a scenario file or a model card, set to NaN, +-inf, +-1e308, 0,
-1, `true` or '5'. Each either is refused in one line naming the file and the field, before anything runs,
or is a finite number the stages then run on, writing only finite outputs:

- the file level, for each of the four inputs: refused in one line, or accepted as the number it spells;
- the stages, for what is accepted: the robot loop on the edited runtime settings and on an edited (and
  sealed, as an export would have written it) model card; simulate -> ingest -> frames -> augment on the
  edited data settings, profile and scenario. Every number they write is finite; the head stays in range.

The training stages are left to the file level and to their own guard (`fits.check_finite`, #27 case 9):
a fit per example is beyond a test's budget.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gazemimic.config import RuntimeParams, load_format_profile, load_params
from gazemimic.data.scenario import load_scenario
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard, card_path_for, seal

REPO = Path(__file__).resolve().parents[1]
HOSTILE = (float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 0, -1, True, "5")
SWEEP = settings(
    deadline=None,
    derandomize=True,  # the same examples on every run and machine
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def numeric_leaves(node, path: tuple = ()) -> list[tuple]:
    """The path of every number (not true/false) in a YAML/JSON tree."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in numeric_leaves(v, (*path, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in numeric_leaves(v, (*path, i))]
    return [path] if isinstance(node, int | float) and not isinstance(node, bool) else []


def edited(raw, path: tuple, value):
    out = copy.deepcopy(raw)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def dotted(path: tuple) -> str:
    return ".".join(str(p) for p in path)


def refused_or_a_number(load, file: Path, path: tuple, value):
    """load(file), or None when it refuses in one line naming the file and the field."""
    try:
        loaded = load(file)
    except GazemimicError as exc:
        message = str(exc)
        assert "\n" not in message and str(file) in message, message
        assert str(path[-1]) in message or isinstance(path[-1], int), f"{dotted(path)}: {message}"
        return None
    assert not isinstance(value, bool), f"{dotted(path)}: true was taken as a number"
    assert math.isfinite(float(value)), f"{dotted(path)}: {value} was accepted"
    return loaded


def loaded_edited(load, name: str, raw, path: tuple, value):
    """`raw` with the number at `path` set to `value`, written to a temporary `name` and loaded: the loaded
    object, or None when the loader refuses it in one line (refused_or_a_number)."""
    with tempfile.TemporaryDirectory() as folder:
        return refused_or_a_number(load, write(Path(folder), name, edited(raw, path, value)), path, value)


def write(folder: Path, name: str, raw) -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


PARAMS_RAW = yaml.safe_load((REPO / "params.yaml").read_text())
PARAM_LEAVES = numeric_leaves(PARAMS_RAW)
FORMATS = sorted((REPO / "data" / "formats").glob("*.yaml"))
FORMAT_LEAVES = [(f, p) for f in FORMATS for p in numeric_leaves(yaml.safe_load(f.read_text()))]
SCENARIOS = sorted((REPO / "data" / "scenarios").glob("*.yaml"))
SCENARIO_LEAVES = [(f, p) for f in SCENARIOS for p in numeric_leaves(yaml.safe_load(f.read_text()))]


def test_the_sweep_sees_every_input():
    assert len(PARAM_LEAVES) > 50 and {dotted(p) for p in PARAM_LEAVES} >= {"runtime.max_speed_deg_s", "train.lr"}
    assert len(FORMATS) >= 2 and len(SCENARIOS) >= 3 and len(SCENARIO_LEAVES) > 300


# --- the files -------------------------------------------------------------------------------------------


@settings(SWEEP, max_examples=500)
@given(path=st.sampled_from(PARAM_LEAVES), value=st.sampled_from(HOSTILE))
def test_params_yaml_refuses_or_takes_the_number(path, value):
    params = loaded_edited(load_params, "params.yaml", PARAMS_RAW, path, value)
    if params is not None and not isinstance(path[-1], int):
        node = params
        for key in path:
            node = getattr(node, key)
        assert float(node) == float(value), f"{dotted(path)}: {value!r} read as {node!r}"


@settings(SWEEP, max_examples=150)
@given(leaf=st.sampled_from(FORMAT_LEAVES), value=st.sampled_from(HOSTILE))
def test_a_format_profile_refuses_or_takes_the_number(leaf, value):
    source, path = leaf
    loaded_edited(load_format_profile, source.name, yaml.safe_load(source.read_text()), path, value)


@settings(SWEEP, max_examples=200)
@given(leaf=st.sampled_from(SCENARIO_LEAVES), value=st.sampled_from(HOSTILE))
def test_a_scenario_file_refuses_or_takes_the_number(leaf, value):
    source, path = leaf
    sc = loaded_edited(load_scenario, source.name, yaml.safe_load(source.read_text()), path, value)
    if sc is not None:  # the scene the features come from: finite
        from gazemimic.data.scene import feature_matrix, scene_state

        assert np.isfinite(feature_matrix(scene_state(sc))).all(), dotted(path)


# the card's own numbers: the free-form records (cv_results, params, training_data) are not read by the runtime
CARD_FIELDS = ("window", "step_s", "opset", "class_edges_deg", "class_centres_deg")


def _card_leaves(card: ModelCard) -> list[tuple]:
    data = asdict(card)
    return [p for p in numeric_leaves({k: data[k] for k in CARD_FIELDS}) if p]


# --- the stages ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def salience_model(tmp_path_factory) -> Path:
    """tests/runtime/salience_model.py: a small model whose head follows the room's salience."""
    import sys

    if str(REPO / "tests" / "runtime") not in sys.path:
        sys.path.insert(0, str(REPO / "tests" / "runtime"))
    import salience_model as sm

    return sm.build(tmp_path_factory.mktemp("salience_model"))


def _loop_outputs(model: Path, folder: Path, runtime: RuntimeParams) -> list[dict]:
    from gazemimic.runtime.app import build_loop
    from gazemimic.runtime.clock import ManualClock

    log = folder / "run.jsonl"
    scenario = REPO / "data" / "scenarios" / "scenario2.yaml"
    loop = build_loop(model, f"replay:{scenario}", "sim", runtime, duration_s=6.0, log_path=log, clock=ManualClock())
    loop.run()
    return [json.loads(line) for line in log.read_text().splitlines()]


def _assert_head_finite(records: list[dict], runtime: RuntimeParams, what: str) -> None:
    assert records, what
    for r in records:
        for key in ("target_deg", "yaw_deg", "head_yaw_rad"):
            assert math.isfinite(r[key]), f"{what}: step {r['step']}: {key} {r[key]}"
        assert abs(r["yaw_deg"]) <= runtime.max_yaw_deg + 1e-9, f"{what}: step {r['step']}: yaw {r['yaw_deg']}"


RUNTIME_LEAVES = [p for p in PARAM_LEAVES if p[0] == "runtime"]


@settings(SWEEP, max_examples=40)
@given(path=st.sampled_from(RUNTIME_LEAVES), value=st.sampled_from(HOSTILE))
def test_the_robot_loop_runs_finite_on_every_runtime_setting_it_accepts(path, value, salience_model):
    with tempfile.TemporaryDirectory() as folder:
        file = write(Path(folder), "params.yaml", edited(PARAMS_RAW, path, value))
        params = refused_or_a_number(load_params, file, path, value)
        if params is None:
            return
        _assert_head_finite(_loop_outputs(salience_model, Path(folder), params.runtime), params.runtime, dotted(path))


@settings(SWEEP, max_examples=120)
@given(data=st.data())
def test_a_sealed_card_with_a_hostile_number_is_refused_or_runs_finite(data, salience_model):
    card = ModelCard.load(card_path_for(salience_model))
    path = data.draw(st.sampled_from(_card_leaves(card)))
    value = data.draw(st.sampled_from(HOSTILE))
    raw = edited({k: getattr(card, k) for k in CARD_FIELDS}, path, value)
    with tempfile.TemporaryDirectory() as folder:
        onnx = Path(folder) / "model.onnx"
        onnx.write_bytes(salience_model.read_bytes())
        try:
            # what an export would have written: embedded and beside the file, so only the card's
            # own checks stand between it and the head
            seal(onnx, replace(card, **raw))
        except (TypeError, ValueError):
            return  # not even a card: no export writes it
        try:
            records = _loop_outputs(onnx, Path(folder), RuntimeParams())
        except GazemimicError as exc:
            assert "\n" not in str(exc), str(exc)
            return
    assert not isinstance(value, bool) and math.isfinite(float(value)), f"{dotted(path)}: {value!r} ran"
    _assert_head_finite(records, RuntimeParams(), dotted(path))


def _all_finite(folder: Path) -> None:
    """Every number in the data stages' outputs (Parquet, npz, json) is finite, the NaN yaw of a step
    outside the log (the frames' documented gap value) aside."""
    for path in sorted(folder.rglob("*")):
        if path.suffix == ".parquet":
            table = pd.read_parquet(path)
            for column in table.select_dtypes("number").columns:
                values = table[column].to_numpy(dtype=np.float64)
                if column == "yaw_deg" and path.name == "frames.parquet":
                    values = values[~np.isnan(values)]
                assert np.isfinite(values).all(), f"{path}: {column}"
        elif path.suffix == ".npz":
            with np.load(path) as npz:
                for name in npz.files:
                    if npz[name].dtype.kind in "fc":
                        assert np.isfinite(npz[name]).all(), f"{path}: {name}"
        elif path.suffix == ".json":
            constants: list[str] = []  # NaN, Infinity, -Infinity: what Python's json writes for them
            json.loads(path.read_text(), parse_constant=constants.append)
            assert not constants, f"{path}: {constants}"


DATA_SECTIONS = ("simulate", "ingest", "frames", "windows", "augment")
DATA_LEAVES = [p for p in PARAM_LEAVES if p[0] in DATA_SECTIONS]


def _data_stages(folder: Path, params, scenario: Path) -> None:
    from gazemimic.data.frames import run_frames
    from gazemimic.data.ingest import run_ingest
    from gazemimic.data.simulate import run_simulate
    from gazemimic.training.augment import run_augment

    raw, interim, processed = folder / "raw", folder / "interim", folder / "processed"
    run_simulate(scenario, raw, participants=4, seed=params.simulate.seed, damaged_files=params.simulate.damaged_files)
    run_ingest(
        raw,
        interim,
        params.ingest.profile(),
        max_bad_fraction=params.ingest.max_bad_fraction,
        max_drop_fraction=params.ingest.max_drop_fraction,
    )
    run_frames(scenario, interim / "samples.parquet", processed, params)
    run_augment(scenario, processed / "frames.parquet", processed / "augment", params)
    _all_finite(folder)


@pytest.mark.slow
def test_the_data_stages_run_finite_on_every_data_setting_they_accept(tmp_path):
    """Every hostile value the data sections accept (all of them, not a sample: few are accepted, and
    each costs a run of four stages) gives finite outputs, or a stage refuses it in one line."""
    ran = []
    for path in DATA_LEAVES:
        for value in HOSTILE:
            case = tmp_path / f"{dotted(path)}={value!r}"
            case.mkdir()
            params = refused_or_a_number(
                load_params, write(case, "params.yaml", edited(PARAMS_RAW, path, value)), path, value
            )
            if params is None:
                continue
            try:
                _data_stages(case / "out", params, REPO / "data" / "scenarios" / "kitchen.yaml")
            except GazemimicError as exc:  # a stage may still refuse what the file allows, in one line
                assert "\n" not in str(exc), f"{dotted(path)}: {exc}"
                continue
            ran.append(f"{dotted(path)}={value!r}")
    assert {"augment.noise_std=0", "augment.max_shift=0", "frames.min_coverage=0", "simulate.seed=0"} <= set(ran), ran
