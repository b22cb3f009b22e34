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
    robot = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gazemimic.cli",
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
            str(out / "run.jsonl"),
            "--status-file",
            str(out / "status.json"),
            *cfg.get("robot_args", []),
        ],
        stdout=(out / "robot.out").open("w"),
        stderr=subprocess.STDOUT,
        env=env,
        cwd=out,
    )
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
