"""`gazemimic augment`: the class-balancing pool of augmented windows."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params, scenario_option

HELP = "write the class-balancing pool of augmented windows"


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--output", required=True, help="output folder (augmented.npz, augment_counts.json, plot)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.training.augment import run_augment

    run_augment(Path(args.scenario), Path(args.frames), Path(args.output), params(args))
