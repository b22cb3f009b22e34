"""docs/deploy/: the podman quadlet (a systemd unit) and the compose file a lab runs the image with for months
(issue #26 §4). Both give the same container; the unit parses (with podman's own generator, where this
podman has one); and the image runs with exactly the unit's options: host network, the health check, the
logs on a named volume, SIGTERM a clean stop, and a restart keeping the log of the run before."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
import uuid
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
QUADLET = REPO / "docs/deploy/gazemimic.container"
COMPOSE = REPO / "docs/deploy/compose.yaml"
# [Container] keys of podman-container.unit(5) -> the `podman run` option each becomes (the keys the unit uses)
RUN_OPTION = {
    "ContainerName": "--name",
    "Network": "--network",
    "Environment": "--env",
    "Volume": "--volume",
    "HealthCmd": "--health-cmd",
    "HealthInterval": "--health-interval",
    "HealthTimeout": "--health-timeout",
    "HealthRetries": "--health-retries",
    "HealthStartPeriod": "--health-start-period",
}
DDS_ENV = {"ROS_DOMAIN_ID", "CYCLONEDDS_URI"}  # read by DDS itself (the ROS 2 variant)
SITE = ("PERCEPTION", "NAO_URL")  # the lab's own sensor and robot: the test has a replay and the sim robot


def read_unit(path: Path) -> dict[str, list[tuple[str, str]]]:
    """A systemd unit file (systemd.syntax(7): sections, `Key=value` lines, `#`/`;` comments, repeated
    keys kept in order); a line that is none of these fails, as systemd would warn about it."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], [])
            continue
        key, sep, value = line.partition("=")
        assert sep and current is not None and re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", key.strip()), f"{path}:{n}: {raw}"
        current.append((key.strip(), value.strip()))
    return sections


def quadlet_container(path: Path = QUADLET) -> tuple[str, list[tuple[str, str]], dict[str, str]]:
    """(image, the `podman run` options of its [Container] section, its [Service] section)."""
    unit = read_unit(path)
    image, options = None, []
    for key, value in unit["Container"]:
        if key == "Image":
            image = value
        else:
            assert key in RUN_OPTION, f"{path}: [Container] {key}= is not a key this test knows"
            options.append((RUN_OPTION[key], value))
    assert image
    return image, options, dict(unit.get("Service", []))


def compose_container(path: Path = COMPOSE) -> tuple[str, list[tuple[str, str]], dict]:
    """(image with its ${VAR:-default} default, the `podman run` options of the one service, the service)."""
    spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    (service,) = spec["services"].values()
    image = re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", service["image"])
    health = service["healthcheck"]
    kind, *command = health["test"]
    assert kind == "CMD-SHELL" and len(command) == 1  # podman's --health-cmd string form runs through the shell
    options = [("--name", service["container_name"]), ("--network", service["network_mode"])]
    options += [("--env", f"{k}={v}") for k, v in service["environment"].items()]
    options += [("--volume", v) for v in service["volumes"]]
    options += [
        ("--health-cmd", command[0]),
        ("--health-interval", health["interval"]),
        ("--health-timeout", health["timeout"]),
        ("--health-retries", str(health["retries"])),
        ("--health-start-period", health["start_period"]),
    ]
    for volume in service["volumes"]:  # a named volume is declared at the top level
        assert volume.split(":")[0] in (spec.get("volumes") or {}), volume
    return image, options, service


def test_the_unit_and_the_compose_file_run_the_same_container():
    from gazemimic.stages.robot import ROBOT_ENV_DEFAULTS

    q_image, q_options, q_service = quadlet_container()
    c_image, c_options, c_service = compose_container()
    assert q_image == c_image
    assert sorted(q_options) == sorted(c_options)
    assert q_service["Restart"] == c_service["restart"] == "on-failure"
    assert int(q_service["TimeoutStopSec"]) == int(c_service["stop_grace_period"].rstrip("s"))
    options = dict(q_options)
    assert options["--network"] == "host"  # DDS discovery and the Kinect's UDP
    env = dict(v.split("=", 1) for f, v in q_options if f == "--env")
    unread = set(env) - set(ROBOT_ENV_DEFAULTS.values()) - DDS_ENV
    assert not unread, f"not read by `gazemimic robot` (a misspelt setting would be ignored): {unread}"
    volume, mount = options["--volume"].split(":")[:2]
    assert not volume.startswith("/") and env["LOG_FILE"].startswith(mount + "/"), "the log lands on the volume"
    # the health check is the image's own (Dockerfile HEALTHCHECK), on the status file the image writes
    dockerfile = (REPO / "Dockerfile").read_text(encoding="utf-8")
    assert options["--health-cmd"] == "python -m gazemimic.runtime.health /tmp/gazemimic/status.json"
    assert 'CMD python -m gazemimic.runtime.health "$STATUS_FILE"' in dockerfile
    assert "STATUS_FILE=/tmp/gazemimic/status.json" in dockerfile


