"""`dvc repro` for real, in a throwaway copy of the repository, on a small study."""

from __future__ import annotations

import json
import subprocess

import yaml


def _run(cmd: list[str], cwd, env) -> str:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout + out.stderr


def test_data_stages_reproduce_and_a_second_run_does_nothing(repo_copy, venv_env):
    params = yaml.safe_load((repo_copy / "params.yaml").read_text())
    params["simulate"]["participants"] = 9
    (repo_copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    _run(["git", "init", "-q"], repo_copy, venv_env)

    first = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    for name in ("scenario1", "scenario2"):
        assert f"Running stage 'frames@{name}'" in first
        summary = json.loads((repo_copy / f"data/processed/{name}/summary.json").read_text())
        assert len(summary["participants_kept"]) == 8  # one of the 9 logs lacks its yaw column
        report = json.loads((repo_copy / f"data/interim/{name}/ingest_report.json").read_text())
        assert report["quarantined"] and (repo_copy / f"data/interim/{name}/quarantine").is_dir()
    lock = yaml.safe_load((repo_copy / "dvc.lock").read_text())
    assert {"simulate@scenario1", "ingest@scenario2", "frames@scenario1"} <= set(lock["stages"])
    # outputs are DVC's, ignored by git
    ignored = _run(["git", "check-ignore", "data/processed/scenario1/frames.parquet", "data/raw/sim/scenario1"], repo_copy, venv_env)
    assert "frames.parquet" in ignored

    second = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    assert "Running stage" not in second
    status = _run(["dvc", "status", "frames"], repo_copy, venv_env)
    assert "up to date" in status

    # a lab's change of one params section reruns only the stages that read it
    params["frames"]["min_coverage"] = 0.5
    (repo_copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    third = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    assert "Running stage 'frames@scenario1'" in third and "Running stage 'ingest@scenario1'" not in third


def test_bytecode_caches_do_not_change_a_code_dependency(repo_copy, venv_env):
    """A clone has no __pycache__ where the machine that wrote dvc.lock had one: it must not make the
    stages that depend on src/ look changed."""
    _run(["git", "init", "-q"], repo_copy, venv_env)
    stage = ["dvc", "stage", "add", "-n", "code", "-d", "src/gazemimic/runtime", "-o", "out.txt",
             "python -c \"open('out.txt', 'w').write('x')\""]
    _run(stage, repo_copy, venv_env)
    _run(["dvc", "repro", "code"], repo_copy, venv_env)
    cache = repo_copy / "src" / "gazemimic" / "runtime" / "__pycache__"
    cache.mkdir(exist_ok=True)
    (cache / "loop.cpython-311.pyc").write_bytes(b"\x00bytecode")
    assert "up to date" in _run(["dvc", "status", "code"], repo_copy, venv_env)
    (repo_copy / "src" / "gazemimic" / "runtime" / "loop.py").write_text("# changed\n", encoding="utf-8")
    assert "modified" in _run(["dvc", "status", "code"], repo_copy, venv_env)
