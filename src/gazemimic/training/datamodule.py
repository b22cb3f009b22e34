"""Fold data for Lightning: arrays in memory, a scaler (models/checkpoint.py) fitted on the fold's training part."""

from __future__ import annotations

from dataclasses import dataclass

import lightning as L
import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, RandomSampler, SequentialSampler, TensorDataset

from gazemimic.models.checkpoint import Scaler


@dataclass(frozen=True)
class FoldArrays:
    """Raw (unscaled) windows of one fold; augmented windows are already part of `X_train`.

    `y_train` holds class indices (N,) or class distributions (N, C) (soft targets); `y_val` indices."""

    X_train: np.ndarray
    y_train: np.ndarray
    X_val: np.ndarray
    y_val: np.ndarray


class FoldDataModule(L.LightningDataModule):
    def __init__(
        self, arrays: FoldArrays, *, batch_size: int, seed: int, scale: bool = True, scaler: Scaler | None = None
    ) -> None:
        """`scaler` given: used as it is instead of one fitted here (only the paper-leaky variant does,
        with one fitted on every window)."""
        super().__init__()
        self.arrays = arrays
        self.batch_size = batch_size
        self.seed = seed
        if scaler is None:
            scaler = Scaler.fit(arrays.X_train) if scale else Scaler.identity(arrays.X_train.shape[-1])
        self.scaler = scaler

    def _dataset(self, X: np.ndarray, y: np.ndarray) -> TensorDataset:
        target = y.astype(np.float32) if y.ndim == 2 else y.astype(np.int64)
        return TensorDataset(torch.from_numpy(self.scaler.transform(X)), torch.from_numpy(target))

    def setup(self, stage: str | None = None) -> None:
        self.train_set = self._dataset(self.arrays.X_train, self.arrays.y_train)
        self.val_set = self._dataset(self.arrays.X_val, self.arrays.y_val)

    def train_dataloader(self) -> DataLoader:
        generator = torch.Generator().manual_seed(self.seed)
        if self.trainer is not None and self.trainer.world_size > 1:
            # Lightning swaps in its DistributedSampler here, which wants a per-window loader
            return DataLoader(self.train_set, batch_size=self.batch_size, shuffle=True, generator=generator)
        # the same shuffled batches as DataLoader(shuffle=True, generator=...) gives, each cut from the
        # tensors in one indexing instead of window by window and collated (a tenth of a small
        # model's training time)
        batches = BatchSampler(RandomSampler(self.train_set, generator=generator), self.batch_size, drop_last=False)
        return DataLoader(self.train_set, sampler=batches, batch_size=None, generator=generator)

    def val_dataloader(self) -> DataLoader:
        # 512: where these models' forward pass runs fastest per window (bigger batches leave the cache)
        batches = BatchSampler(SequentialSampler(self.val_set), max(self.batch_size, 512), drop_last=False)
        if self.trainer is not None and self.trainer.world_size > 1:
            return DataLoader(self.val_set, batch_size=max(self.batch_size, 512))
        return DataLoader(self.val_set, sampler=batches, batch_size=None)
