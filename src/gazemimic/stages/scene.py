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
    from gazemimic.errors import GazemimicError

    # resolved, not as typed: `--out a/../room.yaml` names the scenario itself even while `a` does not exist
    # (#27 case 19: the folder was made and the scenario overwritten with Parquet)
    if Path(args.out).resolve() == Path(args.scenario).resolve():
        raise GazemimicError(
            f"{args.out}: is the scenario file {args.scenario} itself; write the scene to another --out"
        )
    write_scene(Path(args.scenario), Path(args.out))
