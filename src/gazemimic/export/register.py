"""The `register` stage: exported models into the MLflow model registry, and its champion/challenger aliases.

`run_register` logs the exported model (models/<scenario>/<model>/model.onnx + model.json) of every
scenario and model of params (`scenarios`, `models`) with `mlflow.onnx.log_model` as a new version of
the registered model `gazemimic-<scenario>`, then moves the aliases:

- the best new version (by `registry.promote_metric` from metrics.json, higher is better) takes
  `challenger`;
- it also takes `champion` when there is no champion yet, or when it beats the champion's recorded
  value of the same metric by at least `registry.min_gain`. Otherwise the champion stays.

Inside a DVC experiment (`dvc exp run`, queued, temp or in the workspace: DVC sets DVC_EXP_NAME for
its stages) the champion never moves: the best new version takes `challenger` only when it beats the
current challenger (so that after a queue of experiments the challenger is the best of them), and
`gazemimic register --promote` (`promote`) is the explicit way to make it the champion. Only a
`dvc repro` (or `gazemimic register` by hand) applies the min_gain rule to the champion.

Every decision is printed and written to models/registry.json. A model already registered (same
ONNX sha256) is not registered twice: its existing version takes part in the decision instead.

Lineage: each version's run (`<model>-register`) carries the tags `mlflow.source.git.commit` (the
commit register ran at), `training_run_id` (the final-fit run that made the weights: the card's, else
train.json's runs.final.run_id), `training.git_commit` (the commit it was trained at) and the sha256s
and DVC md5 of model.onnx; the version carries the same as tags and says it in its description. The
md5 is what dvc.lock records for the export stage's model.onnx: the first commit that
`git log --all --reverse -S <md5> -- dvc.lock` lists is the pipeline state that produced it.

The DVC stage runs with `--skip-unchanged` and `always_changed: true` (the store is outside DVC's view:
a new MLFLOW_TRACKING_URI changes nothing DVC can see): when models/registry.json already records the
same exports registered in the same store under the same rule, nothing is asked of MLflow and the file
is left byte for byte as it is, so `package` does not rerun; any difference registers for real.

With `manifests` (the dvc stage: models/exports, written by `gazemimic export --manifest`), the
models are exactly those of params, each named by its manifest <scenario>-<model>.json
({scenario, model, onnx, card, onnx_sha256, card_sha256}); before anything is registered every
model.onnx and model.json is checked against its manifest, and a missing or stale one is refused in
one line naming the file and the stage to rerun. Without it, every model of params.models that has a
model.onnx under models_dir is registered (the others are listed as missing).

`gazemimic register --promote` is `gazemimic.export.promote`; `pull-model` is `gazemimic.export.pull`.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gazemimic.artifacts import CARD, METRICS, ONNX, PARITY, REGISTRY, TRAIN_SUMMARY, write_json
from gazemimic.config import POOLED, Params, read_json
from gazemimic.errors import GazemimicError
from gazemimic.export.registry import (
    EPS,
    MODEL_ARTIFACT,
    alias_version,
    aliases,
    metric_value,
    recorded,
    registered_model_name,
    tag_value,
    versions,
)
from gazemimic.tracking import no_progress_bars, registry_client, safe_uri, using_uri

log = logging.getLogger("gazemimic.registry")


def _signature(card):
    import numpy as np
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    return ModelSignature(
        inputs=Schema([TensorSpec(np.dtype(np.float32), (-1, card.window, len(card.feature_names)), card.input_name)]),
        outputs=Schema([TensorSpec(np.dtype(np.float32), (-1, card.n_classes), card.output_name)]),
    )


def _input_example(card) -> dict:
    """The scenario's first window of raw scene features, batch 1."""
    import numpy as np

    from gazemimic.data.scene import feature_matrix, scene_state

    scene = feature_matrix(scene_state(card.scenario_definition()))
    return {card.input_name: np.ascontiguousarray(scene[None, : card.window], dtype=np.float32)}


