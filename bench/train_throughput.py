"""Training throughput: our Lightning training step vs a minimal hand-written PyTorch loop.

Same model, same data, same batch size, in the same run; each variant runs in its own subprocess so
its peak RSS is its own. Prints samples/s for both, the ratio Lightning / hand loop (target >= 0.8)
and peak RSS, for both models.

    .venv/bin/python bench/train_throughput.py [--windows 4096] [--epochs 3] [--batch-size 128]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    from gazemimic.models import ModelName


def _data(n: int, n_classes: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 30, 24)).astype("float32")
    y = rng.integers(0, n_classes, n)
    return X, y


def run_lightning(model: str, n: int, epochs: int, batch_size: int) -> float:
    import logging

    import lightning as L

    from gazemimic.training.datamodule import FoldArrays, FoldDataModule
    from gazemimic.training.module import GazeClassifier

    logging.getLogger("lightning.pytorch.utilities.rank_zero").setLevel(logging.WARNING)
    X, y = _data(n, 7)
    L.seed_everything(0, verbose=False)
    dm = FoldDataModule(FoldArrays(X, y, X[:256], y[:256]), batch_size=batch_size, seed=0)
    module = GazeClassifier(model, 7)
    trainer = L.Trainer(
        max_epochs=epochs,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        limit_val_batches=0,
        accelerator="cpu",
        devices=1,
    )
    started = time.perf_counter()
    trainer.fit(module, datamodule=dm)
    return n * epochs / (time.perf_counter() - started)


def run_plain(model: str, n: int, epochs: int, batch_size: int) -> float:
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    from gazemimic.models import build_model

    X, y = _data(n, 7)
    torch.manual_seed(0)
    net = build_model(cast("ModelName", model), 7)  # argparse's choices: a ModelName
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss_fn = torch.nn.CrossEntropyLoss()
    loader = DataLoader(
        TensorDataset(torch.from_numpy(X), torch.from_numpy(y)),
        batch_size=batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(0),
    )
    net.train()
    started = time.perf_counter()
    for _ in range(epochs):
        for xb, yb in loader:
            opt.zero_grad()
            loss = loss_fn(net(xb), yb)
            if hasattr(net, "regularization_loss"):
                loss = loss + net.regularization_loss()  # type: ignore[operator]  # the LSTM's, hasattr above
            loss.backward()
            opt.step()
    return n * epochs / (time.perf_counter() - started)


def child(args: argparse.Namespace) -> None:
    fn = run_lightning if args.variant == "lightning" else run_plain
    rate = fn(args.model, args.windows, args.epochs, args.batch_size)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"samples_per_s": rate, "peak_rss_mib": peak_mib}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=4096)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--rounds", type=int, default=2, help="alternate the variants this many times, keep the best")
    parser.add_argument("--variant", choices=["lightning", "plain"], help=argparse.SUPPRESS)
    parser.add_argument("--model", choices=["lstm", "transformer"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.variant:
        child(args)
        return
    print(
        f"{args.windows} windows x {args.epochs} epochs, batch {args.batch_size}, best of {args.rounds} alternating "
        "rounds"
    )
    print(f"{'model':<12} {'lightning/s':>12} {'hand loop/s':>12} {'ratio':>7} {'RSS L (MiB)':>12} {'RSS hand':>9}")
    for model in ("lstm", "transformer"):
        best: dict[str, dict] = {}
        for _ in range(args.rounds):
            for variant in ("lightning", "plain"):
                out = subprocess.run(
                    [
                        sys.executable,
                        __file__,
                        "--variant",
                        variant,
                        "--model",
                        model,
                        "--windows",
                        str(args.windows),
                        "--epochs",
                        str(args.epochs),
                        "--batch-size",
                        str(args.batch_size),
                    ],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                result = json.loads(out.stdout.strip().splitlines()[-1])
                if variant not in best or result["samples_per_s"] > best[variant]["samples_per_s"]:
                    best[variant] = result
        light, plain = best["lightning"], best["plain"]
        print(
            f"{model:<12} {light['samples_per_s']:>12.0f} {plain['samples_per_s']:>12.0f} "
            f"{light['samples_per_s'] / plain['samples_per_s']:>7.2f} {light['peak_rss_mib']:>12.0f} "
            f"{plain['peak_rss_mib']:>9.0f}"
        )


if __name__ == "__main__":
    main()
