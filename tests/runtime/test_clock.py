"""The loop's pacing, driven through its own clock: deadlines, a late step caught up, a stall skipped and
counted, a stop during a wait. No test here sleeps or reads the machine's time, so none depends on load."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from rt_helpers import paced_loop, read_log

from gazemimic.runtime.app import run_loop
from gazemimic.runtime.clock import ManualClock, SystemClock
from gazemimic.runtime.loop import MAX_CATCHUP_S


class StallingPerception:
    """Someone in the room from t = 0; at loop time `stall_at` a poll takes `stall_s` of the clock (a
    slow sensor read, a swap to disk) and, when `stop_at` is reached, the loop is told to stop."""

    name = "stalling"
    finished = False

    def __init__(self, clock: ManualClock, stall_at: float = 1e9, stall_s: float = 0.0):
        self.clock, self.stall_at, self.stall_s = clock, stall_at, stall_s
        self.row = np.zeros(24, dtype=np.float32)
        self.row[16] = 1.0  # scenario 2's door_open
        self.last_update: float | None = None
        self.polled: list[float] = []

    def poll(self, t: float) -> None:
        self.polled.append(t)
        if abs(t - self.stall_at) < 1e-9:
            self.clock.advance(self.stall_s)
        self.last_update = t

    def features(self):
        return self.row

    def close(self):
        pass


def test_the_manual_clock_moves_only_when_told_or_waited_on():
    clock = ManualClock(start=2.0, epoch=1_000.0)
    stop = threading.Event()
    assert (clock.monotonic(), clock.wall()) == (2.0, 1_000.0)
    assert clock.wait(stop, 0.25) is False and clock.monotonic() == 2.25
    clock.advance(0.75)
    assert clock.monotonic() == 3.0 and clock.wall() == 1_001.0
    stop.set()
    assert clock.wait(stop, 5.0) is True and clock.monotonic() == 3.0, "a set stop ends the wait at once"
    with pytest.raises(ValueError, match="does not go back"):
        clock.advance(-0.1)
    with pytest.raises(ValueError):
        clock.advance(float("nan"))


def test_the_system_clock_waits_on_the_stop_event():
    stop = threading.Event()
    stop.set()
    clock = SystemClock()
    assert clock.wait(stop, 30.0) is True
    assert clock.monotonic() <= clock.monotonic()


def test_a_paced_loop_runs_every_step_on_its_deadline(salience_model, tmp_path):
    clock = ManualClock(epoch=5_000.0)
    perception = StallingPerception(clock)
    summary = run_loop(paced_loop(salience_model, tmp_path, 4.0, perception=perception, clock=clock))
    recs = read_log(tmp_path / "run.jsonl")
    assert summary.steps == 40 and summary.skipped == 0 and summary.stopped_by == "duration"
    assert [r["step"] for r in recs] == list(range(40))
    assert [r["wall"] for r in recs] == pytest.approx([5_000.0 + 0.1 * k for k in range(40)])
    assert all(r["late_ms"] == 0.0 for r in recs)
    assert perception.polled == pytest.approx([0.1 * k for k in range(40)]), "perception sees loop time"


def test_a_late_step_is_caught_up_and_none_is_lost(salience_model, tmp_path):
    """A poll at t = 2.0 takes 0.3 s: the next three steps run late (200, 100, 0 ms), on their own loop
    time, and the loop is back on its deadlines without skipping one."""
    clock = ManualClock()
    perception = StallingPerception(clock, stall_at=2.0, stall_s=0.3)
    summary = run_loop(paced_loop(salience_model, tmp_path, 4.0, perception=perception, clock=clock))
    recs = read_log(tmp_path / "run.jsonl")
    assert summary.skipped == 0 and [r["step"] for r in recs] == list(range(40))
    late = [r["late_ms"] for r in recs]
    assert late[21:24] == pytest.approx([200.0, 100.0, 0.0], abs=1e-6) and late[:21] == [0.0] * 21
    assert summary.max_late_ms == pytest.approx(200.0)
    assert [r["t"] for r in recs] == pytest.approx([0.1 * k for k in range(40)])


def test_a_stall_longer_than_the_catch_up_is_skipped_and_counted(salience_model, tmp_path, caplog):
    """A poll at t = 2.0 takes 1.25 s: step 21 would start 1.15 s late, more than MAX_CATCHUP_S, so the
    11 steps it missed are skipped (counted in the log and the status), and the loop resumes at step 32
    on its deadline; the head is never commanded for a step that did not run."""
    assert MAX_CATCHUP_S < 1.15
    clock = ManualClock()
    perception = StallingPerception(clock, stall_at=2.0, stall_s=1.25)
    loop = paced_loop(salience_model, tmp_path, 5.0, perception=perception, clock=clock)
    with caplog.at_level("WARNING", logger="gazemimic.loop"):
        summary = run_loop(loop)
    recs = read_log(tmp_path / "run.jsonl")
    steps = [r["step"] for r in recs]
    assert steps == list(range(21)) + list(range(32, 50))
    assert summary.skipped == 11 and summary.steps == 39 and recs[-1]["skipped"] == 11
    assert recs[21]["t"] == pytest.approx(3.2) and recs[21]["late_ms"] == pytest.approx(50.0, abs=1e-6)
    assert len(loop.robot.trajectory) == 39
    assert "skipping 11 step(s)" in caplog.text


def test_a_stop_during_a_wait_ends_the_loop_at_that_step(salience_model, tmp_path):
    clock = ManualClock()
    stop = threading.Event()

    class StopAt(StallingPerception):
        def poll(self, t):
            super().poll(t)
            if t >= 1.5 - 1e-9:
                stop.set()

    loop = paced_loop(salience_model, tmp_path, 10.0, perception=StopAt(clock), clock=clock, stop=stop)
    summary = run_loop(loop)
    assert summary.stopped_by == "stop" and summary.steps == 16
    assert [r["step"] for r in read_log(tmp_path / "run.jsonl")] == list(range(16))


class FullDisk:
    """The --log's open file on a disk that fills after `room` lines: every write after that is ENOSPC."""

    def __init__(self, room: int):
        self.room, self.lines = room, 0

    def write(self, line: str) -> None:
        import errno

        if self.lines >= self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.lines += 1

    def close(self) -> None:
        pass


