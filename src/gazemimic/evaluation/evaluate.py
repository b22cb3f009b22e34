"""The `evaluate` stage: each model's fold predictions scored beside baselines and the ceiling.

Scores are computed in the same folds as the model: the majority class and the per-step lookup come
from each fold's training windows, the stimulus heuristic from the scene alone, and the consensus
ceiling from the fold's own test participants (no scene-only model can beat it).

`evaluate_one` (the dvc stage `evaluate@<scenario>-<model>`) scores one model: its metrics.json,
folds.csv, confusion.csv and confusion plots, the fold and summary metrics logged into its MLflow
training runs, and its scores in reports/scores/<scenario>-<model>.json, which the `results` stage
(`gazemimic.evaluation.report`) turns into reports/results.md. `run_evaluate` does all of it for every
scenario and model of params in one go.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import METRICS, TRAIN_SUMMARY, atomic_path, write_json, write_text
from gazemimic.config import PAPER_LEAKY_KEY, PAPER_LEAKY_PROTOCOL, Params
from gazemimic.errors import GazemimicError
from gazemimic.evaluation.report import (
    PROTOCOL_TITLES,
    fmt,
    results_markdown,
    run_report,
    runs_reachable,
    scores_path,
)

log = logging.getLogger("gazemimic.evaluate")

TOPK = (1, 2, 3)
__all__ = [
    "PROTOCOL_TITLES",
    "evaluate_model",
    "evaluate_one",
    "fold_metrics",
    "results_markdown",
    "run_evaluate",
    "summarise",
    "summarise_seeds",
]


def _scores(split, n_classes: int) -> np.ndarray:
    return split[[f"p{c}" for c in range(n_classes)]].to_numpy()


def fold_metrics(test, train, state, spec, window: int) -> tuple[dict[str, float], np.ndarray]:
    """Model, baseline and ceiling scores of one fold (test/train: prediction rows of that fold)."""
    from gazemimic.evaluation import baselines, metrics

    C = spec.n_classes
    y_test, y_train = test["label"].to_numpy(), train["label"].to_numpy()
    test_steps = test["end_step"].to_numpy()
    p_test, p_train = _scores(test, C), _scores(train, C)
    out: dict[str, float] = {}
    for k in TOPK:
        out[f"test_top{k}"] = metrics.topk_accuracy(p_test, y_test, k)
        out[f"train_top{k}"] = metrics.topk_accuracy(p_train, y_train, k)
    conf = metrics.confusion_matrix(y_test, p_test.argmax(axis=1), C)
    for c, r in enumerate(metrics.per_class_recall(conf)):
        out[f"recall_class{c}"] = float(r)
    majority = baselines.majority_scores(y_train, len(y_test), C)
    lookup = baselines.lookup_scores(train["end_step"].to_numpy(), y_train, test_steps, C)
    available = baselines.lookup_available(lookup)
    heuristic = baselines.heuristic_scores(state, test_steps, spec, window=window)
    ceiling = baselines.ceiling_scores(test_steps, y_test, C)
    for k in TOPK:
        out[f"majority_top{k}"] = metrics.topk_accuracy(majority, y_test, k)
        out[f"heuristic_top{k}"] = metrics.topk_accuracy(heuristic, y_test, k)
        out[f"ceiling_top{k}"] = metrics.topk_accuracy(ceiling, y_test, k)
        # lookup is n/a where no training window ends at a test step (always under time_block)
        out[f"lookup_top{k}"] = (
            metrics.topk_accuracy(lookup[available], y_test[available], k) if available.mean() > 0.5 else float("nan")
        )
    out["top1_of_ceiling"] = out["test_top1"] / out["ceiling_top1"] if out["ceiling_top1"] > 0 else float("nan")
    return out, conf


def summarise(per_fold: list[dict]) -> dict:
    from gazemimic.evaluation.metrics import mean_sd

    keys = per_fold[0].keys()
    out: dict[str, dict[str, float | None]] = {}
    for key in keys:
        values = np.array([f[key] for f in per_fold], dtype=float)
        if np.isnan(values).all():
            out[key] = {"mean": None, "sd": None}
            continue
        m, s = mean_sd(values[~np.isnan(values)])
        out[key] = {"mean": round(float(m), 4), "sd": round(float(s), 4)}
    return out


SEED_SD_KEYS = ("test_top1", "test_top2", "test_top3", "top1_of_ceiling")


def _mean_dict(rows: list[dict]) -> dict:
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


def summarise_seeds(per_run: dict[tuple[int, int], dict]) -> dict:
    """Fold metrics of every (seed, fold) -> the protocol's summary: each fold's metrics averaged over
    the seeds first, so `mean` is the mean over seeds and folds and `sd` the SD over folds as with one
    seed; with several seeds the test scores also get `seed_sd`, the SD of the seeds' fold means."""
    from gazemimic.evaluation.metrics import mean_sd

    seeds = sorted({s for s, _ in per_run})
    folds = sorted({f for _, f in per_run})
    missing = [(s, f) for s in seeds for f in folds if (s, f) not in per_run]
    if missing:
        raise GazemimicError(f"predictions miss (seed, fold) {missing[:3]}: rerun train")
    per_fold = [_mean_dict([per_run[s, f] for s in seeds]) for f in folds]
    out = {"folds": len(folds), "seeds": len(seeds), **summarise(per_fold)}
    if len(seeds) > 1:
        per_seed = [_mean_dict([per_run[s, f] for f in folds]) for s in seeds]
        for key in SEED_SD_KEYS:
            out[key]["seed_sd"] = round(mean_sd([r[key] for r in per_seed])[1], 4)
    return out


