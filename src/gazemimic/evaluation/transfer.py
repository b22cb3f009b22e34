"""The `transfer` stages: a pointer trained on one study, re-targeted to another room, scored there.

`run_transfer` (stage `transfer@<from>-<to>`) re-targets the pointer trained on study `from` to the
scenario file of `to` (`gazemimic retarget`), then scores the exported ONNX model on every window of
`to`'s frames at the training stride, beside the stimulus heuristic and the consensus ceiling on the
same windows. Nothing of `to`'s participants reached the model: it is a new room and new people.
The diagonal (`from` = `to`) is the in-sample check that re-targeting to its own room is its own
model; the report labels it so. `run_transfer_report` gathers the directions into
`reports/transfer.md` and `models/transfer.json` (DVC metrics).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import write_json
from gazemimic.config import Params, read_json
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.transfer")

TOPK = (1, 2, 3)


def score_windows(proba: np.ndarray, labels: np.ndarray, heuristic: np.ndarray, ceiling: np.ndarray) -> dict:
    from gazemimic.evaluation.metrics import topk_accuracy

    out: dict[str, Any] = {"windows": int(len(labels))}
    for k in TOPK:
        out[f"test_top{k}"] = round(topk_accuracy(proba, labels, k), 4)
        out[f"heuristic_top{k}"] = round(topk_accuracy(heuristic, labels, k), 4)
        out[f"ceiling_top{k}"] = round(topk_accuracy(ceiling, labels, k), 4)
    out["top1_of_ceiling"] = round(out["test_top1"] / out["ceiling_top1"], 4) if out["ceiling_top1"] else None
    return out


def run_transfer(checkpoint: Path, scenario_path: Path, frames_path: Path, out_dir: Path, params: Params) -> dict:
    import pandas as pd

    from gazemimic.data.frames import frames_scene, frames_window_index, window_features
    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state
    from gazemimic.evaluation import baselines
    from gazemimic.export import onnx_model
    from gazemimic.export.retarget import run_retarget
    from gazemimic.runtime.onnx_session import open_session

    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    if not Path(frames_path).exists():
        raise GazemimicError(f"{frames_path}: not found (run the frames stage of {sc.name} first)")
    result = run_retarget(Path(checkpoint), Path(scenario_path), Path(out_dir), params)
    frames = pd.read_parquet(frames_path, columns=["participant", "step", "label"])
    win = params.windows
    idx = frames_window_index(frames, win.length, win.stride)
    if len(idx.label) == 0:
        raise GazemimicError(f"{frames_path}: no complete windows of {win.length} steps")
    state = scene_state(sc)
    X = window_features(frames_scene(Path(frames_path), sc), idx.end_step, win.length).astype(np.float32)
    proba = onnx_model.onnx_proba(open_session(result["onnx"], batch=True), X, onnx_model.BATCH)
    scores = score_windows(
        proba,
        idx.label,
        baselines.heuristic_scores(state, idx.end_step, spec, window=win.length),
        baselines.ceiling_scores(idx.end_step, idx.label, spec.n_classes),
    )
    summary = {
        "trained_on": result["trained_on"],
        "targeted_to": sc.name,
        "in_sample": result["trained_on"] == sc.name,
        "participants": int(len(np.unique(idx.participant))),
        "onnx_sha256": result["onnx_sha256"],
        "parity_max_abs_diff": result["max_abs_diff"],
        **scores,
    }
    write_json(Path(out_dir) / "transfer.json", summary)
    log.info(
        "pointer of %s on %s: top-1 %.3f (heuristic %.3f, ceiling %.3f) over %d windows",
        summary["trained_on"],
        sc.name,
        scores["test_top1"],
        scores["heuristic_top1"],
        scores["ceiling_top1"],
        scores["windows"],
    )
    return summary


def transfer_markdown(rows: list[dict]) -> str:
    def pct(v) -> str:
        return "n/a" if v is None else f"{100 * v:.1f}"

    lines = [
        "# Transfer: a pointer trained on one study, re-targeted to another room",
        "",
        "Top-k accuracy (%) on every window of the target study (its participants and its room were never",
        "seen in training), beside the stimulus heuristic and the consensus ceiling on the same windows. The",
        "model is re-targeted from the target's scenario file alone (`gazemimic retarget`), without retraining.",
        "",
        "| trained on | targeted to | windows | Top 1 | Top 2 | Top 3 | Heuristic top 1 | Ceiling top 1 | of ceiling "
        "| margin over heuristic |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        note = " (in sample)" if r["in_sample"] else ""
        lines.append(
            f"| {r['trained_on']} | {r['targeted_to']}{note} | {r['windows']} | {pct(r['test_top1'])} | "
            f"{pct(r['test_top2'])} | "
            f"{pct(r['test_top3'])} | {pct(r['heuristic_top1'])} | {pct(r['ceiling_top1'])} | "
            f"{'n/a' if r['top1_of_ceiling'] is None else format(r['top1_of_ceiling'], '.2f')} | "
            f"{100 * (r['test_top1'] - r['heuristic_top1']):+.1f} |"
        )
    lines += [
        "",
        "In sample: re-targeted to its own study's room, i.e. its own exported model scored on the windows it",
        "was trained on (a check of re-targeting, not a transfer score).",
        "",
    ]
    return "\n".join(lines)


def run_transfer_report(transfer_dir: Path, report: Path, metrics: Path, params: Params) -> dict:
    rows, missing = [], []
    for source in params.scenarios:
        for target in params.scenarios:
            path = Path(transfer_dir) / f"{source}-{target}" / "transfer.json"
            if not path.exists():
                missing.append(str(path))
                continue
            rows.append(read_json(path, what="transfer result", missing="not found", hint="run dvc repro transfer"))
    if missing:
        raise GazemimicError(f"transfer results not found: {', '.join(missing)} (run dvc repro transfer)")
    out = {
        f"{r['trained_on']}-{r['targeted_to']}": {
            k: r[k]
            for k in (
                "test_top1",
                "test_top2",
                "test_top3",
                "heuristic_top1",
                "ceiling_top1",
                "top1_of_ceiling",
                "windows",
                "in_sample",
            )
        }
        for r in rows
    }
    report.parent.mkdir(parents=True, exist_ok=True)
    md = transfer_markdown(rows)
    report.write_text(md)
    metrics.parent.mkdir(parents=True, exist_ok=True)
    write_json(metrics, out)
    print(md)
    return out
