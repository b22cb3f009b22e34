"""`gazemimic model-info`: a network's trainable parameter count."""

from __future__ import annotations

import argparse
import json

from gazemimic.errors import GazemimicError
from gazemimic.stages.options import model_option, number, scenario_option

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
    p.add_argument(
        "--features",
        type=number(int, low=1, high=512),  # data.scenario.MAX_FEATURES
        metavar="N",
        help="input columns of the LSTM and Transformer without --scenario (default 24, the paper's rooms)",
    )
    scenario_option(
        p,
        "scenario YAML: the room's columns and classes (classes from params.yaml); required for the pointer",
        required=False,
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> None:
    from gazemimic.models import LAYOUT_MODELS, PointerLayout, build_model, trainable_params

    layout, classes, n_features = None, args.classes, args.features
    if args.scenario:
        from gazemimic.config import load_params
        from gazemimic.data.scenario import load_scenario

        sc = load_scenario(args.scenario)
        edges = load_params(args.params).label_spec(sc).edges
        if n_features is not None and n_features != len(sc.features):
            raise GazemimicError(f"--features {n_features}: {args.scenario} has {len(sc.features)} feature columns")
        if classes is not None and classes != len(edges) - 1:
            raise GazemimicError(f"--classes {classes}: {args.scenario}'s class edges give {len(edges) - 1} classes")
        classes, n_features = len(edges) - 1, len(sc.features)
        if args.model in LAYOUT_MODELS:
            layout = PointerLayout.from_scenario(sc, edges)
    elif args.model in LAYOUT_MODELS:
        raise GazemimicError(
            f"model-info --model {args.model}: --scenario is required (the model is laid out on the room's entities)"
        )
    elif classes is None:
        raise GazemimicError(f"model-info --model {args.model}: --classes (or --scenario) is required")
    n_features = 24 if n_features is None else n_features
    n = trainable_params(build_model(args.model, classes, n_features=n_features, layout=layout))
    if args.json:
        print(json.dumps({"model": args.model, "classes": classes, "features": n_features, "trainable_params": n}))
    else:
        print(f"{args.model} with {n_features} feature columns and {classes} classes: {n:,} trainable parameters")
