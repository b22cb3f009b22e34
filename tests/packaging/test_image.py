"""The runtime image for real: built by `gazemimic package` from the local Debian base with the test
model, then run with no network on the scenario's replay and the sim robot, against the stand-in
NAOqi over loopback, and checked for its user, its contents and its HEALTHCHECK."""

from __future__ import annotations

import io
import json
import os
import subprocess
import tarfile
import time
import uuid
from pathlib import Path

import pytest

from gazemimic.packaging.builders import oci_archive_info

pytestmark = pytest.mark.image  # on the worker of the packaged images (tests/conftest.py ONE_WORKER)

REPO_ROOT = Path(__file__).resolve().parents[2]

SCENARIO_IN_IMAGE = "/opt/gazemimic/model/scenario.yaml"
REPLAY = f"replay:{SCENARIO_IN_IMAGE}"
MAX_IMAGE_MB = 400


def _run(argv, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def _records(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture
def container(packaged):
    """A unique container name, removed afterwards."""
    name = f"gazemimic-test-{uuid.uuid4().hex[:10]}"
    yield name
    _run(packaged["_runner"].stop_cmd(name), 60)


def test_image_json_archive_labels_and_size(packaged):
    info = packaged
    assert info["tag"].endswith(":" + f"{info['version']}-scenario2")
    assert info["builder"] in ("docker", "podman", "buildah")
    assert info["size_bytes"] and info["size_mb"] < MAX_IMAGE_MB, f"image is {info['size_mb']} MB"
    on_disk = json.loads((packaged["_out"] / "image.json").read_text())
    assert on_disk["tag"] == info["tag"] and on_disk["digest"] == info["digest"]
    layout = oci_archive_info(packaged["_out"] / "scenario2.oci.tar")
    assert layout["oci"] and layout["manifest_digest"] == info["digest"] and layout["layers"] >= 2
    labels = info["labels"]
    assert labels["io.gazemimic.model.sha256"] == info["model_sha256"]
    assert labels["io.gazemimic.scenario"] == "scenario2"
    assert labels["org.opencontainers.image.revision"] == info["git_commit"]
    assert labels["org.opencontainers.image.base.name"] == info["base_image"]
    assert info["healthcheck"] and "gazemimic.runtime.health" in " ".join(info["healthcheck"])
    # what travels in the archive: the labels, and the health command as a label where the OCI config
    # cannot carry the HEALTHCHECK itself
    assert layout["labels"]["io.gazemimic.model.sha256"] == info["model_sha256"]
    assert layout["labels"]["org.opencontainers.image.revision"] == info["git_commit"]
    assert info["health_cmd_label"] == layout["labels"]["io.gazemimic.healthcheck"]
    assert info["archive_healthcheck"] == layout["healthcheck"]
    if not layout["healthcheck"]:
        assert any("--health-cmd" in line for line in info["_lines"]), "the stage says how to get the health check back"
    runner = packaged["_runner"]
    # the build stage's image does not pile up build after build: none of ours is left dangling (how many
    # the prune removed depends on what the store held before, so that count is not the test)
    if info["builder"] in ("podman", "docker"):
        assert info["pruned_dangling_images"] >= 0
        left = _run(
            [
                *runner.base(),
                "images",
                "--quiet",
                "--filter",
                "dangling=true",
                "--filter",
                "label=io.gazemimic.build-stage",
            ]
        )
        assert left.returncode == 0 and left.stdout.strip() == "", left.stdout + left.stderr
    assert info["user"] and not info["user"].startswith(("0", "root"))
    print(
        f"\nimage {info['tag']}: {info['size_mb']} MB, archive {info['archive_bytes'] / 1e6:.0f} MB, "
        f"package {info['_seconds']:.0f} s ({info['builder']}, base {info['base_image']})"
    )


def test_replay_on_the_sim_robot_without_network(packaged, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.chmod(out, 0o777)  # the image's user (10001) writes the log
    # bare `replay:` is the scenario the model card carries; the other tests name the file it is written to
    argv = packaged["_runner"].run_cmd(
        packaged["tag"],
        ["--perception", "replay:", "--robot", "sim", "--duration", "5", "--log", "/out/run.jsonl"],
        network="none",
        volumes=[f"{out}:/out"],
    )
    t0 = time.monotonic()
    proc = _run(argv, timeout=120)
    wall = time.monotonic() - t0
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-3000:]
    assert wall >= 4.5, "5 s of loop time run in real time"
    assert "robot loop: replay:" in text and "-> sim at 10 Hz" in text
    assert "robot loop done: 50 steps" in text and "stopped by duration" in text
    records = _records(out / "run.jsonl")
    assert [r["step"] for r in records] == list(range(50))
    assert all(r["state"] == "filling" for r in records[:29]) and all(r["state"] == "model" for r in records[29:])
    assert all(r["proba"] is not None and abs(sum(r["proba"]) - 1) < 1e-3 for r in records[29:])
    assert max(abs(r["yaw_deg"]) for r in records) <= 119.5


def test_drives_the_standin_naoqi_over_loopback(packaged, tmp_path):
    from rt_helpers import StandIn, assert_every_command_accounted_for, free_port, robot_stats

    runner = packaged["_runner"]
    standin = StandIn(free_port(), tmp_path)
    standin.start()
    try:
        argv = runner.run_cmd(
            packaged["tag"],
            ["--perception", REPLAY, "--duration", "20", "--speed", "5"],
            network="host",
            env={"NAO_URL": f"nao://127.0.0.1:{standin.port}"},
        )
        proc = _run(argv, timeout=120)
        text = proc.stdout + proc.stderr
        assert proc.returncode == 0, text[-3000:]
        assert f"connected to NAO at tcp://127.0.0.1:{standin.port}" in text
        assert "robot loop done: 200 steps" in text
        calls = standin.calls()
        moves = [c for c in calls if c[2] == "setAngles"]
        assert all(c[3][0] == "HeadYaw" for c in moves)
        stats = robot_stats(text)
        assert_every_command_accounted_for(stats, 200, len(moves))
        assert stats["failed"] == 0 and stats["sent"] >= 100, stats  # 5x: a 20 ms step, some superseded
        assert any(abs(c[3][1]) > 0.05 for c in moves), "the head turned at least once"
        assert moves[-1][3][1] == 0.0, "the head returns ahead at the end"
        setup = [(c[1], c[2], tuple(c[3])) for c in calls[: calls.index(moves[0])]]
        assert ("ALAutonomousLife", "setState", ("disabled",)) in setup
    finally:
        standin.kill()


def test_runs_as_non_root_without_the_training_stack(packaged):
    code = (
        "import importlib.util as u, json, os; print(json.dumps({'uid': os.getuid(), 'found': [m for m in "
        "('torch', 'lightning', 'mlflow', 'pandas', 'dvc', 'pip') if u.find_spec(m)], "
        "'needed': [m for m in ('onnxruntime', 'numpy', 'qi', 'yaml', 'pydantic', 'gazemimic') if u.find_spec(m)]}))"
    )
    proc = _run(packaged["_runner"].run_cmd(packaged["tag"], ["-c", code], network="none", entrypoint="python"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen["uid"] != 0
    assert seen["found"] == []
    assert seen["needed"] == ["onnxruntime", "numpy", "qi", "yaml", "pydantic", "gazemimic"]


def test_entrypoint_defaults_come_from_the_environment(packaged):
    """No flags but --duration: MODEL, PERCEPTION (udp on 0.0.0.0 via BIND) and NAO_URL (sim) of the image."""
    proc = _run(packaged["_runner"].run_cmd(packaged["tag"], ["--duration", "1.5"], network="none"), timeout=60)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-3000:]
    assert "robot loop: udp://0.0.0.0:5005 -> sim" in text and "model /opt/gazemimic/model/model.onnx" in text


def test_healthcheck_passes_while_the_loop_runs(packaged, container):
    runner = packaged["_runner"]
    argv = runner.run_cmd(
        packaged["tag"],
        ["--perception", REPLAY, "--duration", "60"],
        name=container,
        network="none",
        detach=True,
        remove=False,
    )
    started = _run(argv, timeout=60)
    assert started.returncode == 0, started.stderr[-2000:]
    health = ["python", "-m", "gazemimic.runtime.health", "/tmp/gazemimic/status.json"]
    deadline = time.monotonic() + 30
    while True:
        direct = _run(runner.exec_cmd(container, health), timeout=30)
        if direct.returncode == 0 or time.monotonic() > deadline:
            break
        time.sleep(1)
    assert direct.returncode == 0, direct.stdout + direct.stderr
    assert direct.stdout.startswith("ok: step")
    if runner.name == "podman":  # the image's own HEALTHCHECK command, run on demand
        hc = _run(runner.healthcheck_cmd(container), timeout=60)
        assert hc.returncode == 0, hc.stdout + hc.stderr
    stale = _run(runner.exec_cmd(container, ["python", "-m", "gazemimic.runtime.health", "/tmp/no-such-status.json"]))
    assert stale.returncode == 1
    user = _run(runner.exec_cmd(container, ["id", "-u"]))
    assert user.stdout.strip() == "10001"


def test_dockerignore_lets_only_the_allow_list_into_a_repo_root_context(packaged, image_builder, tmp_path):
    """`docker build .` at the repository root: the .dockerignore keeps .venv, data/, mlruns, the DVC
    cache, models' other files and caches out, and lets exported models in."""
    from gazemimic.packaging.builders import BuildSpec, run

    repo = tmp_path / "repo"
    keep = [
        "Dockerfile",
        "pyproject.toml",
        "README.md",
        "constraints.txt",
        "src/gazemimic/cli.py",
        "models/scenario2/lstm/model.onnx",
        "models/scenario2/lstm/model.json",
    ]
    drop = [
        ".venv/bin/python",
        "data/raw/sim/P01.csv",
        "mlruns/0/meta.yaml",
        ".dvc/cache/files/md5/ab/cd",
        "mlflow.db",
        "models/scenario2/lstm/model.ckpt",
        "models/registry.json",
        "models/image/scenario2.oci.tar",
        "src/gazemimic/__pycache__/cli.cpython-311.pyc",
        "src/gazemimic.egg-info/PKG-INFO",
        ".git/HEAD",
        "notes.txt",
    ]
    for rel in keep + drop:
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text("x")
    (repo / ".dockerignore").write_text((REPO_ROOT / ".dockerignore").read_text())
    dockerfile = tmp_path / "Dockerfile.context"
    dockerfile.write_text(f"FROM {packaged['base_image']}\nCOPY . /ctx\n")
    tag = f"localhost/gazemimic-context-test-{uuid.uuid4().hex[:8]}"
    rc, out, err = run(image_builder.build_cmd(BuildSpec(context=repo, tag=tag, dockerfile=dockerfile)), 300)
    assert rc == 0, (out + err)[-2000:]
    try:
        runner = packaged["_runner"]
        listing = _run(runner.run_cmd(tag, ["/ctx", "-type", "f"], network="none", entrypoint="find"))
        assert listing.returncode == 0, listing.stderr
        got = sorted(line[len("/ctx/") :] for line in listing.stdout.split())
        assert got == sorted(keep + [".dockerignore"]) or got == sorted(keep), got
    finally:
        run(image_builder.remove_cmd(tag), 120)


def _retagged_archive(archive: Path, out: Path, ref: str) -> Path:
    """A copy of an OCI archive whose index names `ref`, so loading it leaves the built tag alone."""
    with tarfile.open(archive) as src, tarfile.open(out, "w") as dst:
        for member in src.getmembers():
            data = src.extractfile(member) if member.isfile() else None
            if member.name.lstrip("./") == "index.json" and data is not None:
                index = json.loads(data.read())
                for m in index["manifests"]:
                    m.setdefault("annotations", {})["org.opencontainers.image.ref.name"] = ref
                raw = json.dumps(index).encode()
                member.size = len(raw)
                data = io.BytesIO(raw)
            dst.addfile(member, data)
    return out


def test_the_archive_loads_and_its_label_restores_the_health_check(packaged, tmp_path):
    """What a deployer does with models/image/<scenario>.oci.tar: load it, run it with the health
    command from its label, and ask for the health status."""
    runner = packaged["_runner"]
    if runner.name != "podman":
        pytest.skip(f"loading and health-checking the archive is checked with podman (runner: {runner.name})")
    ref = f"localhost/gazemimic-archive-test-{uuid.uuid4().hex[:8]}:1"
    archive = _retagged_archive(packaged["_out"] / "scenario2.oci.tar", tmp_path / "copy.oci.tar", ref)
    base = runner.base()
    loaded = _run([*base, "load", "--input", str(archive)], timeout=300)
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    name = f"gazemimic-archive-{uuid.uuid4().hex[:8]}"
    try:
        health_cmd = packaged["health_cmd_label"]
        argv = runner.run_cmd(
            ref,
            ["--perception", "replay:", "--duration", "60"],
            name=name,
            network="none",
            detach=True,
            remove=False,
            extra=["--health-cmd", health_cmd, "--health-interval", "disable"],
        )
        started = _run(argv, timeout=60)
        assert started.returncode == 0, started.stderr[-2000:]
        deadline = time.monotonic() + 30
        while True:
            hc = _run(runner.healthcheck_cmd(name), timeout=60)
            if hc.returncode == 0 or time.monotonic() > deadline:
                break
            time.sleep(1)
        assert hc.returncode == 0, hc.stdout + hc.stderr
    finally:
        _run(runner.stop_cmd(name), 60)
        _run([*base, "rmi", "--force", ref], 120)
