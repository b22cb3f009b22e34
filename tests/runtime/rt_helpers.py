"""Helpers of the runtime tests (the fixtures in conftest.py use them too)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SCENARIO2 = REPO / "data" / "scenarios" / "scenario2.yaml"
SMALL_ROOM = REPO / "tests" / "fixtures" / "rooms" / "smallroom.yaml"  # 1 person, 2 objects, 6 columns


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class StandIn:
    """tests/runtime/naoqi_standin.py in a child process on a fixed loopback port."""

    def __init__(self, port: int, log_dir: Path):
        self.port = port
        self.url = f"tcp://127.0.0.1:{port}"
        self.log_dir = log_dir
        self.proc: subprocess.Popen | None = None
        self.generation = 0

    def start(self, timeout_s: float = 20.0) -> None:
        self.generation += 1
        log = (self.log_dir / f"standin{self.generation}.log").open("w")
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "naoqi_standin.py"), str(self.port)],
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
        )
        assert self.proc.stdout is not None  # stdout=PIPE
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if line.startswith("ready"):
                return
            if not line and self.proc.poll() is not None:
                break
        self.kill()
        raise RuntimeError(
            f"stand-in NAOqi did not start: {(self.log_dir / f'standin{self.generation}.log').read_text()[-2000:]}"
        )

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def _service(self):
        import qi

        session = qi.Session()
        session.connect(self.url)
        return session, session.service("GazemimicStandin")

    def calls(self, service: str | None = None, method: str | None = None) -> list:
        """[wall time, service, method, args] of every call this process received."""
        session, standin = self._service()
        try:
            calls = standin.getCalls()
        finally:
            session.close()
        return [c for c in calls if (service is None or c[1] == service) and (method is None or c[2] == method)]

    def state(self) -> list:
        """[head yaw rad, head stiffness, autonomous life state, basic awareness enabled]"""
        session, standin = self._service()
        try:
            return list(standin.getState())
        finally:
            session.close()


def robot_cmd(model: Path, perception: str, robot: str, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "gazemimic.cli",
        "robot",
        "--model",
        str(model),
        "--perception",
        perception,
        "--robot",
        robot,
        *extra,
    ]


def start_robot(cmd: list[str], cwd: Path) -> subprocess.Popen:
    """`gazemimic robot` in a child process; cwd has no params.yaml, so the runtime defaults apply
    (as in the runtime container)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


def robot_stats(out: str) -> dict:
    """The robot's counters from the run's last line ("robot loop done: ... robot {json}")."""
    done = [line for line in out.splitlines() if "robot loop done:" in line]
    assert done, f"no 'robot loop done' line:\n{out[-3000:]}"
    return json.loads(done[-1].split("; robot ", 1)[1])


def assert_every_command_accounted_for(stats: dict, steps: int, received: int | None) -> None:
    """One command per loop step; each one sent, superseded in the one-slot mailbox, stale or failed;
    and the robot received exactly the sent ones plus the close's head-ahead (`received`: the
    setAngles one robot recorded; None where two stand-ins shared the run)."""
    assert stats["commands"] == steps, stats
    assert stats["sent"] + stats["superseded"] + stats["stale"] + stats["failed"] == stats["commands"], stats
    if received is not None:
        assert received == stats["sent"] + 1, (received, stats)


def read_log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def wait_for(predicate, timeout_s: float, interval_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval_s)
    return predicate()


def paced_loop(
    model: Path, tmp_path: Path, duration_s: float, *, perception=None, clock=None, scenario: Path | None = None, **kw
):
    """The loop in process on a manual clock (paced as on the robot, in no real time, the same under any
    load), replaying `scenario` (scenario 2) to the sim robot, with its log and status file in tmp_path;
    `perception` takes the replay's place."""
    from gazemimic.config import RuntimeParams
    from gazemimic.runtime.app import build_loop
    from gazemimic.runtime.clock import ManualClock

    loop = build_loop(
        model,
        f"replay:{scenario or SCENARIO2}",
        "sim",
        RuntimeParams(),
        duration_s=duration_s,
        log_path=tmp_path / "run.jsonl",
        status_path=tmp_path / "status.json",
        clock=clock or ManualClock(),
        **kw,
    )
    if perception is not None:
        loop.perception.close()
        loop.perception = perception
    return loop
