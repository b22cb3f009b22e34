"""Training throughput: what this CPU can do, what the paper's networks get of it, and at what precision.

Three tables from one run, every figure measured here and now (the machines are noisy):

1. The machine: its SIMD/matrix flags and the measured matmul peak of a plain ``torch.mm`` loop
   (square 512 x 512, `--threads` torch threads) in fp32 and bf16.
2. Per model, our Lightning training step vs a minimal hand-written PyTorch loop: same model, data and
   batch size, each variant in its own subprocess so its peak RSS is its own. Prints windows/s for
   both, the ratio Lightning / hand loop (target >= 0.8), peak RSS, the matmul FLOPs of one training
   window (forward + backward, counted by ``torch.utils.flop_counter.FlopCounterMode`` over a real
   step, not estimated) and the share of the fp32 peak the Lightning step achieves.
3. Precision (with `--scenario` outputs of the pipeline on disk): the same short fixed run (the
   first time_block fold of the scenario, its training part cut to `--precision-windows`, fixed
   epochs, no early stopping) in fp32 and under bf16 autocast (the loss and softmax stay fp32),
   side by side: windows/s and test top-1 on the fold's held-out block.

4. With `--compile`: the hand loop eager and under ``torch.compile`` (inductor): steady windows/s, the
   first step's time in a cold and in a warm-cache process, and the seconds it would save or cost over
   the fits of one `make repro` (counted from the pipeline's train.json files).

    .venv/bin/python bench/train_throughput.py [--windows 4096] [--epochs 3] [--batch-size 128] [--threads 1]
        [--scenario scenario2] [--precision-windows 1024] [--precision-epochs 3] [--compile | --compile-only]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

if TYPE_CHECKING:
    from gazemimic.models import ModelName

ROOT = Path(__file__).resolve().parents[1]


def _data(n: int, n_classes: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 30, 24)).astype("float32")
    y = rng.integers(0, n_classes, n)
    return X, y


CPU_FLAGS = ("avx2", "avx512f", "avx512_bf16", "avx512_vnni", "amx_bf16", "amx_int8", "amx_tile")


def cpu_description() -> str:
    """The CPU's model name and which of the flags that decide fp32/bf16 speed it has."""
    model, flags = "unknown CPU", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        pass
    have = " ".join(f"{flag}{'+' if flag in flags else '-'}" for flag in CPU_FLAGS)
    return f"{model}; {have}"


def matmul_peak(dtype_name: str, threads: int, n: int = 512, seconds: float = 1.0) -> float:
    """GFLOP/s of a plain ``torch.mm`` loop on square n x n matrices (2 n^3 FLOPs a product)."""
    import torch

    torch.set_num_threads(threads)
    dtype = getattr(torch, dtype_name)
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    torch.mm(a, b)
    reps, started = 0, time.perf_counter()
    while True:
        torch.mm(a, b)
        reps += 1
        elapsed = time.perf_counter() - started
        if elapsed >= seconds:
            return 2 * n**3 * reps / elapsed / 1e9


