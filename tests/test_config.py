"""params.yaml's `labels`: overrides of the class edges a scenario file gives, checked like every number."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from gazemimic.config import Params
from gazemimic.data.scenario import load_scenario
from gazemimic.errors import GazemimicError


@pytest.fixture
def raw(repo) -> dict:
    return yaml.safe_load((repo / "params.yaml").read_text())


@pytest.fixture
def scenario2(repo):
    return load_scenario(repo / "data/scenarios/scenario2.yaml")


def test_the_scenario_file_gives_the_classes_unless_params_overrides_them(raw, scenario2):
    assert raw["labels"] == {}, "the repository's rooms keep their classes in their files"
    assert Params.model_validate(raw).label_spec(scenario2).edges == scenario2.class_edges_deg
    assert scenario2.class_edges_deg is not None and len(scenario2.class_edges_deg) == 8  # 7 classes, the paper's
    override = Params.model_validate({**raw, "labels": {"scenario2": {"edges": [-90, -30, 30, 90]}}})
    assert override.label_spec(scenario2).edges == [-90, -30, 30, 90]
    assert override.label_spec(scenario2).n_classes == 3


def test_a_room_without_classes_names_both_places_to_give_them(raw, scenario2):
    bare = scenario2.model_copy(update={"class_edges_deg": None})
    with pytest.raises(GazemimicError, match=r"class_edges_deg in its scenario file .*labels\.scenario2\.edges"):
        Params.model_validate(raw).label_spec(bare)


@pytest.mark.parametrize(
    ("edges", "where", "why"),
    [
        ([float("nan"), 0, 90], ".edges.0", "Input should be a finite number"),
        ([-90, float("inf"), 90], ".edges.1", "Input should be a finite number"),
        ([-90, True, 90], ".edges.1", "Value error, a number is required, not true/false"),
        ([-90, 0], "", "Value error, edges .*at least 3"),
        ([0, 0, 90], "", "Value error, edges .*increase strictly"),
        ([-90, 0, 270], "", "Value error, edges .*finite degrees in"),
    ],
    ids=["nan", "inf", "true", "two", "repeated", "beyond-180"],
)
def test_label_overrides_refuse_edges_that_are_no_classes(raw, edges, where, why):
    with pytest.raises(ValidationError, match=rf"labels\.scenario2{re.escape(where)}\s+{why}"):
        Params.model_validate({**raw, "labels": {"scenario2": {"edges": edges}}})


def test_an_override_for_a_room_not_in_scenarios_is_a_typo(raw):
    with pytest.raises(ValidationError, match=r"'scenaro2'.*not in studies"):
        Params.model_validate({**raw, "labels": {"scenaro2": {"edges": [-90, 0, 90]}}})


def test_every_scenario_has_a_study_and_a_study_is_listed_once(raw):
    """#24: `studies` holds the rooms with a study; `scenarios` (the per-room reproduction) are among them."""
    with pytest.raises(ValidationError, match=r"scenarios \['scenario1'\] must also be in studies"):
        Params.model_validate({**raw, "studies": ["scenario2", "kitchen"]})
    with pytest.raises(ValidationError, match="studies lists an entry twice"):
        Params.model_validate({**raw, "studies": ["scenario1", "scenario2", "scenario2"]})
    p = Params.model_validate(raw)
    assert p.study_files("kitchen", "salience") == (
        Path("data/processed/kitchen/frames.parquet"),
        Path("data/processed/kitchen/augment/augmented.npz"),
    )
    assert p.study_files("kitchen", "race")[1] == Path("data/robustness/kitchen-race/augment/augmented.npz")


# --- one range table for the runtime's settings (#27 case 1) -----------------------------------------


@pytest.mark.parametrize(
    "key, value",
    [
        ("max_speed_deg_s", ".inf"),  # the logged yaw jumped 74 deg in one 0.1 s step
        ("max_speed_deg_s", "1.0e+12"),
        ("max_speed_deg_s", "481"),  # faster than NAO's HeadYaw can turn
        ("min_move_s", "1.0e-300"),  # ZeroDivisionError in the smoothing
        ("min_move_s", "0.001"),
        ("silence_timeout_s", ".nan"),
        ("hz", ".inf"),
        ("deadband_deg", "1.0e+308"),
        ("aim", "sideways"),  # entity or class (#26 §2)
        ("aim_margin_deg", ".nan"),
        ("aim_margin_deg", "-5"),
    ],
)
def test_params_yaml_runtime_settings_keep_to_their_range(tmp_path, key, value):
    from gazemimic.runtime.app import load_runtime_params

    f = tmp_path / "params.yaml"
    f.write_text(f"runtime:\n  {key}: {value}\n")
    with pytest.raises(GazemimicError) as exc:
        load_runtime_params(f)
    text = str(exc.value)
    assert f"{f}: runtime" in text and key in text and len(text.splitlines()) == 1, text


