"""Benchmark: the robot loop at 10 Hz in real time, replaying scenario 2 into the `sim` robot.

    .venv/bin/python bench/runtime.py [--seconds 60] [--model M] [--perception replay|udp] [--speed 1]

Prints, over every step after the 30-step window has filled:
  decision latency (features -> ONNX -> command) p50 / p99 / max   target p99 < 1 ms
  ONNX run alone p50 / p99
  loop jitter: start lateness p99 and period error |period - 100 ms| p99   target p99 < 5 ms
  CPU share of one core (user + system time / wall time)           target < 10 %
  peak RSS of the process
The model is --model, else the trained models/scenario2/lstm/model.onnx (then scenario1's) when it exists
(its card verified), else the
hand-made test model of tests/runtime/salience_model.py, built in a child process so that this one
never imports torch (the printout says which model ran). `--perception udp` instead listens on a
loopback port fed by a child process sending the model's scenario as 30 Hz Kinect frames
(tests/runtime/kinect_synth.py), so that the rules and the one-step feature build are in the figures.
Use --speed > 1 (replay only) for a quick smoke run: jitter and CPU figures mean something at real time.
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gazemimic.config import RuntimeParams
from gazemimic.errors import GazemimicError
from gazemimic.runtime.app import build_loop, run_loop
from gazemimic.runtime.card import verified_card

REPO = Path(__file__).resolve().parents[1]
TRAINED = [REPO / "models" / name / "lstm" / "model.onnx" for name in ("scenario2", "scenario1")]


def pick_model(requested: str | None, tmp: Path) -> tuple[Path, str]:
    if requested:
        return Path(requested), f"{requested} (as given)"
    for trained in TRAINED:
        if trained.exists():
            try:
                card = verified_card(trained)
                return trained, f"trained {card.model} of {card.scenario} ({trained.relative_to(REPO)})"
            except GazemimicError as exc:
                print(f"trained model not usable ({exc})", file=sys.stderr)
    out = subprocess.run(
        [sys.executable, str(REPO / "tests" / "runtime" / "salience_model.py"), str(tmp)],
        capture_output=True,
        text=True,
        check=True,
    )
    return Path(
        out.stdout.strip().splitlines()[-1]
    ), "hand-made salience test model (tests/runtime/salience_model.py; no trained model found)"


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pct(values, q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if len(values) else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="loop time to run (default: %(default)s)")
    ap.add_argument(
        "--model", help="an ONNX model with its card (default: trained LSTM if present, else the test model)"
    )
    ap.add_argument("--speed", type=float, default=1.0, help="times real time (default: %(default)s)")
    ap.add_argument("--perception", choices=["replay", "udp"], default="replay")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")

    with tempfile.TemporaryDirectory() as tmp:
        model, which = pick_model(args.model, Path(tmp))
        scenario = REPO / "data" / "scenarios" / f"{verified_card(model).scenario}.yaml"  # replay what it learned
        sender = None
        if args.perception == "udp":
            port = free_udp_port()
            perception = f"udp://127.0.0.1:{port}"
        else:
            perception = f"replay:{scenario}"
        loop = build_loop(
            model, perception, "sim", RuntimeParams(), duration_s=args.seconds, speed=args.speed, keep_timings=True
        )
        if args.perception == "udp":
            sender = subprocess.Popen(
                [sys.executable, str(REPO / "tests" / "runtime" / "kinect_synth.py"), str(port), str(scenario)]
            )
            time.sleep(1.5)  # the sender renders the scenario before its first frame
        ru0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        try:
            summary = run_loop(loop)
        finally:
            if sender is not None:
                sender.terminate()
                sender.wait()
        ru1, wall = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - t0

    window = loop.card.window
    timings = loop.timings[window:]  # decisions only (the window is full)
    late = [t[0] * 1e3 for t in loop.timings]
    decision = [t[1] * 1e3 for t in timings]
    onnx = [t[2] * 1e3 for t in timings]
    period_err = [abs(b - a) for a, b in zip(late, late[1:])]  # period = nominal + (late[k+1] - late[k])
    cpu = (ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime) / wall
    figures = {
        "model": which,
        "perception": args.perception,
        "seconds": args.seconds,
        "speed": args.speed,
        "steps": summary.steps,
        "skipped": summary.skipped,
        "decisions": len(decision),
        "decision_ms": {
            "p50": pct(decision, 50),
            "p90": pct(decision, 90),
            "p99": pct(decision, 99),
            "max": max(decision, default=float("nan")),
        },
        "onnx_ms": {"p50": pct(onnx, 50), "p99": pct(onnx, 99)},
        "lateness_ms": {"p50": pct(late, 50), "p99": pct(late, 99), "max": max(late, default=float("nan"))},
        "period_error_ms": {"p50": pct(period_err, 50), "p99": pct(period_err, 99)},
        "cpu_share_of_one_core": cpu,
        "peak_rss_mib": ru1.ru_maxrss / 1024,
    }
    print(f"model: {which}; perception: {args.perception}")
    print(
        f"{summary.steps} steps over {wall:.1f} s wall ({args.speed:g}x real time), {summary.skipped} skipped, "
        f"{len(decision)} decisions"
    )
    print(
        f"decision latency (features -> ONNX -> command): p50 {figures['decision_ms']['p50']:.3f} ms, p90 "
        f"{figures['decision_ms']['p90']:.3f} ms, "
        f"p99 {figures['decision_ms']['p99']:.3f} ms, max {figures['decision_ms']['max']:.3f} ms   (target p99 < 1 ms)"
    )
    print(f"  of which ONNX: p50 {figures['onnx_ms']['p50']:.3f} ms, p99 {figures['onnx_ms']['p99']:.3f} ms")
    print(
        f"loop jitter: start lateness p99 {figures['lateness_ms']['p99']:.3f} ms (max "
        f"{figures['lateness_ms']['max']:.3f}); "
        f"period error p99 {figures['period_error_ms']['p99']:.3f} ms   (target p99 < 5 ms)"
    )
    print(f"CPU: {cpu:.2%} of one core   (target < 10%)")
    print(f"peak RSS: {figures['peak_rss_mib']:.1f} MiB")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
