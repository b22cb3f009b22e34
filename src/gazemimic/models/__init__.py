"""The paper's two classifiers, built by name.

Both map a (batch, window, n_features) float32 window to (batch, n_classes) logits; the softmax is
applied at the edge (training loss, ONNX export), never inside the module.
"""

from __future__ import annotations

from typing import Literal, get_args

from torch import nn

from gazemimic.errors import GazemimicError
from gazemimic.models.lstm import BiLSTMClassifier
from gazemimic.models.transformer import TransformerClassifier

ModelName = Literal["lstm", "transformer"]
MODEL_NAMES: tuple[ModelName, ...] = get_args(ModelName)

__all__ = [
    "MODEL_NAMES",
    "BiLSTMClassifier",
    "ModelName",
    "TransformerClassifier",
    "build_model",
    "trainable_params",
]


def build_model(name: ModelName, n_classes: int, *, n_features: int = 24, window: int = 30) -> nn.Module:
    """A freshly initialised model; seed with ``torch.manual_seed`` first for a reproducible one.

    `window` only shapes the Transformer (its positional embeddings); the LSTM takes any length.
    """
    if n_classes < 2:
        raise GazemimicError(f"a classifier needs at least 2 classes, got n_classes={n_classes}")
    if name == "lstm":
        return BiLSTMClassifier(n_classes, n_features=n_features)
    if name == "transformer":
        return TransformerClassifier(n_classes, n_features=n_features, window=window)
    raise GazemimicError(f"unknown model {name!r}; expected one of {', '.join(MODEL_NAMES)}")


def trainable_params(module: nn.Module) -> int:
    """The number of trainable scalars, the figure the paper reports (Keras's "Trainable params")."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
