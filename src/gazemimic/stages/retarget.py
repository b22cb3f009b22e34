"""`gazemimic retarget`: a trained pointer laid out on another room's scenario file, without retraining."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params, scenario_option

HELP = "lay a trained pointer out on another room's scenario file (no retraining): ONNX + card"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="the pointer's model.ckpt (from the train stage)")
    scenario_option(p, "the room's scenario YAML (its class_edges_deg, or labels.<room> in params.yaml)")
    p.add_argument("--out", required=True, help="output folder (model.onnx, model.json, parity.json)")
    p.add_argument("--exporter", choices=["legacy", "dynamo"], help="override the default ONNX exporter")


def run(args: argparse.Namespace) -> None:
    from gazemimic.export.retarget import run_retarget

    result = run_retarget(Path(args.model), Path(args.scenario), Path(args.out), params(args), exporter=args.exporter)
    print(
        f"{result['onnx']}: trained on {result['trained_on']}, targeted to {result['targeted_to']}, max |delta proba| "
        f"{result['max_abs_diff']:.2e}, sha256 {result['onnx_sha256'][:12]}"
    )
