"""The GitHub workflows: valid against the workflow schema, every action pinned by commit SHA, and the
retrain job's steps (scripts/ci-retrain.sh) run for real here: the pipeline in a throwaway repo copy
with a local-folder DVC remote, and the git trace (the new dvc.lock on a branch of a local bare
"origin", its pull request through a stand-in `gh`, the tag job's pull) with a two-stage project."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import cast

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
WORKFLOWS = REPO / ".github" / "workflows"
SCRIPT = REPO / "scripts" / "ci-retrain.sh"
BIN = Path(sys.executable).parent


def _workflow(name: str) -> dict:
    return cast(dict, yaml.safe_load((WORKFLOWS / name).read_text()))  # a workflow file is a mapping


def _triggers(wf: dict) -> dict:
    return cast(dict, wf.get("on", wf.get(True)))  # PyYAML reads the bare key `on` as True


def _steps_running(job: dict) -> list[str]:
    return [s.get("run", "") for s in job["steps"] if "run" in s]


def test_workflows_validate_against_the_github_schema():
    exe = BIN / "check-jsonschema"
    assert exe.exists(), "check-jsonschema is in the dev extra: make venv"
    out = subprocess.run(
        [
            str(exe),
            "--builtin-schema",
            "vendor.github-workflows",
            str(WORKFLOWS / "retrain.yml"),
            str(WORKFLOWS / "test.yml"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_retrain_triggers_and_steps():
    wf = _workflow("retrain.yml")
    on = _triggers(wf)
    assert set(on["push"]["paths"]) == {"data/**.dvc", "params.yaml", "dvc.yaml", "src/**"}
    assert "workflow_dispatch" in on and on["push"]["tags"] == ["v*"]
    retrain = wf["jobs"]["retrain"]
    runs = "\n".join(_steps_running(retrain))
    assert "make venv" in runs
    # the same steps as the local runs below, in this order (branch only after push)
    order = [
        f"scripts/ci-retrain.sh {s}" for s in ("remote", "pull", "repro", "push", "register", "branch", "pr", "report")
    ]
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


def test_retrain_job_pushes_a_branch_and_opens_a_pull_request():
    """The contract of #13 §3 in the workflow: write permissions on the retrain job only, the branch step
    after dvc push, the pull request only when a branch was pushed, the tag job through `release`."""
    wf = _workflow("retrain.yml")
    assert wf["permissions"] == {"contents": "read"}
    retrain = wf["jobs"]["retrain"]
    assert retrain["permissions"] == {"contents": "write", "pull-requests": "write"}
    checkout = next(s for s in retrain["steps"] if s.get("uses", "").startswith("actions/checkout"))
    assert checkout.get("with", {}).get("persist-credentials", True) is not False  # the push needs it
    branch = next(s for s in retrain["steps"] if s.get("run") == "scripts/ci-retrain.sh branch")
    assert branch["id"] == "branch" and "github.ref_name" in branch["env"]["RETRAIN_BASE_BRANCH"]
    assert "if" not in branch  # never after a failed push (no `always()`)
    pr = next(s for s in retrain["steps"] if s.get("run") == "scripts/ci-retrain.sh pr")
    assert pr["if"] == "steps.branch.outputs.pushed == 'true'"
    assert "secrets.GITHUB_TOKEN" in pr["env"]["GH_TOKEN"]
    image = wf["jobs"]["image"]
    assert "contents" not in image["permissions"] or image["permissions"]["contents"] == "read"
    runs = "\n".join(_steps_running(image))
    assert "scripts/ci-retrain.sh remote release" in runs and "--allow-missing" not in runs
    pull = next(s for s in image["steps"] if s.get("run", "").startswith("scripts/ci-retrain.sh remote release"))
    assert pull["env"]["DVC_RELEASE_TARGETS"] == "register"
    assert runs.index("ci-retrain.sh remote release") < runs.index("gazemimic package")


_USES = re.compile(r"^\s*(?:-\s+)?uses:\s*(?P<ref>\S+)(?P<comment>.*)$")


def test_every_action_is_pinned_by_a_commit_sha():
    """`uses: owner/repo@<40 hex>  # vX.Y.Z`: a tag can be moved, a commit cannot; one SHA per action."""
    seen: dict[str, set[str]] = {}
    for path in sorted(WORKFLOWS.glob("*.y*ml")):
        text = path.read_text()
        uses = [m for m in map(_USES.match, text.splitlines()) if m]
        parsed = [
            s.get("uses")
            for job in yaml.safe_load(text)["jobs"].values()
            for s in [job, *job.get("steps", [])]
            if s.get("uses")
        ]
        assert len(uses) == len(parsed), f"{path.name}: a `uses:` the line scan missed"
        for m in uses:
            ref = m["ref"]
            if ref.startswith("./"):
                continue  # an action of this repository, at this very commit
            action, _, sha = ref.partition("@")
            assert re.fullmatch(r"[0-9a-f]{40}", sha), f"{path.name}: {ref} is not pinned by a full commit SHA"
            assert re.fullmatch(r"\s+#\s*v\d+(\.\d+)*\s*", m["comment"]), (
                f"{path.name}: {ref} has no `# vX.Y.Z` comment naming the pinned tag"
            )
            seen.setdefault(action, set()).add(ref + m["comment"].strip())
    assert {"actions/checkout", "actions/setup-python"} <= set(seen)
    for action, refs in seen.items():
        assert len(refs) == 1, f"{action} pinned to different commits: {sorted(refs)}"


def test_test_workflow_runs_make_test():
    wf = _workflow("test.yml")
    runs = _steps_running(wf["jobs"]["test"])
    assert any(r.startswith("make test") for r in runs)


def _tiny_profile(path: Path) -> None:
    """One room (scenario2's first 30 s), the LSTM only, one protocol, one seed: what the retrain steps need
    to move (a lock, outputs on a remote, a registered model, a metrics diff) at the least training. Every
    stage and every room of the graph runs in tests/test_dvc_params.py."""
    from tests.conftest import first_seconds, with_models

    room = first_seconds("scenario2", description="scenario 2's first 30 s")
    (path.parent / "data/scenarios/scenario2.yaml").write_text(yaml.safe_dump(room, sort_keys=False))
    params = with_models(yaml.safe_load(path.read_text()), ["lstm"])
    params["scenarios"] = params["studies"] = ["scenario2"]
    params["simulate"]["participants"] = 9
    params["windows"]["stride"] = 30
    params["cv"]["k"] = 2
    params["cv"]["protocols"] = [params["cv"]["default"]]  # one protocol: 3 fits per model instead of 7
    params["cv"]["seeds"] = 1  # one training seed (the robustness stages follow it too)
    params["train"].update(max_epochs=1, patience=1, batch_size=64)
    params["machine"]["progress_bar"] = False
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def _git(cwd: Path, *args: str) -> str:
    env = dict(
        os.environ,
        GIT_AUTHOR_NAME="ci",
        GIT_AUTHOR_EMAIL="ci@example.invalid",
        GIT_COMMITTER_NAME="ci",
        GIT_COMMITTER_EMAIL="ci@example.invalid",
    )
    out = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def _ci(cwd: Path, env: dict, *steps: str, timeout: float = 900) -> subprocess.CompletedProcess:
    out = subprocess.run(
        ["bash", "scripts/ci-retrain.sh", *steps], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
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
    env = dict(
        venv_env,
        DVC_REMOTE_URL=str(remote),
        MLFLOW_TRACKING_URI=f"sqlite:///{tmp_path / 'mlflow.db'}",
        GITHUB_STEP_SUMMARY=str(summary),
        BASELINE_REF="main",
        DVC_NO_ANALYTICS="1",
    )
    env.pop("GITHUB_ACTIONS", None)
    t0 = time.monotonic()
    # `all` less `branch` (this copy has no git origin: the git trace has its own tests below)
    out = _ci(repo_copy, env, "remote", "pull", "repro", "push", "register", "report")
    elapsed = time.monotonic() - t0
    print(f"\nci-retrain.sh remote ... report (tiny profile): {elapsed:.0f} s")
    # printed, not asserted (#28 §2): a test does not time the machine

    assert (repo_copy / ".dvc" / "config.local").read_text().count(str(remote)) == 1
    assert "DVC_REMOTE_URL" not in (repo_copy / ".dvc" / "config").read_text()
    assert any(p.is_file() for p in remote.rglob("*")), "dvc push put nothing on the remote"
    lock = yaml.safe_load((repo_copy / "dvc.lock").read_text())
    assert {
        "simulate@scenario2",
        "train@scenario2-lstm",
        "evaluate@scenario2-lstm",
        "export@scenario2-lstm",
        "results",
        "robustness@scenario2-race",
        "robustness-report@race",
    } <= set(lock["stages"])
    assert "| scenario2 | `race` |" in (repo_copy / "reports" / "robustness.md").read_text()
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
    # up to date but `register`, which is always_changed (DVC cannot see the MLflow store it writes to)
    assert status.returncode == 0 and status.stdout.split() == ["register:", "always", "changed"], (
        status.stdout + status.stderr
    )


# --- the git trace (#13 §3): a two-stage project, a bare "origin", a folder DVC remote, a stand-in gh --

_PREPARE = """import pathlib, yaml
lr = yaml.safe_load(open("params.yaml"))["train"]["lr"]
pathlib.Path("data").mkdir(exist_ok=True)
pathlib.Path("data/data.txt").write_text(f"{lr}\\n")
"""
_SCORE = """import json, pathlib
lr = float(pathlib.Path("data/data.txt").read_text())
pathlib.Path("metrics.json").write_text(json.dumps({"score": round(lr * 10, 3)}) + "\\n")
"""
_DVC_YAML = {
    "stages": {
        "prepare": {
            "cmd": "python prepare.py",
            "deps": ["prepare.py"],
            "params": ["train.lr"],
            "outs": ["data/data.txt"],
        },
        # a metric kept in git (cache: false): the branch commits it beside dvc.lock
        "score": {
            "cmd": "python score.py",
            "deps": ["score.py", "data/data.txt"],
            "metrics": [{"metrics.json": {"cache": False}}],
        },
    }
}
# what gh (GitHub's CLI: no GitHub here) is asked, one argument a line, and a pull request URL back
_FAKE_GH = """#!/usr/bin/env bash
printf '%s\\n' "$@" > "$FAKE_GH_ARGS"
pwd > "$FAKE_GH_ARGS.cwd"
while [ "$#" -gt 0 ]; do
    if [ "$1" = --body-file ]; then cp "$2" "$FAKE_GH_ARGS.body"; fi
    shift
done
echo https://github.example/lab/gazemimic/pull/7
"""


class Trace:
    # set by the fixture that commits and pushes the baseline
    base: str
    work: Path

    def __init__(self, tmp: Path, env: dict):
        self.tmp, self.env = tmp, env
        self.origin = tmp / "origin.git"
        self.gh_args = Path(env["FAKE_GH_ARGS"])
        self.outputs = Path(env["GITHUB_OUTPUT"])

    def git(self, cwd: Path, *args: str) -> str:
        out = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, env=self.env, timeout=60)
        assert out.returncode == 0, f"git {' '.join(args)}: {out.stderr}"
        return out.stdout.strip()

    def heads(self) -> dict[str, str]:
        refs = self.git(self.origin, "for-each-ref", "--format=%(refname:short) %(objectname)", "refs/heads/")
        return dict(line.split() for line in refs.splitlines())

    def checkout(self, name: str, rev: str | None = None) -> Path:
        """A fresh clone of origin, as actions/checkout makes it, with the script of this working tree."""
        dst = self.tmp / name
        self.git(self.tmp, "clone", "-q", str(self.origin), str(dst))
        if rev:
            self.git(dst, "checkout", "-q", rev)
        return dst

    def run(self, cwd: Path, *steps: str, env: dict | None = None) -> subprocess.CompletedProcess:
        return subprocess.run(
            ["bash", str(SCRIPT), *steps], cwd=cwd, env=env or self.env, capture_output=True, text=True, timeout=300
        )


@pytest.fixture
def trace(tmp_path, venv_env) -> Trace:
    """origin (bare) with one commit on main whose dvc.lock is up to date and whose outputs are on the DVC
    remote; the script runs with real git and real dvc, and without any git identity configured."""
    home = tmp_path / "home"
    (home / "bin").mkdir(parents=True)
    gh = home / "bin" / "gh"
    gh.write_text(_FAKE_GH)
    gh.chmod(0o755)
    (home / "gitconfig").write_text("")
    env = {k: v for k, v in venv_env.items() if not k.startswith(("GITHUB_", "GIT_", "RETRAIN_", "DVC_", "GH_"))}
    env.update(
        PATH=f"{home / 'bin'}{os.pathsep}{venv_env['PATH']}",
        HOME=str(home),
        DVC_NO_ANALYTICS="1",
        GIT_CONFIG_GLOBAL=str(home / "gitconfig"),
        GIT_CONFIG_NOSYSTEM="1",
        DVC_REMOTE_URL=str(tmp_path / "dvc-remote"),
        FAKE_GH_ARGS=str(tmp_path / "gh-args.txt"),
        GITHUB_OUTPUT=str(tmp_path / "github-output.txt"),
        GITHUB_STEP_SUMMARY=str(tmp_path / "summary.md"),
        BASELINE_REF="main",
    )
    t = Trace(tmp_path, env)
    t.git(tmp_path, "init", "-q", "--bare", "-b", "main", str(t.origin))
    work = tmp_path / "work"
    t.git(tmp_path, "init", "-q", "-b", "main", str(work))
    (work / "params.yaml").write_text("train:\n  lr: 0.1\n")
    (work / "prepare.py").write_text(_PREPARE)
    (work / "score.py").write_text(_SCORE)
    (work / "notes.md").write_text("Not a dependency of any stage.\n")
    (work / "dvc.yaml").write_text(yaml.safe_dump(_DVC_YAML, sort_keys=False))
    dvc = str(BIN / "dvc")
    for args in (["init", "-q"], ["config", "core.autostage", "true"], ["repro", "-q"]):
        out = subprocess.run([dvc, *args], cwd=work, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
    t.git(work, "add", "-A")
    t.git(work, "-c", "user.name=lab", "-c", "user.email=lab@example.invalid", "commit", "-q", "-m", "baseline")
    t.git(work, "remote", "add", "origin", str(t.origin))
    t.git(work, "push", "-q", "origin", "main")
    out = t.run(work, "remote", "push")  # the baseline's outputs on the DVC remote, as a previous run left them
    assert out.returncode == 0, out.stderr
    t.base = t.git(work, "rev-parse", "HEAD")
    t.work = work
    return t


def _lock(text: str) -> dict:
    return yaml.safe_load(text)["stages"]


@pytest.mark.slow
def test_retrain_commits_the_new_lock_on_a_branch_and_opens_its_pull_request(trace):
    # a params change lands on main: the retrain job checks that out and runs its steps
    (trace.work / "params.yaml").write_text("train:\n  lr: 0.2\n")
    trace.git(
        trace.work, "-c", "user.name=lab", "-c", "user.email=lab@example.invalid", "commit", "-q", "-am", "lr 0.2"
    )
    trace.git(trace.work, "push", "-q", "origin", "main")
    base = trace.git(trace.work, "rev-parse", "HEAD")
    ci = trace.checkout("ci")
    out = trace.run(ci, "all", "pr")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]

    heads = trace.heads()
    assert heads["main"] == base, "main itself is never pushed to"
    (branch,) = set(heads) - {"main"}
    assert re.fullmatch(rf"retrain/\d{{8}}-\d{{6}}-{base[:8]}", branch), branch
    tip = heads[branch]
    origin = trace.origin
    assert (
        trace.git(origin, "rev-parse", f"{tip}^") == base
        and trace.git(origin, "rev-list", "--count", f"{base}..{tip}") == "1"
    )
    # exactly what DVC wrote into git: the lock and the git-kept metric
    assert trace.git(origin, "diff-tree", "--no-commit-id", "--name-only", "-r", tip).split() == [
        "dvc.lock",
        "metrics.json",
    ]
    old, new = (_lock(trace.git(origin, "show", f"{rev}:dvc.lock")) for rev in (base, tip))
    assert new != old
    assert old["prepare"]["params"]["params.yaml"]["train.lr"] == 0.1  # the stale lock main still has
    assert new["prepare"]["params"]["params.yaml"]["train.lr"] == 0.2
    assert old["prepare"]["outs"][0]["md5"] != new["prepare"]["outs"][0]["md5"]
    assert json.loads(trace.git(origin, "show", f"{tip}:metrics.json")) == {"score": 2.0}
    message = trace.git(origin, "log", "-1", "--format=%an <%ae>%n%B", tip)
    assert message.startswith("github-actions[bot] <41898282+github-actions[bot]@users.noreply.github.com>")
    assert f"Retrain main@{base[:8]}: dvc.lock of dvc repro" in message and f"Base: {base}" in message

    outputs = trace.outputs.read_text()
    assert f"branch={branch}\n" in outputs and "pushed=true\n" in outputs
    assert "pr=https://github.example/lab/gazemimic/pull/7\n" in outputs
    body_path = ci / "reports" / "retrain-pr.md"
    body = body_path.read_text()
    assert base in body and "## Metrics against" in body and "## Params against" in body
    assert re.search(r"\| metrics\.json\s+\| score\s+\| 1\.0\s+\| 2\.0\s+\| 1\.0\s+\|", body), body
    assert re.search(r"\| params\.yaml\s+\| train\.lr\s+\| 0\.1\s+\| 0\.2\s+\|", body), body
    gh = trace.gh_args.read_text().splitlines()
    assert gh[:2] == ["pr", "create"]
    flags = dict(zip(gh[2::2], gh[3::2]))
    assert flags["--base"] == "main" and flags["--head"] == branch and flags["--title"].startswith("Retrain main@")
    cwd = Path(trace.gh_args.with_name(trace.gh_args.name + ".cwd").read_text().strip())
    assert (cwd / flags["--body-file"]).resolve() == body_path.resolve()
    assert trace.gh_args.with_name(trace.gh_args.name + ".body").read_text() == body  # read when called
    assert "https://github.example/lab/gazemimic/pull/7" in Path(trace.env["GITHUB_STEP_SUMMARY"]).read_text()

    # the tag job on main before the merge: its lock is not what its params produce, so no release
    # (the params are of the upstream stage of the target: --with-deps sees them)
    release_env = dict(trace.env, DVC_RELEASE_TARGETS="score")
    stale = trace.checkout("tag-stale", base)
    out = trace.run(stale, "remote", "release", env=release_env)
    assert out.returncode == 1 and "not what its code and params produce" in out.stderr, out.stderr
    # after the merge (a fast-forward here): the tag job pulls the new lock's outputs off the DVC remote
    trace.git(origin, "update-ref", "refs/heads/main", tip, base)
    merged = trace.checkout("tag-merged")
    out = trace.run(merged, "remote", "release", env=release_env)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert (merged / "data" / "data.txt").read_text() == "0.2\n"
    assert json.loads((merged / "metrics.json").read_text()) == {"score": 2.0}


@pytest.mark.slow
def test_retrain_with_nothing_changed_pushes_nothing(trace):
    before = trace.heads()
    ci = trace.checkout("ci")
    out = trace.run(ci, "all", "pr")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "nothing changed" in out.stderr and "no pull request" in out.stderr
    assert trace.heads() == before and not trace.gh_args.exists()
    assert trace.outputs.read_text().splitlines() == ["pushed=false"]
    assert trace.git(ci, "status", "--porcelain", "--untracked-files=no") == ""
    assert trace.git(ci, "rev-parse", "--abbrev-ref", "HEAD") == "main"

    # a change that is not DVC's (its commit would not produce the lock) or a stale workspace: refused
    (ci / "notes.md").write_text("An uncommitted edit.\n")
    out = trace.run(ci, "branch")
    assert out.returncode == 1 and "files other than DVC's differ" in out.stderr and "notes.md" in out.stderr
    trace.git(ci, "checkout", "-q", "--", "notes.md")
    (ci / "params.yaml").write_text("train:\n  lr: 0.3\n")
    out = trace.run(ci, "branch")
    assert out.returncode == 1 and "not what dvc.lock says" in out.stderr, out.stderr
    assert trace.heads() == before and not trace.gh_args.exists()
