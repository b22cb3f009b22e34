"""`gazemimic frames`: samples -> the scenario's 0.1 s grid, labelled and joined with its scene features."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params, scenario_option

HELP = "resample samples to the scenario's 0.1 s grid, label and join scene features"


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    p.add_argument("--samples", required=True, help="samples.parquet from ingest")
    p.add_argument("--output", required=True, help="output folder (frames.parquet, summary.json, plots)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.data.frames import run_frames

    run_frames(Path(args.scenario), Path(args.samples), Path(args.output), params(args))
