"""The deployable graph: raw scene features in, class probabilities out, and its parity with torch.

`ProbaModel` folds the training scaler and the softmax around a logits network, so the runtime feeds
the scene matrix's columns as they are; the pointer is exported as `PointerGraph`, the same function
in fewer nodes. `parity` compares onnxruntime with the training-time path
(numpy scaling, then the torch network, then softmax) at batch 1 and at a large batch, so the check
covers the scaler folding and the dynamic batch axis as well as the exporter.
"""

from __future__ import annotations

import logging
import tempfile
import warnings
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gazemimic.artifacts import write_bytes
from gazemimic.export.pointer_graph import PointerGraph
from gazemimic.models.onnx_export import DEFAULT_OPSET, INPUT_NAME, Exporter, export_onnx
from gazemimic.runtime.onnx_session import open_session

OUTPUT_NAME = "proba"
ATTENTION_NAME = "attention"  # the pointer's second output: (batch, E + 1) over its entities and "ahead"
# One exporter per model (both pass parity for both models with torch 2.13 / onnxruntime 1.31):
# - lstm: the legacy (TorchScript) exporter writes nn.LSTM as one ONNX LSTM op and exports in ~1 s;
#   dynamo's LSTM path is the one with known pitfalls (and takes ~10 s) for the same runtime speed.
# - transformer: dynamo, torch's default and supported path; matmul/softmax/LayerNorm only, ~3 s.
# - pointer: legacy; matmul/einsum/erf only, no control flow, exports in well under a second.
DEFAULT_EXPORTER: dict[str, Exporter] = {"lstm": "legacy", "transformer": "dynamo", "pointer": "legacy"}
OTHER_EXPORTER: dict[str, Exporter] = {"legacy": "dynamo", "dynamo": "legacy"}

PARITY_ATOL = 1e-5  # max |onnxruntime - torch| over every probability of every window
TOP1_MARGIN = 1e-5  # windows whose torch top-2 margin exceeds this must keep their top-1 class
N_RANDOM = 1000
BATCH = 512  # the large batch of the parity check; batch 1 is checked too
N_SINGLE = 64  # windows of each set also run one by one (batch 1)


def has_attention(net: nn.Module) -> bool:
    """Whether `net` also says what it attends to (the pointer)."""
    return callable(getattr(net, "proba_and_attention", None))


class ProbaModel(nn.Module):
    """proba = softmax(net((x - mean) / std)) for raw windows x (B, T, F); with the pointer also its
    attention (one scoring pass: proba is the softmax of the same log-probabilities training sees)."""

    mean: torch.Tensor  # buffers: nn.Module's __getattr__ types them as Tensor | Module
    std: torch.Tensor

    def __init__(self, net: nn.Module, mean, std) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("mean", torch.as_tensor(np.asarray(mean, np.float32)).reshape(1, 1, -1))
        self.register_buffer("std", torch.as_tensor(np.asarray(std, np.float32)).reshape(1, 1, -1))

    def forward(self, x: torch.Tensor):
        z = (x - self.mean) / self.std
        if has_attention(self.net):
            logits, attention = self.net.logits_and_attention(z)  # type: ignore[operator]  # the pointer's method
            return torch.softmax(logits, dim=-1), attention
        return torch.softmax(self.net(z), dim=-1)


