"""`gazemimic model-card model.onnx`: the model card as a readable markdown page.

Reads `model.json` beside the file (after checking the file's sha256 against it) or, when there is
none, the copy embedded in the ONNX metadata_props (read with onnxruntime, so this works in the
runtime image without torch or onnx; that copy carries no hash, which the page says).

Its Lineage section leads back from the file: the registered version it is (from the pull-model
record `pulled.json` beside it, or the `models/registry.json` two folders up that lists its sha256),
the MLflow training run that made its weights, the commit that run was at, and the md5 that
dvc.lock records for it (the first commit `git log --all --reverse -S <md5> -- dvc.lock` lists is the
pipeline state that produced it; later ones replaced it).
"""

from __future__ import annotations

import json
from pathlib import Path

from gazemimic import tracking  # stdlib only: file_md5, the md5 dvc.lock records
from gazemimic.artifacts import PARITY, REGISTRY
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import METADATA_KEY, ModelCard, card_path_for, sha256_file, verified_card
from gazemimic.runtime.onnx_session import open_session

PROTOCOL_TITLES = {
    "time_block": "time blocks (held-out stretches of the scenario, purged)",
    "participant": "participants (held-out people)",
    "window": "random windows (optimistic: neighbouring windows leak)",
}


def embedded_card(onnx_path: Path) -> ModelCard:
    """The card copy inside the ONNX metadata_props (onnx_sha256 is empty there)."""
    onnx_path = Path(onnx_path)
    if not onnx_path.exists():
        raise GazemimicError(f"{onnx_path}: model file not found")
    try:
        sess = open_session(onnx_path, batch=True)
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types for unreadable files
        raise GazemimicError(f"{onnx_path}: not a loadable ONNX model: {str(exc).splitlines()[0][:300]}") from None
    raw = sess.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    if raw is None:
        raise GazemimicError(
            f"{onnx_path}: no model.json beside it and no '{METADATA_KEY}' in its metadata: not a gazemimic export"
        )
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise GazemimicError(f"{onnx_path}: unreadable embedded model card: {exc}") from None
    return ModelCard.from_dict(data, f"{onnx_path} (embedded card)")


def load_card(onnx_path: Path) -> tuple[ModelCard, str]:
    """(card, where it came from): model.json beside the file (sha256 verified), else the embedded copy."""
    onnx_path = Path(onnx_path)
    beside = card_path_for(onnx_path)
    if beside.exists():
        return verified_card(onnx_path, beside), f"{beside.name} (sha256 of {onnx_path.name} verified)"
    return embedded_card(
        onnx_path
    ), "the card embedded in the ONNX metadata (no model.json beside it: sha256 not verified)"


def _num(value, digits: int = 3) -> str:
    if isinstance(value, dict):
        mean, sd = value.get("mean"), value.get("sd")
        if mean is None:
            return "–"
        return f"{mean:.{digits}f} ± {sd:.{digits}f}" if sd is not None else f"{mean:.{digits}f}"
    if value is None:
        return "–"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _mean(value):
    return value.get("mean") if isinstance(value, dict) else value


def registration(onnx_path: Path, onnx_sha256: str) -> dict:
    """{registered_model, version, run_id, (tracking_uri)} of the registered version this file is, when
    something beside it says so: pull-model's pulled.json, or models/registry.json two folders up
    (models/<scenario>/<model>/model.onnx) listing this sha256; else {}."""
    onnx_path = Path(onnx_path)
    try:
        pulled = json.loads(onnx_path.with_name("pulled.json").read_text())
        if pulled.get("onnx_sha256") in (None, onnx_sha256) and pulled.get("version"):
            return {
                k: str(pulled[k]) for k in ("registered_model", "version", "run_id", "tracking_uri") if pulled.get(k)
            }
    except (OSError, ValueError, AttributeError):
        pass
    try:
        registry = json.loads((onnx_path.parent.parent.parent / REGISTRY).read_text())
        for sc in (registry.get("scenarios") or {}).values():
            for v in sc.get("versions") or []:
                if v.get("onnx_sha256") == onnx_sha256 and v.get("version"):
                    return {
                        "registered_model": str(sc.get("registered_model", "")),
                        "version": str(v["version"]),
                        "run_id": str(v.get("run_id") or ""),
                        "tracking_uri": str(registry.get("tracking_uri") or ""),
                    }
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    return {}


