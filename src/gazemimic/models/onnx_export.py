"""Export a window classifier to ONNX with a dynamic batch axis (checked against torch by the export
stage's `gazemimic.export.onnx_model.parity`).

Generic on purpose: the export stage wraps the logits model with its softmax and passes that in.
Two exporters are offered because they fail differently: the legacy TorchScript exporter turns
nn.LSTM into one ONNX ``LSTM`` op, while the dynamo exporter (``torch.export`` + onnxscript) is
PyTorch's supported path going forward. See tests/models/test_onnx_export.py for which one each model
passes with.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import torch
from torch import nn

Exporter = Literal["dynamo", "legacy"]

INPUT_NAME = "x"
# Per-exporter default opsets: 17 is the legacy exporter's well-trodden target; the dynamo exporter
# implements nothing below 18 and would otherwise build 18 and down-convert. onnxruntime 1.31 runs both.
DEFAULT_OPSET: dict[str, int] = {"legacy": 17, "dynamo": 18}


def export_onnx(
    model: nn.Module,
    path: str | Path,
    *,
    exporter: Exporter,
    output_name: str = "proba",
    extra_outputs: tuple[str, ...] = (),
    window: int = 30,
    n_features: int = 24,
    opset_version: int | None = None,
) -> Path:
    """Write `model` (eval mode, x (B, window, n_features) -> (B, C)) to `path` with batch dynamic.

    A model that returns a tuple names its further outputs in `extra_outputs` (batch-first too).

    `opset_version` defaults per exporter (see ``DEFAULT_OPSET``). A model in training mode is
    refused rather than switched: the caller owns the module's state, and an export with dropout
    active would be silently wrong.
    """
    if model.training:
        raise ValueError("export_onnx needs a model in eval mode; call model.eval() first")
    if exporter not in DEFAULT_OPSET:
        raise ValueError(f"unknown exporter {exporter!r}; expected 'dynamo' or 'legacy'")
    opset = DEFAULT_OPSET[exporter] if opset_version is None else opset_version
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Batch 2, not 1: torch.export specialises a dimension whose example size is 0 or 1.
    example = torch.zeros(2, window, n_features)
    outputs = [output_name, *extra_outputs]
    with torch.no_grad():
        if exporter == "legacy":
            torch.onnx.export(
                model,
                (example,),
                str(path),
                dynamo=False,
                opset_version=opset,
                input_names=[INPUT_NAME],
                output_names=outputs,
                dynamic_axes={INPUT_NAME: {0: "batch"}, **{name: {0: "batch"} for name in outputs}},
            )
        else:
            program = torch.onnx.export(
                model,
                (example,),
                dynamo=True,
                verbose=False,
                opset_version=opset,
                input_names=[INPUT_NAME],
                output_names=outputs,
                dynamic_shapes={INPUT_NAME: {0: torch.export.Dim("batch")}},
            )
            assert program is not None  # a dynamo export without `f` returns its program
            program.save(str(path))
    return path
