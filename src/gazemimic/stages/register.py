"""`gazemimic register`: exported models into the MLflow registry, and the champion/challenger aliases."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.errors import GazemimicError
from gazemimic.stages.options import params

HELP = "register exported models in MLflow and move the champion/challenger aliases"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--models", default="models", help="folder with <scenario>/<model>/model.onnx (default: %(default)s)"
    )
    p.add_argument(
        "--manifests",
        help="folder of export manifests <scenario>-<model>.json (gazemimic export --manifest; "
        "the dvc stage: models/exports): register exactly the scenarios x models of params, each refused "
        "unless its model.onnx and model.json match their manifest; default: every model of params.models "
        "exported under --models",
    )
    p.add_argument(
        "--skip-unchanged",
        action="store_true",
        help="do nothing when --models/registry.json already records these exports registered in this "
        "store under the same rule (the dvc stage, which always runs: DVC cannot see MLFLOW_TRACKING_URI)",
    )
    p.add_argument(
        "--promote",
        action="store_true",
        help="register nothing: make the challenger (or --version) the champion, by hand, and record it "
        "in --models/registry.json (the way to promote a DVC experiment's model: experiments register as "
        "challenger at most)",
    )
    p.add_argument("--scenario", help="with --promote: only this scenario (default: every scenario of params)")
    p.add_argument("--version", help="with --promote: this version instead of the challenger (needs one scenario)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.export.promote import promote
    from gazemimic.export.register import run_register

    if args.promote:
        if args.manifests or args.skip_unchanged:
            raise GazemimicError(
                "--promote moves the champion alias and registers nothing: leave out --manifests and --skip-unchanged"
            )
        promote(
            params(args),
            scenarios=[args.scenario] if args.scenario else None,
            version=args.version,
            models_dir=Path(args.models),
        )
        return
    if args.version or args.scenario:
        raise GazemimicError("--version and --scenario go with --promote")
    run_register(
        Path(args.models),
        params(args),
        manifests=Path(args.manifests) if args.manifests else None,
        skip_unchanged=args.skip_unchanged,
    )
