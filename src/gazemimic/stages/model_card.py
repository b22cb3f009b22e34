"""`gazemimic model-card`: an exported model's card as Markdown."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "print an exported model's card as markdown"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("onnx", help="model.onnx (its model.json beside it is read and its sha256 checked)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.export.model_card import render

    print(render(Path(args.onnx)), end="")
