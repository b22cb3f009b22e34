"""`gazemimic pooled-export`: the pointer fit on every study, laid out for the room it serves, for the registry."""

from __future__ import annotations

import argparse
from pathlib import Path

from gazemimic.stages.options import params

HELP = "lay the pointer fit on every study out for a room (ONNX + card + manifest), scored leave-one-room-out"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="the pooled pointer's model.ckpt (gazemimic pool --all)")
    p.add_argument("--room", help="the room's scenario YAML, with a study or not (default: params.yaml package.room)")
    p.add_argument("--scores", required=True, help="folder of the pooled-<study>/transfer.json results")
    p.add_argument("--out", required=True, help="output folder (model.onnx, model.json, parity.json, metrics.json)")
    p.add_argument("--manifest", help="write the export manifest here (what register reads)")


def run(args: argparse.Namespace) -> None:
    from gazemimic.export.pooled import run_pooled_export

    p = params(args)
    result = run_pooled_export(
        Path(args.model),
        Path(args.room or p.package.room),
        Path(args.scores),
        Path(args.out),
        p,
        manifest=Path(args.manifest) if args.manifest else None,
    )
    print(
        f"{result['onnx']}: trained on {', '.join(result['metrics']['trained_on'])}, laid out for "
        f"{result['targeted_to']}; leave-one-room-out mean top-1 {result['metrics'].get('test_top1')}"
    )
