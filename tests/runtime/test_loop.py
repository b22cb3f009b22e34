"""The loop in process: resting before a full window, model decisions, silence (hold, then ease back
ahead), --top-k, the model's sha256 check, the params section, the status file and its health check."""

from __future__ import annotations

import json
import shutil
import time

import numpy as np
import pytest
from rt_helpers import SCENARIO2, paced_loop, read_log

from gazemimic.cli import main
from gazemimic.config import RuntimeParams
from gazemimic.errors import GazemimicError
from gazemimic.runtime import health
from gazemimic.runtime.app import build_loop, load_runtime_params, run_loop
from gazemimic.runtime.card import verified_card
from gazemimic.runtime.loop import Decider

DOOR_OPEN = 16  # scenario 2's door_open column


class FakePerception:
    """Door open (column 16) from t = 0, silent in [silent_from, back_at)."""

    name = "fake"
    finished = False

    def __init__(self, silent_from=1e9, back_at=1e9):
        self.silent_from, self.back_at = silent_from, back_at
        self.last_update = None
        self.row = np.zeros(24, dtype=np.float32)
        self.row[DOOR_OPEN] = 1.0

    def poll(self, t):
        if not self.silent_from <= t < self.back_at:
            self.last_update = t

    def features(self):
        return self.row if self.last_update is not None else None

    def close(self):
        pass


def test_rest_then_decide_then_hold_then_ease_back_ahead(salience_model, tmp_path):
    p = RuntimeParams()
    loop = paced_loop(salience_model, tmp_path, 12.0, perception=FakePerception(silent_from=5.0, back_at=9.0))
    summary = run_loop(loop)
    recs = read_log(tmp_path / "run.jsonl")
    assert summary.steps == len(recs) == 120
    states = [r["state"] for r in recs]
    assert states[:29] == ["filling"] * 29 and all(r["yaw_deg"] == 0.0 for r in recs[:29])
    assert recs[29]["state"] == "model" and recs[29]["class"] == 6 and recs[29]["target_deg"] == 77.0
    assert recs[49]["yaw_deg"] == pytest.approx(77.0)
    # silent from 5.0: age > silence_timeout_s after 6.0 s -> hold until timeout + hold, then ease
    hold = [r for r in recs if r["state"] == "hold"]
    ease = [r for r in recs if r["state"] == "ease"]
    assert hold and ease
    assert hold[0]["t"] == pytest.approx(5.0 + p.silence_timeout_s, abs=0.11)
    assert all(r["yaw_deg"] == pytest.approx(77.0) for r in hold)
    assert ease[0]["t"] == pytest.approx(5.0 + p.silence_timeout_s + p.silence_hold_s, abs=0.11)
    assert all(r["target_deg"] == 0.0 for r in ease)
    assert ease[-1]["yaw_deg"] == pytest.approx(0.0, abs=1e-6), "back ahead before perception returns at 9 s"
    # perception back at 9.0: the window refills before the model decides again
    after = [r for r in recs if r["t"] >= 9.0]
    assert [r["state"] for r in after[:29]] == ["filling"] * 29 and after[29]["state"] == "model"
    yaws = [r["yaw_deg"] for r in recs]
    assert max(abs(b - a) for a, b in zip(yaws, yaws[1:])) <= p.max_speed_deg_s * 0.1 + 1e-6
    rec = recs[40]
    assert set(rec) >= {
        "step",
        "t",
        "wall",
        "state",
        "features",
        "proba",
        "class",
        "target_deg",
        "yaw_deg",
        "head_yaw_rad",
        "perception_age_s",
        "robot_connected",
        "skipped",
        "latency_ms",
    }
    assert set(rec["latency_ms"]) == {"perception", "features", "onnx", "command", "decision"}
    assert len(rec["features"]) == 24 and len(rec["proba"]) == 7 and abs(sum(rec["proba"]) - 1) < 1e-3
    assert loop.robot.trajectory[40][1] == pytest.approx(rec["head_yaw_rad"], abs=1e-6)


