"""`gazemimic report`: results.md from the evaluate stages' score files."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "write results.md for every scenario and model of params from their scores files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--reports",
        default="reports",
        help="folder with scores/<scenario>-<model>.json (from gazemimic "
        "evaluate); results.md goes here (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.report import run_report

    print(run_report(Path(args.reports), params(args)))
