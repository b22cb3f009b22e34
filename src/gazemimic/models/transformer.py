"""The paper's Transformer classifier: two post-norm encoder blocks, global max-pool, Dense C.

Ported from Keras, so the attention is Keras's ``MultiHeadAttention(num_heads=4, key_dim=24)``: each
head projects the 24 features to its own 24-wide query/key/value (4 x 24 = 96 > 24), which
``torch.nn.MultiheadAttention`` cannot express (it splits ``embed_dim`` across heads). It is written
out with matmul/softmax, which both ONNX exporters translate op for op.

Initialisation follows Keras too: glorot-uniform kernels with Keras's fans (Keras computes the fans of
the 3-D attention kernels as if they were convolution kernels), zero biases, ``uniform(-0.05, 0.05)``
positional embeddings (Keras's Embedding default) and LayerNorm eps 1e-6 (the Keras examples' value;
Keras's own default is 1e-3, PyTorch's 1e-5).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gazemimic.models.lstm import keras_dense_init_

LAYER_NORM_EPS = 1e-6


def _glorot_uniform_(tensor: torch.Tensor, fan_in: int, fan_out: int) -> None:
    """Keras's glorot_uniform with explicit fans, for kernels whose Keras shape differs from ours."""
    limit = math.sqrt(6.0 / (fan_in + fan_out))
    with torch.no_grad():
        tensor.uniform_(-limit, limit)


class KerasMultiHeadSelfAttention(nn.Module):
    """Self-attention with a free per-head key size, like Keras's MultiHeadAttention.

    q/k/v: ``d_model -> heads * key_dim`` with bias; output: ``heads * key_dim -> d_model`` with bias.
    """

    def __init__(self, d_model: int, num_heads: int, key_dim: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.key_dim = key_dim
        inner = num_heads * key_dim
        self.query = nn.Linear(d_model, inner)
        self.key = nn.Linear(d_model, inner)
        self.value = nn.Linear(d_model, inner)
        self.output = nn.Linear(inner, d_model)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Keras's fans: q/k/v kernels are (d_model, heads, key_dim), the output (heads, key_dim, d_model)."""
        d_model = self.query.in_features
        for proj in (self.query, self.key, self.value):
            _glorot_uniform_(proj.weight, fan_in=self.num_heads * d_model, fan_out=self.key_dim * d_model)
            nn.init.zeros_(proj.bias)
        _glorot_uniform_(self.output.weight, fan_in=self.key_dim * self.num_heads, fan_out=d_model * self.num_heads)
        nn.init.zeros_(self.output.bias)

    def _split_heads(self, x: torch.Tensor) -> torch.Tensor:
        # (B, T, heads * key_dim) -> (B, heads, T, key_dim); unflatten keeps the batch axis symbolic.
        return x.unflatten(-1, (self.num_heads, self.key_dim)).transpose(1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = self._split_heads(self.query(x)) * (1.0 / math.sqrt(self.key_dim))
        k = self._split_heads(self.key(x))
        v = self._split_heads(self.value(x))
        weights = torch.softmax(q @ k.transpose(-2, -1), dim=-1)  # (B, heads, T, T)
        context = (weights @ v).transpose(1, 2).flatten(-2)  # (B, T, heads * key_dim)
        return self.output(context)


class EncoderBlock(nn.Module):
    """Positional embedding + attention + residual + LayerNorm, then SiLU FFN + residual + LayerNorm."""

    def __init__(self, window: int, d_model: int, *, num_heads: int, key_dim: int, ff_units: int) -> None:
        super().__init__()
        self.position = nn.Parameter(torch.empty(window, d_model))
        self.attention = KerasMultiHeadSelfAttention(d_model, num_heads, key_dim)
        self.norm1 = nn.LayerNorm(d_model, eps=LAYER_NORM_EPS)
        self.ff_in = nn.Linear(d_model, ff_units)
        self.ff_out = nn.Linear(ff_units, d_model)
        self.norm2 = nn.LayerNorm(d_model, eps=LAYER_NORM_EPS)
        nn.init.uniform_(self.position, -0.05, 0.05)
        keras_dense_init_(self.ff_in)
        keras_dense_init_(self.ff_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.position  # (T, D) broadcasts over the batch; T must equal the window
        x = self.norm1(x + self.attention(x))
        return self.norm2(x + self.ff_out(nn.functional.silu(self.ff_in(x))))


class TransformerClassifier(nn.Module):
    """Two encoder blocks -> global max-pool over time -> Dense C (logits; softmax is the caller's)."""

    def __init__(
        self,
        n_classes: int,
        *,
        n_features: int = 24,
        window: int = 30,
        num_blocks: int = 2,
        num_heads: int = 4,
        key_dim: int = 24,
        ff_units: int = 1024,
    ) -> None:
        super().__init__()
        self.blocks = nn.Sequential(
            *(
                EncoderBlock(window, n_features, num_heads=num_heads, key_dim=key_dim, ff_units=ff_units)
                for _ in range(num_blocks)
            )
        )
        self.head = nn.Linear(n_features, n_classes)
        keras_dense_init_(self.head)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.blocks(x).amax(dim=1))
