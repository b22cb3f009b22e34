"""`gazemimic replay-video`: the paper's top-down replay (Figs. 10/13), the robot's gaze beside the humans'."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import number, scenario_option, setting_number

HELP = "top-down replay of a scenario: stimuli, human gaze mean ± SD, robot gaze"


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    p.add_argument("--model", required=True, help="model.onnx (its model.json card beside it)")
    p.add_argument("--frames", required=True, help="frames.parquet of the human participants")
    p.add_argument(
        "--out", required=True, help="output .gif or .mp4 (.mp4 needs ffmpeg); a 6-panel _strip.png goes beside it"
    )
    p.add_argument(
        "--every", type=number(int, low=1, high=1000), default=2, help="render every k-th step (default: %(default)s)"
    )
    p.add_argument(
        "--max-speed",
        type=setting_number("runtime.max_speed_deg_s"),
        help="robot head speed limit, deg/s (default: params runtime.max_speed_deg_s)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.analysis.replay_video import run_replay_video

    run_replay_video(
        Path(args.scenario),
        Path(args.model),
        Path(args.frames),
        Path(args.out),
        every=args.every,
        max_speed_deg_s=args.max_speed,
        params_path=Path(args.params),
    )