def step_flops_per_window(model: str, batch_size: int) -> float:
    """Matmul FLOPs of one training window, forward + backward, counted over one real training step."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from gazemimic.models import build_model

    X, y = _data(batch_size, 7)
    net = build_model(cast("ModelName", model), 7)
    with FlopCounterMode(display=False) as counter:
        loss = torch.nn.functional.cross_entropy(net(torch.from_numpy(X)), torch.from_numpy(y))
        loss.backward()
    return (counter.get_total_flops() + recurrent_flops(net, X.shape[1], batch_size)) / batch_size


def recurrent_flops(net, steps: int, batch_size: int) -> int:
    """The matmul FLOPs of the nn.LSTM layers, which FlopCounterMode does not see (torch runs them as
    one fused op): counted from each layer's weight shapes, as it counts a matmul (2 FLOPs a
    multiply-add, the backward twice the forward: the gradients of the input and of the weights)."""
    import torch

    total = 0
    for layer in net.modules():
        if isinstance(layer, torch.nn.LSTM):
            for name, weight in layer.named_parameters():
                if name.startswith("weight_"):  # weight_ih_l*, weight_hh_l* (and _reverse): (4H, in) each
                    total += 2 * weight.shape[0] * weight.shape[1] * steps * batch_size
    return 3 * total  # forward + backward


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


class HandFit(NamedTuple):
    net: Any
    samples_per_s: float  # every step, the first one included
    first_step_s: float  # the first step alone: where torch.compile compiles
    steady_samples_per_s: float  # every step after the first


def hand_fit(
    model: str,
    n_classes: int,
    X,
    y,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    seed: int,
    bf16: bool = False,
    compiled: bool = False,
) -> HandFit:
    """A minimal hand-written PyTorch loop: Adam, shuffled batches, the LSTM's regularisation, under bf16
    autocast when asked (the loss stays fp32), the network under `torch.compile` when asked."""
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    from gazemimic.models import build_model

    torch.manual_seed(seed)
    net = build_model(cast("ModelName", model), n_classes)  # argparse's choices: a ModelName
    forward = torch.compile(net) if compiled else net
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    loader = DataLoader(
        TensorDataset(torch.from_numpy(X), torch.from_numpy(y)),
        batch_size=batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(seed),
    )
    net.train()
    started = time.perf_counter()
    first = 0.0
    for _ in range(epochs):
        for xb, yb in loader:
            opt.zero_grad()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                logits = forward(xb)
            loss = torch.nn.functional.cross_entropy(logits.float(), yb)
            if hasattr(net, "regularization_loss"):
                loss = loss + net.regularization_loss()  # type: ignore[operator]  # the LSTM's, hasattr above
            loss.backward()
            opt.step()
            if not first:
                first = time.perf_counter() - started
    elapsed = time.perf_counter() - started
    steps = len(y) * epochs
    return HandFit(net, steps / elapsed, first, (steps - min(batch_size, len(y))) / (elapsed - first))


def run_plain(model: str, n: int, epochs: int, batch_size: int) -> float:
    X, y = _data(n, 7)
    return hand_fit(model, 7, X, y, epochs=epochs, batch_size=batch_size, lr=1e-3, seed=0).samples_per_s


def run_compile(model: str, n: int, epochs: int, batch_size: int, compiled: bool) -> dict:
    """The hand loop eager or under torch.compile (inductor): its first step and its steady rate."""
    X, y = _data(n, 7)
    fit = hand_fit(model, 7, X, y, epochs=epochs, batch_size=batch_size, lr=1e-3, seed=0, compiled=compiled)
    return {"first_step_s": fit.first_step_s, "steady_samples_per_s": fit.steady_samples_per_s}


def repro_training(models_dir: Path) -> dict[str, tuple[int, int]]:
    """{model: (fits, training windows x epochs)} of every fit the last `dvc repro` ran (its train.json files):
    what a compile would have to pay back in one `make repro`."""
    totals: dict[str, tuple[int, int]] = {}
    for path in sorted(models_dir.glob("*/*/train.json")):
        record = json.loads(path.read_text())
        fits = [f for run in record["runs"].values() for f in run.get("folds", [run])]
        n, windows = totals.get(record["model"], (0, 0))
        totals[record["model"]] = (n + len(fits), windows + sum(f["epochs"] * f["train_windows"] for f in fits))
    return totals


def precision_fold(scenario: str, params_path: Path, n_windows: int):
    """(X_train, y_train, X_test, y_test, n_classes, lr, seed), windows scaled: the first time_block fold
    of the pipeline's data, its balanced training part cut to a seeded `n_windows`, scored on the fold's
    held-out block."""
    import numpy as np

    from gazemimic.config import load_params
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.train import data_folds, load_training_data, training_part

    params = load_params(params_path)
    sc = load_scenario(ROOT / params.data.scenarios_dir / f"{scenario}.yaml")
    spec = params.label_spec(sc)
    processed = ROOT / params.data.processed_dir / scenario
    data = load_training_data(sc, processed / "frames.parquet", processed / "augment" / "augmented.npz", params)
    fold = data_folds(data, "time_block", params)[0]
    arrays, _ = training_part(
        data, fold, spec.n_classes, params, pointer=False, seed=params.cv.seed, protocol="time_block"
    )
    keep = np.random.default_rng(params.train.seed).permutation(len(arrays.y_train))[:n_windows]
    scaler = Scaler.fit(arrays.X_train[keep])
    return (
        scaler.transform(arrays.X_train[keep]).astype(np.float32),
        arrays.y_train[keep],
        scaler.transform(data.X[fold.test]).astype(np.float32),
        data.label[fold.test],
        spec.n_classes,
        params.train.lr,
        params.train.seed,
    )


def run_precision(model: str, precision: str, args: argparse.Namespace) -> dict:
    """A fixed hand-loop fit under `precision` ("fp32" or "bf16" autocast): windows/s and test top-1."""
    import torch

    X, y, X_test, y_test, n_classes, lr, seed = precision_fold(args.scenario, args.params, args.precision_windows)
    bf16 = precision == "bf16"
    net, rate, _, _ = hand_fit(
        model, n_classes, X, y, epochs=args.precision_epochs, batch_size=args.batch_size, lr=lr, seed=seed, bf16=bf16
    )
    net.eval()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        pred = net(torch.from_numpy(X_test)).float().argmax(dim=1).numpy()
    return {"samples_per_s": rate, "test_top1": float((pred == y_test).mean()), "test_windows": len(y_test)}


def child(args: argparse.Namespace) -> None:
    import torch

    torch.set_num_threads(args.threads)
    if args.variant == "peak":
        print(json.dumps({"gflops": matmul_peak(args.model, args.threads)}))
        return
    if args.variant in ("fp32", "bf16"):
        print(json.dumps(run_precision(args.model, args.variant, args)))
        return
    if args.variant in ("eager", "compiled"):
        print(
            json.dumps(run_compile(args.model, args.windows, args.epochs, args.batch_size, args.variant == "compiled"))
        )
        return
    fn = run_lightning if args.variant == "lightning" else run_plain
    rate = fn(args.model, args.windows, args.epochs, args.batch_size)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"samples_per_s": rate, "peak_rss_mib": peak_mib}))


def _in_child(args: argparse.Namespace, variant: str, model: str, env: dict[str, str] | None = None) -> dict:
    """Run one variant in a fresh interpreter (its own RSS, no state shared between variants but `env`'s)."""
    command = [sys.executable, __file__, "--variant", variant, "--model", model]
    for option in ("windows", "epochs", "batch_size", "threads", "scenario", "precision_windows", "precision_epochs"):
        command += [f"--{option.replace('_', '-')}", str(getattr(args, option))]
    command += ["--params", str(args.params)]
    out = subprocess.run(command, capture_output=True, text=True, check=False, env=env)
    if out.returncode != 0:
        raise ChildFailed(f"{variant} {model}", out.stderr.strip())
    return json.loads(out.stdout.strip().splitlines()[-1])


class ChildFailed(RuntimeError):
    def __init__(self, what: str, stderr: str) -> None:
        self.last_line = stderr.splitlines()[-1] if stderr else "no output"
        super().__init__(f"{what} failed:\n{stderr}")


def compile_table(args: argparse.Namespace) -> None:
    """torch.compile against eager in the hand loop, and whether it pays back its compile time within one
    `make repro`: every fit runs in a fresh worker process, so each pays a compile, the first one cold and
    the others from inductor's on-disk cache (measured here: a cold and a warm process on one cache dir)."""
    import os
    import tempfile

    repro = repro_training(ROOT / "models")
    print(f"\ntorch.compile (inductor), hand loop, {args.windows} windows x {args.epochs} epochs")
    print(
        f"{'model':<12} {'eager w/s':>10} {'compiled w/s':>13} {'ratio':>6} {'eager 1st step':>15} {'cold 1st':>9} "
        f"{'warm 1st':>9} {'fits':>5} {'net s in one make repro':>24}"
    )
    for model in ("lstm", "transformer"):
        eager = _in_child(args, "eager", model)
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache}
            try:
                cold = _in_child(args, "compiled", model, env)
                warm = _in_child(args, "compiled", model, env)
            except ChildFailed as e:
                print(f"{model:<12} {eager['steady_samples_per_s']:>10.0f}  (torch.compile failed: {e.last_line})")
                continue
        rate_e, rate_c = eager["steady_samples_per_s"], min(cold["steady_samples_per_s"], warm["steady_samples_per_s"])
        fits, windows = repro.get(model, (0, 0))
        # one cold compile, then a warm one per further fit, against the steady time saved on every window
        cost = (cold["first_step_s"] - eager["first_step_s"]) + max(fits - 1, 0) * (
            warm["first_step_s"] - eager["first_step_s"]
        )
        saved = windows / rate_e - windows / rate_c
        net = f"{saved - cost:+.0f} (saves {saved:.0f}, costs {cost:.0f})" if fits else "n/a (no train.json)"
        print(
            f"{model:<12} {rate_e:>10.0f} {rate_c:>13.0f} {rate_c / rate_e:>6.2f} {eager['first_step_s']:>14.2f}s "
            f"{cold['first_step_s']:>8.1f}s {warm['first_step_s']:>8.1f}s {fits:>5} {net:>24}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=4096)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (params.yaml machine.threads: 1)")
    parser.add_argument("--rounds", type=int, default=2, help="alternate the variants this many times, keep the best")
    parser.add_argument("--scenario", default="scenario2", help="whose pipeline outputs the precision run trains on")
    parser.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    parser.add_argument("--precision-windows", type=int, default=1024)
    parser.add_argument("--precision-epochs", type=int, default=3)
    parser.add_argument("--compile", action="store_true", help="also measure torch.compile (inductor) in the hand loop")
    parser.add_argument("--compile-only", action="store_true", help="the machine's line and the torch.compile table")
    parser.add_argument(
        "--variant", choices=["lightning", "plain", "peak", "fp32", "bf16", "eager", "compiled"], help=argparse.SUPPRESS
    )
    parser.add_argument("--model", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.variant:
        child(args)
        return
    print(f"CPU: {cpu_description()}; torch threads {args.threads}")
    if args.compile_only:
        compile_table(args)
        return
    peak = {dtype: _in_child(args, "peak", dtype)["gflops"] for dtype in ("float32", "bfloat16")}
    print(
        f"matmul peak (torch.mm 512x512): fp32 {peak['float32']:.1f} GFLOP/s, bf16 {peak['bfloat16']:.1f} GFLOP/s "
        f"(bf16/fp32 {peak['bfloat16'] / peak['float32']:.2f})"
    )
    print(
        f"\n{args.windows} windows x {args.epochs} epochs, batch {args.batch_size}, best of {args.rounds} alternating "
        "rounds"
    )
    print(
        f"{'model':<12} {'lightning/s':>12} {'hand loop/s':>12} {'ratio':>7} {'RSS L (MiB)':>12} {'RSS hand':>9} "
        f"{'MFLOP/window':>13} {'GFLOP/s':>8} {'of fp32 peak':>13}"
    )
    for model in ("lstm", "transformer"):
        best: dict[str, dict] = {}
        for _ in range(args.rounds):
            for variant in ("lightning", "plain"):
                result = _in_child(args, variant, model)
                if variant not in best or result["samples_per_s"] > best[variant]["samples_per_s"]:
                    best[variant] = result
        light, plain = best["lightning"], best["plain"]
        flops = step_flops_per_window(model, args.batch_size)
        achieved = light["samples_per_s"] * flops / 1e9
        print(
            f"{model:<12} {light['samples_per_s']:>12.0f} {plain['samples_per_s']:>12.0f} "
            f"{light['samples_per_s'] / plain['samples_per_s']:>7.2f} {light['peak_rss_mib']:>12.0f} "
            f"{plain['peak_rss_mib']:>9.0f} {flops / 1e6:>13.2f} {achieved:>8.1f} {achieved / peak['float32']:>13.1%}"
        )
    if args.compile:
        compile_table(args)
    processed = ROOT / "data" / "processed" / args.scenario / "augment" / "augmented.npz"
    if not processed.exists():
        print(f"\nprecision run skipped: {processed} not found (dvc repro augment@{args.scenario})")
        return
    print(
        f"\nprecision: {args.scenario} time_block fold 0, {args.precision_windows} training windows x "
        f"{args.precision_epochs} epochs, batch {args.batch_size}, hand loop"
    )
    print(f"{'model':<12} {'fp32 w/s':>9} {'bf16 w/s':>9} {'bf16/fp32':>10} {'fp32 top-1':>11} {'bf16 top-1':>11}")
    for model in ("lstm", "transformer"):
        fp32 = _in_child(args, "fp32", model)
        try:
            bf16 = _in_child(args, "bf16", model)
        except ChildFailed as e:  # e.g. oneDNN has no bf16 LSTM primitive for this CPU
            print(
                f"{model:<12} {fp32['samples_per_s']:>9.0f} {'n/a':>9} {'n/a':>10} {fp32['test_top1']:>11.1%} "
                f"{'n/a':>11}  (bf16 failed: {e.last_line})"
            )
            continue
        print(
            f"{model:<12} {fp32['samples_per_s']:>9.0f} {bf16['samples_per_s']:>9.0f} "
            f"{bf16['samples_per_s'] / fp32['samples_per_s']:>10.2f} {fp32['test_top1']:>11.1%} "
            f"{bf16['test_top1']:>11.1%}  ({fp32['test_windows']} test windows)"
        )


if __name__ == "__main__":
    try:
        main()
    except ChildFailed as e:
        sys.exit(str(e))
