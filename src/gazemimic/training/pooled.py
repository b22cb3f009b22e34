"""One entity pointer fit on the studies of several rooms at once (issue #24 §2), and of one room alone.

Each room keeps its own layout (which column is which cue of which entity, its objects' directions, its
class edges) and its own per-entity residual; everything the pointer learns that holds no room (the
scorer, the "ahead" option, the head gain and spread, the azimuth lags: `pointer.SHARED_STATE`) is one
set of weights shared by every room's network. A training step takes one batch of every room
(Lightning's `max_size_cycle`: the smaller rooms' batches come round again) and minimises the mean of
the rooms' cross-entropies, so a room with a longer study does not outweigh the others. Validation is
each room's own validation part (the final fit's split, as in `train`), and early stopping watches the
mean of the rooms' validation losses.

Why rooms as separate layouts over one shared scorer, not one graph with an entity axis: every room's
network is then exactly the exported pointer of `export` and `retarget` (same graph, same parity check,
same card, the runtime unchanged), and pooling needs nothing but the tying. A new room costs a
re-targeting (a millisecond), not a new graph.

The saved checkpoint is the first training room's network with the shared weights, its per-entity
residual set to zero (no room's identity is carried to the room it will serve) and no memory (the
memory's windows are one room's columns; re-targeting to another room drops it anyway). `trained_on`
lists every training room.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.config import Params
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.pooled")

# the shared state of `pointer.SHARED_STATE`, by attribute: submodules and parameters tied across rooms
SHARED_MODULES = ("scorer", "ahead")
SHARED_PARAMETERS = ("log_gain", "log_spread", "spread_slope", "lag_logits")


@dataclass(frozen=True)
class RoomPart:
    """One training room: its scenario, layout and the pointer's training part (soft targets) of its study."""

    scenario: Any  # gazemimic.data.scenario.Scenario
    layout: Any  # gazemimic.models.PointerLayout
    arrays: Any  # gazemimic.training.datamodule.FoldArrays
    spec: Any  # config.LabelSpec
    provenance: dict[str, str]


def room_part(scenario_path: Path, frames: Path, augmented: Path, params: Params) -> RoomPart:
    """A room's final-fit training part, cut as `train` cuts the final fit (all windows, validation per
    `cv.default`)."""
    from gazemimic import tracking
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import PointerLayout
    from gazemimic.training.train import final_fold, load_training_data, training_part

    sc = load_scenario(scenario_path)
    spec = params.label_spec(sc)
    data = load_training_data(sc, Path(frames), Path(augmented), params)
    fold = final_fold(data, params)
    arrays, _ = training_part(
        data, fold, spec.n_classes, params, pointer=True, seed=params.cv.seed, protocol=params.cv.default
    )
    provenance = {
        f"data.{sc.name}.frames_md5": tracking.file_md5(Path(frames)),
        f"data.{sc.name}.augmented_md5": tracking.file_md5(Path(augmented)),
    }
    return RoomPart(sc, PointerLayout.from_scenario(sc, spec.edges), arrays, spec, provenance)


def tie_shared(nets: list) -> None:
    """Make every network after the first use the first one's shared submodules and parameters."""
    first = nets[0]
    for net in nets[1:]:
        for name in SHARED_MODULES + SHARED_PARAMETERS:
            setattr(net, name, getattr(first, name))


def _module(parts: list[RoomPart], params: Params):
    import lightning as L
    import torch
    from torch import nn

    from gazemimic.models import build_model

    class PooledPointer(L.LightningModule):
        """Every training room's pointer, the shared weights tied (see the module docstring)."""

        def __init__(self) -> None:
            super().__init__()
            hidden, window = params.train.pointer.hidden, params.windows.length
            nets = [
                build_model(
                    "pointer",
                    p.layout.n_classes,
                    n_features=len(p.layout.columns),
                    window=window,
                    layout=p.layout,
                    hidden=hidden,
                )
                for p in parts
            ]
            tie_shared(nets)
            self.nets = nn.ModuleList(nets)
            self.loss = nn.CrossEntropyLoss()
            self._val: dict[int, torch.Tensor] = {}  # room -> (loss * n, correct, n) this epoch

        def training_step(self, batch, batch_idx: int):
            losses = [self.loss(self.nets[int(room)](x), y) for room, (x, y) in batch.items()]
            loss = torch.stack(losses).mean()
            return loss + sum(net.regularization_loss() for net in self.nets)  # type: ignore[operator]

        def on_validation_epoch_start(self) -> None:
            self._val = {}

        def validation_step(self, batch, batch_idx: int, dataloader_idx: int = 0) -> None:
            x, y = batch
            logits = self.nets[dataloader_idx](x)
            total = torch.stack(
                [
                    self.loss(logits, y) * len(y),
                    (logits.argmax(dim=1) == y).sum().to(logits.dtype),
                    logits.new_tensor(float(len(y))),
                ]
            )
            self._val[dataloader_idx] = self._val.get(dataloader_idx, torch.zeros(3)) + total.detach()

        def on_validation_epoch_end(self) -> None:
            if not self._val:
                return
            per_room = torch.stack([t[:2] / t[2] for t in self._val.values()])  # (rooms, [loss, acc])
            # the rooms weigh alike, whatever the length of their studies
            self.log("val_loss", per_room[:, 0].mean(), prog_bar=True)
            self.log("val_acc", per_room[:, 1].mean(), prog_bar=True)

        def configure_optimizers(self):
            return torch.optim.Adam(self.parameters(), lr=params.train.pointer.lr)

    return PooledPointer()


