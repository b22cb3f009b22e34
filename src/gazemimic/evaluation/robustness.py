"""The `robustness` stages: do the conclusions hold under another account of human attention?

Every score of the main pipeline comes from one simulator, whose participants choose an entity by a
softmax over salience (`simulate.behaviour: salience`); the entity pointer is shaped like that choice.
A study of the scenario under another account (`race`, `gazemimic.data.race`), with its own seed, is
made by the main pipeline's own stage commands, each a DVC stage of its own under
data/robustness/<scenario>-<behaviour>/: `robustness-simulate` (`gazemimic simulate --study robustness`),
`robustness-ingest`, `robustness-frames` (its `summary.json` carries the consensus ceiling) and
`robustness-augment`. `run_robustness` (stage `robustness@<scenario>-<behaviour>`) then cross-validates
each model of `robustness.models` on it under ``time_block`` only, with the folds, training seeds
(`cv.seeds`) and fit settings of the main pipeline's `train` stage (no MLflow runs, no final fit:
nothing is exported or registered from it). The fold predictions are scored by the `evaluate` stage's
own `evaluate_model`, beside the stimulus heuristic and the consensus ceiling of the same folds, into
`models/robustness/<scenario>-<behaviour>/scores.json`.

`run_robustness_report` (stage `robustness-report@<behaviour>`) puts, per scenario, the salience scores
of the main pipeline (`reports/scores/<scenario>-<model>.json`, the evaluate stages' handoffs) beside
the other behaviour's: each model's ``time_block`` test top-1 (mean over seeds and folds, SD over folds,
SD over seeds), the heuristic's and the ceiling's, the pointer's margins over the heuristic and over
each other model, and which of those comparisons keep their sign under both accounts
(`reports/robustness.md`, `models/robustness.json`: DVC metrics).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from gazemimic.artifacts import write_json, write_text
from gazemimic.config import Params, read_json
from gazemimic.errors import GazemimicError

if TYPE_CHECKING:
    from gazemimic.training.splits import Protocol as SplitProtocol

log = logging.getLogger("gazemimic.robustness")

PROTOCOL: Final = "time_block"
SALIENCE = "salience"
SCORES = "scores.json"


def study_dir(out_root: Path, scenario: str, behaviour: str) -> Path:
    """models/robustness/<scenario>-<behaviour>: one robustness study's scores and predictions."""
    return Path(out_root) / f"{scenario}-{behaviour}"


def protocol_params(params: Params) -> Params:
    """Params whose `cv.protocols` is time_block alone (what `evaluate_model` scores). `cv.default` is set
    to time_block too (the validator wants it among the protocols); the number of training seeds is
    decided from the original params (`training_seeds`), so it is the main pipeline's. No paper-leaky
    variant: the robustness study compares honest scores only."""
    cv = params.cv.model_copy(update={"protocols": [PROTOCOL], "default": PROTOCOL, "paper_leaky": False})
    return params.model_copy(update={"cv": cv})


def robustness_cv(params: Params):
    """cv with the robustness study's training seeds (`robustness.seeds`; None: the main pipeline's cv.seeds)."""
    seeds = params.robustness.seeds
    return params.cv if seeds is None else params.cv.model_copy(update={"seeds": seeds})


# --- the stage -----------------------------------------------------------------------------------------


