"""The `results` stage: reports/results.md from the evaluate stages' score files.

Each `evaluate@<scenario>-<model>` stage writes its model's scores to
reports/scores/<scenario>-<model>.json (the handoff). DVC cannot list params-driven paths in a stage's
deps, so `results` depends on the folder reports/scores and reads exactly the files of the scenarios
and models of params, in params order; a missing or stale one fails the stage, naming it. The
table also goes to MLflow: results.md is logged into every parent run (per protocol) of each model.
"""

from __future__ import annotations

import logging
from pathlib import Path

from gazemimic.artifacts import write_text
from gazemimic.config import PAPER_LEAKY_KEY, PAPER_LEAKY_PROTOCOL, Params, read_json
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.evaluate")

SCORES_DIR = "scores"  # under the reports folder
DISPLAY_NAMES = {"lstm": "LSTM", "transformer": "Transformer", "pointer": "Pointer"}
PROTOCOL_TITLES = {
    "time_block": "time block (the paper's; unseen situations)",
    "participant": "participant (unseen people)",
    "window": "window (random windows; inflated)",
}


def scores_path(reports_dir: Path, scenario: str, model: str) -> Path:
    """reports/scores/<scenario>-<model>.json: one model's scores, written by `gazemimic evaluate`."""
    return Path(reports_dir) / SCORES_DIR / f"{scenario}-{model}.json"


def display_name(model: str) -> str:
    return DISPLAY_NAMES.get(model, model)


def fmt(entry: dict | None, pct: bool = True) -> str:
    """A {mean, sd} score as the tables print it: "67.7 ± 4.6" (percent) or "0.85 ± 0.03"."""
    if not entry or entry.get("mean") is None:
        return "n/a"
    m, s = entry["mean"], entry["sd"]
    return f"{100 * m:.1f} ± {100 * s:.1f}" if pct else f"{m:.2f} ± {s:.2f}"


def _seed_sd(summary: dict) -> str:
    n = summary.get("seeds", 1)
    sd = summary["test_top1"].get("seed_sd")
    return f"{100 * sd:.1f} ({n} seeds)" if n > 1 and sd is not None else "(1 seed)"


