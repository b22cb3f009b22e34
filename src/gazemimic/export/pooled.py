"""The `pooled-export` stage: the pointer fit on every study (`gazemimic pool --all`), laid out for the room
it will serve (`package.room`, a scenario file that may have no study at all), with the card, parity
check and export manifest of `export`, and the metrics the registry promotes on.

Its promote metric is the leave-one-room-out mean: each study's `pooled-<study>` transfer result (a
pointer fit on every other study, scored on that one) says how a pooled pointer does in a room it never
saw, which is what this one is about to do. `metrics.json` holds the mean of `test_top1` (and of the
heuristic's and ceiling's) over the held-out rooms, beside each room's figures, so the registry's
champion rule (`registry.promote_metric`, `registry.min_gain`) reads it as it reads a scenario's.
The registered model is `gazemimic-pooled` (registry.json key `pooled`).
"""

from __future__ import annotations

import logging
from pathlib import Path

from gazemimic.artifacts import CARD, METRICS, ONNX, write_json
from gazemimic.config import POOLED, Params, read_json
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.pooled_export")

MEAN_KEYS = ("test_top1", "test_top2", "test_top3", "heuristic_top1", "ceiling_top1", "top1_of_ceiling")


def leave_one_out_metrics(scores_dir: Path, params: Params) -> dict:
    """The mean of the pooled@<study> results over the studies (those with another study to train on)."""
    rows = {}
    for study in params.studies:
        path = Path(scores_dir) / f"pooled-{study}" / "transfer.json"
        r = read_json(
            path, what="pooled transfer result", missing="not found", hint=f"run dvc repro pooled@pointer-{study}"
        )
        if not r.get("skipped"):
            rows[study] = {k: r[k] for k in (*MEAN_KEYS, "trained_on", "windows")}
    if not rows:
        return {"leave_one_out": {}, "note": "one study: no room was left out"}
    means = {k: round(sum(r[k] for r in rows.values()) / len(rows), 4) for k in MEAN_KEYS if k != "top1_of_ceiling"}
    means["top1_of_ceiling"] = round(means["test_top1"] / means["ceiling_top1"], 4) if means["ceiling_top1"] else None
    return {**means, "held_out_rooms": len(rows), "leave_one_out": rows}


def run_pooled_export(
    checkpoint: Path, room: Path, scores_dir: Path, out_dir: Path, params: Params, *, manifest: Path | None = None
) -> dict:
    from gazemimic.export.retarget import run_retarget
    from gazemimic.export.stage import write_manifest
    from gazemimic.models.checkpoint import Checkpoint
    from gazemimic.runtime.card import ModelCard

    trained_on = Checkpoint.load(Path(checkpoint)).training_rooms
    if trained_on != list(params.studies):
        raise GazemimicError(
            f"{checkpoint}: trained on {trained_on}, not on every study {params.studies} (run dvc repro pooled-fit)"
        )
    metrics = {"trained_on": trained_on, **leave_one_out_metrics(Path(scores_dir), params)}
    result = run_retarget(Path(checkpoint), Path(room), Path(out_dir), params)
    metrics["targeted_to"] = result["targeted_to"]
    write_json(Path(out_dir) / METRICS, metrics)
    if manifest is not None:
        card_path = Path(out_dir) / CARD
        card = ModelCard.load(card_path)
        write_manifest(Path(manifest), card, Path(out_dir) / ONNX, card_path, name=POOLED)
    log.info(
        "pooled pointer (trained on %s) laid out for %s: leave-one-room-out mean top-1 %s",
        "+".join(trained_on),
        result["targeted_to"],
        metrics.get("test_top1"),
    )
    return {**result, "metrics": metrics}
