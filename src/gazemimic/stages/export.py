"""`gazemimic export`: a checkpoint as ONNX with its parity check and model card."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "export a checkpoint to ONNX (raw features in, probabilities out) with a parity check and a model card"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True, help="model.ckpt from the train stage")
    p.add_argument(
        "--frames", help="frames.parquet the model was trained on: parity also on the final fit's held-out windows"
    )
    p.add_argument("--out", required=True, help="output folder (model.onnx, model.json, parity.json)")
    p.add_argument("--exporter", choices=["legacy", "dynamo"], help="override the model's default ONNX exporter")
    p.add_argument(
        "--manifest", help="also write this JSON handoff for `register` (paths and sha256s of what was written)"
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.export.stage import run_export

    result = run_export(
        Path(args.checkpoint),
        Path(args.frames) if args.frames else None,
        Path(args.out),
        params(args),
        exporter=args.exporter,
        manifest=Path(args.manifest) if args.manifest else None,
    )
    print(
        f"{result['onnx']}: {result['exporter']} exporter, opset {result['opset']}, max |delta proba| "
        f"{result['max_abs_diff']:.2e}, {result['top1_mismatches']} top-1 changes, sha256 {result['onnx_sha256'][:12]}"
    )
