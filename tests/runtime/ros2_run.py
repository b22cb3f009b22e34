"""One ROS 2 round trip, run by the tests inside a private network namespace (ros2_helpers.in_netns):
the peer (ros2_peer.py, rclpy or Cyclone) and `gazemimic robot --perception ros2: --robot ros2:`,
both bounded; their outputs land in OUT_DIR (peer.json, run.jsonl, robot.out, peer.err).

    python ros2_run.py CONFIG.json
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def rclpy_paths(python: Path) -> tuple[Path, list[str]]:
    """(site-packages, library folders) of the ros-* wheels' venv: what a sourced ROS installation puts on
    PYTHONPATH and LD_LIBRARY_PATH (the wheels' bootstrapper would re-exec its own python with them)."""
    venv = python.parent.parent
    site = next((venv / "lib").glob("python3*/site-packages"))
    return site, [str(venv / "lib"), *(str(p) for p in sorted(site.glob("ros_*.libs")))]


def _start_script_when_up(peer: subprocess.Popen, robot: subprocess.Popen, log: Path, guard_s: float = 60.0) -> None:
    """Tell the peer to start its script once the robot has logged its first step (or has exited): the
    scene's 0 is then the runtime's start, however long the machine took to get it there. `guard_s` only
    guards against a hang."""
    deadline = time.monotonic() + guard_s
    while robot.poll() is None and time.monotonic() < deadline:
        if log.exists() and log.stat().st_size > 0:
            break
        time.sleep(0.02)
    assert peer.stdin is not None  # stdin=PIPE
    try:
        peer.stdin.write("go\n")
        peer.stdin.close()
    except BrokenPipeError:  # the peer is gone already: its exit code tells
        pass


def main() -> int:
    cfg = json.loads(Path(sys.argv[1]).read_text())
    out = Path(cfg["out_dir"])
    env = dict(os.environ, ROS_DOMAIN_ID=str(cfg.get("domain", 0)), PYTHONUNBUFFERED="1")
    env.pop("CYCLONEDDS_URI", None)
    peer_env = dict(env, **cfg.get("peer_env", {}))
    script = out / "script.json"
    script.write_text(json.dumps(cfg["script"]))
    peer = subprocess.Popen(
        [cfg["peer_python"], str(HERE / "ros2_peer.py"), cfg["backend"], str(script), str(out / "peer.json")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=(out / "peer.err").open("w"),
        text=True,
        env=peer_env,
        cwd=out,
    )
    assert peer.stdout is not None  # stdout=PIPE
    line = peer.stdout.readline()
    if not line.startswith("ready"):
        peer.kill()
        print("peer did not start", file=sys.stderr)
        return 3
    log = out / "run.jsonl"  # the robot's log: its first step starts the peer's script
    robot_env, launcher = dict(env), ["-m", "gazemimic.cli"]
    if cfg.get("robot_rclpy"):  # the runtime as a ROS 2 node: rclpy from the peer's venv, as a sourced ROS install
        site, libs = rclpy_paths(Path(cfg["peer_python"]))
        robot_env.update(LD_LIBRARY_PATH=os.pathsep.join(libs), _ROS_WHEELS_BOOTSTRAP_COMPLETE="1")
        launcher = ["-c", f"import site, sys; site.addsitedir({str(site)!r}); from gazemimic.cli import main; "
                    "sys.exit(main(sys.argv[1:]))"]  # fmt: skip
    robot = subprocess.Popen(
        [
            sys.executable,
            *launcher,
            "robot",
            "--model",
            cfg["model"],
            "--perception",
            cfg["perception"],
            "--robot",
            cfg["robot"],
            "--duration",
            str(cfg["robot_duration_s"]),
            "--log",
            str(log),
            "--status-file",
            str(out / "status.json"),
            *cfg.get("robot_args", []),
        ],
        stdout=(out / "robot.out").open("w"),
        stderr=subprocess.STDOUT,
        env=robot_env,
        cwd=out,
    )
    _start_script_when_up(peer, robot, log)
    deadline = time.monotonic() + cfg["script"]["duration_s"] + 40
    rcs: dict[str, int | str] = {}
    for name, proc in (("robot", robot), ("peer", peer)):
        try:
            rcs[name] = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            rcs[name] = "timeout"
    (out / "rcs.json").write_text(json.dumps(rcs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
