"""The `gazemimic` console command: it dispatches each subcommand to its module in `gazemimic.stages`.

Only the module of the command that runs is imported (`gazemimic --help` imports them all, for their
one-line help): so `gazemimic robot` (the runtime image) never imports the training stack, and a
stage's code is exactly the import closure of its module (`tests/test_dvc_deps.py` holds dvc.yaml to it).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from types import ModuleType

from gazemimic import __version__
from gazemimic.errors import GazemimicError

# subcommand -> its module under gazemimic.stages, in the order `gazemimic --help` lists them
COMMANDS: dict[str, str] = {
    "scene": "scene",
    "simulate": "simulate",
    "ingest": "ingest",
    "frames": "frames",
    "augment": "augment",
    "train": "train",
    "evaluate": "evaluate",
    "report": "report",
    "model-info": "model_info",
    "survey": "survey",
    "replay-video": "replay_video",
    "responses": "responses",
    "kinect-bridge": "kinect_bridge",
    "export": "export",
    "retarget": "retarget",
    "pool": "pool",
    "pooled-export": "pooled_export",
    "transfer": "transfer",
    "transfer-report": "transfer_report",
    "robustness": "robustness",
    "robustness-report": "robustness_report",
    "model-card": "model_card",
    "register": "register",
    "pull-model": "pull_model",
    "robot": "robot",
    "package": "package",
    "base-image": "base_image",
}


def stage_module(command: str) -> ModuleType | None:
    """The module that implements `command` (HELP, add_arguments, run); None where this installation
    does not ship it (the runtime image ships only what `gazemimic robot` runs)."""
    name = f"gazemimic.stages.{COMMANDS[command]}"
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name != name:
            raise
        return None


def _global_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version", version=f"gazemimic {__version__}")
    parser.add_argument("--params", default="params.yaml", help="the params file (default: %(default)s)")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def build_parser(commands: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of `commands` (default: every subcommand this installation ships)."""
    parser = argparse.ArgumentParser(prog="gazemimic", description=__doc__.splitlines()[0])
    _global_options(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in commands if commands is not None else COMMANDS:
        module = stage_module(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(handler=module.run)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The subcommand `argv` names, when it names a known one (global options may come first)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--params")
    pre.add_argument("-v", "--verbose", action="store_true")
    try:
        _, rest = pre.parse_known_args(argv)
    except SystemExit:  # a malformed global option: the full parser says so
        return None
    first = rest[0] if rest else None
    return first if first in COMMANDS and stage_module(first) is not None else None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = _command_of(argv)
    parser = build_parser([command] if command else None)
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
    except Exception as exc:
        from gazemimic.tracking import store_failure

        message = store_failure(exc)  # the MLflow store's database: one line, not SQLAlchemy's traceback
        if message is None:
            raise
        print(f"gazemimic {args.command}: error: {message}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
