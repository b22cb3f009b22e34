"""`gazemimic transfer-report`: the transfer directions as one table and DVC metrics."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "gather the transfer directions into a table and DVC metrics"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dir", default="models/transfer", help="folder of <from>-<to>/transfer.json (default: %(default)s)"
    )
    p.add_argument("--report", default="reports/transfer.md", help="Markdown table (default: %(default)s)")
    p.add_argument("--metrics", default="models/transfer.json", help="DVC metrics file (default: %(default)s)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.transfer import run_transfer_report

    run_transfer_report(Path(args.dir), Path(args.report), Path(args.metrics), params(args))