def lineage_lines(card: ModelCard, md5: str = "", registered: dict | None = None) -> list[str]:
    """The Lineage section: file -> registered version -> training run -> commit -> dvc.lock."""
    registered = registered or {}
    run = card.training_run_id
    lines = ["## Lineage", "", "| | |", "|---|---|"]
    if registered:
        where = f" at {registered['tracking_uri']}" if registered.get("tracking_uri") else ""
        lines.append(
            f"| registered as | `{registered.get('registered_model', '?')}` version {registered.get('version', '?')}"
            f"{where} (its run `{registered.get('run_id') or '?'}`) |"
        )
    lines += [
        f"| training run | `{run}` (the MLflow final-fit run that made these weights) |"
        if run
        else "| training run | not recorded in this card (exported before cards named it: see train.json "
        "runs.final.run_id) |",
        f"| trained at | git commit `{card.git_commit or '?'}` |",
    ]
    if md5:
        lines.append(
            f"| dvc.lock | model.onnx md5 `{md5}`: the first commit of `git log --all --reverse -S {md5} -- dvc.lock` "
            f"is the one whose dvc.lock recorded it (stage export@{card.scenario}-{card.model}) |"
        )
    return lines


# what each model is, in the card's first sentence (#27 case 15: the pointer's page said "Transformer encoder")
MODEL_SUMMARIES = {
    "lstm": "A bidirectional LSTM (the paper's network)",
    "transformer": "A Transformer encoder (the paper's network)",
    "pointer": "An entity pointer (one scorer shared by the room's entities, which chooses whom or what people "
    "attend to)",
}


def model_summary(model: str) -> str:
    return MODEL_SUMMARIES.get(model, f"A `{model}` network")


def _trained_where(card: ModelCard) -> str:
    rooms = list(card.trained_on) or [card.scenario]
    if rooms == [card.scenario]:
        return ""
    return (
        f" Trained on the studies of {', '.join(f'`{r}`' for r in rooms)} and laid out (re-targeted, not retrained) "
        f"for `{card.scenario}`."
    )


