"""`gazemimic ingest`: raw head-tracking logs -> samples.parquet (params `ingest`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "validate raw head-tracking logs into samples.parquet"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", required=True, help="folder of *.csv, *.txt, *.csv.gz logs, one per participant")
    p.add_argument("--output", required=True, help="output folder (samples.parquet, ingest_report.json, quarantine/)")
    p.add_argument("--format", help="format profile YAML (default: params ingest.format)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.config import load_format_profile
    from gazemimic.data.ingest import run_ingest

    ing = params(args).ingest
    profile = load_format_profile(Path(args.format)) if args.format else ing.profile()
    run_ingest(
        Path(args.input),
        Path(args.output),
        profile,
        max_bad_fraction=ing.max_bad_fraction,
        max_drop_fraction=ing.max_drop_fraction,
        max_file_mb=ing.max_file_mb,
    )
