"""`gazemimic train`: one model cross-validated under every protocol, then its final fit."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import model_option, params, scenario_option

HELP = "cross-validate one model under every protocol, then fit the final model"


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    model_option(p)
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--augmented", required=True, help="augmented.npz from the augment stage")
    p.add_argument("--out", required=True, help="output folder, e.g. models/scenario1/lstm")


def run(args: argparse.Namespace) -> None:
    from gazemimic.training.train import run_train

    run_train(Path(args.scenario), Path(args.frames), Path(args.augmented), Path(args.out), params(args), args.model)
