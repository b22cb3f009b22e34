"""`gazemimic simulate`: a simulated Quest 2 study (params `simulate`; `--study robustness`: the robustness
study's seed and participant count, params `robustness`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import BEHAVIOUR_CHOICES, number, params, scenario_option

HELP = "write a simulated Quest 2 study: one raw log per participant"


def add_arguments(p: argparse.ArgumentParser) -> None:
    scenario_option(p)
    p.add_argument(
        "--participants",
        type=number(int, low=1, high=999),
        help="number of participants (default: params simulate.participants)",
    )
    p.add_argument(
        "--seed", type=number(int, low=0, high=2**32 - 1), help="random seed (default: params simulate.seed)"
    )
    p.add_argument("--out", required=True, help="output folder for P01.csv ..., P01.json ..., truth.parquet")
    p.add_argument(
        "--behaviour",
        choices=list(BEHAVIOUR_CHOICES),
        help="how participants choose what to look at: salience (a softmax over salience) or race (a "
        "leaky competing-accumulator race) (default: params simulate.behaviour)",
    )
    p.add_argument(
        "--study",
        choices=["main", "robustness"],
        default="main",
        help="whose seed and participant count are the defaults: the main study's (params simulate) or the "
        "robustness study's (params robustness.seed, robustness.participants; null: simulate.participants) "
        "(default: %(default)s)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.data.simulate import run_simulate

    p = params(args)
    sim = p.simulate
    if args.study == "robustness":
        rob = p.robustness
        participants = rob.participants if rob.participants is not None else sim.participants
        seed = rob.seed
    else:
        participants, seed = sim.participants, sim.seed
    run_simulate(
        Path(args.scenario),
        Path(args.out),
        participants=args.participants if args.participants is not None else participants,
        seed=args.seed if args.seed is not None else seed,
        damaged_files=sim.damaged_files,
        behaviour=args.behaviour if args.behaviour is not None else sim.behaviour,
    )