def card_markdown(
    card: ModelCard, source: str = "", parity: dict | None = None, *, md5: str = "", registered: dict | None = None
) -> str:
    n = card.n_classes
    default = (card.params.get("cv") or {}).get("default", "time_block")
    edges = card.class_edges_deg
    lines = [
        f"# gazemimic model card: {card.scenario} / {card.model}",
        "",
        f"{model_summary(card.model)} that predicts where a person "
        f"in scenario `{card.scenario}` is likely to turn their head, as one of {n} yaw classes, from the scene alone "
        f"(who is present where, who speaks, moves, points; which objects ring or show something) over the last "
        f"{card.window} steps of {card.step_s:g} s. A robot uses it to look where people would look."
        + _trained_where(card),
        "",
        f"Card read from {source}." if source else "",
        "",
        "## Interface",
        "",
        "| | |",
        "|---|---|",
        f"| input | `{card.input_name}`: float32 (batch, {card.window}, {len(card.feature_names)}), the scene "
        "matrix's raw "
        "feature columns in the order below (the training scaler is folded into the graph: do not standardise) |",
        f"| output | `{card.output_name}`: float32 (batch, {n}), class probabilities (softmax applied) |",
        *(
            [
                f"| output | `{card.attention_output}`: float32 (batch, {len(card.attention_names)}), the attention "
                f"over {', '.join(f'`{a}`' for a in card.attention_names)} |"
            ]
            if card.attention_output
            else []
        ),
        f"| ONNX | opset {card.opset}, {card.exporter} exporter, batch axis dynamic |",
        f"| sha256 | `{card.onnx_sha256 or '(not recorded in this copy)'}` |",
        f"| package | gazemimic {card.package_version or '?'}, trained at commit `{card.git_commit or '?'}` |",
        "| training data | " + (", ".join(f"{k} `{v}`" for k, v in card.training_data.items()) or "–") + " |",
        "",
        "Classes (yaw in the viewer's frame, degrees, + = right; yaw beyond the outer edges falls in the outer "
        "classes):",
        "",
        "| class | from | to | centre |",
        "|---|---|---|---|",
        *[f"| {c} | {edges[c]:g} | {edges[c + 1]:g} | {card.class_centres_deg[c]:g} |" for c in range(n)],
        "",
        "Feature columns: " + ", ".join(f"`{f}`" for f in card.feature_names) + ".",
        "",
        *lineage_lines(card, md5, registered),
        "",
        "## Intended use",
        "",
        f"- Choosing a socially plausible gaze direction for a robot (NAO) placed in the `{card.scenario}` layout: "
        "the runtime rebuilds these features from perception exactly as the scene matrix defines them "
        "(the card carries the scenario file) and turns the head towards the centre of the most likely class.",
        "- Research on human-like attention to human and non-human stimuli.",
        "",
        "Not intended for: predicting one particular person's gaze, judging people, or any safety-relevant decision.",
        "",
        "## Limits",
        "",
        "- **Scene-only model.** The input is the scene, not the person: every participant sees the same input at the "
        "same step, so the model can at best predict the population's most common head direction. People disagree; the "
        "consensus ceiling (the modal class share of the held-out participants at each step) bounds what any "
        "scene-only model can reach.",
        (
            f"- **One room's layout.** The columns are tied to `{card.scenario}`'s entities and their places; "
            "another room needs its scenario file and `gazemimic retarget` (no retraining; the per-entity residual "
            "and the memory do not carry over)."
            if card.attention_output
            else f"- **One scenario.** The columns are tied to `{card.scenario}`'s entities and their places; "
            "another room or layout needs a new scenario file and a new model."
        ),
        f"- Yaw is quantised into {n} classes; pitch is not modelled. Trained on the study's participants "
        "(simulated unless the lab pointed the pipeline at its own logs: see training data).",
    ]
    if card.cv_results:
        ceiling = card.cv_results.get(default, {})
        if ceiling:
            lines.append(
                f"- Under the default protocol (`{default}`) the model reaches top-1 {_num(ceiling.get('test_top1'))} "
                f"against a consensus ceiling of {_num(ceiling.get('ceiling_top1'))} "
                f"({_num(_mean(ceiling.get('top1_of_ceiling')), 2)} of the ceiling)."
            )
        lines += [
            "",
            "## Cross-validated results",
            "",
            "Mean ± SD over folds; the default protocol is marked *.",
            "",
            "| protocol | folds | top-1 | top-2 | top-3 | ceiling top-1 | of ceiling |",
            "|---|---|---|---|---|---|---|",
        ]
        for protocol, r in card.cv_results.items():
            mark = " *" if protocol == default else ""
            lines.append(
                f"| {PROTOCOL_TITLES.get(protocol, protocol)}{mark} | {r.get('folds', '–')} | "
                f"{_num(r.get('test_top1'))} | "
                f"{_num(r.get('test_top2'))} | {_num(r.get('test_top3'))} | {_num(r.get('ceiling_top1'))} | "
                f"{_num(_mean(r.get('top1_of_ceiling')), 2)} |"
            )
    else:
        lines.append("- No cross-validated results in this card (the evaluate stage had not run when it was exported).")
    if parity:
        lines += [
            "",
            "## Export parity",
            "",
            f"onnxruntime vs PyTorch: max |Δ proba| {parity.get('max_abs_diff', float('nan')):.2e} "
            f"(limit {parity.get('atol', 1e-5):g}), {parity.get('top1_mismatches', '?')} top-1 changes, over "
            + ", ".join(f"{s['windows']} {name}" for name, s in parity.get("sets", {}).items())
            + " windows.",
        ]
    if card.params:
        lines += ["", "## Training parameters", "", "```json", json.dumps(card.params, indent=2, sort_keys=True), "```"]
    return "\n".join(line for line in lines) + "\n"


def render(onnx_path: Path) -> str:
    """The markdown page of an exported model (parity figures included when parity.json lies beside it)."""
    onnx_path = Path(onnx_path)
    card, source = load_card(onnx_path)
    parity = None
    parity_path = onnx_path.with_name(PARITY)
    if parity_path.exists():
        try:
            parity = json.loads(parity_path.read_text())
        except ValueError:
            parity = None
        if parity and parity.get("onnx_sha256") not in (None, card.onnx_sha256):
            parity = None  # figures of another export
    return card_markdown(
        card,
        source,
        parity,
        md5=tracking.file_md5(onnx_path),
        registered=registration(onnx_path, card.onnx_sha256 or sha256_file(onnx_path)),
    )
