"""The console command: every stage is a subcommand, and bad input gets one clear line, no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gazemimic.cli import build_parser, main

STAGE_COMMANDS = {"simulate", "ingest", "frames", "augment", "train", "evaluate", "scene", "model-info"}


def test_every_dvc_stage_calls_a_gazemimic_subcommand(repo):
    import yaml

    stages = yaml.safe_load((repo / "dvc.yaml").read_text())["stages"]
    subcommands = set(build_parser()._subparsers._group_actions[0].choices)
    assert STAGE_COMMANDS <= subcommands
    for name, stage in stages.items():
        cmd = (stage.get("do") or stage)["cmd"]
        assert cmd.startswith("gazemimic "), name
        assert cmd.split()[1] in subcommands, name


def _one_line_error(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_missing_inputs_are_one_line(tmp_path, repo, capsys):
    p = ["--params", str(repo / "params.yaml")]
    err = _one_line_error(
        capsys,
        [
            *p,
            "frames",
            "--scenario",
            str(repo / "data/scenarios/scenario1.yaml"),
            "--samples",
            str(tmp_path / "nope.parquet"),
            "--output",
            str(tmp_path / "out"),
        ],
    )
    assert "nope.parquet" in err
    err = _one_line_error(
        capsys,
        [
            *p,
            "train",
            "--scenario",
            str(repo / "data/scenarios/scenario1.yaml"),
            "--model",
            "lstm",
            "--frames",
            str(tmp_path / "f.parquet"),
            "--augmented",
            str(tmp_path / "a.npz"),
            "--out",
            str(tmp_path / "m"),
        ],
    )
    assert "f.parquet" in err and "not found" in err
    err = _one_line_error(capsys, [*p, "evaluate", "--models", str(tmp_path), "--reports", str(tmp_path / "r")])
    assert "predictions.parquet" in err


def test_a_typo_in_params_names_the_key(tmp_path, repo, capsys):
    text = (repo / "params.yaml").read_text().replace("max_gap_s:", "max_gap:")
    bad = tmp_path / "params.yaml"
    bad.write_text(text)
    err = _one_line_error(
        capsys, ["--params", str(bad), "frames", "--scenario", "x.yaml", "--samples", "x", "--output", "x"]
    )
    assert "params.yaml" in err and "frames.max_gap" in err


def test_console_script_runs(venv_env):
    out = subprocess.run(
        [str(Path(sys.executable).parent / "gazemimic"), "--version"], capture_output=True, text=True, env=venv_env
    )
    assert out.returncode == 0 and out.stdout.startswith("gazemimic ")


@pytest.mark.parametrize("module", ["gazemimic.cli", "gazemimic.data.scene", "gazemimic.data.scenario"])
def test_light_modules_do_not_import_the_training_stack(module):
    code = (
        f"import sys, {module}; bad = [m for m in ('torch', 'lightning', 'mlflow') if m in sys.modules]; "
        "print(bad); sys.exit(bool(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


# every numeric option: (argv before the option, option); each must refuse NaN, inf and out-of-range values
NUMERIC_OPTIONS = [
    (["robot", "--model", "m.onnx", "--perception", "replay:", "--robot", "sim"], opt)
    for opt in ("--hz", "--duration", "--max-speed", "--speed", "--top-k")
] + [
    (
        ["replay-video", "--scenario", "s.yaml", "--model", "m.onnx", "--frames", "f.parquet", "--out", "o.gif"],
        "--max-speed",
    ),
    (
        ["replay-video", "--scenario", "s.yaml", "--model", "m.onnx", "--frames", "f.parquet", "--out", "o.gif"],
        "--every",
    ),
    (["responses", "--model", "m.onnx", "--scenario", "s.yaml"], "--within"),
    (["responses", "--model", "m.onnx", "--scenario", "s.yaml"], "--tolerance"),
    (["kinect-bridge", "--send", "udp://127.0.0.1:5005"], "--hz"),
    (["simulate", "--scenario", "s.yaml", "--out", "o"], "--participants"),
    (["simulate", "--scenario", "s.yaml", "--out", "o"], "--seed"),
]


@pytest.mark.parametrize(("argv", "option"), NUMERIC_OPTIONS, ids=[f"{a[0]}{o}" for a, o in NUMERIC_OPTIONS])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "-1", "1e400", "abc"])
def test_numeric_options_refuse_non_finite_and_out_of_range_values(argv, option, value, capsys):
    # refused while parsing, so before any model is loaded or any head moves (the files named do not exist);
    # --opt=VALUE, as argparse would take "-inf" after a bare --opt for an option
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*argv, f"{option}={value}"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"argument {option}:" in err and repr(value) in err and "Traceback" not in err


def test_robot_with_a_nan_speed_limit_moves_nothing(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "robot",
                "--model",
                str(tmp_path / "m.onnx"),
                "--perception",
                "replay:",
                "--robot",
                "sim",
                "--max-speed",
                "nan",
                "--log",
                str(log),
            ]
        )
    assert exc.value.code == 2 and not log.exists()
    assert (
        "--max-speed: 'nan' is not a number in (0, 480]" in capsys.readouterr().err
    )  # runtime.max_speed_deg_s's range


def test_numeric_options_take_their_in_range_values():
    args = build_parser().parse_args(
        [
            "robot",
            "--model",
            "m.onnx",
            "--perception",
            "replay:",
            "--robot",
            "sim",
            "--hz",
            "10",
            "--duration",
            "2.5",
            "--max-speed",
            "120",
            "--speed",
            "4",
            "--top-k",
            "2",
        ]
    )
    assert (args.hz, args.duration, args.max_speed, args.speed, args.top_k) == (10.0, 2.5, 120.0, 4.0, 2)
