"""`gazemimic transfer`: a trained pointer re-targeted to another study's room and scored on that study."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import BEHAVIOUR_CHOICES, params, scenario_option

HELP = "re-target a trained pointer to another study's room and score it on that study"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="the pointer's model.ckpt, trained on the source study")
    scenario_option(p, "the target study's scenario YAML")
    p.add_argument("--frames", required=True, help="the target study's frames.parquet")
    p.add_argument("--out", required=True, help="output folder (the re-targeted model.onnx, model.json, transfer.json)")
    p.add_argument(
        "--behaviour",
        choices=BEHAVIOUR_CHOICES,
        default="salience",
        help="the behaviour model of the target study, for the record in transfer.json (default salience)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.transfer import run_transfer

    run_transfer(
        Path(args.model), Path(args.scenario), Path(args.frames), Path(args.out), params(args), behaviour=args.behaviour
    )
