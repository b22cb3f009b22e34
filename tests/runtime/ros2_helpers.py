"""Helpers of the ROS 2 tests: the private network namespace, the prerequisites (skip with a reason,
or fail when GAZEMIMIC_ROS2_TESTS=require, as .ci/run sets), and one round trip."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REQUIRE = os.environ.get("GAZEMIMIC_ROS2_TESTS", "") == "require"
NETNS_PREFIX = ["unshare", "-n", "sh", "-c", 'ip link set lo up && ip link set lo multicast on && exec "$@"', "netns"]


def missing(reason: str):
    """Skip, or fail where the ROS 2 tests are required (CI)."""
    if REQUIRE:
        pytest.fail(f"GAZEMIMIC_ROS2_TESTS=require: {reason}")
    pytest.skip(reason)


def netns_reason() -> str | None:
    if not shutil.which("unshare") or not shutil.which("ip"):
        return "needs unshare (util-linux) and ip (iproute2) for a private network namespace"
    probe = subprocess.run([*NETNS_PREFIX, "true"], capture_output=True, text=True, timeout=20)
    if probe.returncode != 0:
        why = probe.stderr.strip()[-200:]
        return f"cannot make a private network namespace (unshare -n; root or user namespaces): {why}"
    return None


def require_cyclonedds() -> None:
    try:
        import cyclonedds  # noqa: F401
    except ImportError:
        missing("cyclonedds is not installed (pip install -c constraints.txt -e '.[ros2]')")
    reason = netns_reason()
    if reason:
        missing(reason)


def round_trip(
    tmp_path: Path,
    *,
    model: Path,
    backend: str,
    peer_python: str,
    script: dict,
    perception: str = "ros2:",
    robot: str = "ros2:",
    robot_duration_s: float | None = None,
    robot_args: tuple = (),
    timeout_s: float = 120,
    robot_rclpy: bool = False,
) -> dict:
    """Run ros2_run.py in a fresh network namespace; return its outputs. The log's `t` is the peer script's
    clock (when the script's events happen; the loop's own time is `loop_t`)."""
    out = tmp_path / "rt"
    out.mkdir(exist_ok=True)
    cfg = {
        "out_dir": str(out),
        "model": str(model),
        "backend": backend,
        "peer_python": peer_python,
        "script": script,
        "perception": perception,
        "robot": robot,
        "robot_duration_s": robot_duration_s or script["duration_s"] - 0.5,  # both start at the script's 0
        "robot_args": list(robot_args),
        "domain": 17,
        "robot_rclpy": robot_rclpy,  # the runtime as an rclpy node (transport=rclpy), not bare Cyclone DDS
    }
    (out / "cfg.json").write_text(json.dumps(cfg))
    proc = subprocess.run(
        [*NETNS_PREFIX, sys.executable, str(HERE / "ros2_run.py"), str(out / "cfg.json")],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    robot_out = (out / "robot.out").read_text() if (out / "robot.out").exists() else ""
    peer_err = (out / "peer.err").read_text() if (out / "peer.err").exists() else ""
    assert proc.returncode == 0, f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}\npeer: {peer_err[-2000:]}"
    rcs = json.loads((out / "rcs.json").read_text())
    assert rcs == {"robot": 0, "peer": 0}, f"{rcs}\nrobot:\n{robot_out[-3000:]}\npeer:\n{peer_err[-3000:]}"
    from rt_helpers import read_log

    peer = json.loads((out / "peer.json").read_text())
    log = read_log(out / "run.jsonl")
    for rec in log:  # each step on the script's clock: the robot starts after the peer, later under load
        rec["loop_t"], rec["t"] = rec["t"], round(rec["wall"] - peer["start_wall"], 3)
    return {
        "log": log,
        "peer": peer,
        "robot_out": robot_out,
        "peer_err": peer_err,
        "status": json.loads((out / "status.json").read_text()),
    }
