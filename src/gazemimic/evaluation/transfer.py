"""The `transfer` stages: a pointer trained on one study or several, re-targeted to another room, scored there.

`run_transfer` (stages `transfer@<model>-<from>-<to>`, and the pooled stages after their fit)
re-targets a trained pointer to the scenario file of `to` (`gazemimic retarget`), then scores the
exported ONNX model on every window of `to`'s frames at the training stride, beside the stimulus
heuristic and the consensus ceiling on the same windows. Nothing of `to`'s participants reached the
model: it is a new room and new people. The diagonal (`from` = `to`) is the in-sample check that
re-targeting to its own room is its own model; the report labels it so. `run_transfer_report` gathers
every direction, single-room and pooled (leave-one-room-out), under each behaviour model into
`reports/transfer.md` and `models/transfer.json` (DVC metrics).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import write_json, write_text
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


TARGET_POINTS = 0.10  # issue #24's floor: at least the heuristic + 10 points ...
TARGET_OF_CEILING = 0.80  # ... and at least 0.80 of that room's ceiling


def run_transfer(
    checkpoint: Path,
    scenario_path: Path,
    frames_path: Path,
    out_dir: Path,
    params: Params,
    *,
    behaviour: str = "salience",
    pooled: bool = False,
) -> dict:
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
    trained_on = list(result["trained_on"])
    summary = {
        "trained_on": trained_on,
        "targeted_to": sc.name,
        "behaviour": behaviour,
        "pooled": pooled,
        "in_sample": sc.name in trained_on,
        "participants": int(len(np.unique(idx.participant))),
        "onnx_sha256": result["onnx_sha256"],
        "parity_max_abs_diff": result["max_abs_diff"],
        **scores,
        "gap_closed": gap_closed(scores),
    }
    write_json(Path(out_dir) / "transfer.json", summary)
    log.info(
        "pointer of %s on %s (%s): top-1 %.3f (heuristic %.3f, ceiling %.3f) over %d windows",
        "+".join(trained_on),
        sc.name,
        behaviour,
        scores["test_top1"],
        scores["heuristic_top1"],
        scores["ceiling_top1"],
        scores["windows"],
    )
    return summary


def gap_closed(scores: dict) -> float | None:
    """The share of the heuristic-to-ceiling gap the model closes (None where there is no gap)."""
    gap = scores["ceiling_top1"] - scores["heuristic_top1"]
    return round((scores["test_top1"] - scores["heuristic_top1"]) / gap, 4) if gap > 1e-9 else None


def behaviours(params: Params) -> list[str]:
    """The behaviour models the transfer rows are measured under: the main study's and the robustness ones."""
    return [params.simulate.behaviour, *[b for b in params.robustness.behaviours if b != params.simulate.behaviour]]


def result_paths(transfer_dir: Path, params: Params) -> dict[tuple[str, str], Path]:
    """(behaviour, direction) -> transfer.json of every direction the params ask for: `<from>-<to>` for
    the single-room fits, `pooled-<held out>` for the leave-one-room-out pooled fits."""
    out = {}
    for b in behaviours(params):
        for source in params.studies:
            for target in params.studies:
                out[(b, f"{source}-{target}")] = Path(transfer_dir) / b / f"{source}-{target}" / "transfer.json"
        for held_out in params.studies:
            out[(b, f"pooled-{held_out}")] = Path(transfer_dir) / b / f"pooled-{held_out}" / "transfer.json"
    return out


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f}"


def _ratio(v) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def meets_target(r: dict) -> bool:
    return (
        r["test_top1"] >= r["heuristic_top1"] + TARGET_POINTS - 1e-9
        and r["test_top1"] >= TARGET_OF_CEILING * r["ceiling_top1"] - 1e-9
    )


