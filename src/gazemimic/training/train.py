"""The `train` stage: k-fold cross-validation under every protocol, then one final fit.

For one (scenario, model): each protocol's folds are fit with Lightning (validation carved from the
training part, early stopping on validation top-1, best weights restored) and predict their own test
windows and training windows; `evaluate` turns those predictions into scores. MLflow gets a parent run
per protocol with a child run per fold (holding the epoch curves Lightning logged during that fit, so
there is one run per fold, not two). The final model is fit on all windows and saved with its scaler.
The fits run side by side in `machine.processes` worker processes (training/fits.py), with the same
bits and the same records as one after another. A run
is ended FINISHED, or FAILED (KILLED on an interrupt) when its part raises; each carries MLflow's
`mlflow.source.git.commit` tag.

With `cv.paper_leaky` the LSTM and the Transformer also run the predecessor code's protocol as its own
labelled variant (`time_block_paper_leaky`): the same time_block folds, training parts, seeds and epochs,
but the scaler fitted on every window before splitting and early stopping (with the best weights
restored) on the test block's accuracy. Its scores show what those two leaks add; nothing promotes on them.

Under `train.strategy: ddp`, Lightning starts the other ranks as copies of this command: every rank
walks the same folds in lockstep (each fit is one distributed fit, its epoch metrics synced, so early
stopping and the best-weights restore decide alike everywhere), and only global rank 0 creates MLflow
runs and writes files. `train.batch_size` is the global batch, split across the world's processes.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gazemimic.artifacts import CHECKPOINT, TRAIN_SUMMARY, atomic_path, write_json
from gazemimic.config import PAPER_LEAKY_PROTOCOL, Params
from gazemimic.errors import GazemimicError
from gazemimic.training.fits import FitJob, FitPool, processes_for, replay, take

if TYPE_CHECKING:
    from gazemimic.training.splits import Protocol as SplitProtocol

log = logging.getLogger("gazemimic.train")


@dataclass(frozen=True)
class TrainingData:
    """Original windows of one scenario plus the augmentation pool, aligned by window key."""

    X: np.ndarray  # (N, window, F) raw scene features
    label: np.ndarray
    participant: np.ndarray
    end_step: np.ndarray
    pool_X: np.ndarray
    pool_label: np.ndarray
    pool_source: np.ndarray  # index into the original windows
    pool_end_step: np.ndarray  # the (jittered) end step each copy was cut at
    situation_changes: np.ndarray
    n_steps: int
    scene: np.ndarray  # (n_steps, F) the scene matrix
    # every window at stride 1 (the pointer's soft targets are read at every step)
    dense_participant: np.ndarray
    dense_end_step: np.ndarray
    dense_label: np.ndarray


def load_training_data(scenario, frames_path: Path, augmented_path: Path, params: Params) -> TrainingData:
    import pandas as pd

    from gazemimic.data.frames import frames_scene, frames_window_index, window_features
    from gazemimic.training.augment import AugmentedPool, window_keys
    from gazemimic.training.splits import situation_changes

    for path in (frames_path, augmented_path):
        if not path.exists():
            raise GazemimicError(f"{path}: not found (run the frames and augment stages first: dvc repro augment)")
    frames = pd.read_parquet(frames_path, columns=["participant", "step", "label"])
    win = params.windows
    idx = frames_window_index(frames, win.length, win.stride)
    scene = frames_scene(frames_path, scenario)
    pool = AugmentedPool.load(augmented_path)
    position = {k: i for i, k in enumerate(window_keys(idx))}
    try:
        source = np.array([position[k] for k in pool.source_key], dtype=np.int64)
    except KeyError as exc:
        raise GazemimicError(
            f"{augmented_path}: augmented window from {exc.args[0]}, which is not an original window "
            "of these frames (stale augment output: run dvc repro augment)"
        ) from None
    dense = frames_window_index(frames, win.length, 1)
    return TrainingData(
        window_features(scene, idx.end_step, win.length),
        idx.label,
        idx.participant,
        idx.end_step,
        pool.X,
        pool.label,
        source,
        idx.end_step[source] + pool.shift,
        situation_changes(scenario),
        scenario.n_steps,
        scene,
        dense.participant,
        dense.end_step,
        dense.label,
    )


def fold_arrays(data: TrainingData, fold, n_classes: int, seed: int, *, protocol: str, window: int):
    """Training part = the fold's original training windows + a balancing draw of augmented copies of them.

    Under time_block a jittered copy of a window at the edge of the purge gap could reach into held-out
    steps (inputs are scene-only, so steps are shared across participants): such copies are left out.
    """
    from gazemimic.training.augment import balance
    from gazemimic.training.datamodule import FoldArrays
    from gazemimic.training.splits import augmented_membership, clear_of_held_out

    allowed = augmented_membership(fold, data.pool_source)
    if protocol == "time_block":
        allowed &= clear_of_held_out(fold, data.end_step, data.pool_end_step, window=window)
    allowed = np.flatnonzero(allowed)
    picked = allowed[balance(data.label[fold.train], data.pool_label[allowed], n_classes, seed)]
    X_train = np.concatenate([data.X[fold.train], data.pool_X[picked]])
    y_train = np.concatenate([data.label[fold.train], data.pool_label[picked]])
    return FoldArrays(X_train, y_train, data.X[fold.val], data.label[fold.val]), len(picked)


def soft_targets(end_step: np.ndarray, label: np.ndarray, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """(distinct end steps, (S, C) class distribution of the windows ending at each)."""
    steps, inverse = np.unique(np.asarray(end_step, dtype=np.int64), return_inverse=True)
    counts = np.zeros((len(steps), n_classes))
    np.add.at(counts, (inverse, np.asarray(label, dtype=np.int64)), 1.0)
    return steps, counts / counts.sum(axis=1, keepdims=True)


def pointer_fold_arrays(data: TrainingData, fold, n_classes: int, *, protocol: str, window: int):
    """The pointer's training part: one row per distinct input, the training participants' class
    distribution as its target (the same cross-entropy as one row per window, up to the weights of
    steps where some participants are missing, at a fraction of the cost).

    Inputs are scene-only, so the distinct inputs are the window end steps. Under ``time_block`` and
    ``participant`` every step (stride 1) of the training part is used: under ``time_block`` the steps
    whose windows overlap no validation or test window (the purge the other models get), under
    ``participant`` every step, labelled by the training participants only. Under ``window`` the
    held-out windows are single (participant, step) pairs whose neighbouring steps carry nearly the
    same label, so only the fold's own training windows are used. No class balancing: the target is
    the participants' own distribution, class prior included (see the README's Training section).
    """
    from gazemimic.data.frames import window_features
    from gazemimic.training.datamodule import FoldArrays
    from gazemimic.training.splits import clear_of_held_out

    if protocol == "window":
        steps, target = soft_targets(data.end_step[fold.train], data.label[fold.train], n_classes)
    else:
        keep = np.isin(data.dense_participant, np.unique(data.participant[fold.train]))
        if protocol == "time_block":
            keep &= clear_of_held_out(fold, data.end_step, data.dense_end_step, window=window)
        steps, target = soft_targets(data.dense_end_step[keep], data.dense_label[keep], n_classes)
    X = window_features(data.scene, steps, window).astype(np.float32)
    return FoldArrays(X, target.astype(np.float32), data.X[fold.val], data.label[fold.val]), 0


def data_folds(data: TrainingData, protocol: SplitProtocol, params: Params):
    """The folds of `protocol` over these windows, cut as every stage that cross-validates cuts them."""
    from gazemimic.training.splits import make_folds

    cv = params.cv
    return make_folds(
        protocol,
        data.participant,
        data.end_step,
        data.label,
        k=cv.k,
        seed=cv.seed,
        window=params.windows.length,
        val_fraction=cv.val_fraction,
        situation_changes=data.situation_changes,
        n_steps=data.n_steps,
    )


def final_fold(data: TrainingData, params: Params):
    """The final fit's split: all windows, validation carved per the default protocol."""
    from gazemimic.training.splits import final_split

    cv = params.cv
    return final_split(
        cv.default,
        data.participant,
        data.end_step,
        data.label,
        seed=cv.seed,
        window=params.windows.length,
        val_fraction=cv.val_fraction,
        n_steps=data.n_steps,
    )


