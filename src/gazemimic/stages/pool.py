"""`gazemimic pool`: one entity pointer fit on the studies of several rooms, or of one room alone."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import BEHAVIOUR_CHOICES, params

HELP = "fit one pointer on several rooms' studies (or one room's); with --leave-out, score it on the room left out"


def add_arguments(p: argparse.ArgumentParser) -> None:
    rooms = p.add_mutually_exclusive_group(required=True)
    rooms.add_argument("--rooms", nargs="+", metavar="ROOM", help="the studies (rooms) to train on")
    rooms.add_argument("--all", action="store_true", help="train on every room of params.yaml `studies`")
    rooms.add_argument(
        "--leave-out",
        metavar="ROOM",
        help="train on every room of params.yaml `studies` but this one, then re-target to it and score it there",
    )
    p.add_argument(
        "--behaviour",
        choices=BEHAVIOUR_CHOICES,
        default="salience",
        help="whose studies: the main study's (simulate.behaviour) or a robustness study's (default salience)",
    )
    p.add_argument(
        "--out", required=True, help="output folder: model.ckpt, fit.json (and with --leave-out transfer.json)"
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.pool import run_pool

    run_pool(
        rooms=None if args.all else args.rooms,
        leave_out=args.leave_out,
        behaviour=args.behaviour,
        out_dir=Path(args.out),
        params=params(args),
    )