def cross_validate(
    sc, frames_path: Path, augmented_path: Path, params: Params, model_name: str, protocol: SplitProtocol = PROTOCOL
) -> list[dict]:
    """The `train` stage's folds of one protocol for one model, without MLflow and without a final fit:
    the same training parts, seeds and fits (`gazemimic.training.train`, side by side in
    `machine.processes` workers as there), so the same predictions. Returns the prediction rows
    (`train.write_predictions` writes them)."""
    from functools import partial

    from tqdm import tqdm

    from gazemimic.models import LAYOUT_MODELS, PointerLayout
    from gazemimic.training.fits import FitJob, FitPool, processes_for, take
    from gazemimic.training.train import (
        data_folds,
        fit_seed,
        load_training_data,
        prediction_rows,
        training_part,
        training_seeds,
    )

    spec = params.label_spec(sc)
    n_classes = spec.n_classes
    cv = params.cv
    data = load_training_data(sc, frames_path, augmented_path, params)
    folds = data_folds(data, protocol, params)
    layout = PointerLayout.from_scenario(sc, spec.edges).to_dict() if model_name in LAYOUT_MODELS else None
    n_seeds = training_seeds(robustness_cv(params), protocol, model_name)
    todo = [(s, fold) for s in range(n_seeds) for fold in folds]

    def job(s: int, fold) -> FitJob:
        arrays, _ = training_part(
            data, fold, n_classes, params, pointer=layout is not None, seed=cv.seed + fold.index, protocol=protocol
        )
        seed = fit_seed(params, fold.index, s)
        predict = (data.X[fold.test], data.X[fold.train])
        label = f"robustness {sc.name} {model_name} {protocol} seed {s} fold {fold.index}"
        return FitJob(arrays, model_name, n_classes, params, seed, layout=layout, predict=predict, label=label)

    rows: list[dict] = []
    with FitPool(params, processes_for(params, len(todo))) as pool:
        handles = pool.stream([partial(job, s, fold) for s, fold in todo])
        for s, fold in tqdm(
            todo,
            desc=f"robustness {sc.name}/{model_name}",
            unit="fold",
            leave=False,
            disable=not params.machine.progress_bar,
        ):
            result = take(next(handles))
            for split, idx, proba in (("test", fold.test, result.proba[0]), ("train", fold.train, result.proba[1])):
                rows.append(prediction_rows(protocol, fold.index, split, idx, data, proba, seed=s))
            acc = float(np.mean(result.proba[0].argmax(axis=1) == data.label[fold.test]))
            log.info(
                "robustness %s/%s %s fold %d seed %d: test top-1 %.3f (%d epochs, %.0f s)",
                sc.name,
                model_name,
                protocol,
                fold.index,
                s,
                acc,
                result.info["epochs"],
                result.info["seconds"],
            )
    return rows


def run_robustness(scenario_path: Path, behaviour: str, data_dir: Path, out_dir: Path, params: Params) -> dict:
    """Every model of robustness.models cross-validated under time_block on the `behaviour` study under
    data_dir (processed/frames.parquet and summary.json, augment/augmented.npz: the robustness-* stages'),
    and scored into out_dir/scores.json."""
    import time

    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state
    from gazemimic.data.simulate import check_behaviour
    from gazemimic.evaluation.evaluate import evaluate_model
    from gazemimic.training.train import write_predictions

    check_behaviour(behaviour)
    if behaviour == SALIENCE:
        raise GazemimicError(
            "robustness --behaviour salience: the main pipeline's study is the salience one; "
            "name another account of attention (race)"
        )
    if PROTOCOL not in params.cv.protocols:
        raise GazemimicError(
            f"robustness: cv.protocols {params.cv.protocols} has no {PROTOCOL}: the salience scores "
            f"to compare with are the main pipeline's {PROTOCOL} ones"
        )
    rp = params.robustness
    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    participants = rp.participants if rp.participants is not None else params.simulate.participants
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    started = time.perf_counter()
    processed, augment = data_dir / "processed", data_dir / "augment"
    frames_summary = read_json(
        processed / "summary.json",
        what="frames summary",
        missing="not found",
        hint=f"run dvc repro robustness-frames@{sc.name}-{behaviour}",
    )

    state = scene_state(sc)
    scoring = protocol_params(params)
    counts = np.asarray(frames_summary["class_counts"], dtype=float)
    result: dict = {
        "scenario": sc.name,
        "behaviour": behaviour,
        "seed": rp.seed,
        "participants": participants,
        "participants_kept": len(frames_summary["participants_kept"]),
        "protocol": PROTOCOL,
        "consensus_ceiling": frames_summary["consensus_ceiling"],
        "class_shares": [round(float(c), 4) for c in counts / counts.sum()],
        "models": {},
        "seconds": {},
    }
    for model in rp.models:
        t0 = time.perf_counter()
        model_dir = out_dir / model
        model_dir.mkdir(parents=True, exist_ok=True)
        rows = cross_validate(sc, processed / "frames.parquet", augment / "augmented.npz", params, model)
        write_predictions(model_dir / "predictions.parquet", rows, spec.n_classes)
        evaluated, fold_rows, _ = evaluate_model(model_dir, state, spec, scoring)
        summary = {k: v for k, v in evaluated["protocols"][PROTOCOL].items() if k != "per_run"}
        result["models"][model] = summary
        _write_folds(model_dir / "folds.csv", fold_rows)
        result["seconds"][model] = round(time.perf_counter() - t0, 1)
        log.info(
            "robustness %s (%s) %s %s: test top-1 %.3f (heuristic %.3f, ceiling %.3f), %.0f s",
            sc.name,
            behaviour,
            model,
            PROTOCOL,
            summary["test_top1"]["mean"],
            summary["heuristic_top1"]["mean"],
            summary["ceiling_top1"]["mean"],
            result["seconds"][model],
        )
    result["seconds"]["total"] = round(time.perf_counter() - started, 1)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / SCORES, result)
    return result