def _generator() -> str | None:
    for path in ("/usr/libexec/podman/quadlet", "/usr/lib/systemd/system-generators/podman-system-generator"):
        if Path(path).exists():
            return path
    return shutil.which("quadlet")


def test_podman_s_generator_reads_the_unit(tmp_path):
    generator = _generator()
    if generator is None:  # podman < 4.4 (this one: `podman --version`) has no quadlet generator
        pytest.skip("no quadlet generator here (podman >= 4.4 has one): the unit is read by read_unit only")
    units = tmp_path / "units"
    units.mkdir()
    shutil.copy2(QUADLET, units / QUADLET.name)
    proc = subprocess.run(
        [generator, "-dryrun", "-user"],
        env={"QUADLET_UNIT_DIRS": str(units), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    exec_start = next(line for line in proc.stdout.splitlines() if line.startswith("ExecStart="))
    for flag, value in quadlet_container()[1]:
        assert flag in exec_start and value.split("=", 1)[-1].split()[0] in exec_start, (flag, value)
    assert "Restart=on-failure" in proc.stdout


def _run(argv, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def test_the_image_runs_for_months_with_the_unit_s_options(packaged):
    runner = packaged["_runner"]
    if runner.name != "podman":
        pytest.skip(f"the quadlet is podman's (runner: {runner.name})")
    _, options, _ = quadlet_container()
    suffix = uuid.uuid4().hex[:10]
    name, volume = f"gazemimic-deploy-{suffix}", f"gazemimic-logs-{suffix}"
    argv = []
    for flag, value in options:  # exactly the unit's, but the lab's sensor and robot, and names of this run
        if flag == "--env" and value.split("=", 1)[0] in SITE:
            value = {"PERCEPTION": "PERCEPTION=replay:", "NAO_URL": "NAO_URL=sim"}[value.split("=", 1)[0]]
        elif flag == "--name":
            value = name
        elif flag == "--volume":
            value = value.replace("gazemimic-logs", volume, 1)
        argv += [flag, value]
    base = runner.base()
    try:
        started = _run(runner.run_cmd(packaged["tag"], detach=True, remove=False, extra=argv), timeout=60)
        assert started.returncode == 0, started.stderr[-2000:]
        deadline = time.monotonic() + 60
        while True:  # the unit's own HealthCmd, run on demand (systemd's timer runs it every HealthInterval)
            health = _run(runner.healthcheck_cmd(name), timeout=60)
            if health.returncode == 0 or time.monotonic() > deadline:
                break
            time.sleep(1)
        assert health.returncode == 0, health.stdout + health.stderr
        inspect = json.loads(_run([*base, "inspect", name]).stdout)[0]
        assert inspect["HostConfig"]["NetworkMode"] == "host"
        (mount,) = [m for m in inspect["Mounts"] if m.get("Name") == volume]
        assert mount["Destination"] == "/var/log/gazemimic"
        first = _run(runner.exec_cmd(name, ["head", "-n", "1", "/var/log/gazemimic/run.jsonl"]))
        assert first.returncode == 0 and json.loads(first.stdout)["step"] == 0, first.stdout + first.stderr
        stopped = _run([*base, "stop", "--time", "30", name], timeout=90)  # SIGTERM, as systemd stops it
        assert stopped.returncode == 0, stopped.stderr
        state = json.loads(_run([*base, "inspect", name]).stdout)[0]["State"]
        assert state["ExitCode"] == 0, "SIGTERM is a clean stop (head ahead, stiffness released), not a failure"
        restarted = _run([*base, "start", name], timeout=60)  # what Restart=on-failure does after a failure
        assert restarted.returncode == 0, restarted.stderr
        deadline = time.monotonic() + 60
        while True:
            kept = _run(runner.exec_cmd(name, ["head", "-n", "1", "/var/log/gazemimic/run.jsonl.1"]))
            if kept.returncode == 0 or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        assert kept.returncode == 0 and json.loads(kept.stdout)["step"] == 0, "the log of the run before is kept"
    finally:
        _run([*base, "rm", "--force", name], 60)
        _run([*base, "volume", "rm", "--force", volume], 60)
