"""Inference latency: one window (batch 1) -> class probabilities, onnxruntime vs torch eager.

The three models in one run, each on one thread (onnxruntime `intra_op_num_threads = 1`, torch
`set_num_threads(1)` + `no_grad`), each call timed on its own over >= 2,000 calls after a warm-up,
cycling through the scenario's real scene windows. The models take turns call by call (all ONNX
decisions in one round, all eager ones in another), so that the ratios between them hold while this
machine's speed wanders during the run. Both sides do the same work: a raw float32 numpy
window in, the scaler-folded softmax graph, a numpy probability row out. Prints p50/p99 per side and
the eager/ONNX ratio; targets: ONNX p99 < 1 ms and ONNX >= 5x faster than eager at p50.

Uses models/<scenario>/<model>/model.ckpt + model.onnx when the pipeline has written them, else
exports freshly initialised networks (random weights, a non-trivial scaler) with each model's default
exporter. Latency does not depend on the weights. The pointer's decision fetches both its outputs
(proba and attention, as the robot loop does); a fresh one gets a memory of the scene's every window,
the size a trained one carries.

    .venv/bin/python bench/inference.py [--calls 3000] [--scenario scenario2] [--models models] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from gazemimic.models import ModelName

ROOT = Path(__file__).resolve().parents[1]
NO_MEMORY = "pointer-no-memory"


def _model(name: str, scenario: str, models_dir: Path, tmp: Path):
    """(ProbaModel in eval mode, onnx path, exporter, source) for one model. `pointer-no-memory` is the
    pointer with its memory of training windows cleared and exported again: what the memory costs."""
    import torch

    if name == NO_MEMORY:
        from gazemimic.export import onnx_model
        from gazemimic.models.checkpoint import Scaler

        proba, _, exporter, source = _model("pointer", scenario, models_dir, tmp)
        net, scaler = proba.net, Scaler(proba.mean.reshape(-1).numpy(), proba.std.reshape(-1).numpy())
        net.clear_memory()
        onnx_path = onnx_model.export_proba_model(
            net, scaler, tmp / f"{NO_MEMORY}.onnx", exporter=exporter, window=30, n_features=24
        )
        return (
            onnx_model.ProbaModel(net, scaler.mean, scaler.std).eval(),
            onnx_path,
            exporter,
            f"{source}, memory cleared",
        )

    from gazemimic.export import onnx_model
    from gazemimic.models.checkpoint import Checkpoint, Scaler
    from gazemimic.runtime.card import ModelCard

    ckpt_path, onnx_path = models_dir / scenario / name / "model.ckpt", models_dir / scenario / name / "model.onnx"
    if ckpt_path.exists() and onnx_path.exists():
        ckpt = Checkpoint.load(ckpt_path)
        net, scaler = ckpt.network(), ckpt.scaler
        exporter = ModelCard.load(onnx_path.with_name("model.json")).exporter
        source = f"trained ({onnx_path})"
    else:
        from gazemimic.models import build_model

        torch.manual_seed(0)
        rng = np.random.default_rng(0)
        if name == "pointer":
            from gazemimic.config import load_params
            from gazemimic.data.scenario import load_scenario
            from gazemimic.models import PointerLayout

            sc = load_scenario(ROOT / "data" / "scenarios" / f"{scenario}.yaml")
            layout = PointerLayout.from_scenario(sc, load_params(ROOT / "params.yaml").label_spec(sc).edges)
            net = build_model(cast("ModelName", name), layout.n_classes, layout=layout).eval()
            every = torch.from_numpy(_windows(scenario, stride=1))
            net.build_memory(  # type: ignore[operator]  # the pointer's method, not nn.Module's
                every, torch.full((len(every), layout.n_classes), 1.0 / layout.n_classes)
            )
            scaler = Scaler.identity(24)  # the pointer reads raw features
        else:
            net = build_model(cast("ModelName", name), 7).eval()
            scaler = Scaler(rng.uniform(-0.5, 0.5, 24).astype(np.float32), rng.uniform(0.5, 2.0, 24).astype(np.float32))
        exporter = onnx_model.DEFAULT_EXPORTER[name]
        onnx_path = onnx_model.export_proba_model(
            net, scaler, tmp / f"{name}.onnx", exporter=exporter, window=30, n_features=24
        )
        source = "random weights, exported now"
    return onnx_model.ProbaModel(net, scaler.mean, scaler.std).eval(), onnx_path, exporter, source


def _windows(scenario: str, stride: int = 1) -> np.ndarray:
    from gazemimic.data.frames import window_features
    from gazemimic.data.scenario import load_scenario
    from gazemimic.data.scene import feature_matrix, scene_state

    sc = load_scenario(ROOT / "data" / "scenarios" / f"{scenario}.yaml")
    scene = feature_matrix(scene_state(sc))
    return window_features(scene, np.arange(29, len(scene), stride), 30).astype(np.float32)


def _time(fn, windows: np.ndarray, calls: int, warmup: int) -> np.ndarray:
    n = len(windows)
    for i in range(warmup):
        fn(windows[i % n : i % n + 1])
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        x = windows[i % n : i % n + 1]
        t0 = clock()
        fn(x)
        out[i] = clock() - t0
    return out / 1e3  # microseconds


def _time_side_by_side(fns: list, windows: np.ndarray, calls: int, warmup: int) -> list[np.ndarray]:
    """Per function, `calls` timings in microseconds, the functions taking turns call by call (the first
    of each turn rotating), so that a change in the machine's speed during the run reaches all alike."""
    n, k = len(windows), len(fns)
    for i in range(warmup):
        for fn in fns:
            fn(windows[i % n : i % n + 1])
    out = np.empty((k, calls))
    clock = time.perf_counter_ns
    for i in range(calls):
        x = windows[i % n : i % n + 1]
        for j in range(k):
            m = (i + j) % k
            t0 = clock()
            fns[m](x)
            out[m, i] = clock() - t0
    return list(out / 1e3)


