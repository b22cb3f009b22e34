"""`gazemimic robustness`: the models cross-validated again on a study simulated under another account of
attention (made by the robustness-simulate, -ingest, -frames and -augment stages)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import BEHAVIOUR_CHOICES, params, scenario_option

HELP = (
    "cross-validate params robustness.models under time_block on a study simulated under another "
    "account of attention (no MLflow, no final fit)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    p.add_argument(
        "--behaviour",
        required=True,
        choices=[b for b in BEHAVIOUR_CHOICES if b != "salience"],
        help="the account of attention of the simulated participants",
    )
    p.add_argument(
        "--data",
        required=True,
        help="the study's folder: its processed/ (frames.parquet, summary.json with the consensus ceiling) "
        "and augment/ (augmented.npz), e.g. data/robustness/scenario2-race",
    )
    p.add_argument(
        "--out",
        required=True,
        help="folder for scores.json and <model>/predictions.parquet, folds.csv, e.g. models/robustness/scenario2-race",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.robustness import run_robustness

    run_robustness(Path(args.scenario), args.behaviour, Path(args.data), Path(args.out), params(args))
