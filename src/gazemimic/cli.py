"""The `gazemimic` console command. Each subcommand is a thin wrapper around a stage module.

Stage modules are imported inside their handlers so that `gazemimic robot` (the runtime image) never
imports the training stack, and so that `gazemimic --help` is fast.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from pathlib import Path

from gazemimic import __version__
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic")

Handler = Callable[[argparse.Namespace], int | None]


def _params(args: argparse.Namespace):
    from gazemimic.config import load_params

    return load_params(args.params)


# --- handlers ------------------------------------------------------------------------------------


def _cmd_scene(args: argparse.Namespace) -> None:
    from gazemimic.data.scene import write_scene

    write_scene(Path(args.scenario), Path(args.out))


def _cmd_simulate(args: argparse.Namespace) -> None:
    from gazemimic.data.simulate import run_simulate

    params = _params(args)
    run_simulate(
        Path(args.scenario),
        Path(args.out),
        participants=args.participants if args.participants is not None else params.simulate.participants,
        seed=args.seed if args.seed is not None else params.simulate.seed,
        damaged_files=params.simulate.damaged_files,
    )


def _cmd_ingest(args: argparse.Namespace) -> int:
    from gazemimic.config import load_format_profile
    from gazemimic.data.ingest import run_ingest

    params = _params(args)
    profile = load_format_profile(Path(args.format)) if args.format else params.ingest.profile()
    return run_ingest(Path(args.input), Path(args.output), profile, max_bad_fraction=params.ingest.max_bad_fraction)


def _cmd_frames(args: argparse.Namespace) -> None:
    from gazemimic.data.frames import run_frames

    run_frames(Path(args.scenario), Path(args.samples), Path(args.output), _params(args))


def _cmd_augment(args: argparse.Namespace) -> None:
    from gazemimic.training.augment import run_augment

    run_augment(Path(args.scenario), Path(args.frames), Path(args.output), _params(args))


def _cmd_train(args: argparse.Namespace) -> None:
    from gazemimic.training.train import run_train

    run_train(Path(args.scenario), Path(args.frames), Path(args.augmented), Path(args.out), _params(args), args.model)


def _cmd_evaluate(args: argparse.Namespace) -> None:
    from gazemimic.evaluation.evaluate import run_evaluate

    run_evaluate(Path(args.models), Path(args.reports), _params(args))


def _cmd_model_info(args: argparse.Namespace) -> None:
    import json

    from gazemimic.models import build_model, trainable_params

    n = trainable_params(build_model(args.model, args.classes))
    if args.json:
        print(json.dumps({"model": args.model, "classes": args.classes, "trainable_params": n}))
    else:
        print(f"{args.model} with {args.classes} classes: {n:,} trainable parameters")


# --- parser ----------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gazemimic", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"gazemimic {__version__}")
    parser.add_argument("--params", default="params.yaml", help="the params file (default: %(default)s)")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, handler: Handler, help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(handler=handler)
        return p

    p = add("scene", _cmd_scene, "turn a scenario file into its scene-properties matrix (Parquet)")
    p.add_argument("scenario", help="scenario YAML, e.g. data/scenarios/scenario1.yaml")
    p.add_argument("--out", required=True, help="output Parquet file")

    p = add("simulate", _cmd_simulate, "write a simulated Quest 2 study: one raw log per participant")
    p.add_argument("--scenario", required=True, help="scenario YAML")
    p.add_argument("--participants", type=int, help="number of participants (default: params simulate.participants)")
    p.add_argument("--seed", type=int, help="random seed (default: params simulate.seed)")
    p.add_argument("--out", required=True, help="output folder for P01.csv ..., P01.json ..., truth.parquet")

    p = add("ingest", _cmd_ingest, "validate raw head-tracking logs into samples.parquet")
    p.add_argument("--input", required=True, help="folder of *.csv, *.txt, *.csv.gz logs, one per participant")
    p.add_argument("--output", required=True, help="output folder (samples.parquet, ingest_report.json, quarantine/)")
    p.add_argument("--format", help="format profile YAML (default: params ingest.format)")

    p = add("frames", _cmd_frames, "resample samples to the scenario's 0.1 s grid, label and join scene features")
    p.add_argument("--scenario", required=True, help="scenario YAML")
    p.add_argument("--samples", required=True, help="samples.parquet from ingest")
    p.add_argument("--output", required=True, help="output folder (frames.parquet, summary.json, plots)")

    p = add("augment", _cmd_augment, "write the class-balancing pool of augmented windows")
    p.add_argument("--scenario", required=True, help="scenario YAML")
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--output", required=True, help="output folder (augmented.npz, augment_counts.json, plot)")

    p = add("train", _cmd_train, "cross-validate one model under every protocol, then fit the final model")
    p.add_argument("--scenario", required=True, help="scenario YAML")
    p.add_argument("--model", required=True, choices=["lstm", "transformer"])
    p.add_argument("--frames", required=True, help="frames.parquet")
    p.add_argument("--augmented", required=True, help="augmented.npz from the augment stage")
    p.add_argument("--out", required=True, help="output folder, e.g. models/scenario1/lstm")

    p = add("evaluate", _cmd_evaluate, "score every model beside baselines and the consensus ceiling")
    p.add_argument("--models", default="models", help="folder with <scenario>/<model>/predictions.parquet")
    p.add_argument("--reports", default="reports", help="output folder for results.md")

    p = add("model-info", _cmd_model_info, "print a model's trainable parameter count")
    p.add_argument("--model", required=True, choices=["lstm", "transformer"])
    p.add_argument("--classes", required=True, type=int)
    p.add_argument("--json", action="store_true", help="print one JSON object")

    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    try:
        rc = args.handler(args)
    except GazemimicError as exc:
        print(f"gazemimic {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gazemimic {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