def _write_folds(path: Path, fold_rows: list[dict]) -> None:
    import pandas as pd

    pd.DataFrame(fold_rows).to_csv(path, index=False)


# --- the report --------------------------------------------------------------------------------------------


def _entry(summary: dict, key: str) -> dict:
    e = summary.get(key) or {}
    return {"mean": e.get("mean"), "sd": e.get("sd"), "seed_sd": e.get("seed_sd")}


def behaviour_row(models: dict[str, dict], extra: dict | None = None) -> dict:
    """One behaviour's row from {model: time_block summary}: each model's test top-1, the heuristic's
    and the ceiling's (the same folds for every model: taken from the first), and the pointer's margins
    (points of top-1, difference of the means over the same folds) over the heuristic and each other model."""
    if not models:
        raise GazemimicError("robustness: no model scores to report")
    first = next(iter(models.values()))
    row: dict[str, Any] = {
        "models": {m: _entry(s, "test_top1") for m, s in models.items()},
        "seeds": {m: int(s.get("seeds", 1)) for m, s in models.items()},
        "heuristic_top1": _entry(first, "heuristic_top1"),
        "ceiling_top1": _entry(first, "ceiling_top1"),
        "margins": {},
    }
    if "pointer" in models:
        pointer = row["models"]["pointer"]["mean"]
        row["margins"]["pointer_minus_heuristic"] = _diff(pointer, row["heuristic_top1"]["mean"])
        for m in models:
            if m != "pointer":
                row["margins"][f"pointer_minus_{m}"] = _diff(pointer, row["models"][m]["mean"])
    if extra:
        row.update(extra)
    return row


def _diff(a, b):
    return None if a is None or b is None else round(a - b, 4)


def comparisons(row: dict) -> dict[str, float | None]:
    """Signed differences (top-1 points) of the comparisons a conclusion rests on: the pointer's margins,
    and each paper network against the heuristic."""
    out = dict(row["margins"])
    h = row["heuristic_top1"]["mean"]
    for m, e in row["models"].items():
        if m != "pointer":
            out[f"{m}_minus_heuristic"] = _diff(e["mean"], h)
    return out


def salience_scores(scores_dir: Path, scenario: str, models: list[str]) -> dict[str, dict]:
    """{model: time_block summary} of the main pipeline from reports/scores/<scenario>-<model>.json."""
    from gazemimic.evaluation.report import scores_path

    out = {}
    for model in models:
        path = Path(scores_dir) / scores_path(Path(), scenario, model).name
        hint = f"run dvc repro evaluate@{scenario}-{model}"
        scores = read_json(path, what="scores", missing="not found", hint=hint)
        try:
            if (scores["scenario"], scores["model"]) != (scenario, model):
                raise GazemimicError(
                    f"{path}: holds {scores['scenario']}/{scores['model']}, not {scenario}/{model} ({hint})"
                )
            out[model] = scores["protocols"][PROTOCOL]
        except (KeyError, TypeError):
            raise GazemimicError(f"{path}: no {PROTOCOL} scores of gazemimic evaluate ({hint})") from None
    return out


def behaviour_scores(robust_dir: Path, scenario: str, behaviour: str, models: list[str]) -> tuple[dict, dict]:
    """({model: summary}, study info) of one robustness study from its scores.json."""
    path = study_dir(robust_dir, scenario, behaviour) / SCORES
    hint = f"run dvc repro robustness@{scenario}-{behaviour}"
    scores = read_json(path, what="robustness scores", missing="not found", hint=hint)
    try:
        missing = [m for m in models if m not in scores["models"]]
        if missing or (scores["scenario"], scores["behaviour"]) != (scenario, behaviour):
            raise GazemimicError(f"{path}: not the {scenario}/{behaviour} study of models {models} ({hint})")
        info = {
            k: scores[k] for k in ("seed", "participants", "participants_kept", "consensus_ceiling", "class_shares")
        }
        return {m: scores["models"][m] for m in models}, info
    except (KeyError, TypeError):
        raise GazemimicError(f"{path}: not a robustness scores file ({hint})") from None