def run(calls: int, warmup: int, scenario: str, models_dir: Path) -> list[dict]:
    import onnxruntime as ort
    import torch

    torch.set_num_threads(1)
    windows = np.ascontiguousarray(_windows(scenario), dtype=np.float32)
    names = ("lstm", "transformer", "pointer", NO_MEMORY)
    rows, onnx_fns, eager_fns = [], [], []
    with tempfile.TemporaryDirectory(prefix="gazemimic-bench-") as tmp:
        for name in names:
            model, path, exporter, source = _model(name, scenario, models_dir, Path(tmp))
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1
            options.inter_op_num_threads = 1
            sess = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

            outputs = [o.name for o in sess.get_outputs()]  # the pointer: proba and attention

            def onnx_decide(x, sess=sess, outputs=outputs):
                p = sess.run(outputs, {"x": x})[0]
                return int(p[0].argmax())

            def eager(x, model=model):
                out = model(torch.from_numpy(x))
                return (out[0] if isinstance(out, tuple) else out).numpy()

            def eager_decide(x, eager=eager):
                with torch.no_grad():
                    p = eager(x)
                return int(p[0].argmax())

            # the two sides agree before they are timed
            probe = windows[:64]
            with torch.no_grad():
                diff = float(np.max(np.abs(sess.run(["proba"], {"x": probe})[0] - eager(probe))))
            rows.append({"model": name, "exporter": exporter, "source": source, "calls": calls, "max_abs_diff": diff})
            onnx_fns.append(onnx_decide)
            eager_fns.append(eager_decide)
        # every ONNX decision in one round, then every eager one: each round's models side by side
        for row, onnx_us, eager_us in zip(
            rows,
            _time_side_by_side(onnx_fns, windows, calls, warmup),
            _time_side_by_side(eager_fns, windows, calls, warmup),
        ):
            row.update(
                {
                    "onnx_p50_us": float(np.percentile(onnx_us, 50)),
                    "onnx_p99_us": float(np.percentile(onnx_us, 99)),
                    "eager_p50_us": float(np.percentile(eager_us, 50)),
                    "eager_p99_us": float(np.percentile(eager_us, 99)),
                }
            )
            row["ratio_p50"] = row["eager_p50_us"] / row["onnx_p50_us"]
            row["ratio_p99"] = row["eager_p99_us"] / row["onnx_p99_us"]
            row["onnx_p99_under_1ms"] = row["onnx_p99_us"] < 1000
            row["ratio_p50_at_least_5x"] = row["ratio_p50"] >= 5
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=3000, help="timed calls per model and side (>= 2000)")
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--scenario", default="scenario2")
    ap.add_argument(
        "--models", default=str(ROOT / "models"), help="folder with <scenario>/<model>/model.ckpt + model.onnx"
    )
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args(argv)
    if args.calls < 2000:
        ap.error("--calls must be at least 2000")
    import onnxruntime
    import torch

    rows = run(args.calls, args.warmup, args.scenario, Path(args.models))
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"single-window decision latency, {args.calls} calls each, 1 thread; torch {torch.__version__}, "
        f"onnxruntime {onnxruntime.__version__}, {os.cpu_count()} CPUs, load average {load[0]:.2f}"
    )
    print(
        f"{'model':<18} {'exporter':<8} {'ONNX p50':>10} {'ONNX p99':>10} {'eager p50':>10} {'eager p99':>10} "
        f"{'p50 x':>7} {'p99 x':>7}  targets (p99 < 1 ms, p50 >= 5x)"
    )
    for r in rows:
        print(
            f"{r['model']:<18} {r['exporter']:<8} {r['onnx_p50_us']:>8.0f}us {r['onnx_p99_us']:>8.0f}us "
            f"{r['eager_p50_us']:>8.0f}us {r['eager_p99_us']:>8.0f}us {r['ratio_p50']:>6.1f}x {r['ratio_p99']:>6.1f}x  "
            f"{'ok' if r['onnx_p99_under_1ms'] else 'MISSED'} / {'ok' if r['ratio_p50_at_least_5x'] else 'MISSED'}"
            f"   ({r['source']}, max |delta| {r['max_abs_diff']:.1e})"
        )
    by = {r["model"]: r for r in rows}
    for name in ("pointer", NO_MEMORY):  # #28 §4: the shipped pointer against the LSTM, in this one run
        print(
            f"{name} / lstm ONNX: p50 {by[name]['onnx_p50_us'] / by['lstm']['onnx_p50_us']:.2f}x, "
            f"p99 {by[name]['onnx_p99_us'] / by['lstm']['onnx_p99_us']:.2f}x"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"load_average": load, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    sys.exit(main())
