"""`gazemimic scene`: a scenario file's scene-properties matrix as Parquet."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "turn a scenario file into its scene-properties matrix (Parquet)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML, e.g. data/scenarios/scenario1.yaml")
    p.add_argument("--out", required=True, help="output Parquet file")


def run(args: argparse.Namespace) -> None:
    from gazemimic.data.scene import write_scene

    write_scene(Path(args.scenario), Path(args.out))
