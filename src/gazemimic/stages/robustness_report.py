"""`gazemimic robustness-report`: the salience scores beside the robustness studies'."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "the salience scores beside the robustness studies': Markdown table and DVC metrics"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dir", default="models/robustness", help="folder of <scenario>-<behaviour>/scores.json (default: %(default)s)"
    )
    p.add_argument(
        "--scores",
        default="reports/scores",
        help="folder of the evaluate stages' <scenario>-<model>.json (the salience scores; default: %(default)s)",
    )
    p.add_argument("--report", default="reports/robustness.md", help="Markdown table (default: %(default)s)")
    p.add_argument("--metrics", default="models/robustness.json", help="DVC metrics file (default: %(default)s)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.robustness import run_robustness_report

    run_robustness_report(Path(args.dir), Path(args.scores), Path(args.report), Path(args.metrics), params(args))
