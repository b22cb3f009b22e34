"""`gazemimic evaluate`: fold predictions scored beside the baselines and the consensus ceiling."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.errors import GazemimicError
from gazemimic.stages.options import model_option, params, scenario_option

HELP = "score every model beside baselines and the consensus ceiling"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", default="models", help="folder with <scenario>/<model>/predictions.parquet")
    p.add_argument(
        "--reports", default="reports", help="output folder for scores/<scenario>-<model>.json and results.md"
    )
    scenario_option(
        p,
        "with --model: score this one model (scenario name, e.g. scenario2) and write its scores "
        "file but not results.md (the dvc stage evaluate@<scenario>-<model>); default: every scenario "
        "and model of params, then results.md",
        required=False,
    )
    model_option(p, "with --scenario: the model to score", required=False)


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.evaluate import evaluate_one, run_evaluate

    if (args.scenario is None) != (args.model is None):
        raise GazemimicError(
            "--scenario and --model go together (one model), or neither (every scenario and model of params)"
        )
    if args.scenario is None:
        run_evaluate(Path(args.models), Path(args.reports), params(args))
    else:
        evaluate_one(Path(args.models), Path(args.reports), params(args), args.scenario, args.model)