def training_part(data: TrainingData, fold, n_classes: int, params: Params, *, pointer: bool, seed: int, protocol: str):
    """(arrays, augmented copies drawn) of a fold's training part: the pointer's soft targets or the
    paper's networks' balanced windows."""
    window = params.windows.length
    if pointer:
        return pointer_fold_arrays(data, fold, n_classes, protocol=protocol, window=window)
    return fold_arrays(data, fold, n_classes, seed=seed, protocol=protocol, window=window)


def leaky_part(data: TrainingData, fold, n_classes: int, params: Params, *, seed: int):
    """The predecessor code's protocol: the same training part, but the *test* block is what early
    stopping watches and whose best epoch's weights are restored (no validation part is used)."""
    from gazemimic.training.datamodule import FoldArrays

    arrays, n_aug = fold_arrays(data, fold, n_classes, seed=seed, protocol="time_block", window=params.windows.length)
    return FoldArrays(arrays.X_train, arrays.y_train, data.X[fold.test], data.label[fold.test]), n_aug


def world_rank(num_nodes: int = 1) -> int:
    """This process's global rank, before the first fit: Lightning's DDP launcher starts the other ranks
    as copies of this command with RANK, or NODE_RANK/LOCAL_RANK/WORLD_SIZE, in their environment."""
    env = os.environ
    if "RANK" in env:
        return int(env["RANK"])
    if "LOCAL_RANK" not in env:
        return 0
    per_node = int(env.get("WORLD_SIZE", "1")) // max(num_nodes, 1)
    return int(env.get("NODE_RANK", "0")) * per_node + int(env["LOCAL_RANK"])


