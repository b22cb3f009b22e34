"""`gazemimic model-info`: a network's trainable parameter count."""

from __future__ import annotations

import argparse
import json

from gazemimic.errors import GazemimicError
from gazemimic.stages.options import model_option, scenario_option

HELP = "print a model's trainable parameter count"


def add_arguments(p: argparse.ArgumentParser) -> None:
    model_option(p)
    p.add_argument(
        "--classes",
        type=int,
        choices=range(2, 65),
        metavar="N",
        help="number of gaze classes (the LSTM and Transformer; 2..64)",
    )
    scenario_option(p, "scenario YAML (required for the pointer: its layout; classes from params.yaml)", required=False)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> None:
    from gazemimic.models import LAYOUT_MODELS, PointerLayout, build_model, trainable_params

    layout, classes = None, args.classes
    if args.model in LAYOUT_MODELS:
        if not args.scenario:
            raise GazemimicError(
                f"model-info --model {args.model}: --scenario is required (the model is laid out on "
                "the scenario's entities)"
            )
        from gazemimic.config import load_params
        from gazemimic.data.scenario import load_scenario

        sc = load_scenario(args.scenario)
        edges = load_params(args.params).label_spec(sc).edges
        layout = PointerLayout.from_scenario(sc, edges)
        if classes is not None and classes != layout.n_classes:
            raise GazemimicError(f"--classes {classes}: {args.scenario}'s class edges give {layout.n_classes} classes")
        classes = layout.n_classes
    elif classes is None:
        raise GazemimicError(f"model-info --model {args.model}: --classes is required")
    n = trainable_params(build_model(args.model, classes, layout=layout))
    if args.json:
        print(json.dumps({"model": args.model, "classes": classes, "trainable_params": n}))
    else:
        print(f"{args.model} with {classes} classes: {n:,} trainable parameters")