def results_markdown(all_results: dict, params: Params) -> str:
    """The tables: all_results = {scenario: {model: {"protocols": {protocol: summary}}}}, in that order."""
    models = list(dict.fromkeys(m for per_model in all_results.values() for m in per_model))
    profile = (
        f"Profile: window stride {params.windows.stride}, {params.cv.k} folds, at most {params.train.max_epochs} "
        f"epochs (patience {params.train.patience}), batch {params.train.batch_size}"
    )
    if "pointer" in models:
        p = params.train.pointer
        profile += (
            f"; the Pointer trains on one soft-target row per step with its own settings: at most "
            f"{p.max_epochs} epochs (patience {p.patience}, on {p.monitor}), batch {p.batch_size}, lr {p.lr:g}, scorer "
            f"width {p.hidden}"
        )
    lines = [
        "# Results",
        "",
        "Top-k accuracy (%) of the models of params.yaml `models`, mean ± SD over folds, in the layout of the",
        "paper's Tables III/IV. Beside each test score, in the same folds: the majority class of the training part,",
        "the per-step lookup (the training participants' modal class at that step; n/a under `time_block`,",
        "where test steps are never seen in training), a stimulus heuristic like NAO's ALBasicAwareness, and",
        "the consensus ceiling (modal class share of the test participants at each step, the best any",
        "scene-only model can do). `of ceiling` = model top-1 / ceiling top-1. `Top 1 seed SD`: where a",
        "protocol ran several training seeds (params.yaml `cv.seeds`), every score is the mean over seeds",
        "and folds, the ± beside it the SD over folds, and this column the SD of the seeds' means.",
        "",
        f"{profile}. The paper used 10 folds and 100 epochs on every window; see params.yaml for the paper profile.",
    ]
    if params.cv.seeds > 1:
        one = [display_name(m) for m in models if m in params.cv.one_seed]
        lines += [
            "",
            f"`{params.cv.default}`: {params.cv.seeds} training seeds per fold"
            + (f", except {' and '.join(one)} (one seed: the training budget, `cv.one_seed`)." if one else "."),
        ]
    for scenario, per_model in all_results.items():
        lines += [
            "",
            f"## {scenario}",
            "",
            "| Neural network | Protocol | Train/Test | Top 1 | Top 1 seed SD | Top 2 | Top 3 | Majority top 1 | "
            "Lookup top 1 | Heuristic top 1 | Ceiling top 1 | Ceiling top 3 | of ceiling |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for model, res in per_model.items():
            for protocol in params.cv.protocols:
                r = res["protocols"][protocol]
                lines.append(
                    f"| {display_name(model)} | {protocol} | Train | {fmt(r['train_top1'])} | | "
                    f"{fmt(r['train_top2'])} | "
                    f"{fmt(r['train_top3'])} | | | | | | |"
                )
                lines.append(
                    f"| | | Test | {fmt(r['test_top1'])} | {_seed_sd(r)} | {fmt(r['test_top2'])} | "
                    f"{fmt(r['test_top3'])} | "
                    f"{fmt(r['majority_top1'])} | {fmt(r['lookup_top1'])} | {fmt(r['heuristic_top1'])} | "
                    f"{fmt(r['ceiling_top1'])} | {fmt(r['ceiling_top3'])} | {fmt(r['top1_of_ceiling'], pct=False)} |"
                )
    lines += _leaky_lines(all_results)
    lines += [
        "",
        "Protocols: " + "; ".join(f"`{p}` = {PROTOCOL_TITLES[p]}" for p in params.cv.protocols) + ".",
        "The paper reports (test top-1): scenario 1 LSTM 67.64%, Transformer 70.40%; scenario 2 LSTM 72.04%, "
        "Transformer 71.59% — on its private recordings, under its own folds.",
        "",
    ]
    return "\n".join(lines)


def _points(entry: dict) -> float:
    return 100 * entry["mean"]


def _leaky_lines(all_results: dict) -> list[str]:
    """The paper-leaky rows, in a table of their own, and how many points the leaks add."""
    leaky = {
        (s, m): res for s, per_model in all_results.items() for m, res in per_model.items() if PAPER_LEAKY_KEY in res
    }
    if not leaky:
        return []
    lines = [
        "",
        "## The paper's protocol, leaks included (`time_block (paper-leaky)`; not comparable with the rows above)",
        "",
        "What the predecessor code does, for the paper's networks: the same `time_block` folds, training parts, "
        "seeds and",
        "epochs as the honest rows, but the scaler fitted on every window before splitting, and early stopping with "
        "the",
        "best weights restored on the *test* block's accuracy (params.yaml `cv.paper_leaky`). The registry never "
        "promotes",
        "on these scores.",
        "",
        "| Scenario | Neural network | Protocol | Top 1 | Top 1 seed SD | Top 2 | Top 3 | Heuristic top 1 | Ceiling "
        "top 1 | of ceiling |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    gains = []
    for (scenario, model), res in leaky.items():
        r, honest = res[PAPER_LEAKY_KEY], res["protocols"]["time_block"]
        lines.append(
            f"| {scenario} | {display_name(model)} | time_block (paper-leaky) | {fmt(r['test_top1'])} | "
            f"{_seed_sd(r)} | "
            f"{fmt(r['test_top2'])} | {fmt(r['test_top3'])} | {fmt(r['heuristic_top1'])} | "
            f"{fmt(r['ceiling_top1'])} | {fmt(r['top1_of_ceiling'], pct=False)} |"
        )
        gain = _points(r["test_top1"]) - _points(honest["test_top1"])
        gains.append(
            f"{scenario} {display_name(model)} {gain:+.1f} ({_points(honest['test_top1']):.1f} -> "
            f"{_points(r['test_top1']):.1f}; heuristic {_points(honest['heuristic_top1']):.1f})"
        )
    lines += [
        "",
        "The two leaks add, in test top-1 points over the honest `time_block` rows: " + "; ".join(gains) + ".",
    ]
    return lines


def load_scores(reports_dir: Path, params: Params, models: tuple[str, ...] | list[str] | None = None) -> dict:
    """{scenario: {model: scores}} for every scenario of params and every model (default params.models),
    in params order, from reports/scores. A missing, unreadable or stale file is one GazemimicError."""
    models = list(params.models if models is None else models)
    out: dict = {}
    for scenario in params.scenarios:
        out[scenario] = {}
        for model in models:
            path = scores_path(reports_dir, scenario, model)
            rerun = f"run dvc repro evaluate@{scenario}-{model}"
            scores = read_json(path, what="scores", missing="not found", hint=rerun)
            if not isinstance(scores, dict) or not isinstance(scores.get("protocols"), dict):
                raise GazemimicError(f"{path}: not a scores file of gazemimic evaluate ({rerun})")
            if (scores.get("scenario"), scores.get("model")) != (scenario, model):
                raise GazemimicError(
                    f"{path}: holds the scores of {scores.get('scenario')}/{scores.get('model')}, "
                    f"not {scenario}/{model} ({rerun})"
                )
            for protocol in params.cv.protocols:
                if protocol not in scores["protocols"]:
                    raise GazemimicError(
                        f"{path}: no scores for protocol '{protocol}' (params cv.protocols changed: {rerun})"
                    )
            if params.cv.runs_paper_leaky(model) and not isinstance(scores.get(PAPER_LEAKY_KEY), dict):
                raise GazemimicError(f"{path}: no paper-leaky scores (params cv.paper_leaky changed: {rerun})")
            if not params.cv.runs_paper_leaky(model):
                scores.pop(PAPER_LEAKY_KEY, None)  # cv.paper_leaky switched off: not shown
            out[scenario][model] = scores
    return out


def runs_reachable(client, uri: str, run_id: str, where: str) -> bool:
    """Whether the training run `run_id` is in the tracking store. A run the store does not know (models
    pulled by `dvc pull` into a clone with its own mlflow.db) is a warning; any other error is fatal."""
    from mlflow.exceptions import MlflowException

    try:
        client.get_run(run_id)
    except MlflowException as exc:
        if getattr(exc, "error_code", "") != "RESOURCE_DOES_NOT_EXIST":
            raise GazemimicError(f"{where}: MLflow at {uri}: {str(exc).splitlines()[0]}") from None
        log.warning(
            "%s: its training runs are not in %s (trained against another tracking store): the scores "
            "are in metrics.json but not logged to MLflow",
            where,
            uri,
        )
        return False
    return True


def _with_credentials(stored: str) -> str:
    """The handoff's tracking URI (written without credentials), or this process's own
    MLFLOW_TRACKING_URI when that is the same store (it may carry user:password@)."""
    from gazemimic import tracking
    from gazemimic.tracking import safe_uri

    current = tracking.tracking_uri()
    return current if safe_uri(current) == stored else stored


def _log_report(scores: dict, results_md: Path, params: Params) -> None:
    """results.md into each parent run of the model (those its evaluate stage logged its scores into)."""
    from gazemimic import tracking

    info = scores.get("mlflow") or {}
    shown = [*params.cv.protocols, PAPER_LEAKY_PROTOCOL]
    parents = {p: r for p, r in (info.get("parents") or {}).items() if p in shown}
    if not info.get("logged") or not parents:
        return  # its evaluate stage already said why (no runs, or not in this tracking store)
    client = tracking.client(_with_credentials(info["tracking_uri"]))
    if not runs_reachable(
        client, info["tracking_uri"], next(iter(parents.values())), f"{scores['scenario']}/{scores['model']}"
    ):
        return
    for parent in parents.values():
        client.log_artifact(parent, str(results_md))


def run_report(reports_dir: Path, params: Params, models: tuple[str, ...] | list[str] | None = None) -> str:
    """reports/results.md for every scenario of params and every model (default params.models) from
    reports/scores; logged into the models' MLflow parent runs. Returns the Markdown."""
    reports_dir = Path(reports_dir)
    all_scores = load_scores(reports_dir, params, models)
    md = results_markdown(all_scores, params)
    reports_dir.mkdir(parents=True, exist_ok=True)
    results_md = reports_dir / "results.md"
    write_text(results_md, md)
    for per_model in all_scores.values():
        for scores in per_model.values():
            _log_report(scores, results_md, params)
    return md
