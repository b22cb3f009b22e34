"""The `export` stage: a trained checkpoint -> model.onnx + model.json (its card) + parity.json.

Parity is measured on three sets of raw windows: the final fit's own held-out windows (its
validation part, rebuilt from the frames file given with the checkpoint's params exactly as `train`
carved it), the scene windows at the training stride (inputs are scene-only and all participants'
windows end at the same steps, so these are all the distinct inputs of the training data; without a
frames file they stand in for the held-out set) and 1,000 random windows (scaled values standard
normal). Each set runs at batch 1 and batch 512. The stage fails when any set fails.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from gazemimic import tracking
from gazemimic.artifacts import CARD, METRICS, ONNX, PARITY, write_json, write_text
from gazemimic.config import Params
from gazemimic.errors import GazemimicError

if TYPE_CHECKING:  # importing gazemimic.models imports torch
    from gazemimic.models.checkpoint import Checkpoint
    from gazemimic.models.onnx_export import Exporter

log = logging.getLogger("gazemimic.export")


def held_out_windows(ckpt: Checkpoint, sc, frames_path: Path, scene: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """(X raw, labels, info) of the final fit's validation part, rebuilt like `gazemimic.training.train`
    from `frames_path` and its scene matrix `scene` (`frames_scene`, read once by the caller)."""
    import pandas as pd

    from gazemimic.data.frames import frames_window_index, window_features
    from gazemimic.training.splits import final_split

    p = ckpt.params
    window, stride = int(p["windows"]["length"]), int(p["windows"]["stride"])
    frames = pd.read_parquet(frames_path, columns=["participant", "step", "label"])
    idx = frames_window_index(frames, window, stride)
    if len(idx.label) == 0:
        raise GazemimicError(f"{frames_path}: no complete windows of {window} steps")
    fold = final_split(
        p["cv"]["default"],
        idx.participant,
        idx.end_step,
        idx.label,
        seed=int(p["cv"]["seed"]),
        window=window,
        val_fraction=float(p["cv"]["val_fraction"]),
        n_steps=sc.n_steps,
    )
    md5 = tracking.file_md5(frames_path)
    trained_on = ckpt.provenance.get("data.frames_md5", "")
    if trained_on and md5 != trained_on:
        log.warning(
            "%s is not the frames file the model was trained on (md5 %s, trained on %s): its final "
            "validation windows are rebuilt from this file",
            frames_path,
            md5,
            trained_on,
        )
    info = {
        "frames": str(frames_path),
        "frames_md5": md5,
        "same_frames_as_training": md5 == trained_on,
        "protocol": p["cv"]["default"],
        "windows_in_frames": int(len(idx.label)),
    }
    fitted = ckpt.fit.get("val_windows")
    if fitted is not None:  # the final fit recorded how many validation windows it had: the rebuild must agree
        info["matches_final_fit"] = int(fitted) == len(fold.val)
        if md5 == trained_on and not info["matches_final_fit"]:
            log.warning(
                "%s: rebuilt %d held-out windows, but the final fit validated on %d", frames_path, len(fold.val), fitted
            )
    return window_features(scene, idx.end_step[fold.val], window).astype(np.float32), idx.label[fold.val], info


def _cv_results(model_dir: Path) -> dict:
    path = model_dir / METRICS
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text()).get("protocols", {}) or {}
    except ValueError as exc:
        raise GazemimicError(f"{path}: unreadable metrics: {exc}") from None


def build_card(ckpt: Checkpoint, sc, *, exporter: str, opset: int, cv_results: dict):
    from gazemimic import __version__
    from gazemimic.export.onnx_model import ATTENTION_NAME
    from gazemimic.runtime.card import ModelCard

    prov = ckpt.provenance
    layout = ckpt.layout
    return ModelCard(
        scenario=ckpt.scenario,
        model=ckpt.model,
        feature_names=list(ckpt.feature_names),
        window=ckpt.window,
        step_s=ckpt.step_s,
        class_edges_deg=list(ckpt.class_edges_deg),
        class_centres_deg=list(ckpt.class_centres_deg),
        scenario_spec=sc.model_dump(mode="json", by_alias=True),
        input_name="x",
        output_name="proba",
        opset=opset,
        exporter=exporter,
        onnx_sha256="",
        training_data={k.removeprefix("data."): v for k, v in prov.items() if k.startswith("data.")},
        params={**ckpt.params, "labels": {"edges": list(ckpt.class_edges_deg)}},
        cv_results=cv_results,
        package_version=__version__,
        git_commit=str(prov.get("git_commit", "")),
        training_run_id=str(ckpt.fit.get("run_id") or ""),
        attention_output=ATTENTION_NAME if layout else "",
        attention_names=list(layout["attention"]) if layout else [],
        layout=layout or {},
        trained_on=ckpt.training_rooms,
        targeted_to=sc.name,
    )


def run_export(
    checkpoint: Path,
    frames: Path | None,
    out_dir: Path,
    params: Params,
    *,
    exporter: str | None = None,
    manifest: Path | None = None,
) -> dict:
    """Export `checkpoint` to out_dir/model.onnx with its card (model.json) and parity.json.

    `exporter` overrides the model's default (`onnx_model.DEFAULT_EXPORTER`); the other exporter is
    tried only when the default one fails parity. Raises GazemimicError when parity fails. `manifest`
    (the DVC stage's handoff to `register`) gets the paths and sha256s of what was written.
    """
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models.checkpoint import Checkpoint

    checkpoint, out_dir = Path(checkpoint), Path(out_dir)
    ckpt = Checkpoint.load(checkpoint)
    net = ckpt.network()
    scenario_path = Path(params.data.scenarios_dir) / f"{ckpt.scenario}.yaml"
    sc = load_scenario(scenario_path)
    if sc.feature_names != list(ckpt.feature_names):
        raise GazemimicError(
            f"{scenario_path}: feature columns differ from those {checkpoint} was trained on "
            "(the scenario file changed after training: rerun train)"
        )
    if float(sc.step_s) != ckpt.step_s:
        raise GazemimicError(f"{scenario_path}: step_s {sc.step_s} differs from the checkpoint's {ckpt.step_s}")
    return export_network(
        net,
        ckpt,
        sc,
        out_dir,
        frames=frames,
        exporter=exporter,
        manifest=manifest,
        cv_results=_cv_results(checkpoint.parent),
        source=str(checkpoint),
    )


def export_network(
    net,
    ckpt: Checkpoint,
    sc,
    out_dir: Path,
    *,
    frames: Path | None = None,
    exporter: str | None = None,
    manifest: Path | None = None,
    cv_results: dict | None = None,
    source: str = "",
) -> dict:
    """The export proper, for a network and its checkpoint (a trained one, or one re-targeted)."""
    from gazemimic.data.frames import frames_scene, window_features
    from gazemimic.data.scene import feature_matrix, scene_state
    from gazemimic.export import onnx_model
    from gazemimic.runtime.card import METADATA_KEY, sha256_file
    from gazemimic.runtime.onnx_session import open_session

    cv_results = cv_results or {}
    scaler = ckpt.scaler
    window, n_features = ckpt.window, len(ckpt.feature_names)

    sets: dict[str, np.ndarray] = {}
    held_info: dict = {}
    labels = None
    if frames is not None:
        if not Path(frames).exists():
            raise GazemimicError(f"{frames}: not found (run the frames stage first)")
        scene = frames_scene(Path(frames), sc)  # the study's scene as frames wrote it
        sets["held_out"], labels, held_info = held_out_windows(ckpt, sc, Path(frames), scene)
    else:  # a room with no study (retarget) has only its scenario file
        scene = feature_matrix(scene_state(sc))
    stride = int(ckpt.params["windows"]["stride"])
    sets["scene"] = window_features(scene, np.arange(window - 1, len(scene), stride), window).astype(np.float32)
    sets["random"] = onnx_model.random_windows(
        scaler, onnx_model.N_RANDOM, window, seed=int(ckpt.params["train"]["seed"])
    )

    first = exporter or onnx_model.DEFAULT_EXPORTER[ckpt.model]
    if first not in onnx_model.OTHER_EXPORTER:
        raise GazemimicError(f"unknown exporter {first!r}; expected 'legacy' or 'dynamo'")
    exporters = [cast("Exporter", first), onnx_model.OTHER_EXPORTER[first]]  # an Exporter: checked above

    def metadata(exp: str, opset: int):
        card = build_card(ckpt, sc, exporter=exp, opset=opset, cv_results=cv_results)
        return {
            METADATA_KEY: card.without_hash().to_json()
        }, f"gazemimic {card.scenario} {card.model}: raw scene windows -> class probabilities"

    out_dir.mkdir(parents=True, exist_ok=True)
    onnx_path, card_path, parity_path = out_dir / ONNX, out_dir / CARD, out_dir / PARITY
    for stale in (onnx_path, card_path):
        stale.unlink(missing_ok=True)  # a failed export must not leave the previous model beside its new parity.json
    used, result, attempts = onnx_model.export_with_parity(
        net, scaler, onnx_path, sets, exporters=exporters, window=window, n_features=n_features, metadata=metadata
    )
    report = {
        "checkpoint": source,
        "scenario": ckpt.scenario,
        "model": ckpt.model,
        "exporter": used or None,
        "default_exporter": first,
        "passed": bool(used),
        "opset": result.get("opset"),
        "atol": onnx_model.PARITY_ATOL,
        "top1_margin": onnx_model.TOP1_MARGIN,
        "max_abs_diff": result.get("max_abs_diff"),
        "top1_mismatches": result.get("top1_mismatches"),
        "sets": result.get("sets", {}),
        "held_out": held_info,
        "scene_stride": stride,
        "attempts": attempts,
    }
    if used and labels is not None and len(labels):
        proba = onnx_model.onnx_proba(open_session(onnx_path, batch=True), sets["held_out"], onnx_model.BATCH)
        report["held_out"]["onnx_top1_accuracy"] = round(float(np.mean(proba.argmax(axis=1) == labels)), 4)
    if not used:
        write_json(parity_path, report)
        why = "; ".join(
            a.get("error")
            or f"{a['exporter']}: max |delta proba| {a['max_abs_diff']:.2e} (limit {onnx_model.PARITY_ATOL:g}), "
            f"{a['top1_mismatches']} top-1 changes"
            for a in attempts
        )
        raise GazemimicError(f"{source}: ONNX export failed parity with every exporter ({why}); see {parity_path}")

    sha = sha256_file(onnx_path)
    card = build_card(ckpt, sc, exporter=used, opset=int(result["opset"]), cv_results=cv_results)
    from dataclasses import replace

    card = replace(card, onnx_sha256=sha)
    write_text(card_path, card.to_json())
    report["onnx_sha256"] = sha
    write_json(parity_path, report)
    if manifest is not None:
        write_manifest(Path(manifest), card, onnx_path, card_path, onnx_sha256=sha)
    log.info(
        "%s/%s: exported with %s (opset %s), max |delta proba| %.2e over %s windows, %d top-1 changes -> %s",
        card.scenario,
        card.model,
        used,
        card.opset,
        report["max_abs_diff"],
        " + ".join(f"{s['windows']} {n}" for n, s in report["sets"].items()),
        report["top1_mismatches"],
        onnx_path,
    )
    return {
        "onnx": str(onnx_path),
        "card": str(card_path),
        "parity": str(parity_path),
        "exporter": used,
        "opset": card.opset,
        "onnx_sha256": sha,
        "max_abs_diff": report["max_abs_diff"],
        "top1_mismatches": report["top1_mismatches"],
        "sets": {n: s["windows"] for n, s in report["sets"].items()},
    }


def write_manifest(
    path: Path, card, onnx_path: Path, card_path: Path, *, onnx_sha256: str | None = None, name: str | None = None
) -> None:
    """The export's handoff to `register`: which files, with which content (register refuses stale ones).
    `onnx_sha256`: model.onnx's digest when the caller has just computed it; `name`: the registered
    model's key when it is not the card's scenario (the pooled pointer's `pooled`)."""
    from gazemimic.runtime.card import sha256_file

    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(
        path,
        json.dumps(
            {
                "scenario": name or card.scenario,
                "model": card.model,
                "onnx": str(onnx_path),
                "card": str(card_path),
                "onnx_sha256": onnx_sha256 or sha256_file(onnx_path),
                "card_sha256": sha256_file(card_path),
            },
            indent=2,
        )
        + "\n",
    )