@pytest.mark.parametrize("gap_s", [1.5, 2.5])
def test_a_dropout_shorter_than_the_window_keeps_the_target_while_it_refills(salience_model, tmp_path, gap_s):
    """#26 §1: after a 1.5 s (hold only) or 2.5 s (hold, then easing) dropout the head goes back to the model's
    last target at once and stays there while the 3 s window refills: it does not rest ahead first."""
    loop = paced_loop(salience_model, tmp_path, 12.0, perception=FakePerception(silent_from=5.0, back_at=5.0 + gap_s))
    run_loop(loop)
    recs = read_log(tmp_path / "run.jsonl")
    back = [r for r in recs if r["t"] >= 5.0 + gap_s - 1e-9]
    refill = [r for r in back if r["state"] == "refilling"]
    assert [r["state"] for r in back[: len(refill)]] == ["refilling"] * 29 and back[29]["state"] == "model"
    assert all(r["target_deg"] == 77.0 for r in refill)
    assert refill[-1]["yaw_deg"] == pytest.approx(77.0), "back on its target before the window is full"
    yaws = [r["yaw_deg"] for r in back]
    assert all(b >= a - 1e-9 for a, b in zip(yaws, yaws[1:])), "no swing ahead and back"


def test_top_k_turns_to_the_likely_class_nearest_the_heading(salience_model):
    card = verified_card(salience_model)
    d1 = Decider(salience_model, card, top_k=1)
    d3 = Decider(salience_model, card, top_k=3, top_k_min_ratio=0.5)
    proba = np.array([0.05, 0.35, 0.05, 0.25, 0.05, 0.2, 0.05])  # centres -77 -51 -25.5 0 25.5 51 77
    assert d1.choose(proba, 40.0) == 1
    assert d3.choose(proba, 40.0) == 5, "class 5 (51 deg) is likely enough and nearest the head at 40 deg"
    assert d3.choose(proba, -10.0) == 3
    assert d3.choose(np.array([0.02, 0.8, 0.02, 0.1, 0.02, 0.02, 0.02]), 40.0) == 1, "too unlikely: not taken"


def test_a_model_that_does_not_match_its_card_is_refused(salience_model, tmp_path):
    copy = tmp_path / "m"
    shutil.copytree(salience_model.parent, copy)
    data = bytearray((copy / "model.onnx").read_bytes())
    data[-1] ^= 0xFF
    (copy / "model.onnx").write_bytes(bytes(data))
    with pytest.raises(GazemimicError, match="does not match its model card"):
        build_loop(copy / "model.onnx", f"replay:{SCENARIO2}", "sim", RuntimeParams())
    assert (
        main(["robot", "--model", str(copy / "model.onnx"), "--perception", f"replay:{SCENARIO2}", "--robot", "sim"])
        == 2
    )


@pytest.mark.parametrize(
    "perception, robot, message",
    [
        ("kinect", "sim", "expected replay:"),
        ("udp://10.0.0.5:5005", "sim", "--bind"),
        ("replay:" + str(SCENARIO2), "pepper://x", "expected sim, nao://HOST:PORT or ros2:"),
        ("replay:" + str(SCENARIO2), "nao://host:port", "port must be a number"),
    ],
)
def test_bad_targets_are_one_line_errors(salience_model, perception, robot, message, capsys):
    assert main(["robot", "--model", str(salience_model), "--perception", perception, "--robot", robot]) == 2
    assert message in capsys.readouterr().err


def test_cli_replay_with_sim_and_status(salience_model, tmp_path):
    status = tmp_path / "status.json"
    rc = main(
        [
            "--params",
            str(tmp_path / "absent.yaml"),
            "robot",
            "--model",
            str(salience_model),
            "--perception",
            f"replay:{SCENARIO2}",
            "--robot",
            "sim",
            "--duration",
            "4",
            "--speed",
            "40",
            "--top-k",
            "2",
            "--max-speed",
            "90",
            "--log",
            str(tmp_path / "run.jsonl"),
            "--status-file",
            str(status),
        ]
    )
    assert rc == 0
    recs = read_log(tmp_path / "run.jsonl")
    assert len(recs) == 40
    yaws = [r["yaw_deg"] for r in recs]
    assert max(abs(b - a) for a, b in zip(yaws, yaws[1:])) <= 9.0 + 1e-6
    final = json.loads(status.read_text())
    assert final["stopped"] is True and final["step"] == 40
    assert health.main([str(status)]) == 1, "a stopped loop is unhealthy"