def _plot_confusion(path: Path, conf: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    share = conf / np.maximum(conf.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(5, 4.4), dpi=110)
    im = ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for (i, j), v in np.ndenumerate(conf):
        ax.text(j, i, str(v), ha="center", va="center", fontsize=7, color="white" if share[i, j] > 0.6 else "black")
    ax.set(
        xlabel="predicted class", ylabel="actual class", title=title, xticks=range(len(conf)), yticks=range(len(conf))
    )
    fig.colorbar(im, ax=ax, fraction=0.046, label="share of the actual class")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def evaluate_model(
    model_dir: Path, state, spec, params: Params, model: str | None = None
) -> tuple[dict, list[dict], dict[str, np.ndarray]]:
    """Every protocol's fold scores of one model's predictions (and, for the paper's networks under
    `cv.paper_leaky`, the paper-leaky variant's as the protocol `time_block_paper_leaky`)."""
    import pandas as pd

    preds_path = model_dir / "predictions.parquet"
    if not preds_path.exists():
        raise GazemimicError(f"{preds_path}: not found (run the train stage first)")
    preds = pd.read_parquet(preds_path)
    window = params.windows.length
    result: dict = {"protocols": {}}
    fold_rows = []
    confusions: dict[str, np.ndarray] = {}
    model = model_dir.name if model is None else model
    leaky = [PAPER_LEAKY_PROTOCOL] if params.cv.runs_paper_leaky(model) else []
    for protocol in [*params.cv.protocols, *leaky]:
        mine = preds[preds["protocol"] == protocol]
        if mine.empty:
            raise GazemimicError(
                f"{preds_path}: no predictions for protocol '{protocol}' (params cv.protocols or "
                "cv.paper_leaky changed: rerun train)"
            )
        if "seed" not in mine.columns:
            raise GazemimicError(
                f"{preds_path}: predictions without a seed column (written by an older train: rerun train)"
            )
        per_run: dict[tuple[int, int], dict] = {}
        total = np.zeros((spec.n_classes, spec.n_classes), dtype=np.int64)
        for (seed, fold), group in mine.groupby(["seed", "fold"], sort=True):
            m, conf = fold_metrics(
                group[group["split"] == "test"], group[group["split"] == "train"], state, spec, window
            )
            per_run[int(seed), int(fold)] = m
            total += conf
            fold_rows.append(
                {"protocol": protocol, "seed": int(seed), "fold": int(fold), **{k: round(v, 4) for k, v in m.items()}}
            )
        summary = summarise_seeds(per_run)
        result["protocols"][protocol] = {**summary, "per_run": per_run}
        confusions[protocol] = total
    result["confusion"] = {p: c.tolist() for p, c in confusions.items()}
    return result, fold_rows, confusions


def _log_to_mlflow(model_dir: Path, result: dict, fold_pngs: dict[str, Path]) -> dict:
    """Fold metrics into the fold runs, summaries and confusion plots into the parent runs of the model's
    training; returns the handoff's `mlflow` entry (where results.md goes later: `report.run_report`)."""
    from gazemimic import tracking
    from gazemimic.tracking import safe_uri

    train_path = model_dir / TRAIN_SUMMARY
    try:
        train = json.loads(train_path.read_text())
        uri, train_runs = train["tracking_uri"], train["runs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise GazemimicError(f"{train_path}: unreadable ({exc!r}): rerun the train stage") from None
    runs = {p: r for p, r in train_runs.items() if p != "final" and p in result["protocols"]}
    # no credentials in the handoff (reports/ is shared, e.g. as a CI artifact): `report` takes them
    # from its own MLFLOW_TRACKING_URI when that names the same store
    info: dict[str, Any] = {
        "tracking_uri": safe_uri(uri),
        "parents": {p: r["parent"] for p, r in runs.items()},
        "logged": False,
    }
    if not runs:
        return info
    client = tracking.client(uri)
    if not runs_reachable(client, info["tracking_uri"], next(iter(info["parents"].values())), str(model_dir)):
        return info
    for protocol, protocol_runs in runs.items():
        summary = result["protocols"][protocol]
        for fold_info in protocol_runs["folds"]:
            key = (int(fold_info.get("seed", 0)), int(fold_info["fold"]))
            if key in summary["per_run"]:
                tracking.log_metrics(client, fold_info["run_id"], summary["per_run"][key])
        parent = protocol_runs["parent"]
        flat = {}
        for key, entry in summary.items():
            if isinstance(entry, dict) and entry.get("mean") is not None:
                flat[f"{key}_mean"], flat[f"{key}_sd"] = entry["mean"], entry["sd"]
                if "seed_sd" in entry:
                    flat[f"{key}_seed_sd"] = entry["seed_sd"]
        tracking.log_metrics(client, parent, flat)
        client.log_artifact(parent, str(fold_pngs[protocol]))
    info["logged"] = True
    return info


def evaluate_one(
    models_dir: Path, reports_dir: Path, params: Params, scenario: str, model: str, *, state=None, spec=None
) -> dict:
    """Score models_dir/<scenario>/<model>: metrics.json, folds.csv, confusion.csv, confusion_<protocol>.png
    beside its predictions, the scores logged into its MLflow runs, and reports/scores/<scenario>-<model>.json
    (the handoff of the `results` stage). Returns the evaluation result."""
    import pandas as pd

    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state

    if spec is None or state is None:
        scenario_file = Path(params.data.scenarios_dir) / f"{scenario}.yaml"
        if not scenario_file.exists():
            raise GazemimicError(f"{scenario_file}: not found (scenario '{scenario}' in params data.scenarios_dir)")
        sc = load_scenario(scenario_file)
        spec = spec if spec is not None else params.label_spec(sc)
        state = state if state is not None else scene_state(sc)
    model_dir = Path(models_dir) / scenario / model
    result, fold_rows, confusions = evaluate_model(model_dir, state, spec, params, model)
    if not (model_dir / TRAIN_SUMMARY).exists():
        raise GazemimicError(f"{model_dir / 'train.json'}: not found (run the train stage first)")
    default = result["protocols"][params.cv.default]
    summaries = {p: {k: v for k, v in r.items() if k != "per_run"} for p, r in result["protocols"].items()}
    # the leaky variant under its own key, never among the honest protocols (nothing may read it as one)
    leaky = summaries.pop(PAPER_LEAKY_PROTOCOL, None)
    extra = {PAPER_LEAKY_KEY: {"protocol": "time_block", **leaky}} if leaky is not None else {}
    metrics = {
        "scenario": scenario,
        "model": model,
        "default_protocol": params.cv.default,
        "seeds": default["seeds"],
        "test_top1": default["test_top1"]["mean"],
        "test_top2": default["test_top2"]["mean"],
        "test_top3": default["test_top3"]["mean"],
        "ceiling_top1": default["ceiling_top1"]["mean"],
        "top1_of_ceiling": default["top1_of_ceiling"]["mean"],
        "protocols": summaries,
        **extra,
    }
    write_json(model_dir / METRICS, metrics)
    pd.DataFrame(fold_rows).to_csv(model_dir / "folds.csv", index=False)
    preds = pd.read_parquet(
        model_dir / "predictions.parquet",
        columns=["protocol", "split", "label", *[f"p{c}" for c in range(spec.n_classes)]],
    )
    test = preds[(preds["protocol"] == params.cv.default) & (preds["split"] == "test")]
    pd.DataFrame(
        {"actual": test["label"].to_numpy(), "predicted": _scores(test, spec.n_classes).argmax(axis=1)}
    ).to_csv(model_dir / "confusion.csv", index=False)
    pngs = {}
    for protocol, conf in confusions.items():
        pngs[protocol] = model_dir / f"confusion_{protocol}.png"
        _plot_confusion(pngs[protocol], conf, f"{scenario} {model}: {protocol} (test, all folds)")
    log.info(
        "%s/%s %s: test top-1 %s, ceiling %s",
        scenario,
        model,
        params.cv.default,
        fmt(default["test_top1"]),
        fmt(default["ceiling_top1"]),
    )
    mlflow_info = _log_to_mlflow(model_dir, result, pngs)
    handoff = scores_path(reports_dir, scenario, model)
    handoff.parent.mkdir(parents=True, exist_ok=True)
    write_text(
        handoff,
        json.dumps(
            {
                "scenario": scenario,
                "model": model,
                "default_protocol": params.cv.default,
                "protocols": summaries,
                **extra,
                "mlflow": mlflow_info,
            },
            indent=2,
        )
        + "\n",
    )
    return result


def run_evaluate(
    models_dir: Path, reports_dir: Path, params: Params, models: tuple[str, ...] | list[str] | None = None
) -> dict:
    """Every scenario of params x every model (default params.models): `evaluate_one` each, then
    reports/results.md (`report.run_report`). Returns {scenario: {model: result}}."""
    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state

    models = list(params.models if models is None else models)
    all_results: dict = {}
    for scenario in params.scenarios:
        sc = load_scenario(Path(params.data.scenarios_dir) / f"{scenario}.yaml")
        state, spec = scene_state(sc), params.label_spec(sc)
        all_results[scenario] = {
            m: evaluate_one(models_dir, reports_dir, params, scenario, m, state=state, spec=spec) for m in models
        }
    print(run_report(reports_dir, params, models))
    return all_results