def test_a_cli_option_that_overrides_a_setting_has_the_settings_range():
    import argparse

    from gazemimic.config import MAX_HEAD_SPEED_DEG_S, RuntimeParams
    from gazemimic.stages.options import setting_number

    speed = setting_number("runtime.max_speed_deg_s")
    assert speed(str(MAX_HEAD_SPEED_DEG_S)) == MAX_HEAD_SPEED_DEG_S
    assert RuntimeParams(max_speed_deg_s=MAX_HEAD_SPEED_DEG_S).max_speed_deg_s == MAX_HEAD_SPEED_DEG_S
    for bad in (MAX_HEAD_SPEED_DEG_S + 0.5, 0.0, float("nan"), float("inf")):
        with pytest.raises(argparse.ArgumentTypeError):
            speed(str(bad))
        with pytest.raises(ValidationError):
            RuntimeParams(max_speed_deg_s=bad)
    hz = setting_number("runtime.hz")
    assert hz("100") == 100.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"\(0, 100\]"):
        hz("101")


def test_no_setting_of_any_section_takes_nan_or_inf():
    raw = yaml.safe_load(Path("params.yaml").read_text())
    for section, key in (("train", "lr"), ("augment", "noise_std"), ("runtime", "silence_hold_s")):
        assert key in raw[section], (section, key)
        for bad in (float("nan"), float("inf")):
            broken = {**raw, section: {**raw[section], key: bad}}
            with pytest.raises(ValidationError, match="finite number"):
                Params.model_validate(broken)


@pytest.mark.parametrize(
    "section, key, value",
    [("augment", "pool_factor", 1e9), ("augment", "noise_std", 1e308), ("windows", "length", 10**9)],
)
def test_settings_that_once_ran_out_of_memory_or_made_nothing_are_out_of_range(section, key, value):
    """#27 case 10: pool_factor 1e9 gave MemoryError / OverflowError tracebacks; windows.length 1e9 0 windows."""
    raw = yaml.safe_load(Path("params.yaml").read_text())
    assert key in raw[section]
    with pytest.raises(ValidationError, match=key):
        Params.model_validate({**raw, section: {**raw[section], key: value}})


# --- YAML inputs are bounded (#27 case 13) ----------------------------------------------------------------

LAUGHS = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, "
    f"*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n"
    for i in range(8)
)


def test_nested_aliases_are_refused_before_they_expand(tmp_path):
    """A few hundred bytes of aliases in a scenario's class_edges_deg once took 42 s and 2.6 GB."""
    from tests.conftest import refused_within_memory

    scenario = tmp_path / "room.yaml"
    room = (Path("data/scenarios/scenario2.yaml")).read_text()
    scenario.write_text(LAUGHS + room.replace("class_edges_deg:", "class_edges_deg: *i\nunused:", 1))
    assert len(LAUGHS) < 600
    _, peak = refused_within_memory(
        lambda: load_scenario(scenario), r"room.yaml: more than 200,000 values once its aliases are expanded"
    )
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated before the refusal"


def test_a_few_aliases_are_still_read(tmp_path):
    from gazemimic.config import read_yaml

    f = tmp_path / "p.yaml"
    f.write_text("base: &base {lr: 0.001, seed: 7}\ntrain: *base\n")
    assert read_yaml(f) == {"base": {"lr": 0.001, "seed": 7}, "train": {"lr": 0.001, "seed": 7}}


def test_a_yaml_input_that_is_no_regular_file_or_too_big_is_one_line(tmp_path):
    import os

    from gazemimic.config import MAX_YAML_BYTES, load_format_profile

    fifo = tmp_path / "room.yaml"
    os.mkfifo(fifo)  # reading it would wait for a writer forever
    with pytest.raises(GazemimicError, match="room.yaml: not a regular file"):
        load_scenario(fifo)
    with pytest.raises(GazemimicError, match="/dev/zero: not a regular file"):
        load_format_profile("/dev/zero")  # once read 2.7 GB
    big = tmp_path / "params.yaml"
    big.write_text("# " + "x" * MAX_YAML_BYTES + "\n")
    with pytest.raises(GazemimicError, match="params.yaml: over 4 MiB"):
        load_format_profile(big)
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 50_000 + "]" * 50_000)
    with pytest.raises(GazemimicError, match="deep.yaml: nested too deeply"):
        load_format_profile(deep)


def _numeric_settings(model, prefix: str = ""):
    """(dotted key, annotation) of every int or float setting under `model`, sections included."""
    import typing

    from pydantic import BaseModel

    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _numeric_settings(ann, f"{prefix}{name}.")
            continue
        args = set(typing.get_args(ann)) - {type(None)}
        if ann in (int, float) or (args and args <= {int, float}):
            yield f"{prefix}{name}", ann


def _with(raw: dict, key: str, value) -> dict:
    import copy

    out = copy.deepcopy(raw)
    *sections, name = key.split(".")
    node = out
    for s in sections:
        node = node.setdefault(s, {})
    node[name] = value
    return out


NUMERIC_SETTINGS = sorted(k for k, _ in _numeric_settings(Params))


def test_the_walk_finds_the_settings_of_every_section():
    assert {"runtime.max_speed_deg_s", "train.lr", "train.pointer.lr", "augment.pool_factor", "windows.length"} <= set(
        NUMERIC_SETTINGS
    )
    assert len(NUMERIC_SETTINGS) > 50


@pytest.mark.parametrize("key", NUMERIC_SETTINGS)
def test_no_numeric_setting_takes_nan_or_an_infinity(key):
    """The next round's sweep (#27): every number of params.yaml, set to NaN, +inf or -inf, is refused
    before anything runs."""
    raw = yaml.safe_load(Path("params.yaml").read_text())
    for bad in (float("nan"), float("inf"), float("-inf")):
        with pytest.raises(ValidationError):
            Params.model_validate(_with(raw, key, bad))