def robustness_table(scores_dir: Path, robust_dir: Path, params: Params) -> dict:
    """{scenario: {behaviour: row}} with salience first, for every scenario of params."""
    models: list[str] = list(params.robustness.models)
    table: dict = {}
    for scenario in params.scenarios:
        table[scenario] = {SALIENCE: behaviour_row(salience_scores(scores_dir, scenario, models))}
        for behaviour in params.robustness.behaviours:
            per_model, info = behaviour_scores(robust_dir, scenario, behaviour, models)
            table[scenario][behaviour] = behaviour_row(per_model, {"study": info})
    return table


def _pct(e: dict | None, seeds: int | None = None) -> str:
    if not e or e.get("mean") is None:
        return "n/a"
    text = f"{100 * e['mean']:.1f}"
    if e.get("sd") is not None:
        text += f" ± {100 * e['sd']:.1f}"
    if e.get("seed_sd") is not None:
        text += f" (seeds {100 * e['seed_sd']:.1f})"
    elif seeds == 1:
        text += " (1 seed)"
    return text


def _pts(v) -> str:
    return "n/a" if v is None else f"{100 * v:+.1f}"


def _name(key: str) -> str:
    from gazemimic.evaluation.report import display_name

    return {"pointer": "the pointer", "heuristic": "the stimulus heuristic"}.get(key, f"the {display_name(key)}")


def _short(key: str) -> str:
    from gazemimic.evaluation.report import display_name

    return {"pointer": "pointer", "heuristic": "heuristic"}.get(key, display_name(key))


def conclusion(key: str, value: float | None) -> str:
    """`a_minus_b` and its difference -> the conclusion it supports, e.g. "the pointer beats the LSTM"."""
    a, b = key.split("_minus_")
    if value is None:
        return "n/a"
    if value == 0:
        return f"{_name(a)} and {_name(b)} tie"
    winner, loser = (a, b) if value > 0 else (b, a)
    return f"{_name(winner)} beats {_name(loser)}"