@contextmanager
def _quiet_exporters():
    """Both exporters warn about themselves (deprecation, tracer, missing torchvision ops)."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)


def export_proba_model(net: nn.Module, scaler, path: Path, *, exporter: Exporter, window: int, n_features: int) -> Path:
    """Write the scaler-folded softmax graph of `net` (eval mode) to `path`: input `x`, output `proba`
    (and the pointer's `attention`, from its deployable form `PointerGraph`: the same function)."""
    if has_attention(net):
        model: nn.Module = PointerGraph(net, scaler.mean, scaler.std).eval()  # type: ignore[arg-type]  # the pointer
    else:
        model = ProbaModel(net, scaler.mean, scaler.std).eval()
    extra = (ATTENTION_NAME,) if has_attention(net) else ()
    with _quiet_exporters():
        return export_onnx(
            model,
            path,
            exporter=exporter,
            output_name=OUTPUT_NAME,
            extra_outputs=extra,
            window=window,
            n_features=n_features,
        )


def embed_metadata(path: Path, props: Mapping[str, str], doc_string: str = "") -> None:
    """Add metadata_props to an ONNX file in place, then run onnx.checker on the result."""
    import onnx

    proto = onnx.load(str(path))
    kept = [p for p in proto.metadata_props if p.key not in props]
    del proto.metadata_props[:]
    proto.metadata_props.extend(kept)
    for key, value in props.items():
        proto.metadata_props.add(key=key, value=value)
    if doc_string:
        proto.doc_string = doc_string
    onnx.checker.check_model(proto, full_check=True)
    write_bytes(path, proto.SerializeToString())


def check_graph(path: Path, *, window: int, n_features: int, attention: bool = False) -> dict:
    """onnx.checker plus the interface the runtime relies on; returns {opset, input, output}.

    `attention`: the graph must also give the pointer's `attention` output, second."""
    import onnx

    onnx.checker.check_model(str(path), full_check=True)
    proto = onnx.load(str(path))
    opset = max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx"))
    inputs = [i for i in proto.graph.input if i.name not in {t.name for t in proto.graph.initializer}]
    outputs = [OUTPUT_NAME, ATTENTION_NAME] if attention else [OUTPUT_NAME]
    if [i.name for i in inputs] != [INPUT_NAME] or [o.name for o in proto.graph.output] != outputs:
        raise ValueError(
            f"{path}: graph takes {[i.name for i in inputs]} and gives {[o.name for o in proto.graph.output]}, "
            f"expected [{INPUT_NAME!r}] -> {outputs}"
        )
    dims = inputs[0].type.tensor_type.shape.dim
    shape = [d.dim_param or d.dim_value for d in dims]
    if len(shape) != 3 or not dims[0].dim_param or shape[1:] != [window, n_features]:
        raise ValueError(f"{path}: input shape {shape}, expected [batch, {window}, {n_features}] with a dynamic batch")
    if opset < 17:
        raise ValueError(f"{path}: opset {opset} < 17")
    return {
        "opset": opset,
        "input_shape": shape,
        "output_batch": proto.graph.output[0].type.tensor_type.shape.dim[0].dim_param,
    }


@torch.no_grad()
def reference_proba(net: nn.Module, scaler, X: np.ndarray, batch_size: int = 4096) -> np.ndarray:
    """The training-time path: numpy scaling, the torch network (eval mode), softmax."""
    out = []
    for start in range(0, len(X), batch_size):
        xb = torch.from_numpy(scaler.transform(X[start : start + batch_size]))
        out.append(torch.softmax(net(xb), dim=-1).numpy())
    return np.concatenate(out)


@torch.no_grad()
def reference_attention(net: nn.Module, scaler, X: np.ndarray, batch_size: int = 4096) -> np.ndarray:
    """The pointer's attention on the training-time path (numpy scaling, then the torch network)."""
    out = [
        net.attention(  # type: ignore[operator]  # the pointer's method, not nn.Module's
            torch.from_numpy(scaler.transform(X[s : s + batch_size]))
        ).numpy()
        for s in range(0, len(X), batch_size)
    ]
    return np.concatenate(out)


def onnx_proba(sess, X: np.ndarray, batch_size: int, output: str = OUTPUT_NAME) -> np.ndarray:
    out = []
    for start in range(0, len(X), batch_size):
        (p,) = sess.run([output], {INPUT_NAME: np.ascontiguousarray(X[start : start + batch_size], np.float32)})
        out.append(p)
    return np.concatenate(out)


def random_windows(scaler, n: int, window: int, seed: int = 0) -> np.ndarray:
    """Raw windows whose scaled values are standard normal: inputs the model never saw, in its range."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, window, len(scaler.mean))).astype(np.float32)
    return (z * scaler.std + scaler.mean).astype(np.float32)


def set_parity(
    got_batched: np.ndarray,
    got_single: np.ndarray,
    want: np.ndarray,
    *,
    atol: float = PARITY_ATOL,
    margin: float = TOP1_MARGIN,
) -> dict:
    """Parity figures of one window set: onnxruntime at a large batch and at batch 1 vs torch."""
    diff = float(np.max(np.abs(got_batched - want))) if len(want) else 0.0
    diff_single = float(np.max(np.abs(got_single - want[: len(got_single)]))) if len(got_single) else 0.0
    top2 = np.sort(want, axis=1)[:, -2:] if len(want) else np.zeros((0, 2))
    decided = (top2[:, 1] - top2[:, 0]) > margin
    mismatched = decided & (got_batched.argmax(axis=1) != want.argmax(axis=1))
    if len(got_single):
        mismatched[: len(got_single)] |= decided[: len(got_single)] & (
            got_single.argmax(axis=1) != want[: len(got_single)].argmax(axis=1)
        )
    max_diff = max(diff, diff_single)
    return {
        "windows": int(len(want)),
        "batch_sizes": [1, BATCH],
        "single_windows": int(len(got_single)),
        "max_abs_diff": max_diff,
        "max_abs_diff_batch1": diff_single,
        "top1_checked": int(decided.sum()),
        "top1_mismatches": int(mismatched.sum()),
        "passed": bool(max_diff <= atol and not mismatched.any()),
    }


def parity(path: Path, net: nn.Module, scaler, sets: Mapping[str, np.ndarray]) -> dict:
    """onnxruntime(path)(raw X) vs the torch training-time path for each named window set."""
    sess = open_session(path, batch=True)
    out: dict = {"atol": PARITY_ATOL, "top1_margin": TOP1_MARGIN, "sets": {}}
    for name, X in sets.items():
        want = reference_proba(net, scaler, X)
        got = onnx_proba(sess, X, BATCH)
        single = onnx_proba(sess, X[:N_SINGLE], 1)
        out["sets"][name] = set_parity(got, single, want)
        if has_attention(net):  # what the robot says it attends to must match too
            att = float(
                np.max(np.abs(onnx_proba(sess, X, BATCH, ATTENTION_NAME) - reference_attention(net, scaler, X)))
            )
            out["sets"][name]["attention_max_abs_diff"] = att
            out["sets"][name]["passed"] = out["sets"][name]["passed"] and att <= PARITY_ATOL
    out["max_abs_diff"] = max((s["max_abs_diff"] for s in out["sets"].values()), default=0.0)
    out["top1_mismatches"] = sum(s["top1_mismatches"] for s in out["sets"].values())
    out["passed"] = all(s["passed"] for s in out["sets"].values())
    return out


def export_with_parity(
    net: nn.Module,
    scaler,
    path: Path,
    sets: Mapping[str, np.ndarray],
    *,
    exporters: list[Exporter],
    window: int,
    n_features: int,
    metadata=None,
) -> tuple[str, dict, list[dict]]:
    """Export with the first of `exporters` whose graph passes parity; write it to `path`.

    `metadata(exporter, opset) -> (props, doc_string)` gives the metadata_props embedded before the
    checks, so the checked file is the file written. Returns (exporter, its parity, every attempt);
    when none passes, nothing is written to `path` and the exporter is "" with the last parity.
    """
    attempts: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="gazemimic-export-") as tmp:
        for exporter in exporters:
            candidate = Path(tmp) / f"{exporter}.onnx"
            try:
                export_proba_model(net, scaler, candidate, exporter=exporter, window=window, n_features=n_features)
                if metadata is not None:
                    props, doc = metadata(exporter, DEFAULT_OPSET[exporter])
                    embed_metadata(candidate, props, doc)
                graph = check_graph(candidate, window=window, n_features=n_features, attention=has_attention(net))
            except Exception as exc:  # noqa: BLE001 - an exporter that cannot export this model: one failed attempt
                attempts.append({"exporter": exporter, "error": f"{type(exc).__name__}: {exc}"[:2000], "passed": False})
                continue
            result = parity(candidate, net, scaler, sets)
            attempts.append({"exporter": exporter, **graph, **result})
            if result["passed"]:
                Path(path).parent.mkdir(parents=True, exist_ok=True)
                write_bytes(path, candidate.read_bytes())
                return exporter, attempts[-1], attempts
    return "", attempts[-1] if attempts else {}, attempts