@contextmanager
def mlflow_run(client, exp_id: str, name: str, tags: dict[str, str], params: dict[str, str] | None = None):
    """A run that ends FINISHED, or FAILED (KILLED on an interrupt) when the block raises; yields its id.
    With client None (a DDP rank other than 0) nothing is created and the id is None."""
    if client is None:
        yield None
        return
    from gazemimic import tracking

    run = client.create_run(exp_id, run_name=name, tags=tags)
    run_id = run.info.run_id
    try:
        if params:
            tracking.log_params(client, run_id, params)
        yield run_id
    except (KeyboardInterrupt, SystemExit):
        client.set_terminated(run_id, "KILLED")
        raise
    except BaseException:
        client.set_terminated(run_id, "FAILED")
        raise
    client.set_terminated(run_id, "FINISHED")


def training_seeds(cv, protocol: str, model_name: str) -> int:
    """How many training seeds a protocol's folds get: cv.seeds under the default protocol (the one
    the registry promotes on), one elsewhere and for the models of cv.one_seed."""
    return cv.seeds if protocol == cv.default and model_name not in cv.one_seed else 1


def fit_seed(params: Params, fold_index: int, seed_index: int) -> int:
    """The fit's seed; seed 0 is the one-seed run's, so adding seeds leaves the first one's scores as they were."""
    return params.train.seed + fold_index + 1000 * seed_index


