"""`gazemimic responses`: does the head turn toward door openings and speakers, and how soon?"""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import POSITIVE, number, scenario_option

HELP = "does the head turn toward door openings and speakers, and how soon?"


def add_arguments(p: argparse.ArgumentParser) -> None:
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--log", help="the JSON lines of `gazemimic robot --log` on a replay")
    source.add_argument("--model", help="model.onnx: replay the scenario through the runtime loop offline (sim robot)")
    scenario_option(p, "the replayed scenario YAML")
    p.add_argument("--frames", help="frames.parquet: the human participants' shares beside the robot's")
    p.add_argument(
        "--truth",
        help="truth.parquet of a simulated study (what each participant looked at): the gaze error beside the shares",
    )
    p.add_argument("--out", help="write the events and shares as JSON here")
    p.add_argument(
        "--within",
        type=number(float, high=60.0, **POSITIVE),
        default=1.5,
        help="seconds allowed after the onset (default: %(default)s)",
    )
    p.add_argument(
        "--tolerance",
        type=number(float, high=180.0, **POSITIVE),
        default=25.0,
        help="deg between head and stimulus (default: %(default)s)",
    )


def _path(value: str | None) -> Path | None:
    return Path(value) if value else None


def run(args: argparse.Namespace) -> None:
    from gazemimic.analysis.responses import run_responses

    run_responses(
        Path(args.scenario),
        log_path=_path(args.log),
        model=_path(args.model),
        frames=_path(args.frames),
        truth=_path(args.truth),
        out=_path(args.out),
        params_path=_path(args.params),
        within_s=args.within,
        tol_deg=args.tolerance,
    )
