"""`gazemimic robot` against a stand-in NAOqi over the real qi protocol (loopback, another process)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import time

import pytest
from rt_helpers import (
    SCENARIO2,
    assert_every_command_accounted_for,
    read_log,
    robot_cmd,
    robot_stats,
    start_robot,
    wait_for,
)

from gazemimic.analysis.responses import response_events, share
from gazemimic.config import RuntimeParams
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import scene_state

DEFAULTS = RuntimeParams()
HEAD_YAW_LIMIT_RAD = 2.0857
MAX_STEP_RAD = math.radians(DEFAULTS.max_speed_deg_s) * 0.1  # the speed limit over one 0.1 s step
MATCH_TOL = 2e-6  # the log rounds head_yaw_rad to 6 decimals


def _finish(proc, timeout_s: float) -> str:
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(f"gazemimic robot did not finish in {timeout_s} s:\n{out[-3000:]}") from None
    return out


def assert_sent_within_limits(sent: list[float], logged: list[float], start_rad: float = 0.0) -> None:
    """Every HeadYaw the robot received is one the loop commanded (in order, some possibly superseded
    in the one-slot mailbox), inside the joint range, and no faster than the speed limit allows for
    the steps between it and the previous one."""
    assert sent, "no setAngles reached the robot"
    j_prev, prev = -1, start_rad
    j = 0
    for a in sent:
        assert abs(a) <= HEAD_YAW_LIMIT_RAD + 1e-9, f"HeadYaw {a} outside +-{HEAD_YAW_LIMIT_RAD}"
        while j < len(logged) and abs(logged[j] - a) > MATCH_TOL:
            j += 1
        assert j < len(logged), f"HeadYaw {a} was never commanded by the loop (after step {j_prev})"
        steps = j - j_prev
        assert abs(a - prev) <= MAX_STEP_RAD * steps + 1e-5, (
            f"HeadYaw jumped {math.degrees(abs(a - prev)):.2f} deg in {steps} step(s)"
        )
        j_prev, prev = j, a


def test_replay_of_scenario2_drives_the_standin(salience_model, standin, tmp_path):
    """The whole 120 s of scenario 2 at 20x real time: limits, speed limit, setup and restore, and the
    head turning toward the door and toward speakers."""
    log = tmp_path / "run.jsonl"
    proc = start_robot(
        robot_cmd(
            salience_model, f"replay:{SCENARIO2}", f"nao://127.0.0.1:{standin.port}", "--speed", "20", "--log", str(log)
        ),
        tmp_path,
    )
    out = _finish(proc, 90)
    assert proc.returncode == 0, out[-3000:]
    records = read_log(log)
    assert [r["step"] for r in records] == list(range(1200)), "one log line per 0.1 s step of the 120 s scenario"
    assert all(r["state"] == "filling" and r["yaw_deg"] == 0.0 for r in records[:29]), (
        "the head rests ahead before 30 steps"
    )
    assert all(r["state"] == "model" for r in records[29:])
    yaws = [r["yaw_deg"] for r in records]
    assert max(abs(y) for y in yaws) <= 119.5
    assert max(abs(b - a) for a, b in zip([0.0, *yaws], yaws)) <= DEFAULTS.max_speed_deg_s * 0.1 + 1e-6

    calls = standin.calls()
    sent = [c[3][1] for c in calls if c[2] == "setAngles"]
    assert all(c[3][0] == "HeadYaw" for c in calls if c[2] == "setAngles")
    stats = robot_stats(out)
    assert_every_command_accounted_for(stats, len(records), len(sent))
    # stale: only those the loop computed before it first heard where the head is
    assert stats["failed"] == 0 and stats["connections"] == 1 and stats["stale"] <= 5, stats
    # At 20x a step is 5 ms, so a busy machine lets some commands be superseded (counted above); the
    # robot still gets most of them, and every one it gets is one the loop commanded.
    print(f"\nrobot: {stats}")
    assert stats["sent"] >= 0.5 * stats["commands"], stats
    assert_sent_within_limits(sent[:-1], [r["head_yaw_rad"] for r in records])
    assert sent[-1] == 0.0, "the head returns ahead at the end"

    order = [(c[1], c[2], tuple(c[3])) for c in calls]
    first_move = next(i for i, c in enumerate(order) if c[1] == "setAngles")
    setup = order[:first_move]
    assert ("ALAutonomousLife", "setState", ("disabled",)) in setup
    assert ("ALBasicAwareness", "setEnabled", (False,)) in setup
    assert ("ALMotion", "setStiffnesses", ("Head", 1.0)) in setup
    assert order[-2:] == [("ALBasicAwareness", "setEnabled", (True,)), ("ALAutonomousLife", "setState", ("solitary",))]
    release = order.index(("ALMotion", "setStiffnesses", ("Head", 0.0)))
    assert release > len(order) - 4 and order[release - 1][1] in ("setAngles", "getAngles")
    assert standin.state() == [0.0, 0.0, "solitary", True]

    events = response_events(records, scene_state(load_scenario(SCENARIO2)))
    door, speech = share(events["door_open"]), share(events["speech_onset"])
    (tmp_path / "shares.json").write_text(json.dumps(events, indent=1))
    print(
        f"\nturned toward the door within 1.5 s: {door:.0%} of {len(events['door_open'])} openings; "
        f"toward the speaker within 1.5 s: {share(events['speech_onset']):.0%} of {len(events['speech_onset'])} "
        "speech onsets"
    )
    missed = [e for e in events["speech_onset"] if e["delay_s"] is None]
    print(f"speech onsets missed: {missed}")
    assert door >= 0.8
    assert speech >= 0.75


def test_standin_killed_and_restarted_mid_run(salience_model, standin, tmp_path):
    """Real time: the loop keeps its clock while the robot is gone, reconnects, re-does the setup and
    continues from where the (new) robot's head actually is."""
    log = tmp_path / "run.jsonl"
    proc = start_robot(
        robot_cmd(
            salience_model,
            f"replay:{SCENARIO2}",
            f"nao://127.0.0.1:{standin.port}",
            "--duration",
            "8",
            "--log",
            str(log),
        ),
        tmp_path,
    )
    lines = lambda: log.read_text().count("\n") if log.exists() else 0  # noqa: E731
    assert wait_for(lambda: lines() >= 30, 20), _finish(proc, 5)
    before = standin.calls(method="setAngles")
    standin.kill()
    time.sleep(1.0)
    standin.start()
    out = _finish(proc, 30)
    assert proc.returncode == 0, out[-3000:]
    records = read_log(log)
    assert [r["step"] for r in records] == list(range(80)), "no step of the loop was lost"
    assert records[-1]["skipped"] == 0
    assert [r["t"] for r in records] == pytest.approx([0.1 * k for k in range(80)]), "on its own clock"
    connected = [r["robot_connected"] for r in records]
    up = connected.index(True)
    assert False in connected[up:], "the loop saw the robot go"
    down = connected.index(False, up)
    assert True in connected[down:], "and come back"
    print(f"\nrobot gone for {connected[down:].index(True)} steps (steps {down}..), the loop ran on")
    assert before, "the first stand-in was driven before it was killed"

    calls = standin.calls()  # the restarted stand-in's own records
    names = [(c[1], c[2], tuple(c[3])) for c in calls]
    assert ("ALAutonomousLife", "setState", ("disabled",)) in names
    assert ("ALMotion", "setStiffnesses", ("Head", 1.0)) in names
    sent = [c[3][1] for c in calls if c[2] == "setAngles"]
    assert len(sent) >= 10, "commands resumed after the reconnection"
    stats = robot_stats(out)
    assert stats["connections"] == 2, stats
    # the first stand-in got some of `sent` (those before the kill), the restarted one the rest
    assert_every_command_accounted_for(stats, len(records), None)
    back = connected.index(True, down)
    # after the reconnection the loop continues from the new robot's head (at 0), rate limited
    assert_sent_within_limits(sent[:-1], [r["head_yaw_rad"] for r in records[back - 1 :]], start_rad=0.0)
    assert standin.state() == [0.0, 0.0, "solitary", True]
    assert "reconnecting" in out


