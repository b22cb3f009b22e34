"""The LightningModule that trains any of the models on gaze classes.

Targets are class indices (B,) or, for the pointer's soft targets, class distributions (B, C); the
cross-entropy takes either, and accuracy compares with the target's top class.
"""

from __future__ import annotations

import copy
from typing import cast

import lightning as L
import torch
from torch import nn

from gazemimic.models import ModelName, build_model


class GazeClassifier(L.LightningModule):
    """Cross-entropy on logits, plus the Keras-style L1/L2 kernel penalty where the network has one."""

    def __init__(
        self,
        model: str,
        n_classes: int,
        *,
        lr: float = 1e-3,
        window: int = 30,
        n_features: int = 24,
        layout: dict | None = None,
        hidden: int = 16,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        # a str from params or a checkpoint's hyperparameters: build_model refuses one that is no ModelName
        self.net = build_model(
            cast(ModelName, model), n_classes, n_features=n_features, window=window, layout=layout, hidden=hidden
        )
        self.loss = nn.CrossEntropyLoss()
        self._epoch_totals: dict[str, torch.Tensor] = {}  # stage -> (loss * n, correct, n) so far this epoch

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def _step(self, batch, stage: str) -> torch.Tensor:
        x, y = batch
        logits = self(x)
        loss = self.loss(logits, y)
        if stage == "train" and hasattr(self.net, "regularization_loss"):
            loss = loss + self.net.regularization_loss()  # type: ignore[operator]  # hasattr above
        target = y.argmax(dim=1) if y.ndim == 2 else y
        correct = (logits.argmax(dim=1) == target).sum()
        # summed here, logged once an epoch: Lightning's self.log costs ~2 ms a call, more than a
        # training step of the pointer
        total = torch.stack([loss.detach() * len(y), correct.to(loss.dtype), loss.new_tensor(float(len(y)))])
        self._epoch_totals[stage] = total if stage not in self._epoch_totals else self._epoch_totals[stage] + total
        return loss

    def _log_epoch(self, stage: str) -> None:
        total = self._epoch_totals.pop(stage, None)
        if total is None:
            return
        # summed over DDP ranks (a no-op in one process), so early stopping and RestoreBest see one
        # val_acc everywhere and every rank stops and restores alike: the batch-weighted means over
        # every rank's windows
        loss_sum, correct, n = self.trainer.strategy.reduce(total, reduce_op="sum")
        # the same value on every rank by now: sync_dist only keeps Lightning from warning about it
        self.log(f"{stage}_loss", loss_sum / n, prog_bar=stage == "val", sync_dist=True)
        self.log(f"{stage}_acc", correct / n, prog_bar=True, sync_dist=True)

    def on_train_epoch_start(self) -> None:
        self._epoch_totals.pop("train", None)

    def on_validation_epoch_start(self) -> None:
        self._epoch_totals.pop("val", None)

    def training_step(self, batch, batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch, batch_idx: int) -> None:
        self._step(batch, "val")

    def on_train_epoch_end(self) -> None:
        self._log_epoch("train")

    def on_validation_epoch_end(self) -> None:
        self._log_epoch("val")

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr)


class RestoreBest(L.Callback):
    """Keep the weights of the best validation epoch in memory and put them back when fitting ends
    (Keras's restore_best_weights), without writing a checkpoint per epoch."""

    def __init__(self, monitor: str = "val_acc", mode: str = "max") -> None:
        if mode not in ("max", "min"):
            raise ValueError(f"mode must be 'max' or 'min', got {mode!r}")
        self.monitor = monitor
        self.mode = mode
        self.best_score: float | None = None
        self.best_epoch: int | None = None
        self._state: dict | None = None

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        metric = trainer.callback_metrics.get(self.monitor)
        if metric is None:
            return
        score = float(metric)
        if self.best_score is None or (score > self.best_score if self.mode == "max" else score < self.best_score):
            self.best_score, self.best_epoch = score, trainer.current_epoch
            self._state = copy.deepcopy(pl_module.state_dict())

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._state is not None:
            pl_module.load_state_dict(self._state)


@torch.no_grad()
def predict_proba(module: nn.Module, X_scaled, batch_size: int = 4096):
    """Softmax probabilities for scaled windows (numpy in, numpy out), in eval mode."""
    import numpy as np

    was_training = module.training
    module.eval()
    out = []
    for start in range(0, len(X_scaled), batch_size):
        xb = torch.from_numpy(np.ascontiguousarray(X_scaled[start : start + batch_size]))
        out.append(torch.softmax(module(xb), dim=1).numpy())
    module.train(was_training)
    return np.concatenate(out) if out else np.zeros((0, 0), np.float32)