def fit_rooms(parts: list[RoomPart], params: Params, *, seed: int, logger=None):
    """(the fitted module, its fit record): one Lightning fit of the tied pointers on every room's part."""
    import lightning as L
    import torch
    from lightning.pytorch.callbacks import EarlyStopping
    from torch.utils.data import DataLoader, TensorDataset

    from gazemimic.training.fit import dependency_warnings_quiet, quiet_lightning
    from gazemimic.training.module import RestoreBest

    if not parts:
        raise GazemimicError("a pooled fit needs at least one training room")
    tp = params.train
    fit = tp.pointer
    quiet_lightning()
    if params.machine.threads:
        torch.set_num_threads(params.machine.threads)
    L.seed_everything(seed, workers=True, verbose=False)
    module = _module(parts, params)

    def train_loader(i: int, p: RoomPart) -> DataLoader:
        ds = TensorDataset(torch.from_numpy(p.arrays.X_train), torch.from_numpy(p.arrays.y_train.astype(np.float32)))
        return DataLoader(
            ds, batch_size=fit.batch_size, shuffle=True, generator=torch.Generator().manual_seed(seed + i)
        )

    def val_loader(p: RoomPart) -> DataLoader:
        ds = TensorDataset(torch.from_numpy(p.arrays.X_val), torch.from_numpy(p.arrays.y_val.astype(np.int64)))
        return DataLoader(ds, batch_size=max(fit.batch_size, 512))

    monitor = fit.monitor
    mode = "min" if monitor == "val_loss" else "max"
    best = RestoreBest(monitor, mode=mode)
    trainer = L.Trainer(
        max_epochs=fit.max_epochs,
        accelerator=tp.accelerator,
        devices=1,
        callbacks=[best, EarlyStopping(monitor=monitor, mode=mode, patience=fit.patience)],
        logger=logger if logger is not None else False,
        enable_checkpointing=False,
        enable_model_summary=False,
        enable_progress_bar=params.machine.progress_bar,
        num_sanity_val_steps=0,
        deterministic=True,
        log_every_n_steps=1,
    )
    started = time.perf_counter()
    with dependency_warnings_quiet():
        trainer.fit(
            module,
            train_dataloaders={str(i): train_loader(i, p) for i, p in enumerate(parts)},
            val_dataloaders=[val_loader(p) for p in parts],
        )
    info = {
        "epochs": int(trainer.current_epoch),
        "best_epoch": best.best_epoch,
        "monitor": monitor,
        f"best_{monitor}": best.best_score,
        "seconds": round(time.perf_counter() - started, 2),
        "rooms": [p.scenario.name for p in parts],
        "train_windows": {p.scenario.name: int(len(p.arrays.y_train)) for p in parts},
        "val_windows": {p.scenario.name: int(len(p.arrays.y_val)) for p in parts},
    }
    for name, value in trainer.callback_metrics.items():
        if not np.isfinite(float(value)):
            raise GazemimicError(f"pooled fit on {info['rooms']}: {name} is not finite ({float(value)})")
    return module.cpu(), info


def pooled_checkpoint(module, parts: list[RoomPart], params: Params, info: dict, provenance: dict):
    """The first room's network with the shared weights, no per-entity residual and no memory."""
    import torch

    from gazemimic.models.checkpoint import Checkpoint, Scaler

    first = parts[0]
    state = {k: v.clone() for k, v in module.nets[0].state_dict().items()}
    state["entity_bias"] = torch.zeros_like(state["entity_bias"])
    sc, spec = first.scenario, first.spec
    return Checkpoint(
        model="pointer",
        n_classes=spec.n_classes,
        state_dict=state,
        scaler=Scaler.identity(len(sc.features)),
        class_edges_deg=spec.edges,
        class_centres_deg=spec.centres,
        feature_names=sc.feature_names,
        window=params.windows.length,
        step_s=sc.step_s,
        scenario=sc.name,
        params={s: getattr(params, s).model_dump() for s in ("windows", "augment", "cv", "train")},
        fit=info,
        provenance=provenance,
        layout=first.layout.to_dict(),
        hidden=params.train.pointer.hidden,
        trained_on=[p.scenario.name for p in parts],
    )
