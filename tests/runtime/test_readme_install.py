"""The README's robot-PC steps, as a NAO owner runs them: a fresh venv, `pip install -c constraints.txt
".[runtime]"` from the checkout (no torch, Lightning or MLflow come with it), then `gazemimic robot
--perception replay:` on the sim robot and on a NAO — here the qi stand-in on loopback."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def robot_venv(tmp_path_factory) -> Path:
    venv = tmp_path_factory.mktemp("robot_pc") / ".venv-robot"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    src = tmp_path_factory.mktemp("checkout") / "gazemimic"
    # a copy of the checkout's sources, so the build leaves nothing in the work tree
    skip_top = {".venv", ".git", "data", "models", "mlartifacts", "mlflow.db", ".dvc", "build", "reports"}
    shutil.copytree(
        REPO,
        src,
        ignore=lambda folder, names: [
            n
            for n in names
            if (Path(folder) == REPO and n in skip_top) or n.endswith(".egg-info") or n == "__pycache__"
        ],
    )
    proc = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "--quiet", "-c", "constraints.txt", ".[runtime]"],
        cwd=src,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return venv


def _gazemimic(venv: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return subprocess.run(["gazemimic", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def test_the_runtime_extra_brings_no_training_stack(robot_venv):
    code = (
        "import importlib.util as u; "
        "print([m for m in ('torch', 'lightning', 'mlflow', 'pandas') if u.find_spec(m)]); "
        "import onnxruntime, qi, gazemimic.runtime.app"
    )
    proc = subprocess.run([str(robot_venv / "bin" / "python"), "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_readme_steps_move_the_head(robot_venv, salience_model, standin, tmp_path):
    model = tmp_path / "model"
    model.mkdir()
    for name in ("model.onnx", "model.json"):
        shutil.copy(salience_model.parent / name, model / name)

    sim = _gazemimic(
        robot_venv,
        "robot",
        "--model",
        "model/model.onnx",
        "--perception",
        "replay:",
        "--robot",
        "sim",
        "--duration",
        "3",
        cwd=tmp_path,
    )
    assert sim.returncode == 0, sim.stderr[-2000:]
    assert "robot loop done: 30 steps" in sim.stderr

    nao = _gazemimic(
        robot_venv,
        "robot",
        "--model",
        "model/model.onnx",
        "--perception",
        "replay:",
        "--robot",
        f"nao://127.0.0.1:{standin.port}",
        "--duration",
        "8",
        cwd=tmp_path,
    )
    assert nao.returncode == 0, nao.stderr[-2000:]
    yaws = [c[3][1] for c in standin.calls("ALMotion", "setAngles") if c[3][0] == "HeadYaw"]
    assert len(yaws) >= 70, "about one command a step"
    assert max(abs(y) for y in yaws) > 0.1, "the head turned away from ahead at some point"
    head_yaw, stiffness, life, awareness = standin.state()
    assert abs(head_yaw) < 1e-6 and stiffness == 0.0, "head ahead and released at exit"
    assert life == "solitary" and awareness is True, "autonomous life and basic awareness restored"
