"""The pointer's deployable graph computes what the training form computes, in any room, with and without
its memory, with a scaler, and through onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gazemimic.data.frames import window_features
from gazemimic.data.scenario import load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.export.onnx_model import ATTENTION_NAME, OUTPUT_NAME, ProbaModel, export_proba_model
from gazemimic.export.pointer_graph import PointerGraph
from gazemimic.models.checkpoint import Scaler
from gazemimic.models.pointer import EntityPointer, PointerLayout
from gazemimic.runtime.onnx_session import open_session
from tests.conftest import REPO

ROOMS = {
    "scenario2": REPO / "data" / "scenarios" / "scenario2.yaml",
    "kitchen": REPO / "data" / "scenarios" / "kitchen.yaml",
    "smallroom": REPO / "tests" / "fixtures" / "rooms" / "smallroom.yaml",  # 1 person, 2 objects, 6 columns
}


def _pointer(room: str, params, *, memory: bool, seed: int = 0, only: tuple[str, ...] = ()):
    """(a pointer with weights that make every piece matter, the room's scene windows). `only`: perturb
    just the parameters named so, leaving the head gain, spread and lags at their starting values."""
    sc = load_scenario(ROOMS[room])
    layout = PointerLayout.from_scenario(sc, params.label_spec(sc).edges)
    torch.manual_seed(seed)
    net = EntityPointer(layout, n_features=len(layout.columns)).eval()
    with torch.no_grad():
        for name, p in net.named_parameters():
            if not only or name.startswith(only):
                p.add_(torch.randn_like(p) * 0.5)
    scene = feature_matrix(scene_state(sc))
    X = torch.from_numpy(window_features(scene, np.arange(29, len(scene)), 30).astype(np.float32))
    if memory:  # what people did: a function of the moment, as a study's distributions are
        mix = torch.randn(X.shape[-1], layout.n_classes, generator=torch.Generator().manual_seed(seed))
        net.build_memory(X, torch.softmax(3.0 * X.mean(dim=1) @ mix, dim=-1))
    return net, X


def _inputs(X: torch.Tensor, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "seen": X[::3],  # the stored windows themselves: the memory decides
        "near": X[::7] + 0.05 * torch.randn(X[::7].shape, generator=g),
        "random": torch.randn(200, *X.shape[1:], generator=g),  # anything, beyond the 0/1 cues' range
    }


@pytest.mark.parametrize("room", sorted(ROOMS))
@pytest.mark.parametrize("memory", [True, False])
def test_the_graph_is_the_training_form(room, memory, params):
    net, X = _pointer(room, params, memory=memory)
    F = X.shape[-1]
    scaler = Scaler.identity(F)
    want, graph = ProbaModel(net, scaler.mean, scaler.std).eval(), PointerGraph(net, scaler.mean, scaler.std).eval()
    with torch.no_grad():
        for name, x in _inputs(X).items():
            (p0, a0), (p1, a1) = want(x), graph(x)
            np.testing.assert_allclose(p1.numpy(), p0.numpy(), atol=1e-5, err_msg=f"{room} {name}")
            np.testing.assert_allclose(a1.numpy(), a0.numpy(), atol=1e-5, err_msg=f"{room} {name}")
            assert torch.equal(p1.argmax(1), p0.argmax(1)) or name == "random"


def test_an_absent_person_is_masked_as_in_training(params):
    """The mask is 1e4 wide: a present cue of exactly 1 must give exactly no mask, as 1 - 1 = 0 does."""
    net, X = _pointer("scenario2", params, memory=False, seed=3)
    scaler = Scaler.identity(X.shape[-1])
    graph = PointerGraph(net, scaler.mean, scaler.std).eval()
    present = [j for j, (_, kind) in enumerate(net.layout.columns) if kind == "present"]
    x = X[::5].clone()
    x[:, :, present[0]] = 0.0  # this person leaves
    x[:, :, present[1:]] = 1.0  # the others are there
    with torch.no_grad():
        _, att = graph(x)
        _, want = ProbaModel(net, scaler.mean, scaler.std).eval()(x)
    gone = net.layout.columns[present[0]][0]
    assert att[:, gone].max() < 1e-4
    np.testing.assert_allclose(att.numpy(), want.numpy(), atol=1e-6)


def test_a_scaler_is_applied_as_the_training_form_applies_it(params):
    net, X = _pointer("scenario2", params, memory=True, seed=1)
    rng = np.random.default_rng(1)
    mean = rng.uniform(-0.5, 0.5, X.shape[-1]).astype(np.float32)
    std = rng.uniform(0.5, 2.0, X.shape[-1]).astype(np.float32)
    raw = X * torch.from_numpy(std) + torch.from_numpy(mean)  # what the scaler turns back into X
    with torch.no_grad():
        (p0, a0), (p1, a1) = ProbaModel(net, mean, std).eval()(raw), PointerGraph(net, mean, std).eval()(raw)
    np.testing.assert_allclose(p1.numpy(), p0.numpy(), atol=1e-5)
    np.testing.assert_allclose(a1.numpy(), a0.numpy(), atol=1e-5)


@pytest.mark.parametrize("room", ["scenario2", "smallroom"])
def test_onnxruntime_runs_the_graph_at_any_batch(room, params, tmp_path):
    # A spread far narrower than training gives makes a far class's probability ~1e-7, where onnxruntime's
    # erf and torch's part, and the memory can lift such a class a thousandfold: scorer weights only here.
    net, X = _pointer(room, params, memory=True, seed=2, only=("scorer.", "ahead.", "entity_bias"))
    scaler = Scaler.identity(X.shape[-1])
    path = export_proba_model(net, scaler, tmp_path / "p.onnx", exporter="legacy", window=30, n_features=X.shape[-1])
    sess = open_session(path, batch=True)
    want_p, want_a = ProbaModel(net, scaler.mean, scaler.std).eval()(X)
    for batch in (1, 7, len(X)):
        got = [sess.run([OUTPUT_NAME, ATTENTION_NAME], {"x": X[i : i + batch].numpy()}) for i in range(0, 21, batch)]
        p = np.concatenate([g[0] for g in got])[:21]
        a = np.concatenate([g[1] for g in got])[:21]
        np.testing.assert_allclose(p, want_p.detach().numpy()[:21], atol=1e-5)
        np.testing.assert_allclose(a, want_a.detach().numpy()[:21], atol=1e-5)
