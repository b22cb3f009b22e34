"""The paper's two classifiers and the entity pointer, built by name.

All map a (batch, window, n_features) float32 window to (batch, n_classes) logits; the softmax is
applied at the edge (training loss, ONNX export), never inside the module. The pointer's "logits" are
log-probabilities (softmax leaves them as they are) and it needs the scenario's layout.
"""

from __future__ import annotations

from typing import Literal, get_args

from torch import nn

from gazemimic.errors import GazemimicError
from gazemimic.models.lstm import BiLSTMClassifier
from gazemimic.models.pointer import EntityPointer, PointerLayout
from gazemimic.models.transformer import TransformerClassifier

ModelName = Literal["lstm", "transformer", "pointer"]
# the models that read the scenario's layout (and so train on raw, unscaled features)
LAYOUT_MODELS = ("pointer",)
MODEL_NAMES: tuple[ModelName, ...] = get_args(ModelName)

__all__ = [
    "MODEL_NAMES",
    "BiLSTMClassifier",
    "EntityPointer",
    "LAYOUT_MODELS",
    "PointerLayout",
    "ModelName",
    "TransformerClassifier",
    "build_model",
    "trainable_params",
]


def build_model(
    name: ModelName,
    n_classes: int,
    *,
    n_features: int = 24,
    window: int = 30,
    layout: PointerLayout | dict | None = None,
    hidden: int = 16,
) -> nn.Module:
    """A freshly initialised model; seed with ``torch.manual_seed`` first for a reproducible one.

    `window` only shapes the Transformer (its positional embeddings) and the pointer (its recency
    decays); the LSTM takes any length. `layout` (the pointer only) is the scenario's entity layout,
    `hidden` the width of the pointer's scorer.
    """
    if n_classes < 2:
        raise GazemimicError(f"a classifier needs at least 2 classes, got n_classes={n_classes}")
    if name == "pointer":
        if layout is None:
            raise GazemimicError("the pointer model needs the scenario's layout (give --scenario)")
        if isinstance(layout, dict):
            layout = PointerLayout.from_dict(layout)
        if layout.n_classes != n_classes:
            raise GazemimicError(f"the layout has {layout.n_classes} classes, the model {n_classes}")
        return EntityPointer(layout, n_features=n_features, window=window, hidden=hidden)
    if name == "lstm":
        return BiLSTMClassifier(n_classes, n_features=n_features)
    if name == "transformer":
        return TransformerClassifier(n_classes, n_features=n_features, window=window)
    raise GazemimicError(f"unknown model {name!r}; expected one of {', '.join(MODEL_NAMES)}")


def trainable_params(module: nn.Module) -> int:
    """The number of trainable scalars, the figure the paper reports (Keras's "Trainable params")."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
