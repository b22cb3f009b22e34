"""One Lightning fit of one model on one training part: what `training/fits.py` runs in each worker.

It is seeded on its own and reads only its arguments, so it gives the same weights wherever it runs.
"""

from __future__ import annotations

import logging
import time
import warnings
from contextlib import contextmanager

from gazemimic.config import Params


def quiet_lightning() -> None:
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.pytorch.accelerators.cuda", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)


@contextmanager
def dependency_warnings_quiet():
    """Lightning's own use of a torch API torch deprecated (`isinstance(treespec, LeafSpec)`) warns in
    every fit: nothing a user of this pipeline can act on. Filtered only where it comes from, only here."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
        yield


def fit_one(
    arrays,
    model_name: str,
    n_classes: int,
    params: Params,
    *,
    seed: int,
    logger=None,
    layout: dict | None = None,
    scaler=None,
):
    """One Lightning fit; returns (module with the best validation weights, scaler, info). `scaler`:
    a fitted one to use instead of fitting on the training part (the paper-leaky variant only)."""
    import lightning as L
    import torch
    from lightning.pytorch.callbacks import EarlyStopping

    from gazemimic.models import LAYOUT_MODELS
    from gazemimic.training.datamodule import FoldDataModule
    from gazemimic.training.module import GazeClassifier, RestoreBest

    tp = params.train
    quiet_lightning()
    if params.machine.threads:
        torch.set_num_threads(params.machine.threads)
    L.seed_everything(seed, workers=True, verbose=False)
    pointer = model_name in LAYOUT_MODELS
    # the pointer has its own fit settings; the paper's networks keep the shared ones
    fit = tp.pointer if pointer else tp
    module = GazeClassifier(
        model_name,
        n_classes,
        lr=fit.lr,
        window=arrays.X_train.shape[1],
        n_features=arrays.X_train.shape[2],
        layout=layout,
        hidden=tp.pointer.hidden,
    )
    monitor = tp.pointer.monitor if pointer else "val_acc"
    mode = "min" if monitor == "val_loss" else "max"
    best = RestoreBest(monitor, mode=mode)
    trainer = L.Trainer(
        max_epochs=fit.max_epochs,
        accelerator=tp.accelerator,
        devices=tp.devices,
        strategy=tp.strategy,
        num_nodes=tp.num_nodes,
        callbacks=[best, EarlyStopping(monitor=monitor, mode=mode, patience=fit.patience)],
        logger=logger if logger is not None else False,
        enable_checkpointing=False,
        enable_model_summary=False,
        enable_progress_bar=params.machine.progress_bar,
        num_sanity_val_steps=0,
        deterministic=True,
        log_every_n_steps=1,
    )
    # batch_size is the global batch: each of the world's processes takes its share
    dm = FoldDataModule(
        arrays, batch_size=max(1, fit.batch_size // trainer.world_size), seed=seed, scale=not pointer, scaler=scaler
    )
    started = time.perf_counter()
    with dependency_warnings_quiet():
        trainer.fit(module, datamodule=dm)
    if pointer:  # after the best weights are back: the memory holds what these weights get wrong where seen
        module.net.build_memory(  # type: ignore[operator]  # the pointer's method, not nn.Module's
            torch.from_numpy(dm.scaler.transform(arrays.X_train)), torch.from_numpy(arrays.y_train)
        )
    seconds = time.perf_counter() - started
    info = {
        "epochs": int(trainer.current_epoch),
        "best_epoch": best.best_epoch,
        "monitor": monitor,
        f"best_{monitor}": best.best_score,
        "seconds": round(seconds, 2),
        "train_windows": int(len(arrays.y_train)),
        "val_windows": int(len(arrays.y_val)),
        "samples_per_s": round(len(arrays.y_train) * max(trainer.current_epoch, 1) / seconds, 1),
        "world_size": int(trainer.world_size),
    }
    if pointer:
        info["memory_windows"] = int(module.net.memory_windows)  # type: ignore[arg-type]  # the pointer's property
    return module.cpu(), dm.scaler, info