def test_health_check(tmp_path, capsys):
    status = tmp_path / "status.json"
    assert health.main([str(status)]) == 1
    status.write_text(
        json.dumps(
            {
                "step": 5,
                "wall_time": time.time(),
                "stopped": False,
                "state": "model",
                "robot": "nao",
                "robot_connected": False,
            }
        )
    )
    assert health.main([str(status)]) == 0
    assert health.main([str(status), "--require-robot"]) == 1
    status.write_text(json.dumps({"step": 5, "wall_time": time.time() - 10, "stopped": False}))
    assert health.main([str(status), "--max-age", "3"]) == 1
    assert "ago" in capsys.readouterr().out


def test_runtime_params(tmp_path):
    assert load_runtime_params(tmp_path / "absent.yaml") == RuntimeParams()
    f = tmp_path / "params.yaml"
    f.write_text("seed: 1\nruntime:\n  max_speed_deg_s: 60\n  silence_timeout_s: 2\n")
    p = load_runtime_params(f)
    assert p.max_speed_deg_s == 60 and p.silence_timeout_s == 2 and p.hz == 10
    f.write_text("runtime:\n  max_sped_deg_s: 60\n")
    with pytest.raises(GazemimicError, match="runtime: max_sped_deg_s"):
        load_runtime_params(f)
    f.write_text("runtime:\n  max_yaw_deg: 200\n")  # past any pan joint (150 is allowed: a robot's own limit caps it)
    with pytest.raises(GazemimicError, match="max_yaw_deg"):
        load_runtime_params(f)
    f.write_text("runtime:\n  max_people: 0\n")
    with pytest.raises(GazemimicError, match="max_people"):
        load_runtime_params(f)


def test_the_repository_params_yaml_has_a_valid_runtime_section():
    from rt_helpers import REPO

    assert load_runtime_params(REPO / "params.yaml").max_yaw_deg == 119.5


def test_bare_replay_replays_the_scenario_the_card_carries(salience_model, tmp_path):
    """`replay:` needs no scenario file (the runtime image ships none): it steps through the card's own
    scenario, feature for feature the same as replaying the YAML it was trained on."""
    logs = {}
    for name, spec in (("bare", "replay:"), ("file", f"replay:{SCENARIO2}")):
        logs[name] = tmp_path / f"{name}.jsonl"
        assert (
            main(
                [
                    "--params",
                    str(tmp_path / "absent.yaml"),
                    "robot",
                    "--model",
                    str(salience_model),
                    "--perception",
                    spec,
                    "--robot",
                    "sim",
                    "--duration",
                    "5",
                    "--speed",
                    "40",
                    "--log",
                    str(logs[name]),
                ]
            )
            == 0
        )
    bare, file = read_log(logs["bare"]), read_log(logs["file"])
    assert len(bare) == len(file) == 50
    assert [r["features"] for r in bare] == [r["features"] for r in file]
    assert [r["yaw_deg"] for r in bare] == [r["yaw_deg"] for r in file]