def robustness_markdown(table: dict, params: Params) -> str:
    from gazemimic.evaluation.report import display_name

    models = list(params.robustness.models)
    behaviours = [SALIENCE, *params.robustness.behaviours]
    margin_keys = []
    if "pointer" in models:
        margin_keys = ["pointer_minus_heuristic", *[f"pointer_minus_{m}" for m in models if m != "pointer"]]
    head = [
        "scenario",
        "participants choose by",
        *[display_name(m) for m in models],
        "heuristic",
        "ceiling",
        *(["pointer of ceiling"] if "pointer" in models else []),
        *[f"pointer − {_short(k.split('_minus_')[1])}" for k in margin_keys],
    ]
    others = ", ".join(f"`{b}`" for b in params.robustness.behaviours)
    lines = [
        "# Robustness: the scores under another account of human attention",
        "",
        "The main pipeline's participants choose what to look at by a softmax over salience (`salience`,",
        "`gazemimic/data/simulate.py`), a structure the pointer resembles. Here the same models are trained and",
        "scored with the same code, folds, training seeds and fit settings on a study of each scenario simulated",
        f"under another account of attention ({others}, with its own seed `robustness.seed` {params.robustness.seed}).",
        "`race` is a leaky competing-accumulator race in which the latency emerges from the race",
        "(`gazemimic/data/race.py` says what it assumes); head, headset logging and damaged files are the same.",
        "",
        f"Test top-1 (%) under `{PROTOCOL}` (unseen time blocks): mean over training seeds and folds ± SD over",
        "folds (seeds: SD of the seeds' means); the stimulus heuristic and the consensus ceiling on the same",
        "folds; margins in top-1 points (differences of the means over the same folds). Training seeds per fold:",
        f"`salience` the main pipeline's (`cv.seeds` {params.cv.seeds}), the others `robustness.seeds` "
        f"({'the same' if params.robustness.seeds is None else params.robustness.seeds}); `cv.one_seed` models keep "
        "one.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for scenario, rows in table.items():
        for behaviour in behaviours:
            r = rows[behaviour]
            cells = [
                scenario,
                f"`{behaviour}`",
                *[_pct(r["models"][m], r["seeds"][m]) for m in models],
                _pct({"mean": r["heuristic_top1"]["mean"], "sd": r["heuristic_top1"]["sd"]}),
                _pct({"mean": r["ceiling_top1"]["mean"], "sd": r["ceiling_top1"]["sd"]}),
            ]
            if "pointer" in models:
                p, c = r["models"]["pointer"]["mean"], r["ceiling_top1"]["mean"]
                cells.append("n/a" if p is None or not c else f"{p / c:.2f}")
            cells += [_pts(r["margins"].get(k)) for k in margin_keys]
            lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Which conclusions hold under both accounts",
        "",
        "Each conclusion of the `salience` scores, and whether the other accounts give the same one (the same",
        "sign of the difference; differences in top-1 points).",
        "",
        "| scenario | difference | "
        + " | ".join(f"`{b}`" for b in behaviours)
        + " | conclusion under `salience` | holds |",
        "|" + "---|" * (4 + len(behaviours)),
    ]
    for scenario, rows in table.items():
        per = {b: comparisons(rows[b]) for b in behaviours}
        for key in per[SALIENCE]:
            values = [per[b].get(key) for b in behaviours]
            known = [v for v in values if v is not None]
            holds = (
                "n/a"
                if len(known) < len(values)
                else ("yes" if all(v > 0 for v in known) or all(v < 0 for v in known) else "**no**")
            )
            a, b = key.split("_minus_")
            lines.append(
                f"| {scenario} | {_short(a)} − {_short(b)} | "
                + " | ".join(_pts(v) for v in values)
                + f" | {conclusion(key, per[SALIENCE][key])} | {holds} |"
            )
    studies = [(s, b, rows[b]["study"]) for s, rows in table.items() for b in behaviours if "study" in rows[b]]
    if studies:
        lines += [
            "",
            "The robustness studies (frames stage of each: "
            "`data/robustness/<scenario>-<behaviour>/processed/summary.json`):",
            "",
        ]
        for s, b, st in studies:
            shares = ", ".join(f"{100 * x:.1f}" for x in st["class_shares"])
            lines.append(
                f"- {s} `{b}`: {st['participants_kept']} of {st['participants']} participants kept (seed "
                f"{st['seed']}), "
                f"consensus ceiling {st['consensus_ceiling']:.3f}, class shares (%) {shares}"
            )
    lines.append("")
    return "\n".join(lines)


def robustness_metrics(table: dict) -> dict:
    """models/robustness.json: {scenario: {behaviour: {<model>_top1, heuristic_top1, ceiling_top1, margins...}}}."""
    out: dict = {}
    for scenario, rows in table.items():
        out[scenario] = {}
        for behaviour, r in rows.items():
            entry = {f"{m}_top1": e["mean"] for m, e in r["models"].items()}
            entry.update({f"{m}_top1_sd": e["sd"] for m, e in r["models"].items()})
            entry["heuristic_top1"] = r["heuristic_top1"]["mean"]
            entry["ceiling_top1"] = r["ceiling_top1"]["mean"]
            entry.update(r["margins"])
            if "study" in r:
                entry["consensus_ceiling"] = r["study"]["consensus_ceiling"]
            out[scenario][behaviour] = entry
    return out


def run_robustness_report(robust_dir: Path, scores_dir: Path, report: Path, metrics: Path, params: Params) -> dict:
    """reports/robustness.md and models/robustness.json; with robustness.behaviours [] a report that says so
    (the DVC graph then has no robustness stages at all)."""
    report, metrics = Path(report), Path(metrics)
    report.parent.mkdir(parents=True, exist_ok=True)
    metrics.parent.mkdir(parents=True, exist_ok=True)
    if not params.robustness.behaviours:
        md = (
            "# Robustness\n\nNo other account of attention is configured (`robustness.behaviours: []` in params.yaml): "
            "every score comes from the salience simulator alone.\n"
        )
        out: dict = {}
    else:
        table = robustness_table(Path(scores_dir), Path(robust_dir), params)
        md = robustness_markdown(table, params)
        out = robustness_metrics(table)
    write_text(report, md)
    write_json(metrics, out)
    print(md)
    return out
