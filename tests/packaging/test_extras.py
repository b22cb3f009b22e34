"""`gazemimic package --extras` without a builder: the comma list refused while parsing (one line),
the EXTRAS build arg, the variant's tag, archive name and label, and an out folder of another variant
refused before anything is built."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from gazemimic.cli import build_parser, main
from gazemimic.errors import GazemimicError
from gazemimic.packaging import stage
from gazemimic.packaging.extras import (
    DEFAULT_EXTRAS,
    IMAGE_EXTRAS,
    LABEL_EXTRAS,
    extras_arg,
    parse_extras,
    variant_suffix,
)

REPO = Path(__file__).resolve().parents[2]
# pyproject's extras that never go into the runtime image (the training stack, DVC remotes, the Kinect's
# Windows PC, the test tools): a new extra must be put on one side or the other
NOT_IN_IMAGE = {"pipeline", "remote-s3", "remote-ssh", "remote-gs", "remote-azure", "kinect", "dev"}


def test_image_extras_are_pyprojects_runtime_side_extras():
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert set(IMAGE_EXTRAS) | NOT_IN_IMAGE == set(extras) and not set(IMAGE_EXTRAS) & NOT_IN_IMAGE
    assert any(req.startswith("cyclonedds==") for req in extras["ros2"])
    assert DEFAULT_EXTRAS == ("runtime",)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("runtime", ("runtime",)),
        ("runtime,ros2", ("runtime", "ros2")),
        ("ros2,runtime", ("runtime", "ros2")),  # one order, so one tag per variant
        (" runtime , ros2 ", ("runtime", "ros2")),
    ],
)
def test_extras_taken(text, expected):
    assert parse_extras(text) == expected
    assert build_parser().parse_args(["package", "--out", "o", "--extras", text]).extras == expected


def test_extras_default_is_the_runtime():
    assert build_parser().parse_args(["package", "--out", "o"]).extras == ("runtime",)
    assert parse_extras(["runtime", "ros2"]) == ("runtime", "ros2")


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("ros2", "runtime is required"),
        ("", "without empty names"),
        ("runtime,", "without empty names"),
        ("runtime,,ros2", "without empty names"),
        (
            "runtime,pipeline",
            "pipeline: not an extra of the runtime image (its extras: runtime, ros2; runtime required)",
        ),
        ("runtime,dev,kinect", "dev, kinect: not extras of the runtime image"),
        ("runtime,ROS2", "ROS2: not an extra"),
        ("runtime,ros2,ros2", "ros2 given twice"),
        ("runtime[ros2]", "not an extra"),
    ],
)
def test_bad_extras_are_refused_while_parsing_in_one_line(text, why, capsys):
    with pytest.raises(GazemimicError, match=re.escape(why)):
        parse_extras(text)
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["package", "--out", "o", f"--extras={text}"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("gazemimic package: error: argument --extras: ") and why in err[-1], err
    assert repr(text) in err[-1] and "Traceback" not in "\n".join(err)


def test_bad_extras_stop_the_stage_before_anything_runs(tmp_path, monkeypatch):
    """run_package called directly (not through the CLI) validates too, before the model or a builder."""
    from gazemimic.config import load_params

    monkeypatch.setattr(stage, "select_model", lambda *a, **k: pytest.fail("the model was looked at"))
    monkeypatch.setattr(stage, "find_builder", lambda *a, **k: pytest.fail("a builder was looked for"))
    with pytest.raises(GazemimicError, match="runtime is required"):
        stage.run_package(load_params(REPO / "params.yaml"), tmp_path / "image", extras="ros2")
    assert not (tmp_path / "image").exists()


def test_variant_tag_archive_and_build_arg():
    ros2 = ("runtime", "ros2")
    assert variant_suffix(DEFAULT_EXTRAS) == "" and variant_suffix(ros2) == "-ros2"
    assert extras_arg(ros2) == "runtime,ros2"
    # the default image keeps its tag and archive name (the dvc stage's outs); the variant gets its own
    assert stage.image_tag("gazemimic-runtime", "0.1.0", "scenario2") == "gazemimic-runtime:0.1.0-scenario2"
    assert (
        stage.image_tag("gazemimic-runtime", "0.1.0", "scenario2", DEFAULT_EXTRAS)
        == "gazemimic-runtime:0.1.0-scenario2"
    )
    assert stage.image_tag("gazemimic-runtime", "0.1.0", "scenario2", ros2) == "gazemimic-runtime:0.1.0-scenario2-ros2"
    long = stage.image_tag("x", "0.1.0", "s" * 200, ros2)
    assert long.endswith("-ros2") and len(long.split(":", 1)[1]) == 128
    assert stage.archive_name("scenario2") == "scenario2.oci.tar"
    assert stage.archive_name("scenario2", ros2) == "scenario2-ros2.oci.tar"

    class Card:
        onnx_sha256, scenario, model = "ab" * 32, "scenario2", "lstm"

    assert stage.build_args(base_image="b", card=Card, version="0.1.0", commit="")["EXTRAS"] == "runtime"
    assert (
        stage.build_args(base_image="b", card=Card, version="0.1.0", commit="", extras=ros2)["EXTRAS"] == "runtime,ros2"
    )


def test_dockerfile_installs_and_labels_the_extras():
    text = (REPO / "Dockerfile").read_text()
    build, runtime = text.split("\n# --- runtime ---", 1)
    assert "ARG EXTRAS=runtime" in build and '"${wheel}[${EXTRAS}]"' in build
    assert "ARG EXTRAS=runtime" in runtime and f'{LABEL_EXTRAS}="${{EXTRAS}}"' in runtime
    assert "gazemimic package --out build/image-ros2 --extras runtime,ros2" in text


def test_an_out_folder_of_another_variant_is_refused(tmp_path):
    default = tmp_path / "image"
    default.mkdir()
    ros2 = ("runtime", "ros2")
    stage.check_out_dir(default, ros2)  # empty: fine
    (default / "image.json").write_text(json.dumps({"tag": "gazemimic-runtime:0.1.0-scenario2"}))  # before --extras
    stage.check_out_dir(default, DEFAULT_EXTRAS)
    with pytest.raises(GazemimicError, match=r"is of the runtime image, not runtime,ros2: .*--out build/image-ros2\)"):
        stage.check_out_dir(default, ros2)
    (default / "image.json").write_text(json.dumps({"extras": "runtime,ros2"}))
    stage.check_out_dir(default, ros2)
    with pytest.raises(GazemimicError, match="is of the runtime,ros2 image, not runtime"):
        stage.check_out_dir(default, DEFAULT_EXTRAS)


def test_cli_passes_the_extras_and_refuses_the_default_images_folder(test_models, tmp_path, capsys, monkeypatch):
    import gazemimic.packaging.builders as builders

    monkeypatch.setattr(builders.shutil, "which", lambda name: None)
    base = [
        "--params",
        str(REPO / "params.yaml"),
        "package",
        "--scenario",
        "scenario2",
        "--model",
        "lstm",
        "--models",
        str(test_models),
    ]
    # accepted and validated: the stage gets as far as looking for a builder
    rc = main([*base, "--out", str(tmp_path / "image-ros2"), "--extras", "runtime,ros2"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "no image builder works here" in err, err
    # the default image's folder (the dvc stage's models/image): refused before the model or a builder
    out = tmp_path / "image"
    out.mkdir()
    (out / "image.json").write_text(json.dumps({"tag": "gazemimic-runtime:0.1.0-scenario2", "extras": "runtime"}))
    rc = main([*base, "--out", str(out), "--extras", "runtime,ros2"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("gazemimic package: error: ") and "is of the runtime image, not runtime,ros2" in err
    assert json.loads((out / "image.json").read_text())["extras"] == "runtime"
