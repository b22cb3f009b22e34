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
    err = _one_line_error(capsys, [*p, "frames", "--scenario", str(repo / "data/scenarios/scenario1.yaml"),
                                   "--samples", str(tmp_path / "nope.parquet"), "--output", str(tmp_path / "out")])
    assert "nope.parquet" in err
    err = _one_line_error(capsys, [*p, "train", "--scenario", str(repo / "data/scenarios/scenario1.yaml"), "--model", "lstm",
                                   "--frames", str(tmp_path / "f.parquet"), "--augmented", str(tmp_path / "a.npz"),
                                   "--out", str(tmp_path / "m")])
    assert "f.parquet" in err and "not found" in err
    err = _one_line_error(capsys, [*p, "evaluate", "--models", str(tmp_path), "--reports", str(tmp_path / "r")])
    assert "predictions.parquet" in err


def test_a_typo_in_params_names_the_key(tmp_path, repo, capsys):
    text = (repo / "params.yaml").read_text().replace("max_gap_s:", "max_gap:")
    bad = tmp_path / "params.yaml"
    bad.write_text(text)
    err = _one_line_error(capsys, ["--params", str(bad), "frames", "--scenario", "x.yaml", "--samples", "x", "--output", "x"])
    assert "params.yaml" in err and "frames.max_gap" in err


def test_console_script_runs(venv_env):
    out = subprocess.run([str(Path(sys.executable).parent / "gazemimic"), "--version"], capture_output=True, text=True, env=venv_env)
    assert out.returncode == 0 and out.stdout.startswith("gazemimic ")


@pytest.mark.parametrize("module", ["gazemimic.cli", "gazemimic.data.scene", "gazemimic.data.scenario"])
def test_light_modules_do_not_import_the_training_stack(module):
    code = f"import sys, {module}; bad = [m for m in ('torch', 'lightning', 'mlflow') if m in sys.modules]; print(bad); sys.exit(bool(bad))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
