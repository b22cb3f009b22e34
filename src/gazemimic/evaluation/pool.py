"""The `pool` stages: a pointer fit on one room's study or several (`training.pooled`), saved, tracked
in MLflow, and with `leave_out`, re-targeted to the room left out and scored on its study.

Stage `transfer-fit@<model>-<room>` (and its robustness twin) fits one room alone: the single-room
pointer every `transfer@` direction re-targets. Stage `pooled@<model>-<room>` trains on every other
room of `studies` (leave one room out) and scores on the one left out, beside its heuristic and
ceiling, as `transfer` scores a single-room direction. With only one study there is no other room to
train on: the stage writes a transfer.json that says so, and the report leaves it out.
"""

from __future__ import annotations

import logging
from pathlib import Path

from gazemimic.artifacts import CHECKPOINT, write_json
from gazemimic.config import Params
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.pool")

FIT_SUMMARY = "fit.json"


def training_rooms(params: Params, rooms: list[str] | None, leave_out: str | None) -> list[str]:
    """--leave-out R: every study but R; --rooms: those; neither: every study (`pool --all`)."""
    if rooms is None and leave_out is None:
        return list(params.studies)
    if leave_out is not None:
        if leave_out not in params.studies:
            raise GazemimicError(f"--leave-out {leave_out}: not one of params.yaml studies {params.studies}")
        return [s for s in params.studies if s != leave_out]
    rooms = list(rooms or [])
    if len(set(rooms)) != len(rooms):
        raise GazemimicError(f"--rooms {' '.join(rooms)}: a room is listed twice")
    return rooms


def run_pool(*, rooms: list[str] | None, leave_out: str | None, behaviour: str, out_dir: Path, params: Params) -> dict:
    from gazemimic import tracking
    from gazemimic.evaluation.transfer import run_transfer
    from gazemimic.training.fits import FitResult, recorder, replay
    from gazemimic.training.pooled import fit_rooms, pooled_checkpoint, room_part
    from gazemimic.training.train import mlflow_run

    train_on = training_rooms(params, rooms, leave_out)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenarios_dir = Path(params.data.scenarios_dir)
    if not train_on:
        skipped = {"skipped": f"no study but {leave_out}'s to train on", "targeted_to": leave_out, "pooled": True}
        write_json(out_dir / "transfer.json", skipped)
        log.warning("pooled fit for %s: no other study in %s, nothing to train", leave_out, params.studies)
        return skipped
    parts = []
    for room in train_on:
        frames, augmented = params.study_files(room, behaviour)
        parts.append(room_part(scenarios_dir / f"{room}.yaml", frames, augmented, params))
    uri = tracking.tracking_uri()
    client = tracking.client(uri)
    exp_id = tracking.experiment_id(client, f"{params.mlflow.experiment_prefix}pooled")
    commit = tracking.git_commit()
    provenance: dict[str, str] = {"git_commit": commit, "behaviour": behaviour}
    for part in parts:
        provenance.update(part.provenance)
    kind = "pooled" if leave_out is not None or len(train_on) > 1 else "single-room"
    name = f"pointer-{kind}-{behaviour}-" + "+".join(train_on)
    tags = {"model": "pointer", "kind": kind, "behaviour": behaviour, "trained_on": ",".join(train_on)}
    sha = tracking.commit_sha(commit)
    if sha:
        tags["mlflow.source.git.commit"] = sha
    run_params = {**tracking.flatten("train.pointer", params.train.pointer.model_dump()), **provenance}
    with mlflow_run(client, exp_id, name, tags, run_params) as run_id:
        rec = recorder()
        module, info = fit_rooms(parts, params, seed=params.train.seed, logger=rec)
        replay(client, run_id, FitResult(info, None, [], rec.metrics, rec.hyperparams))  # type: ignore[arg-type]
        info["run_id"] = run_id
        ckpt = pooled_checkpoint(module, parts, params, info, provenance)
        ckpt.save(out_dir / CHECKPOINT)
        summary: dict = {"trained_on": train_on, "behaviour": behaviour, "tracking_uri": uri, "fit": info}
        if leave_out is not None:
            held_frames, _ = params.study_files(leave_out, behaviour)
            scores = run_transfer(
                out_dir / CHECKPOINT,
                scenarios_dir / f"{leave_out}.yaml",
                held_frames,
                out_dir,
                params,
                behaviour=behaviour,
                pooled=True,
            )
            summary["transfer"] = scores
            for key in ("test_top1", "heuristic_top1", "ceiling_top1"):
                client.log_metric(run_id, f"{leave_out}.{key}", scores[key])
    write_json(out_dir / FIT_SUMMARY, summary)
    log.info(
        "pointer fit on %s (%s): best %s %.4f at epoch %s in %.1f s",
        "+".join(train_on),
        behaviour,
        info["monitor"],
        info["best_" + info["monitor"]],
        info["best_epoch"],
        info["seconds"],
    )
    return summary
