"""The Transformer's ONNX decision under onnxruntime's optional speed-ups, side by side (issue #15).

One run, one thread, batch 1, cycling through the scene's windows: the exported model as the export
stage writes it (onnxruntime's default graph optimisation, level ALL) with and without spinning
threads, after onnxruntime's transformer fusion optimizer (`onnxruntime.transformers.optimizer`, BERT
patterns), and dynamically quantised to int8 (`quantize_dynamic`, signed and unsigned weights, per
tensor and per channel). Each variant's top-1 agreement with the fp32 model over every window of the
scene and its largest probability difference are printed beside p50/p99; a variant may replace the
default only with agreement >= 99.5% (the issue's rule). Eager PyTorch is timed in the same run.

    .venv/bin/python bench/onnx_variants.py [--scenario scenario2] [--models models] [--calls 2000] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import inference  # bench/inference.py: the same model loading, windows and timing

AGREEMENT = 0.995


def variants(path: Path, tmp: Path) -> dict[str, Path | str]:
    """{name: ONNX file, or the reason it could not be built}."""
    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    out: dict[str, Path | str] = {"fp32 (export stage)": path}
    try:
        from onnxruntime.transformers.optimizer import optimize_model

        optimised = optimize_model(str(path), model_type="bert", num_heads=4, hidden_size=96, opt_level=0)
        fused = optimised.get_fused_operator_statistics()
        target = tmp / "fused.onnx"
        optimised.save_model_to_file(str(target))
        ops = Counter(n.op_type for n in onnx.load(str(target)).graph.node)
        print(f"transformer optimizer: fused {({k: v for k, v in fused.items() if v}) or 'nothing'}; ops {dict(ops)}")
        out["transformer optimizer"] = target
    except Exception as e:  # noqa: BLE001  # a bench reports what failed and goes on
        out["transformer optimizer"] = f"failed: {e}"
    # the quantizer's own pre-processing (shape inference, symbolic shapes): without it the dynamo
    # export's value_info trips the quantizer's shape inference
    from onnxruntime.quantization.shape_inference import quant_pre_process

    prepared = tmp / "prepared.onnx"
    quant_pre_process(str(path), str(prepared))
    for weight, per_channel in ((QuantType.QInt8, False), (QuantType.QInt8, True), (QuantType.QUInt8, False)):
        name = f"int8 dynamic, {weight.name}{' per channel' if per_channel else ''}"
        target = tmp / f"{weight.name}-{per_channel}.onnx"
        try:
            quantize_dynamic(str(prepared), str(target), weight_type=weight, per_channel=per_channel)
            out[name] = target
        except Exception as e:  # noqa: BLE001
            out[name] = f"failed: {e}"
    return out


def session(path: Path, *, spin: bool):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    if not spin:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="scenario2")
    ap.add_argument("--models", default=str(inference.ROOT / "models"))
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2, help="time every variant this many times, alternating")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    windows = np.ascontiguousarray(inference._windows(args.scenario), dtype=np.float32)
    with tempfile.TemporaryDirectory(prefix="gazemimic-bench-") as tmp:
        model, path, _, source = inference._model("transformer", args.scenario, Path(args.models), Path(tmp))
        print(f"Transformer: {source}; {len(windows)} scene windows; load average {os.getloadavg()[0]:.2f}")
        built = variants(Path(path), Path(tmp))
        reference = session(Path(path), spin=True).run(["proba"], {"x": windows})[0]
        with torch.no_grad():
            eager = inference._time(lambda x: model(torch.from_numpy(x)).numpy(), windows, args.calls, args.warmup)
        print(f"eager PyTorch: p50 {np.percentile(eager, 50):.0f} us, p99 {np.percentile(eager, 99):.0f} us")
        print(f"{'variant':<34} {'spinning':<9} {'p50':>7} {'p99':>7} {'eager/p50':>9} {'agree':>7} {'max |dp|':>9}")
        for r in range(args.rounds):
            for name, target in built.items():
                if isinstance(target, str):
                    if r == 0:
                        print(f"{name:<34} {target}")
                    continue
                for spin in (True, False):
                    sess = session(target, spin=spin)
                    proba = sess.run(["proba"], {"x": windows})[0]
                    agree = float(np.mean(proba.argmax(axis=1) == reference.argmax(axis=1)))
                    us = inference._time(
                        lambda x, s=sess: s.run(["proba"], {"x": x})[0], windows, args.calls, args.warmup
                    )
                    p50, p99 = np.percentile(us, 50), np.percentile(us, 99)
                    verdict = "" if agree >= AGREEMENT else f"  (agreement < {AGREEMENT:.1%}: not usable)"
                    print(
                        f"{name:<34} {'on' if spin else 'off':<9} {p50:>5.0f}us {p99:>5.0f}us "
                        f"{np.percentile(eager, 50) / p50:>8.1f}x {agree:>7.2%} {np.abs(proba - reference).max():>9.1e}"
                        f"{verdict}"
                    )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(inference.ROOT / "src"))
    sys.exit(main())