def prediction_rows(protocol, fold_index, split, idx, data: TrainingData, proba, seed: int = 0) -> dict:
    """The predictions.parquet columns of one fold's split (`write_predictions`): the train stage's and
    the robustness stage's folds write the same rows."""
    return {
        "protocol": np.full(len(idx), protocol, dtype=object),
        "seed": np.full(len(idx), seed, dtype=np.int16),
        "fold": np.full(len(idx), fold_index, dtype=np.int16),
        "split": np.full(len(idx), split, dtype=object),
        "window": idx.astype(np.int64),
        "participant": data.participant[idx],
        "end_step": data.end_step[idx],
        "label": data.label[idx].astype(np.int16),
        "proba": proba,
    }


@dataclass(frozen=True)
class _Run:
    """What every fit of one train stage shares: its data, settings and MLflow experiment."""

    data: TrainingData
    params: Params
    model_name: str
    n_classes: int
    scenario: str
    layout: dict | None  # the pointer's entity layout (None for the paper's networks)
    lead: bool  # global rank 0: the one process that tracks and writes (see the module doc)
    client: object | None  # MlflowClient on the lead rank, None elsewhere
    exp_id: str
    source: dict[str, str]  # MLflow's git tag, when the commit is known
    run_params: dict[str, str]  # the sections' params and the provenance, logged on each parent run

    def training_part(self, fold, *, seed: int, protocol: str):
        pointer = self.layout is not None
        return training_part(
            self.data, fold, self.n_classes, self.params, pointer=pointer, seed=seed, protocol=protocol
        )

    def leaky_part(self, fold, *, seed: int, protocol: str):
        return leaky_part(self.data, fold, self.n_classes, self.params, seed=seed)


def fold_fits(run: _Run, fold_protocol: SplitProtocol) -> list[tuple[int, Any]]:
    """(seed index, fold) of one protocol's fits, in the order they run and are recorded."""
    folds = data_folds(run.data, fold_protocol, run.params)
    return [(s, fold) for s in range(training_seeds(run.params.cv, fold_protocol, run.model_name)) for fold in folds]


def fold_job(run: _Run, part, scaler, protocol: str, fold_protocol: SplitProtocol, s: int, fold) -> FitJob:
    """One fold's fit: its training part (the fold's whatever the seed: only the fit's seed varies),
    predicting its test and training windows."""
    arrays, n_aug = part(fold, seed=run.params.cv.seed + fold.index, protocol=fold_protocol)
    return FitJob(
        arrays,
        run.model_name,
        run.n_classes,
        run.params,
        fit_seed(run.params, fold.index, s),
        layout=run.layout,
        scaler=scaler,
        predict=(run.data.X[fold.test], run.data.X[fold.train]),
        augmented=n_aug,
        label=f"{run.scenario} {run.model_name} {protocol} seed {s} fold {fold.index}",
    )


def cross_validate(
    run: _Run, protocol: str, fits: list[tuple[int, Any]], handles: Iterator[Any], rows: list[dict]
) -> dict:
    """One protocol's fits (`fold_fits`), each recorded in its own MLflow child run under one parent
    run as its result is taken from `handles` (the pool's stream); appends the test and training
    predictions to `rows`; returns train.json's record."""
    from tqdm import tqdm

    data = run.data
    n_seeds = 1 + max(s for s, _ in fits)
    tags = {"model": run.model_name, "protocol": protocol, "scenario": run.scenario, **run.source}
    record: dict = {"parent": None, "seeds": n_seeds, "folds": []}
    with mlflow_run(
        run.client,
        run.exp_id,
        f"{run.model_name}-{protocol}",
        {**tags, "kind": "cv"},
        {**run.run_params, "protocol": protocol, "seeds": str(n_seeds)},
    ) as parent:
        record["parent"] = parent
        bars = run.params.machine.progress_bar and run.lead
        for s, fold in tqdm(
            fits, desc=f"{run.scenario}/{run.model_name} {protocol}", unit="fold", leave=True, disable=not bars
        ):
            name = f"{run.model_name}-{protocol}-fold{fold.index}" + (f"-seed{s}" if s else "")
            child_tags = {**tags, "mlflow.parentRunId": parent, "fold": str(fold.index), "seed": str(s), "kind": "fold"}
            with mlflow_run(run.client, run.exp_id, name, child_tags) as child:
                result = take(next(handles))
                replay(run.client, child, result)
            info = result.info
            for split, idx, proba in (("test", fold.test, result.proba[0]), ("train", fold.train, result.proba[1])):
                rows.append(prediction_rows(protocol, fold.index, split, idx, data, proba, seed=s))
            test_acc = float(np.mean(result.proba[0].argmax(axis=1) == data.label[fold.test]))
            info.update(
                fold=fold.index,
                seed=s,
                run_id=child,
                augmented=result.augmented,
                test_windows=int(len(fold.test)),
                test_top1=round(test_acc, 4),
            )
            record["folds"].append(info)
            if run.lead:
                seed_note = f" (seed {s})" if n_seeds > 1 else ""
                tqdm.write(
                    f"{run.scenario}/{run.model_name} {protocol} fold {fold.index}{seed_note}: test top-1 "
                    f"{test_acc:.3f}, best {info['monitor']} {info['best_' + info['monitor']]:.3f} at epoch "
                    f"{info['best_epoch']}, {info['epochs']} epochs, {info['seconds']:.0f} s",
                    file=sys.stderr,
                )  # beside the bars
    return record


