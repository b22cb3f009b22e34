"""Shapes, determinism and the Keras details of the two classifiers."""

from __future__ import annotations

import copy
import io
import math
from typing import Any

import pytest
import torch
from torch import nn

from gazemimic.errors import GazemimicError
from gazemimic.models import MODEL_NAMES, BiLSTMClassifier, ModelName, TransformerClassifier, build_model
from tests.conftest import REPO

WINDOW, FEATURES = 30, 24

# small models on 2 shared cores: one thread is faster and keeps the numbers stable
pytestmark = pytest.mark.usefixtures("torch_one_thread")


def _x(batch: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(batch, WINDOW, FEATURES, generator=torch.Generator().manual_seed(seed))


def _layout(n_classes: int):
    """The pointer's layout: scenario 1 has 6 classes, scenario 2 has 7 (the repository's class edges)."""
    from gazemimic.config import load_params
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import PointerLayout

    name = {6: "scenario1", 7: "scenario2"}[n_classes]
    sc = load_scenario(REPO / "data" / "scenarios" / f"{name}.yaml")
    return PointerLayout.from_scenario(sc, load_params(REPO / "params.yaml").label_spec(sc).edges)


# Any: the tests probe the named model's own parts, which build_model's nn.Module does not declare
def _seeded(name: ModelName, n_classes: int = 6, seed: int = 0) -> Any:
    torch.manual_seed(seed)
    return build_model(name, n_classes, layout=_layout(n_classes) if name == "pointer" else None)


def _bias_hh(model: BiLSTMClassifier) -> dict[str, torch.Tensor]:
    return {k: v for k, v in model.named_buffers() if "bias_hh" in k}


# --- registry, shapes, determinism ---------------------------------------------------------------


def test_build_model_classes_and_errors() -> None:
    assert isinstance(build_model("lstm", 6), BiLSTMClassifier)
    assert isinstance(build_model("transformer", 7), TransformerClassifier)
    with pytest.raises(GazemimicError, match="unknown model"):
        build_model("gru", 6)  # type: ignore[arg-type]
    with pytest.raises(GazemimicError, match="at least 2"):
        build_model("lstm", 1)


@pytest.mark.parametrize("name", MODEL_NAMES)
@pytest.mark.parametrize("n_classes", [6, 7])
@pytest.mark.parametrize("train", [True, False])
def test_output_shape(name: ModelName, n_classes: int, train: bool) -> None:
    model = _seeded(name, n_classes).train(train)
    for batch in (1, 5):
        out = model(_x(batch))
        assert out.shape == (batch, n_classes)
        assert out.dtype == torch.float32
        assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_seeded_build_and_eval_are_deterministic(name: ModelName) -> None:
    a, b = _seeded(name).eval(), _seeded(name).eval()
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    x = _x(4)
    with torch.no_grad():
        assert torch.equal(a(x), a(x))
        assert torch.equal(a(x), b(x))
    first = next(k for k, v in a.named_parameters() if v.dim() > 1)  # a randomly initialised weight matrix
    assert not torch.equal(_seeded(name, seed=1).state_dict()[first], a.state_dict()[first])


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_train_mode_is_reproducible_under_a_seed(name: ModelName) -> None:
    model = _seeded(name).train()
    x = _x(4)
    torch.manual_seed(3)
    first = model(x)
    torch.manual_seed(3)
    assert torch.equal(first, model(x))


def test_lstm_dropout_is_active_only_in_training() -> None:
    model = _seeded("lstm").train()
    x = _x(8)
    torch.manual_seed(1)
    first = model(x)
    assert not torch.equal(first, model(x))  # a different dropout mask
    model.eval()
    assert torch.equal(model(x), model(x))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_permuting_the_batch_permutes_the_output(name: ModelName) -> None:
    model = _seeded(name).eval()
    x = _x(6)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    with torch.no_grad():
        torch.testing.assert_close(model(x[perm]), model(x)[perm], rtol=0, atol=1e-6)


# --- LSTM: one bias, Keras init, Keras's last-step output ----------------------------------------


def test_lstm_recurrent_bias_is_a_zero_buffer() -> None:
    model = _seeded("lstm")
    buffers = _bias_hh(model)
    assert sorted(buffers) == [
        "lstm1.bias_hh_l0",
        "lstm1.bias_hh_l0_reverse",
        "lstm2.bias_hh_l0",
        "lstm2.bias_hh_l0_reverse",
    ]
    assert all(torch.count_nonzero(b) == 0 for b in buffers.values())
    assert not any("bias_hh" in name for name, _ in model.named_parameters())
    assert set(buffers) <= set(model.state_dict())


def test_lstm_reads_the_buffer() -> None:
    """Guards the swap of parameter for buffer: nn.LSTM must compute with the buffer we registered."""
    model = _seeded("lstm").eval()
    x = _x(3)
    with torch.no_grad():
        before = model(x)
        model.lstm1.bias_hh_l0.fill_(0.5)
        assert not torch.equal(before, model(x))


def test_lstm_bias_hh_stays_zero_after_optimiser_steps() -> None:
    model = _seeded("lstm").train()
    model.requires_grad_(True)  # e.g. Lightning's unfreeze(): cannot revive a buffer
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2, weight_decay=0.1)
    x, y = _x(8), torch.arange(8) % 6
    before = {k: v.clone() for k, v in model.state_dict().items()}
    for _ in range(2):
        opt.zero_grad()
        loss = nn.functional.cross_entropy(model(x), y) + model.regularization_loss()
        loss.backward()
        opt.step()
    after = model.state_dict()
    assert not torch.equal(after["lstm2.bias_ih_l0"], before["lstm2.bias_ih_l0"])  # it did train
    assert all(torch.count_nonzero(b) == 0 for b in _bias_hh(model).values())


