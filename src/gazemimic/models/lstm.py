"""The paper's BiLSTM classifier, with Keras's parameter layout and initialisation.

The paper's model was built in Keras. Two Keras details matter for a faithful port:

* Keras's LSTM has one bias vector per gate, PyTorch's two (``bias_ih`` and ``bias_hh``, which are
  only ever summed). We keep ``bias_ih`` as the trainable bias and turn ``bias_hh`` into a zero
  *buffer*: it is no parameter at all, so no optimiser, weight decay or ``requires_grad_(True)``
  (Lightning's ``unfreeze``) can move it, and every parameter count (``sum(p.numel())``, Lightning's
  model summary) equals the paper's. A buffer is still in ``state_dict`` under the usual key, follows
  ``.to()``, and is an initialiser of the ONNX graph, so checkpoints and exports keep their shape.
* Keras initialises kernels glorot-uniform, recurrent kernels orthogonal and biases zero except the
  forget gate's (``unit_forget_bias=True``). Keras's gate order (i, f, c, o) is PyTorch's (i, f, g, o),
  so the forget-gate bias is the second quarter of ``bias_ih``.
"""

from __future__ import annotations

from typing import cast

import torch
from torch import nn


def keras_dense_init_(layer: nn.Linear) -> None:
    """Keras's Dense defaults: glorot-uniform kernel, zero bias (PyTorch's default is He-like)."""
    nn.init.xavier_uniform_(layer.weight)
    nn.init.zeros_(layer.bias)


def _drop_recurrent_bias(lstm: nn.LSTM) -> None:
    """Replace every ``bias_hh*`` parameter of `lstm` by a zero buffer of the same name.

    nn.LSTM reads its weights through ``_flat_weights`` (a list built from attribute names), so after
    swapping parameters for buffers that list must be rebuilt; ``_init_flat_weights`` is what
    nn.LSTM itself calls after ``.to()``. Both names are private to torch, so the swap is pinned by
    tests (the LSTM must compute with the buffer, across save/load, deepcopy, pickling and ``.to()``).
    """
    for name in list(lstm._flat_weights_names):
        if name.startswith("bias_hh"):
            old = lstm._parameters.pop(name)
            assert old is not None  # a flat-weight name is a parameter of the LSTM (torch's dict also allows None)
            lstm.register_buffer(name, torch.zeros_like(old.detach()))
    lstm._init_flat_weights()


def keras_lstm_init_(lstm: nn.LSTM) -> None:
    """Keras's LSTM initialisation: glorot kernels, orthogonal recurrent kernels, forget bias 1.

    ``xavier_uniform_`` on PyTorch's (4H, in) kernel uses the same fans as Keras's glorot on its
    (in, 4H) kernel, and ``orthogonal_`` on the whole (4H, H) recurrent kernel is the transpose of
    Keras's orthogonal (H, 4H) one (all four gates drawn jointly, as Keras does).
    """
    hidden = lstm.hidden_size
    with torch.no_grad():
        for name, param in lstm.named_parameters():
            if name.startswith("weight_ih"):
                nn.init.xavier_uniform_(param)
            elif name.startswith("weight_hh"):
                nn.init.orthogonal_(param)
            elif name.startswith("bias_ih"):
                param.zero_()
                param[hidden : 2 * hidden] = 1.0
        for name, buf in lstm.named_buffers():
            if name.startswith("bias_hh"):
                buf.zero_()


def keras_bidirectional_lstm(input_size: int, hidden_size: int) -> nn.LSTM:
    """A one-layer bidirectional LSTM (tanh, sigmoid gates) laid out and initialised like Keras's."""
    lstm = nn.LSTM(input_size, hidden_size, num_layers=1, batch_first=True, bidirectional=True)
    _drop_recurrent_bias(lstm)
    keras_lstm_init_(lstm)
    return lstm


class BiLSTMClassifier(nn.Module):
    """BiLSTM(32, sequences) -> BiLSTM(32, last) -> Dropout -> Dense 32 sigmoid -> Dense C (logits).

    Maps (batch, window, n_features) to (batch, n_classes) logits; softmax belongs to the caller.
    ``regularization_loss()`` is the penalty Keras adds for the second layer's regulariser and must
    be added to the training loss by the training step (Keras adds it, unscaled, to every batch loss).
    """

    def __init__(
        self,
        n_classes: int,
        *,
        n_features: int = 24,
        units: int = 32,
        dense_units: int = 32,
        dropout: float = 0.2,
        l1: float = 1e-5,
        l2: float = 1e-4,
    ) -> None:
        super().__init__()
        self.l1 = l1
        self.l2 = l2
        self.lstm1 = keras_bidirectional_lstm(n_features, units)
        self.lstm2 = keras_bidirectional_lstm(2 * units, units)
        self.dropout = nn.Dropout(dropout)
        self.dense = nn.Linear(2 * units, dense_units)
        self.head = nn.Linear(dense_units, n_classes)
        keras_dense_init_(self.dense)
        keras_dense_init_(self.head)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        seq, _ = self.lstm1(x)
        _, (h_n, _) = self.lstm2(seq)
        # h_n[0]: forward state after the last step; h_n[1]: backward state after the whole reversed
        # sequence (i.e. at t = 0). Keras's Bidirectional(return_sequences=False) concatenates these.
        last = torch.cat((h_n[0], h_n[1]), dim=-1)
        hidden = torch.sigmoid(self.dense(self.dropout(last)))  # Flatten is a no-op on (B, 64)
        return self.head(hidden)

    def regularized_weights(self) -> list[torch.Tensor]:
        """The tensors Keras's ``kernel_regularizer`` covers: the second layer's input kernels.

        Keras keeps ``kernel_regularizer`` (input kernel) apart from ``recurrent_regularizer`` and
        ``bias_regularizer``; the paper names only "L1 & L2 regularizers", which we read as the
        kernel regulariser, so the recurrent kernels and biases are not penalised.
        """
        # nn.LSTM sets its weights by name: nn.Module's __getattr__ types them as Tensor | Module
        return [cast(torch.Tensor, self.lstm2.weight_ih_l0), cast(torch.Tensor, self.lstm2.weight_ih_l0_reverse)]

    def regularization_loss(self) -> torch.Tensor:
        """Keras L1L2: ``l1 * sum|W| + l2 * sum W**2`` over :meth:`regularized_weights` (no 1/2)."""
        weights = self.regularized_weights()
        l1 = sum(w.abs().sum() for w in weights)
        l2 = sum(w.square().sum() for w in weights)
        # a Tensor: `weights` is never empty, so neither sum is its start value 0
        return cast(torch.Tensor, self.l1 * l1 + self.l2 * l2)