def test_sigterm_leaves_the_head_ahead_and_released(salience_model, standin, tmp_path):
    status = tmp_path / "status.json"
    proc = start_robot(
        robot_cmd(
            salience_model, f"replay:{SCENARIO2}", f"nao://127.0.0.1:{standin.port}", "--status-file", str(status)
        ),
        tmp_path,
    )
    # the conversation of w1 (-30 deg) and m1 turns the head left once the window is full (3 s)
    assert wait_for(lambda: abs(standin.state()[0]) > 0.1, 20, 0.2), _finish(proc, 5)
    assert standin.state()[1:] == [1.0, "disabled", False]
    proc.send_signal(signal.SIGTERM)
    out = _finish(proc, 15)
    assert proc.returncode == 0, out[-3000:]
    assert standin.state() == [0.0, 0.0, "solitary", True], "head ahead, stiffness off, autonomy restored"
    calls = [(c[2], tuple(c[3])) for c in standin.calls()]
    last_move = max(i for i, c in enumerate(calls) if c[0] == "setAngles")
    assert calls[last_move] == ("setAngles", ("HeadYaw", 0.0, pytest.approx(calls[last_move][1][2])))
    assert calls[last_move][1][1] == 0.0
    assert calls.index(("setStiffnesses", ("Head", 0.0))) > last_move
    final = json.loads(status.read_text())
    assert final["stopped"] is True
    assert "SIGTERM" in out


def test_a_tilt_goes_to_headpitch_with_the_pan_and_the_head_is_levelled_at_the_end(standin):
    """#26 §2 pitch on a NAO: a command with a pitch (+ = up) is one setAngles of HeadYaw and HeadPitch
    (+ = down), within NAO's 29.5 deg down and max_pitch_deg; at the end the head comes back ahead and
    level. A command without one stays a HeadYaw-only setAngles."""
    from gazemimic.runtime.robots import NaoRobot

    robot = NaoRobot("127.0.0.1", standin.port, RuntimeParams(max_pitch_deg=25.0))
    robot.start()
    try:
        assert wait_for(lambda: robot.connected, 20.0), robot.stats()
        robot.take_resync()
        robot.command(10.0, 0.0, 0.1)
        assert wait_for(lambda: robot.sent >= 1, 10.0)
        robot.command(10.0, 0.1, 0.1, pitch_deg=12.0)
        assert wait_for(lambda: robot.sent >= 2, 10.0)
        robot.command(10.0, 0.2, 0.1, pitch_deg=-60.0)
        assert wait_for(lambda: robot.sent >= 3, 10.0)
    finally:
        robot.close()
    moves = [c[3] for c in standin.calls() if c[2] == "setAngles"]
    assert moves[0][0] == "HeadYaw" and moves[0][1] == pytest.approx(math.radians(-10.0))
    names, angles, fraction = moves[1]
    assert list(names) == ["HeadYaw", "HeadPitch"] and 0 < fraction <= 1
    assert angles == pytest.approx([math.radians(-10.0), math.radians(-12.0)]), "up is a negative HeadPitch"
    assert moves[2][1] == pytest.approx([math.radians(-10.0), math.radians(25.0)]), "down within max_pitch_deg"
    assert list(moves[-1][0]) == ["HeadYaw", "HeadPitch"] and list(moves[-1][1]) == [0.0, 0.0], "ahead and level"