def test_lstm_state_survives_save_load_copy_and_dtype() -> None:
    model = _seeded("lstm", seed=0).eval()
    buf = io.BytesIO()
    torch.save(model.state_dict(), buf)
    buf.seek(0)
    fresh = _seeded("lstm", seed=1).eval()
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    x = _x(3)
    with torch.no_grad():
        want = model(x)
        assert torch.equal(fresh(x), want)
        assert torch.equal(copy.deepcopy(model)(x), want)
        whole = io.BytesIO()
        torch.save(model, whole)  # what mlflow.pytorch.log_model does
        whole.seek(0)
        assert torch.equal(torch.load(whole, weights_only=False)(x), want)
        double = copy.deepcopy(model).double()
        assert double.lstm1.bias_hh_l0.dtype == torch.float64
        torch.testing.assert_close(double(x.double()).float(), want, rtol=0, atol=1e-5)
    assert all(torch.count_nonzero(b) == 0 for b in _bias_hh(fresh).values())


def test_lstm_keras_initialisation() -> None:
    model = _seeded("lstm")
    hidden = 32
    for lstm, n_in in ((model.lstm1, 24), (model.lstm2, 64)):
        for sfx in ("", "_reverse"):
            bias = getattr(lstm, f"bias_ih_l0{sfx}")
            expected = torch.zeros(4 * hidden)
            expected[hidden : 2 * hidden] = 1.0  # gate order i, f, g, o: forget gate second
            assert torch.equal(bias.detach(), expected)
            w_hh = getattr(lstm, f"weight_hh_l0{sfx}").detach()
            torch.testing.assert_close(w_hh.T @ w_hh, torch.eye(hidden), rtol=0, atol=1e-5)
            w_ih = getattr(lstm, f"weight_ih_l0{sfx}").detach()
            assert w_ih.abs().max() <= math.sqrt(6 / (n_in + 4 * hidden))
    assert torch.count_nonzero(model.dense.bias) == 0 and torch.count_nonzero(model.head.bias) == 0


def _reference_lstm(x: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Keras's LSTM step with its single bias; returns the hidden state after every step."""
    hidden = w_hh.shape[1]
    h = c = torch.zeros(x.shape[0], hidden, dtype=x.dtype)
    states = []
    for t in range(x.shape[1]):
        i, f, g, o = (x[:, t] @ w_ih.T + h @ w_hh.T + b).chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        states.append(h)
    return torch.stack(states, dim=1)


def test_lstm_matches_a_keras_reference() -> None:
    """Bidirectional sequences from layer 1, then [forward last state, backward state at t = 0]."""
    model = _seeded("lstm").eval()
    x = _x(2).double()
    model = copy.deepcopy(model).double()

    def bidir(lstm: Any, seq: torch.Tensor) -> torch.Tensor:  # an nn.LSTM: its weights are set by name
        fwd = _reference_lstm(seq, lstm.weight_ih_l0, lstm.weight_hh_l0, lstm.bias_ih_l0)
        bwd = _reference_lstm(
            seq.flip(1), lstm.weight_ih_l0_reverse, lstm.weight_hh_l0_reverse, lstm.bias_ih_l0_reverse
        ).flip(1)
        return torch.cat((fwd, bwd), dim=-1)

    with torch.no_grad():
        seq = bidir(model.lstm1, x)
        out2 = bidir(model.lstm2, seq)
        last = torch.cat((out2[:, -1, :32], out2[:, 0, 32:]), dim=-1)
        want = model.head(torch.sigmoid(model.dense(last)))
        torch.testing.assert_close(model(x), want, rtol=0, atol=1e-10)


def test_regularization_loss_is_keras_l1l2_on_the_second_input_kernels() -> None:
    model = _seeded("lstm")
    loss = model.regularization_loss()
    kernels = (model.lstm2.weight_ih_l0, model.lstm2.weight_ih_l0_reverse)
    want = sum(1e-5 * k.abs().sum() + 1e-4 * k.square().sum() for k in kernels)
    assert loss.ndim == 0 and loss.item() > 0
    torch.testing.assert_close(loss, want)
    loss.backward()
    assert all(k.grad is not None and torch.count_nonzero(k.grad) > 0 for k in kernels)
    assert model.lstm2.weight_hh_l0.grad is None  # recurrent kernels are not regularised
    assert model.lstm1.weight_ih_l0.grad is None  # nor is the first layer


# --- Transformer ---------------------------------------------------------------------------------


def test_attention_matches_scaled_dot_product_attention() -> None:
    block = _seeded("transformer").blocks[0]
    att = block.attention
    x = _x(3)
    with torch.no_grad():
        q, k, v = (p(x).unflatten(-1, (4, 24)).transpose(1, 2) for p in (att.query, att.key, att.value))
        ctx = nn.functional.scaled_dot_product_attention(q, k, v).transpose(1, 2).flatten(-2)
        torch.testing.assert_close(att(x), att.output(ctx), rtol=0, atol=1e-6)


def test_transformer_layout() -> None:
    model = _seeded("transformer")
    assert len(model.blocks) == 2
    for block in model.blocks:
        assert block.position.shape == (WINDOW, FEATURES)
        assert block.position.abs().max() <= 0.05  # Keras Embedding's uniform(-0.05, 0.05)
        assert (block.attention.query.in_features, block.attention.query.out_features) == (24, 96)
        assert (block.attention.output.in_features, block.attention.output.out_features) == (96, 24)
        assert block.norm1.eps == block.norm2.eps == 1e-6
        assert block.ff_in.out_features == 1024