def test_a_size_capped_log_keeps_its_newest_steps_in_two_files(salience_model, tmp_path):
    """--log-max-mb: a robot that runs for months keeps at most twice the cap; the steps of the two files
    are the newest, in order; a log already there at start (a restarted container's) is kept as .1."""
    log_path = tmp_path / "run.jsonl"
    log_path.write_text('{"step": "of the run before"}\n', encoding="utf-8")
    loop = paced_loop(salience_model, tmp_path, 3.0, log_max_mb=1.0)
    run_loop(loop)
    assert (tmp_path / "run.jsonl.1").read_text(encoding="utf-8") == '{"step": "of the run before"}\n'
    assert len(read_log(log_path)) == 30
    cap = 20_000
    loop = paced_loop(salience_model, tmp_path, 12.0, log_max_mb=cap / 1e6)
    run_loop(loop)
    older, newer = read_log(tmp_path / "run.jsonl.1"), read_log(log_path)
    assert loop.summary.log_lost == 0 and older and newer
    steps = [r["step"] for r in older + newer]
    assert steps == list(range(steps[0], 120)) and steps[0] > 0, "the newest steps, none lost between the files"
    for f in (log_path, tmp_path / "run.jsonl.1"):
        assert f.stat().st_size <= cap


def test_unpaced_replay_scores_the_same_as_real_time(salience_model, tmp_path):
    """`gazemimic responses --model` replays without the clock; its records are those of a paced run."""
    from gazemimic.analysis.responses import robot_records

    log = tmp_path / "paced.jsonl"
    assert (
        main(
            [
                "--params",
                str(tmp_path / "absent.yaml"),
                "robot",
                "--model",
                str(salience_model),
                "--perception",
                f"replay:{SCENARIO2}",
                "--robot",
                "sim",
                "--speed",
                "40",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    paced = [{"step": r["step"], "yaw_deg": r["yaw_deg"]} for r in read_log(log)]
    unpaced = robot_records(salience_model, SCENARIO2)
    assert len(unpaced) == 1200
    assert [{"step": r["step"], "yaw_deg": r["yaw_deg"]} for r in unpaced] == paced


def test_a_nao_that_is_never_reached_is_a_failure_with_its_reason(salience_model, caplog):
    """Issue #27, 5: exit 0 with `sent 0` hid a robot PC that never reached its NAO."""
    with caplog.at_level("ERROR", logger="gazemimic.robot"):
        rc = main(
            ["robot", "--model", str(salience_model), "--perception", f"replay:{SCENARIO2}"]
            + ["--robot", "nao://127.0.0.1:1", "--duration", "0.5", "--speed", "20"]
        )
    assert rc == 1
    errors = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert any("nao://127.0.0.1:1 was never reached: none of 5 commands was sent (cannot connect" in e for e in errors)


@pytest.mark.parametrize("kind", ["fifo", "folder", "missing_folder"])
@pytest.mark.parametrize("option", ["--log", "--status-file"])
def test_an_output_that_is_not_a_regular_file_is_one_line_before_anything_starts(
    salience_model, tmp_path, capsys, kind, option
):
    """Issue #27, 12: `--log FIFO` blocked in open() for ever, and SIGTERM did not stop it."""
    import os

    path = tmp_path / "out"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    else:
        path = tmp_path / "absent" / "out.jsonl"
    argv = ["robot", "--model", str(salience_model), "--perception", f"replay:{SCENARIO2}", "--robot", "sim"]
    assert main([*argv, "--duration", "0.5", option, str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{option} {path}" in err, err
    assert ("not a regular file" if kind != "missing_folder" else "no folder") in err


def test_health_refuses_a_status_from_the_future_and_a_non_finite_max_age(tmp_path, capsys):
    """Issue #27, 5: a status stamped an hour ahead was healthy, and --max-age nan|inf was accepted."""
    status = tmp_path / "status.json"
    status.write_text(json.dumps({"step": 5, "wall_time": time.time() + 3600, "stopped": False}))
    assert health.main([str(status)]) == 1
    assert "in the future" in capsys.readouterr().out
    status.write_text(json.dumps({"step": 5, "wall_time": time.time(), "stopped": False}))
    assert health.main([str(status)]) == 0
    for bad in ("nan", "inf", "-1", "0"):
        with pytest.raises(SystemExit) as exc:
            health.main([str(status), f"--max-age={bad}"])
        assert exc.value.code == 2
    status.write_text(json.dumps({"step": 5, "wall_time": "NaN", "stopped": False}))
    assert health.main([str(status)]) == 1
