"""`gazemimic pull-model`: a registered model (ONNX + card) fetched by alias, its sha256 verified."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import POSITIVE, number

HELP = "fetch a registered model (ONNX + card) by alias, verifying its sha256"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True, help="scenario name, e.g. scenario2")
    p.add_argument("--alias", default="champion", help="registry alias (default: %(default)s)")
    p.add_argument("--out", required=True, help="output folder for model.onnx and model.json")
    p.add_argument(
        "--timeout",
        type=number(float, **POSITIVE),
        default=30.0,
        help="seconds to wait for a tracking server, in all; no request is retried (default: %(default)g)",
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.artifacts import CARD
    from gazemimic.export.pull import pull_model
    from gazemimic.runtime.card import ModelCard

    path = pull_model(args.scenario, args.alias, Path(args.out), timeout=args.timeout)
    card = ModelCard.load(path.with_name(CARD))
    print(f"{path}: {card.scenario}/{card.model}, sha256 {card.onnx_sha256[:12]} verified")