def _scores(metrics: dict) -> dict[str, str]:
    """Version tags with the protocol scores: <protocol>.test_top1, <protocol>.ceiling_top1, ..."""
    tags = {}
    for protocol, r in (metrics.get("protocols") or {}).items():
        for key in ("test_top1", "test_top3", "ceiling_top1", "top1_of_ceiling"):
            value = metric_value(r, key)
            if value is not None:
                tags[f"{protocol}.{key}"] = tag_value(value)
    return tags


def training_run_id(card, model_dir: Path) -> str:
    """The final-fit run that made a model's weights: its card's `training_run_id`, else the
    train.json beside it (runs.final.run_id, as `gazemimic train` writes it); "" when neither knows."""
    if getattr(card, "training_run_id", ""):
        return card.training_run_id
    try:
        run_id = json.loads((Path(model_dir) / TRAIN_SUMMARY).read_text())["runs"]["final"]["run_id"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return run_id if isinstance(run_id, str) else ""


def _lineage(card, onnx_path: Path, model_dir: Path) -> dict[str, str]:
    from gazemimic import tracking

    return {
        "training_run_id": training_run_id(card, model_dir),
        "training_git_commit": card.git_commit or "",
        "onnx_md5": tracking.file_md5(onnx_path),
    }


def _description(card, lineage: dict[str, str], experiment: dict | None) -> str:
    text = (
        f"gazemimic {card.scenario}/{card.model}: the weights of training run "
        f"{lineage['training_run_id'] or '(unknown)'} "
        f"(final fit) at git commit {lineage['training_git_commit'] or '(unknown)'}; model.onnx sha256 "
        f"{card.onnx_sha256}, md5 {lineage['onnx_md5']} (what dvc.lock records for "
        f"export@{card.scenario}-{card.model}: "
        f"the first commit of git log --all --reverse -S {lineage['onnx_md5']} -- dvc.lock)"
    )
    if experiment:
        name, baseline = experiment.get("name") or "?", experiment.get("baseline_rev") or "?"
        text += f"; registered by DVC experiment {name} (baseline {baseline})"
    return text


def _register_one(
    client, exp_id: str, name: str, export: Export, params: Params, existing: list, experiment: dict | None = None
) -> dict:
    import mlflow
    import onnx

    from gazemimic import tracking
    from gazemimic.runtime.card import sha256_file, verified_card

    onnx_path, card_path, model_dir = export.onnx, export.card, export.onnx.parent
    card = verified_card(onnx_path, card_path)  # a local file that does not match its card is not registered
    # the pooled pointer's card names the room it is laid out for; its registry key is `pooled`
    if (card.scenario if export.scenario != POOLED else POOLED, card.model) != (export.scenario, export.model):
        raise GazemimicError(
            f"{onnx_path}: its card is for {card.scenario}/{card.model}, not {export.scenario}/{export.model}"
        )
    metrics_path = model_dir / METRICS
    try:
        metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    except ValueError as exc:
        raise GazemimicError(f"{metrics_path}: unreadable metrics: {exc}") from None
    key = params.registry.promote_metric
    value = metric_value(metrics, key)
    card_sha = sha256_file(card_path)
    lineage = _lineage(card, onnx_path, model_dir)
    entry = {
        "model": card.model,
        "onnx": str(onnx_path),
        "onnx_sha256": card.onnx_sha256,
        "card_sha256": card_sha,
        "promote_metric": key,
        "value": value,
        "exporter": card.exporter,
        **lineage,
    }
    for mv in existing:
        if mv.tags.get("onnx_sha256") == card.onnx_sha256:
            # what the version itself records wins (it was registered from these very files)
            entry.update({k: mv.tags[k] for k in ("training_run_id", "onnx_md5") if mv.tags.get(k)})
            entry.update(version=str(mv.version), run_id=mv.run_id, new=False)
            return entry

    proto = onnx.load(str(onnx_path))
    if hashlib.sha256(proto.SerializeToString()).hexdigest() != card.onnx_sha256:
        # mlflow re-serialises the model; a file it would not reproduce byte for byte could never be pulled
        raise GazemimicError(
            f"{onnx_path}: its protobuf does not re-serialise to the same bytes; re-export it with gazemimic export"
        )
    tags = {
        "model": card.model,
        "scenario": card.scenario,
        "exporter": card.exporter,
        "opset": str(card.opset),
        "onnx_sha256": card.onnx_sha256,
        "card_sha256": card_sha,
        "git_commit": card.git_commit,
        "training_run_id": lineage["training_run_id"],
        "onnx_md5": lineage["onnx_md5"],
        "promote_metric": key,
        f"promote.{key}": tag_value(value),
        **_scores(metrics),
    }
    here = tracking.git_commit()
    run_tags = {
        "model": card.model,
        "scenario": card.scenario,
        "kind": "register",
        "training_run_id": lineage["training_run_id"],
        "training.git_commit": lineage["training_git_commit"],
        "git_commit": here,
        "onnx_sha256": card.onnx_sha256,
        "card_sha256": card_sha,
        "onnx_md5": lineage["onnx_md5"],
    }
    if tracking.commit_sha(here):  # MLflow's own tag: the commit of the code this run ran (never "-dirty")
        run_tags["mlflow.source.git.commit"] = tracking.commit_sha(here)
    if experiment:
        tags["dvc.experiment"] = run_tags["dvc.experiment"] = experiment.get("name") or "?"
    tags = {k: v for k, v in tags.items() if v != ""}
    run_tags = {k: v for k, v in run_tags.items() if v != ""}
    with mlflow.start_run(experiment_id=exp_id, run_name=f"{card.model}-register", tags=run_tags) as run:
        mlflow.log_params(
            {
                "model": card.model,
                "exporter": card.exporter,
                "opset": card.opset,
                "onnx_sha256": card.onnx_sha256,
                "promote_metric": key,
            }
        )
        if value is not None:
            mlflow.log_metric(key, value)
        info = mlflow.onnx.log_model(
            proto,
            name=MODEL_ARTIFACT,
            signature=_signature(card),
            input_example=_input_example(card),
            onnx_execution_providers=["CPUExecutionProvider"],
            # stated, not inferred: inference loads the model in a subprocess (seconds) to find onnx + onnxruntime
            pip_requirements=mlflow.onnx.get_default_pip_requirements(),
            save_as_external_data=False,  # one file, byte for byte the exported one (its sha256 is in the card)
            extra_files=[str(card_path)],
            metadata={"onnx_sha256": card.onnx_sha256, "card_sha256": card_sha},
        )
        mlflow.log_artifact(str(card_path))  # model.json beside the logged model in the run's artifacts
        if (model_dir / PARITY).exists():
            mlflow.log_artifact(str(model_dir / PARITY))
        # registered here rather than through log_model(registered_model_name=...): the version gets
        # its tags in the same request that creates it, so no version is ever visible untagged
        mv = mlflow.register_model(info.model_uri, name, tags=tags)
        client.update_model_version(name, mv.version, description=_description(card, lineage, experiment))
    entry.update(version=str(mv.version), run_id=run.info.run_id, new=True)
    return entry


def _decide(
    client, name: str, entries: list[dict], params: Params, say: Callable[[str], None], experiment: dict | None = None
) -> dict:
    """Move `challenger` and maybe `champion` of `name`; returns {aliases_before, aliases, decisions}.
    `experiment` (a DVC experiment's {name, baseline_rev}): challenger at most, and only past the current one."""
    key, min_gain = params.registry.promote_metric, params.registry.min_gain
    decisions: list[str] = []

    def note(text: str) -> None:
        decisions.append(text)
        say(f"{name}: {text}")

    before = aliases(client, name)
    candidates = [e for e in entries if e["value"] is not None]
    for e in entries:
        if e["value"] is None:
            note(f"version {e['version']} ({e['model']}) has no '{key}' in its metrics.json: not a candidate")
    if not candidates:
        note("no candidate among the new versions: aliases unchanged")
        return {"aliases_before": before, "aliases": before, "decisions": decisions}
    best = max(candidates, key=lambda e: e["value"])  # ties: the first (models in params.models order)
    others = ", ".join(f"v{e['version']} {e['model']} {e['value']:.4f}" for e in candidates if e is not best)
    if experiment is not None:
        _decide_in_experiment(client, name, best, others, key, experiment, note)
        return {"aliases_before": before, "aliases": aliases(client, name), "decisions": decisions}
    client.set_registered_model_alias(name, "challenger", best["version"])
    note(
        f"challenger -> version {best['version']} ({best['model']}, {key} {best['value']:.4f})"
        + (f"; best of the new versions (others: {others})" if others else "")
    )

    champion = alias_version(client, name, "champion")
    if champion is None:
        client.set_registered_model_alias(name, "champion", best["version"])
        note(f"champion -> version {best['version']}: there was no champion")
    elif str(champion.version) == best["version"]:
        note(f"champion stays version {champion.version}: it is the best new version itself")
    else:
        current = recorded(champion, key)
        if current is None:
            note(f"champion stays version {champion.version}: it has no recorded '{key}' to compare with")
        elif best["value"] - current >= min_gain - EPS:
            client.set_registered_model_alias(name, "champion", best["version"])
            note(
                f"champion -> version {best['version']}: {key} {best['value']:.4f} beats version {champion.version}'s "
                f"{current:.4f} by {best['value'] - current:+.4f} (min_gain {min_gain:g})"
            )
        else:
            note(
                f"champion stays version {champion.version} ({key} {current:.4f}): version {best['version']}'s "
                f"{best['value']:.4f} is {best['value'] - current:+.4f}, short of min_gain {min_gain:g}"
            )
    return {"aliases_before": before, "aliases": aliases(client, name), "decisions": decisions}


def _decide_in_experiment(
    client, name: str, best: dict, others: str, key: str, experiment: dict, note: Callable[[str], None]
) -> None:
    """A DVC experiment's registration: the champion stays; the challenger moves to the best new
    version only when that beats the current challenger's recorded value (or there is none)."""
    exp = f"DVC experiment {experiment.get('name') or '?'}"
    challenger = alias_version(client, name, "challenger")
    current = recorded(challenger, key) if challenger is not None else None
    mine = f"version {best['version']} ({best['model']}, {key} {best['value']:.4f})"
    if challenger is not None and str(challenger.version) == best["version"]:
        note(f"challenger stays version {challenger.version}: it is the best new version itself")
    elif challenger is None or current is None or best["value"] > current + EPS:
        was = (
            "there was none"
            if challenger is None
            else f"it beats version {challenger.version}'s {current:.4f}"
            if current is not None
            else f"version {challenger.version} has no recorded '{key}'"
        )
        client.set_registered_model_alias(name, "challenger", best["version"])
        note(f"challenger -> {mine}: {was}" + (f"; best of the new versions (others: {others})" if others else ""))
    else:
        note(f"challenger stays version {challenger.version} ({key} {current:.4f}): {mine} does not beat it")
    champion = alias_version(client, name, "champion")
    if champion is None:
        note(f"no champion, and {exp} makes none: run dvc repro outside an experiment, or gazemimic register --promote")
    else:
        note(
            f"champion stays version {champion.version}: {exp} registers as challenger at most "
            "(gazemimic register --promote makes the challenger champion)"
        )


@dataclass(frozen=True)
class Export:
    """One exported model to register: its scenario, model name, ONNX file and card."""

    scenario: str
    model: str
    onnx: Path
    card: Path


MANIFEST_KEYS = ("scenario", "model", "onnx", "card", "onnx_sha256", "card_sha256")


def manifest_path(manifests_dir: Path, scenario: str, model: str) -> Path:
    """<manifests_dir>/<scenario>-<model>.json, as the dvc stage export@<scenario>-<model> writes it."""
    return Path(manifests_dir) / f"{scenario}-{model}.json"


def checked_export(manifests_dir: Path, scenario: str, model: str) -> Export:
    """The export that <manifests_dir>/<scenario>-<model>.json names, once its model.onnx and model.json
    are the files it recorded (sha256); else GazemimicError in one line naming the file and the rerun.
    Relative paths in the manifest are relative to the working directory (the repository root, where
    dvc runs the stages), as `gazemimic export --manifest` writes them."""
    from gazemimic.runtime.card import sha256_file

    path = manifest_path(manifests_dir, scenario, model)
    rerun = f"run dvc repro export@{scenario}-{model}"
    manifest = read_json(path, what="export manifest", missing=f"no export manifest for {scenario}/{model}", hint=rerun)
    lacking = [
        k
        for k in MANIFEST_KEYS
        if not (isinstance(manifest, dict) and isinstance(manifest.get(k), str) and manifest[k])
    ]
    if lacking:
        raise GazemimicError(f"{path}: not an export manifest (no {', '.join(lacking)}; {rerun})")
    if (manifest["scenario"], manifest["model"]) != (scenario, model):
        raise GazemimicError(
            f"{path}: the manifest of {manifest['scenario']}/{manifest['model']}, not {scenario}/{model} ({rerun})"
        )
    files = {"onnx": Path(manifest["onnx"]), "card": Path(manifest["card"])}
    for key, file in files.items():
        if not file.exists():
            raise GazemimicError(f"{file}: not found, named by its export manifest {path} ({rerun})")
        actual, recorded = sha256_file(file), manifest[f"{key}_sha256"]
        if actual != recorded:
            raise GazemimicError(
                f"{file}: stale: sha256 {actual} is not the {recorded} of its export "
                f"manifest {path} (changed after the export: {rerun})"
            )
    return Export(scenario, model, files["onnx"], files["card"])


def run_register(
    models_dir: Path,
    params: Params,
    *,
    manifests: Path | None = None,
    echo: Callable[[str], None] = print,
    skip_unchanged: bool = False,
) -> dict:
    """Register the exported model of every scenario of params x model of params.models; write
    models_dir/registry.json. Returns its content.

    manifests: the folder of export manifests (see the module doc): every model must have one that
    matches its files, checked before anything is registered. None: the models found under
    models_dir/<scenario>/<model>/model.onnx. skip_unchanged: when models_dir/registry.json already
    records these very exports registered in this store under the same rule (and the same kind of
    run: a DVC experiment or not), do nothing (MLflow is not asked) and leave the file as it is."""
    with no_progress_bars():
        return _run_register(
            Path(models_dir), params, echo, Path(manifests) if manifests is not None else None, skip_unchanged
        )


def registered_keys(params: Params) -> dict[str, list[str]]:
    """{registry key: its models}: every scenario's `models`, and `pooled` (the pointer fit on every study,
    `gazemimic-pooled`) while the pointer's transfer stages run."""
    keys: dict[str, list[str]] = {s: [str(m) for m in params.models] for s in params.scenarios}
    if params.transfer.models:
        keys[POOLED] = [str(m) for m in params.transfer.models]
    return keys


def _exports(models_dir: Path, params: Params, manifests: Path | None) -> dict[str, tuple[list[Export], list[str]]]:
    """{registry key: (exports to register in params.models order, models without an export)}."""
    out: dict[str, tuple[list[Export], list[str]]] = {}
    for scenario, models in registered_keys(params).items():
        if manifests is not None:
            out[scenario] = ([checked_export(manifests, scenario, m) for m in models], [])
            continue
        found = [
            Export(scenario, m, models_dir / scenario / m / ONNX, models_dir / scenario / m / CARD) for m in models
        ]
        out[scenario] = ([e for e in found if e.onnx.exists()], [e.model for e in found if not e.onnx.exists()])
    return out


def _mode(experiment: dict | None) -> str:
    return "experiment" if experiment else "main"


def _already_recorded(
    path: Path, params: Params, uri: str, experiment: dict | None, exports: dict[str, tuple[list[Export], list[str]]]
) -> dict | None:
    """registry.json's content when it records exactly these exports (model, sha256 of model.onnx and
    of model.json) as registered in this store under this rule and mode; else None."""
    from gazemimic.runtime.card import sha256_file

    try:
        recorded = json.loads(path.read_text())
        if (
            recorded.get("tracking_uri") != safe_uri(uri)
            or recorded.get("mode") != _mode(experiment)
            or recorded.get("promote_metric") != params.registry.promote_metric
            or recorded.get("min_gain") != params.registry.min_gain
        ):
            return None
        wanted = {
            s: ([(e.model, sha256_file(e.onnx), sha256_file(e.card)) for e in todo], missing)
            for s, (todo, missing) in exports.items()
            if todo
        }
        have = {
            s: (
                [(v["model"], v["onnx_sha256"], v["card_sha256"]) for v in r["versions"] if v.get("version")],
                r.get("missing_models", []),
            )
            for s, r in (recorded.get("scenarios") or {}).items()
        }
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return recorded if wanted and wanted == have else None


def _run_register(
    models_dir: Path, params: Params, echo: Callable[[str], None], manifests: Path | None, skip_unchanged: bool = False
) -> dict:
    from gazemimic import tracking

    exports = _exports(models_dir, params, manifests)  # stale exports are refused before MLflow is touched
    uri = tracking.checked_store(tracking.tracking_uri())
    experiment = tracking.dvc_experiment()
    if skip_unchanged:
        recorded = _already_recorded(models_dir / REGISTRY, params, uri, experiment, exports)
        if recorded is not None:
            n = sum(len(r["versions"]) for r in recorded["scenarios"].values())
            echo(
                f"register: {models_dir / 'registry.json'} already records these {n} exports as registered at "
                f"{safe_uri(uri)} ({_mode(experiment)}): nothing to do (aliases as recorded: "
                + "; ".join(f"{r['registered_model']} {r['aliases']}" for r in recorded["scenarios"].values())
                + "; dvc repro -f register asks the store again)"
            )
            return recorded
    with using_uri(uri):
        return _register_all(models_dir, params, echo, uri, registry_client(uri), exports, experiment)


def _register_all(
    models_dir: Path,
    params: Params,
    echo: Callable[[str], None],
    uri: str,
    client,
    exports: dict[str, tuple[list[Export], list[str]]],
    experiment: dict | None = None,
) -> dict:
    from gazemimic import tracking

    out: dict = {
        "tracking_uri": safe_uri(uri),
        "promote_metric": params.registry.promote_metric,
        "min_gain": params.registry.min_gain,
        "mode": _mode(experiment),
        "experiment": experiment,
        "scenarios": {},
    }
    if experiment:
        echo(
            f"register: in DVC experiment {experiment.get('name') or '?'}: versions take 'challenger' at most, "
            "the champion stays (gazemimic register --promote moves it)"
        )
    found = 0
    for scenario, (todo, missing) in exports.items():
        if not todo:
            echo(f"{scenario}: no exported model under {models_dir / scenario} (run gazemimic export): skipped")
            continue
        found += len(todo)
        name = registered_model_name(scenario)
        exp_id = tracking.experiment_id(client, f"{params.mlflow.experiment_prefix}{scenario}")
        existing = versions(client, name)
        entries = []
        for export in todo:
            entry = _register_one(client, exp_id, name, export, params, existing, experiment)
            entries.append(entry)
            echo(
                f"{name}: {'registered' if entry['new'] else 'already registered'} {entry['model']} as version "
                f"{entry['version']} ({entry['promote_metric']} {tag_value(entry['value']) or 'n/a'}, "
                f"sha256 {entry['onnx_sha256'][:12]}, training run {entry.get('training_run_id') or 'unknown'})"
            )
        decision = _decide(client, name, entries, params, echo, experiment)
        out["scenarios"][scenario] = {
            "registered_model": name,
            "versions": entries,
            "missing_models": missing,
            **decision,
        }
    if not found:
        raise GazemimicError(
            f"{models_dir}: no exported models (model.onnx) for scenarios {params.scenarios}: run gazemimic export "
            "first"
        )
    models_dir.mkdir(parents=True, exist_ok=True)
    write_json(models_dir / REGISTRY, out)
    return out