def run_train(
    scenario_path: Path, frames_path: Path, augmented_path: Path, out_dir: Path, params: Params, model_name: str
) -> dict:
    from gazemimic import tracking
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import LAYOUT_MODELS, PointerLayout
    from gazemimic.models.checkpoint import Scaler

    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    data = load_training_data(sc, frames_path, augmented_path, params)
    cv = params.cv
    uri = tracking.tracking_uri()
    lead = world_rank(params.train.num_nodes) == 0
    client = tracking.client(uri) if lead else None
    exp_id = tracking.experiment_id(client, f"{params.mlflow.experiment_prefix}{sc.name}") if lead else ""
    commit = tracking.git_commit()
    sha = tracking.commit_sha(commit)
    provenance = {
        "git_commit": commit,
        "data.frames_md5": tracking.file_md5(frames_path),
        "data.augmented_md5": tracking.file_md5(augmented_path),
        "scenario": sc.name,
        "model": model_name,
    }
    section_params = {}
    for section in ("windows", "augment", "cv", "train"):
        section_params.update(tracking.flatten(section, getattr(params, section).model_dump()))
    section_params["labels.edges"] = str(spec.edges)
    layout = PointerLayout.from_scenario(sc, spec.edges).to_dict() if model_name in LAYOUT_MODELS else None
    run = _Run(
        data=data,
        params=params,
        model_name=model_name,
        n_classes=spec.n_classes,
        scenario=sc.name,
        layout=layout,
        lead=lead,
        client=client,
        exp_id=exp_id,
        source={"mlflow.source.git.commit": sha} if sha else {},  # MLflow's tag takes a commit, not a state
        run_params={**section_params, **provenance},
    )
    if lead:
        log.info(
            "%s/%s: %d windows (%d augmented in the pool), protocols %s, %d folds, tracking %s",
            sc.name,
            model_name,
            len(data.label),
            len(data.pool_label),
            cv.protocols,
            cv.k,
            uri,
        )

    # (protocol, folds protocol, training part, scaler): the honest protocols, then the paper-leaky variant,
    # whose scaler is fitted on every window before any split (the predecessor code's other leak)
    plan: list[tuple[str, SplitProtocol, Callable[..., Any], Scaler | None]] = [
        (p, p, run.training_part, None) for p in cv.protocols
    ]
    if cv.runs_paper_leaky(model_name):
        plan.append((PAPER_LEAKY_PROTOCOL, "time_block", run.leaky_part, Scaler.fit(data.X)))
    fits = {protocol: fold_fits(run, fold_protocol) for protocol, fold_protocol, _, _ in plan}
    fold = final_fold(data, params)

    def final_job() -> FitJob:
        arrays, n_aug = run.training_part(fold, seed=cv.seed, protocol=cv.default)
        return FitJob(
            arrays,
            model_name,
            spec.n_classes,
            params,
            params.train.seed,
            layout=layout,
            keep_module=True,
            augmented=n_aug,
            label=f"{sc.name} {model_name} final fit",
        )

    # the protocols' folds, in the order they are recorded (the final fit is recorded after them)
    jobs: list[Callable[[], FitJob]] = [
        partial(fold_job, run, part, scaler, protocol, fold_protocol, s, f)
        for protocol, fold_protocol, part, scaler in plan
        for s, f in fits[protocol]
    ]
    rows: list[dict] = []
    with FitPool(params, processes_for(params, len(jobs) + 1)) as pool:
        # The final fit, on every window, is the stage's longest: started first, it runs beside the folds
        # instead of alone at the end with the other workers idle. Each fit is seeded on its own, so the
        # order changes no bit; its result is still taken (and tracked) last.
        final_handle = pool.start(final_job)
        handles = pool.stream(jobs)
        runs: dict[str, dict] = {
            protocol: cross_validate(run, protocol, fits[protocol], handles, rows) for protocol, _, _, _ in plan
        }
        # the final model: all windows, validation carved per the default protocol
        with mlflow_run(
            client,
            exp_id,
            f"{model_name}-final",
            {"model": model_name, "protocol": cv.default, "scenario": sc.name, "kind": "final", **run.source},
            {**run.run_params, "protocol": cv.default},
        ) as final:
            result = take(final_handle)
            replay(client, final, result)
    module, scaler, info = result.module, result.scaler, result.info
    info.update(run_id=final, augmented=result.augmented)
    runs["final"] = info
    summary = {
        "scenario": sc.name,
        "model": model_name,
        "tracking_uri": uri,
        "experiment_id": exp_id,
        "provenance": provenance,
        "runs": runs,
    }
    if not lead:
        return summary
    log.info(
        "%s/%s final fit: best %s %.3f at epoch %s",
        sc.name,
        model_name,
        info["monitor"],
        info["best_" + info["monitor"]],
        info["best_epoch"],
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    final_checkpoint(module, scaler, sc, spec, params, model_name, info, provenance, layout=layout).save(
        out_dir / CHECKPOINT
    )
    write_predictions(out_dir / "predictions.parquet", rows, spec.n_classes)
    write_json(out_dir / TRAIN_SUMMARY, summary)
    return summary


def write_predictions(path: Path, rows: list[dict], n_classes: int) -> None:
    import pandas as pd

    frames = []
    for r in rows:
        cols = {k: v for k, v in r.items() if k != "proba"}
        for c in range(n_classes):
            cols[f"p{c}"] = r["proba"][:, c].astype(np.float32)
        frames.append(pd.DataFrame(cols))
    with atomic_path(path) as tmp:
        pd.concat(frames, ignore_index=True).to_parquet(tmp, index=False)


def final_checkpoint(
    module,
    scaler,
    sc,
    spec,
    params: Params,
    model_name: str,
    info: dict,
    provenance: dict,
    *,
    layout: dict | None = None,
):
    """The final fit as the checkpoint `export` and `retarget` read (models/checkpoint.py)."""
    from gazemimic.models.checkpoint import Checkpoint

    return Checkpoint(
        model=model_name,
        n_classes=spec.n_classes,
        state_dict=module.net.state_dict(),
        scaler=scaler,
        class_edges_deg=spec.edges,
        class_centres_deg=spec.centres,
        feature_names=sc.feature_names,
        window=params.windows.length,
        step_s=sc.step_s,
        scenario=sc.name,
        params={s: getattr(params, s).model_dump() for s in ("windows", "augment", "cv", "train")},
        fit=info,
        provenance=provenance,
        layout=layout,
        hidden=params.train.pointer.hidden,
    )
