"""The `evaluate` stage: every model's fold predictions scored beside baselines and the ceiling.

Scores are computed in the same folds as the model: the majority class and the per-step lookup come
from each fold's training windows, the stimulus heuristic from the scene alone, and the consensus
ceiling from the fold's own test participants (no scene-only model can beat it).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from gazemimic.config import Params
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.evaluate")

TOPK = (1, 2, 3)
MODELS = ("lstm", "transformer")
PROTOCOL_TITLES = {
    "time_block": "time block (the paper's; unseen situations)",
    "participant": "participant (unseen people)",
    "window": "window (random windows; inflated)",
}


def _scores(split, n_classes: int) -> np.ndarray:
    return split[[f"p{c}" for c in range(n_classes)]].to_numpy()


def fold_metrics(test, train, state, spec, window: int) -> dict:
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
    out = {}
    for key in keys:
        values = np.array([f[key] for f in per_fold], dtype=float)
        if np.isnan(values).all():
            out[key] = {"mean": None, "sd": None}
            continue
        m, s = mean_sd(values[~np.isnan(values)])
        out[key] = {"mean": round(float(m), 4), "sd": round(float(s), 4)}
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
    ax.set(xlabel="predicted class", ylabel="actual class", title=title, xticks=range(len(conf)), yticks=range(len(conf)))
    fig.colorbar(im, ax=ax, fraction=0.046, label="share of the actual class")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def evaluate_model(model_dir: Path, state, spec, params: Params) -> dict:
    import pandas as pd

    preds_path = model_dir / "predictions.parquet"
    if not preds_path.exists():
        raise GazemimicError(f"{preds_path}: not found (run the train stage first)")
    preds = pd.read_parquet(preds_path)
    window = params.windows.length
    result: dict = {"protocols": {}}
    fold_rows = []
    confusions: dict[str, np.ndarray] = {}
    for protocol in params.cv.protocols:
        mine = preds[preds["protocol"] == protocol]
        if mine.empty:
            raise GazemimicError(f"{preds_path}: no predictions for protocol '{protocol}' (params cv.protocols changed: rerun train)")
        per_fold = []
        total = np.zeros((spec.n_classes, spec.n_classes), dtype=np.int64)
        for fold, group in mine.groupby("fold", sort=True):
            m, conf = fold_metrics(group[group["split"] == "test"], group[group["split"] == "train"], state, spec, window)
            per_fold.append(m)
            total += conf
            fold_rows.append({"protocol": protocol, "fold": int(fold), **{k: round(v, 4) for k, v in m.items()}})
        result["protocols"][protocol] = {"folds": len(per_fold), **summarise(per_fold)}
        result["protocols"][protocol]["per_fold"] = per_fold
        confusions[protocol] = total
    result["confusion"] = {p: c.tolist() for p, c in confusions.items()}
    return result, fold_rows, confusions


def _fmt(entry: dict | None, pct: bool = True) -> str:
    if not entry or entry.get("mean") is None:
        return "n/a"
    m, s = entry["mean"], entry["sd"]
    return f"{100 * m:.1f} ± {100 * s:.1f}" if pct else f"{m:.2f} ± {s:.2f}"


def results_markdown(all_results: dict, params: Params) -> str:
    lines = [
        "# Results",
        "",
        "Top-k accuracy (%) of the paper's models, mean ± SD over folds, in the layout of the paper's",
        "Tables III/IV. Beside each test score, in the same folds: the majority class of the training part,",
        "the per-step lookup (the training participants' modal class at that step; n/a under `time_block`,",
        "where test steps are never seen in training), a stimulus heuristic like NAO's ALBasicAwareness, and",
        "the consensus ceiling (modal class share of the test participants at each step, the best any",
        "scene-only model can do). `of ceiling` = model top-1 / ceiling top-1.",
        "",
        f"Profile: window stride {params.windows.stride}, {params.cv.k} folds, at most {params.train.max_epochs} epochs "
        f"(patience {params.train.patience}), batch {params.train.batch_size}. The paper used 10 folds and 100 epochs "
        "on every window; see params.yaml for the paper profile.",
    ]
    for scenario, models in all_results.items():
        lines += ["", f"## {scenario}", "",
                  "| Neural network | Protocol | Train/Test | Top 1 | Top 2 | Top 3 | Majority top 1 | Lookup top 1 | Heuristic top 1 | Ceiling top 1 | Ceiling top 3 | of ceiling |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for model, res in models.items():
            for protocol in params.cv.protocols:
                r = res["protocols"][protocol]
                name = "LSTM" if model == "lstm" else "Transformer"
                lines.append(f"| {name} | {protocol} | Train | {_fmt(r['train_top1'])} | {_fmt(r['train_top2'])} | {_fmt(r['train_top3'])} | | | | | | |")
                lines.append(
                    f"| | | Test | {_fmt(r['test_top1'])} | {_fmt(r['test_top2'])} | {_fmt(r['test_top3'])} | "
                    f"{_fmt(r['majority_top1'])} | {_fmt(r['lookup_top1'])} | {_fmt(r['heuristic_top1'])} | "
                    f"{_fmt(r['ceiling_top1'])} | {_fmt(r['ceiling_top3'])} | {_fmt(r['top1_of_ceiling'], pct=False)} |"
                )
    lines += ["", "Protocols: " + "; ".join(f"`{p}` = {PROTOCOL_TITLES[p]}" for p in params.cv.protocols) + ".",
              "The paper reports (test top-1): scenario 1 LSTM 67.64%, Transformer 70.40%; scenario 2 LSTM 72.04%, "
              "Transformer 71.59% — on its private recordings, under its own folds.", ""]
    return "\n".join(lines)


def _log_to_mlflow(model_dir: Path, result: dict, fold_pngs: dict[str, Path], results_md: Path) -> None:
    from mlflow.exceptions import MlflowException

    from gazemimic.training import tracking

    train = json.loads((model_dir / "train.json").read_text())
    client = tracking.client(train["tracking_uri"])
    first_parent = next((r["parent"] for p, r in train["runs"].items() if p != "final" and p in result["protocols"]), None)
    if first_parent is None:
        return
    try:
        client.get_run(first_parent)
    except MlflowException as exc:
        if getattr(exc, "error_code", "") != "RESOURCE_DOES_NOT_EXIST":
            raise GazemimicError(f"{model_dir}: MLflow at {train['tracking_uri']}: {str(exc).splitlines()[0]}") from None
        # e.g. a fresh clone whose models came by `dvc pull` while the runs live in another machine's mlflow.db
        log.warning("%s: its training runs are not in %s (trained against another tracking store): the scores "
                    "are in metrics.json but not logged to MLflow", model_dir, train["tracking_uri"])
        return
    for protocol, runs in train["runs"].items():
        if protocol == "final" or protocol not in result["protocols"]:
            continue
        summary = result["protocols"][protocol]
        for fold_info, fold_metrics_ in zip(runs["folds"], summary["per_fold"]):
            tracking.log_metrics(client, fold_info["run_id"], fold_metrics_)
        parent = runs["parent"]
        flat = {}
        for key, entry in summary.items():
            if isinstance(entry, dict) and entry.get("mean") is not None:
                flat[f"{key}_mean"], flat[f"{key}_sd"] = entry["mean"], entry["sd"]
        tracking.log_metrics(client, parent, flat)
        client.log_artifact(parent, str(fold_pngs[protocol]))
        client.log_artifact(parent, str(results_md))


def run_evaluate(models_dir: Path, reports_dir: Path, params: Params, models: tuple[str, ...] = MODELS) -> dict:
    import pandas as pd

    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import scene_state

    all_results: dict = {}
    for scenario in params.scenarios:
        sc = load_scenario(Path(params.data.scenarios_dir) / f"{scenario}.yaml")
        spec = params.label_spec(scenario)
        state = scene_state(sc)
        all_results[scenario] = {}
        for model in models:
            model_dir = models_dir / scenario / model
            result, fold_rows, confusions = evaluate_model(model_dir, state, spec, params)
            all_results[scenario][model] = result
            default = result["protocols"][params.cv.default]
            metrics = {
                "scenario": scenario, "model": model, "default_protocol": params.cv.default,
                "test_top1": default["test_top1"]["mean"], "test_top2": default["test_top2"]["mean"],
                "test_top3": default["test_top3"]["mean"], "ceiling_top1": default["ceiling_top1"]["mean"],
                "top1_of_ceiling": default["top1_of_ceiling"]["mean"],
                "protocols": {p: {k: v for k, v in r.items() if k != "per_fold"} for p, r in result["protocols"].items()},
            }
            (model_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
            pd.DataFrame(fold_rows).to_csv(model_dir / "folds.csv", index=False)
            preds = pd.read_parquet(model_dir / "predictions.parquet", columns=["protocol", "split", "label", *[f"p{c}" for c in range(spec.n_classes)]])
            test = preds[(preds["protocol"] == params.cv.default) & (preds["split"] == "test")]
            pd.DataFrame({"actual": test["label"].to_numpy(), "predicted": _scores(test, spec.n_classes).argmax(axis=1)}).to_csv(
                model_dir / "confusion.csv", index=False)
            pngs = {}
            for protocol, conf in confusions.items():
                pngs[protocol] = model_dir / f"confusion_{protocol}.png"
                _plot_confusion(pngs[protocol], conf, f"{scenario} {model}: {protocol} (test, all folds)")
            log.info("%s/%s %s: test top-1 %s, ceiling %s", scenario, model, params.cv.default,
                     _fmt(default["test_top1"]), _fmt(default["ceiling_top1"]))
            result["_pngs"] = pngs
    reports_dir.mkdir(parents=True, exist_ok=True)
    md = results_markdown(all_results, params)
    (reports_dir / "results.md").write_text(md)
    for scenario, models in all_results.items():
        for model, result in models.items():
            _log_to_mlflow(models_dir / scenario / model, result, result.pop("_pngs"), reports_dir / "results.md")
    print(md)
    return all_results