def transfer_markdown(rows: dict[str, list[dict]]) -> str:
    """rows: behaviour -> its transfer results (pooled ones included)."""
    lines = [
        "# Transfer: a pointer trained on other rooms, re-targeted to a room it never saw",
        "",
        "Top-k accuracy (%) on every window of the target study (its participants and its room were never",
        "seen in training, except on the in-sample diagonal), beside the stimulus heuristic and the",
        "consensus ceiling on the same windows. The model is re-targeted from the target's scenario file",
        "alone (`gazemimic retarget`), without retraining. *Pooled*: one pointer trained on every study",
        "but the target's (leave one room out), the scorer shared, each room read through its own layout.",
        "",
    ]
    for behaviour, rs in rows.items():
        lines += [
            f"## Behaviour model `{behaviour}`",
            "",
            "| trained on | targeted to | windows | Top 1 | Top 2 | Top 3 | Heuristic top 1 | Ceiling top 1 "
            "| of ceiling | margin over heuristic | gap closed |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rs:
            note = " (in sample)" if r["in_sample"] else ""
            source = ("pooled: " if r["pooled"] else "") + " + ".join(r["trained_on"])
            lines.append(
                f"| {source} | {r['targeted_to']}{note} | {r['windows']} | {_pct(r['test_top1'])} | "
                f"{_pct(r['test_top2'])} | {_pct(r['test_top3'])} | {_pct(r['heuristic_top1'])} | "
                f"{_pct(r['ceiling_top1'])} | {_ratio(r['top1_of_ceiling'])} | "
                f"{100 * (r['test_top1'] - r['heuristic_top1']):+.1f} | {_ratio(r.get('gap_closed'))} |"
            )
        lines += ["", *_leave_one_out(rs), ""]
    lines += [
        "In sample: re-targeted to its own study's room, i.e. its own exported model scored on the windows it",
        "was trained on (a check of re-targeting, not a transfer score). Target (issue #24): every",
        f"leave-one-room-out direction at least the heuristic + {100 * TARGET_POINTS:.0f} points and at least",
        f"{TARGET_OF_CEILING:.2f} of that room's ceiling, the pooled pointer at least the best single-room",
        "transfer.",
        "",
    ]
    return "\n".join(lines)


def _leave_one_out(rs: list[dict]) -> list[str]:
    """Per held-out room: the best single-room transfer beside the pooled fit, and whether each meets the target."""
    held_out = sorted({r["targeted_to"] for r in rs if r["pooled"]})
    if not held_out:
        return []
    out = [
        "| held out | heuristic | ceiling | best single-room (from) | pooled | pooled - best single | "
        "target met (single / pooled) |",
        "|---|---|---|---|---|---|---|",
    ]
    for room in held_out:
        singles = [r for r in rs if not r["pooled"] and not r["in_sample"] and r["targeted_to"] == room]
        pooled = next(r for r in rs if r["pooled"] and r["targeted_to"] == room)
        best = max(singles, key=lambda r: r["test_top1"], default=None)
        single_ok = "n/a" if not singles else ("yes" if all(meets_target(r) for r in singles) else "no")
        out.append(
            f"| {room} | {_pct(pooled['heuristic_top1'])} | {_pct(pooled['ceiling_top1'])} | "
            + ("n/a" if best is None else f"{_pct(best['test_top1'])} ({' + '.join(best['trained_on'])})")
            + f" | {_pct(pooled['test_top1'])} | "
            + ("n/a" if best is None else f"{100 * (pooled['test_top1'] - best['test_top1']):+.1f}")
            + f" | {single_ok} / {'yes' if meets_target(pooled) else 'no'} |"
        )
    return out


METRIC_KEYS = (
    "test_top1",
    "test_top2",
    "test_top3",
    "heuristic_top1",
    "ceiling_top1",
    "top1_of_ceiling",
    "gap_closed",
    "windows",
    "in_sample",
    "trained_on",
    "targeted_to",
    "behaviour",
    "pooled",
)


def run_transfer_report(transfer_dir: Path, report: Path, metrics: Path, params: Params) -> dict:
    rows: dict[str, list[dict]] = {}
    missing = []
    for (behaviour, _), path in result_paths(transfer_dir, params).items():
        if not path.exists():
            missing.append(str(path))
            continue
        r = read_json(path, what="transfer result", missing="not found", hint="run dvc repro transfer")
        if r.get("skipped"):  # a pooled fit with no other study to train on
            continue
        rows.setdefault(behaviour, []).append(r)
    if missing:
        raise GazemimicError(f"transfer results not found: {', '.join(missing)} (run dvc repro)")
    out = {
        behaviour: {
            ("pooled-" if r["pooled"] else "+".join(r["trained_on"]) + "-") + r["targeted_to"]: {
                k: r.get(k) for k in METRIC_KEYS
            }
            for r in rs
        }
        for behaviour, rs in rows.items()
    }
    md = transfer_markdown(rows)
    write_text(report, md)
    write_json(metrics, out)
    print(md)
    return out
