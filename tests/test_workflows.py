"""The GitHub workflows: valid against the workflow schema, and the retrain job's steps
(scripts/ci-retrain.sh) run for real here, in a throwaway repo copy with a local-folder DVC remote."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
WORKFLOWS = REPO / ".github" / "workflows"
SCRIPT = REPO / "scripts" / "ci-retrain.sh"
BIN = Path(sys.executable).parent


def _workflow(name: str) -> dict:
    return yaml.safe_load((WORKFLOWS / name).read_text())


def _triggers(wf: dict) -> dict:
    return wf.get("on", wf.get(True))  # PyYAML reads the bare key `on` as True


def _steps_running(job: dict) -> list[str]:
    return [s.get("run", "") for s in job["steps"] if "run" in s]


def test_workflows_validate_against_the_github_schema():
    exe = BIN / "check-jsonschema"
    assert exe.exists(), "check-jsonschema is in the dev extra: make venv"
    out = subprocess.run([str(exe), "--builtin-schema", "vendor.github-workflows", str(WORKFLOWS / "retrain.yml"),
                          str(WORKFLOWS / "test.yml")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_retrain_triggers_and_steps():
    wf = _workflow("retrain.yml")
    on = _triggers(wf)
    assert set(on["push"]["paths"]) == {"data/**.dvc", "params.yaml", "dvc.yaml", "src/**"}
    assert "workflow_dispatch" in on and on["push"]["tags"] == ["v*"]
    retrain = wf["jobs"]["retrain"]
    runs = "\n".join(_steps_running(retrain))
    assert "make venv" in runs
    # the same steps as the local run below, in this order
    order = [f"scripts/ci-retrain.sh {s}" for s in ("remote", "pull", "repro", "push", "register", "report")]
    positions = [runs.index(s) for s in order]
    assert positions == sorted(positions)
    setup = next(s for s in retrain["steps"] if s.get("uses", "").startswith("actions/setup-python"))
    assert setup["with"]["python-version"] == "3.11"
    upload = next(s for s in retrain["steps"] if s.get("uses", "").startswith("actions/upload-artifact"))
    assert "reports/" in upload["with"]["path"]
    assert "secrets.DVC_REMOTE_URL" in wf["env"]["DVC_REMOTE_URL"]
    assert "secrets.MLFLOW_TRACKING_URI" in wf["env"]["MLFLOW_TRACKING_URI"]
    image = wf["jobs"]["image"]
    assert "refs/tags/" in image["if"] and image["permissions"]["packages"] == "write"
    assert any("gazemimic package" in r for r in _steps_running(image))
    assert any("docker push" in r for r in _steps_running(image))


def test_test_workflow_runs_make_test():
    wf = _workflow("test.yml")
    runs = _steps_running(wf["jobs"]["test"])
    assert any(r.startswith("make test") for r in runs)


def _tiny_profile(path: Path) -> None:
    params = yaml.safe_load(path.read_text())
    params["simulate"]["participants"] = 9
    params["windows"]["stride"] = 30
    params["cv"]["k"] = 2
    params["cv"]["protocols"] = [params["cv"]["default"]]  # one protocol: 3 fits per model instead of 7
    params["train"].update(max_epochs=1, patience=1, batch_size=64, progress_bar=False)
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def _git(cwd: Path, *args: str) -> str:
    env = dict(os.environ, GIT_AUTHOR_NAME="ci", GIT_AUTHOR_EMAIL="ci@example.invalid", GIT_COMMITTER_NAME="ci",
               GIT_COMMITTER_EMAIL="ci@example.invalid")
    out = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def _ci(cwd: Path, env: dict, *steps: str, timeout: float = 900) -> subprocess.CompletedProcess:
    out = subprocess.run(["bash", "scripts/ci-retrain.sh", *steps], cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, f"ci-retrain.sh {' '.join(steps)} failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
    return out


@pytest.mark.slow
def test_retrain_steps_run_locally_with_a_folder_remote(repo_copy, venv_env, tmp_path):
    """remote, pull (empty remote), repro (tiny profile), push, register, report: then a fresh copy
    at the same commit + dvc.lock pulls every output back from the remote."""
    assert repo_copy.is_relative_to(tmp_path)  # a throwaway copy, never the working tree
    (repo_copy / "scripts").mkdir(exist_ok=True)
    shutil.copy2(SCRIPT, repo_copy / "scripts" / "ci-retrain.sh")
    _tiny_profile(repo_copy / "params.yaml")
    stages = yaml.safe_load((repo_copy / "dvc.yaml").read_text())
    if "package" in stages["stages"]:  # the image has its own tests (tests/packaging)
        del stages["stages"]["package"]
        (repo_copy / "dvc.yaml").write_text(yaml.safe_dump(stages, sort_keys=False))
    _git(repo_copy, "init", "-q", "-b", "main")
    _git(repo_copy, "add", "-A")
    _git(repo_copy, "commit", "-q", "-m", "baseline")  # dvc metrics diff main needs a git baseline

    remote = tmp_path / "remote"
    summary = tmp_path / "summary.md"
    env = dict(venv_env, DVC_REMOTE_URL=str(remote), MLFLOW_TRACKING_URI=f"sqlite:///{tmp_path / 'mlflow.db'}",
               GITHUB_STEP_SUMMARY=str(summary), BASELINE_REF="main", DVC_NO_ANALYTICS="1")
    env.pop("GITHUB_ACTIONS", None)
    t0 = time.monotonic()
    out = _ci(repo_copy, env, "all")
    elapsed = time.monotonic() - t0
    print(f"\nci-retrain.sh all (tiny profile): {elapsed:.0f} s")
    # measured: 384 s on 2 cores shared with a full `dvc repro`; the bound leaves room for a busy machine
    assert elapsed < 600, f"the tiny profile took {elapsed:.0f} s"

    assert (repo_copy / ".dvc" / "config.local").read_text().count(str(remote)) == 1
    assert "DVC_REMOTE_URL" not in (repo_copy / ".dvc" / "config").read_text()
    assert any(p.is_file() for p in remote.rglob("*")), "dvc push put nothing on the remote"
    lock = yaml.safe_load((repo_copy / "dvc.lock").read_text())
    assert {"simulate@scenario1", "train@scenario2-lstm", "train@scenario2-pointer", "evaluate@scenario2-lstm", "results"} <= set(lock["stages"])
    text = summary.read_text()
    assert "## Retraining: metrics against `main`" in text and "| Path" in text
    assert "metrics.json" in text and "## Plots against `main`" in text
    assert (repo_copy / "reports" / "results.md").is_file()
    assert (repo_copy / "reports" / "plots" / "index.html").is_file()
    if any(repo_copy.glob("models/*/*/model.onnx")):  # an export stage in dvc.yaml: registered too
        registry = json.loads((repo_copy / "models" / "registry.json").read_text())
        assert registry["scenarios"]
    else:
        assert "nothing to register" in out.stderr

    # a fresh clone of the same commit with this dvc.lock gets every output from the remote
    fresh = tmp_path / "fresh"
    _git(tmp_path, "clone", "-q", str(repo_copy), str(fresh))
    shutil.copy2(repo_copy / "dvc.lock", fresh / "dvc.lock")
    _ci(fresh, env, "remote", "pull", timeout=300)
    assert (fresh / "data" / "processed" / "scenario2" / "frames.parquet").is_file()
    assert (fresh / "models" / "scenario2" / "lstm" / "model.ckpt").is_file()
    status = subprocess.run(["dvc", "status"], cwd=fresh, env=env, capture_output=True, text=True, timeout=300)
    assert status.returncode == 0 and "up to date" in status.stdout, status.stdout + status.stderr
