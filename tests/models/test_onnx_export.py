"""ONNX parity: onnxruntime reproduces the torch eval output at batch sizes the export never saw.

Measured with torch 2.13 / onnxruntime 1.31 both exporters work for both models (max |delta| < 2e-6).
The legacy exporter runs in ~0.1 s per model, so it covers every model and class count; the dynamo
exporter takes seconds per export, so it covers each model once (each with a different class count).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gazemimic.models import ModelName, build_model
from gazemimic.models.onnx_export import INPUT_NAME, export_onnx
from gazemimic.runtime.onnx_session import open_session

TOLERANCE = 1e-5

# Both exporters warn about themselves (deprecation, tracer, torch.export internals); none of it is
# about these models, and the parity assertions are the real check.
pytestmark = pytest.mark.filterwarnings("ignore")

CASES = [
    ("legacy", "lstm", 6),
    ("legacy", "lstm", 7),
    ("legacy", "transformer", 6),
    ("legacy", "transformer", 7),
    ("dynamo", "lstm", 6),
    ("dynamo", "transformer", 7),
]


def onnx_max_abs_diff(model: torch.nn.Module, path: Path, x: torch.Tensor) -> float:
    """Largest |onnxruntime(path)(x) - model(x)| (model in eval mode)."""
    (got,) = open_session(path, batch=True).run(None, {INPUT_NAME: x.numpy().astype(np.float32)})
    with torch.no_grad():
        want = model(x).numpy()
    assert got.shape == want.shape
    return float(np.max(np.abs(got - want)))


# small models on 2 shared cores: one thread is faster and keeps the numbers stable
pytestmark = pytest.mark.usefixtures("torch_one_thread")


@pytest.mark.parametrize(("exporter", "name", "n_classes"), CASES)
def test_onnx_matches_torch(tmp_path: Path, exporter: str, name: ModelName, n_classes: int) -> None:
    torch.manual_seed(0)
    model = build_model(name, n_classes).eval()
    path = tmp_path / "model.onnx"
    export_onnx(model, path, exporter=exporter, output_name="logits")  # type: ignore[arg-type]
    gen = torch.Generator().manual_seed(1)
    for batch in (1, 7):
        x = torch.randn(batch, 30, 24, generator=gen)
        assert onnx_max_abs_diff(model, path, x) <= TOLERANCE


def test_export_refuses_training_mode_and_unknown_exporter(tmp_path: Path) -> None:
    model = build_model("transformer", 6)
    with pytest.raises(ValueError, match="eval mode"):
        export_onnx(model, tmp_path / "m.onnx", exporter="legacy")
    with pytest.raises(ValueError, match="unknown exporter"):
        export_onnx(model.eval(), tmp_path / "m.onnx", exporter="jit")  # type: ignore[arg-type]


def test_output_name_and_dynamic_batch(tmp_path: Path) -> None:
    import onnx

    path = export_onnx(build_model("transformer", 6).eval(), tmp_path / "m.onnx", exporter="legacy")
    graph = onnx.load(str(path)).graph
    assert [i.name for i in graph.input] == ["x"]
    assert [o.name for o in graph.output] == ["proba"]
    assert graph.input[0].type.tensor_type.shape.dim[0].dim_param == "batch"
    assert graph.output[0].type.tensor_type.shape.dim[0].dim_param == "batch"