def full_disk_log(path, room: int):
    from gazemimic.runtime.loop import StepLog

    log = StepLog(path)
    log.close()
    log._f = FullDisk(room)  # type: ignore[assignment]  # the open file, on a disk that fills
    return log


def test_a_full_disk_stops_the_log_not_the_head(salience_model, tmp_path, caplog):
    """#27 case 8: with --log on a nearly full disk the loop died at step 248 with a traceback and no
    summary. The log stops with one warning; every step still commands the head, and the loop ends with
    its summary, which counts the steps the log lost. A status file whose folder goes is warned about once."""
    clock = ManualClock()
    loop = paced_loop(salience_model, tmp_path, 40.0, perception=StallingPerception(clock), clock=clock)
    step_log = full_disk_log(tmp_path / "run.jsonl", room=248)
    loop._open_log = lambda: step_log

    class StatusFolderGoes(StallingPerception):
        def poll(self, t):
            super().poll(t)
            if abs(t - 30.0) < 1e-9:
                loop.status.path = tmp_path / "gone" / "status.json"  # a folder that is not there

    loop.perception = StatusFolderGoes(clock)
    with caplog.at_level("WARNING", logger="gazemimic.loop"):
        summary = run_loop(loop)
    assert summary.steps == 400 and summary.stopped_by == "duration"
    assert len(loop.robot.trajectory) == 400, "the head got every step's command"
    assert summary.log_lost == 400 - 248
    warned = [r.getMessage() for r in caplog.records if "cannot write the log" in r.getMessage()]
    assert len(warned) == 1 and "after 248 lines" in warned[0] and "No space left" in warned[0], warned
    status_warned = [r.getMessage() for r in caplog.records if "cannot write the status file" in r.getMessage()]
    assert len(status_warned) == 1, status_warned


def test_the_robot_command_exits_non_zero_when_its_log_was_cut_short(salience_model, tmp_path, monkeypatch):
    from gazemimic.cli import main
    from gazemimic.runtime.loop import RobotLoop

    log = tmp_path / "run.jsonl"
    monkeypatch.setattr(RobotLoop, "_open_log", lambda self: full_disk_log(log, room=10))
    rc = main(
        ["robot", "--model", str(salience_model), "--perception", "replay:", "--robot", "sim"]
        + ["--duration", "3", "--speed", "50", "--log", str(log)]
    )
    assert rc == 1
