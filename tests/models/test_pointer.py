"""Model behaviour of the entity pointer: what it must be invariant to, and what it must learn."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gazemimic.data.frames import label_yaw, window_features
from gazemimic.data.scenario import Scenario, load_scenario
from gazemimic.data.scene import feature_matrix, scene_state
from gazemimic.evaluation.baselines import heuristic_yaw
from gazemimic.models import build_model, trainable_params
from gazemimic.models.pointer import AHEAD, EntityPointer, PointerLayout, retarget_state
from tests.conftest import REPO

WINDOW = 30


def _scenario(name: str = "scenario2") -> Scenario:
    return load_scenario(REPO / "data" / "scenarios" / f"{name}.yaml")


def _edges(params, name: str = "scenario2") -> list[float]:
    return params.label_spec(_scenario(name)).edges


def _windows(sc: Scenario, stride: int = 1) -> np.ndarray:
    scene = feature_matrix(scene_state(sc))
    return window_features(scene, np.arange(WINDOW - 1, len(scene), stride), WINDOW).astype(np.float32)


def _with(sc: Scenario, **changes) -> Scenario:
    return Scenario.model_validate({**sc.model_dump(by_alias=True), **changes})


def _moved_object(sc: Scenario, entity: str, azimuth_deg: float) -> Scenario:
    ents = [e.model_copy(update={"azimuth_deg": azimuth_deg}) if e.id == entity else e for e in sc.entities]
    return _with(sc, entities=[e.model_dump(by_alias=True) for e in ents])


@pytest.fixture(scope="module")
def taught(params):
    """A pointer taught the stimulus heuristic's choice on every scenario-2 window (learnable from the cues)."""
    sc = _scenario()
    spec = params.label_spec(sc)
    state = scene_state(sc)
    steps = np.arange(WINDOW - 1, sc.n_steps, 2)
    target = label_yaw(heuristic_yaw(state, steps, window=WINDOW), spec).astype(np.int64)
    X = torch.from_numpy(_windows(sc, stride=2))
    y = torch.from_numpy(target)
    torch.manual_seed(0)
    net = EntityPointer(PointerLayout.from_scenario(sc, spec.edges))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(200):
        loss = torch.nn.functional.nll_loss(net(X), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()
    return net, sc, X, target


def test_layout_comes_from_the_scenario_file(params):
    sc = _scenario()
    layout = PointerLayout.from_scenario(sc, _edges(params))
    card = layout.to_dict()
    assert card["attention"] == [e.id for e in sc.entities] + [AHEAD]
    door = next(e for e in card["entities"] if e["id"] == "door")
    assert door["kind"] == "object" and door["azimuth_deg"] == 72.0 and door["modalities"] == ["sound", "visual"]
    assert next(e for e in card["entities"] if e["id"] == "w1")["azimuth_deg"] is None  # persons: their column
    assert PointerLayout.from_dict(card) == layout


def test_needs_the_layout_and_counts_its_parameters(params):
    from gazemimic.errors import GazemimicError

    with pytest.raises(GazemimicError, match="layout"):
        build_model("pointer", 7)
    net = build_model("pointer", 7, layout=PointerLayout.from_scenario(_scenario(), _edges(params)))
    # one scorer shared by all entities: only the per-entity residual grows with the number of entities
    other = build_model(
        "pointer", 6, layout=PointerLayout.from_scenario(_scenario("scenario1"), _edges(params, "scenario1"))
    )
    assert trainable_params(net) - trainable_params(other) == net.layout.n_entities - other.layout.n_entities
    assert trainable_params(net) < 10_000


def test_permuting_person_slots_with_their_columns_changes_nothing(params):
    sc = _scenario()
    layout = PointerLayout.from_scenario(sc, _edges(params))
    torch.manual_seed(1)
    net = EntityPointer(layout).eval()
    with torch.no_grad():
        net.entity_bias.copy_(torch.randn(layout.n_entities))  # identities matter: they must travel with the slots
    # swap persons w1 and m1: their entity entries and their four feature columns
    ents = list(sc.entities)
    i, j = [e.id for e in ents].index("w1"), [e.id for e in ents].index("m1")
    ents[i], ents[j] = ents[j], ents[i]
    feats = list(sc.features)
    cols = {e: [k for k, f in enumerate(feats) if f.entity == e] for e in ("w1", "m1")}
    perm = list(range(len(feats)))
    for a, b in zip(cols["w1"], cols["m1"]):
        perm[a], perm[b] = b, a
    swapped = _with(
        sc,
        entities=[e.model_dump(by_alias=True) for e in ents],
        features=[feats[k].model_dump(by_alias=True) for k in perm],
    )
    X = _windows(sc, stride=7)
    assert np.array_equal(_windows(swapped, stride=7), X[..., perm])  # the scene really is the permuted one
    other_layout = PointerLayout.from_scenario(swapped, _edges(params))
    other = EntityPointer(other_layout).eval()
    other.load_state_dict(retarget_state(net.state_dict(), layout, other_layout), strict=False)
    with torch.no_grad():
        p, att = net.proba_and_attention(torch.from_numpy(X))
        q, att2 = other.proba_and_attention(torch.from_numpy(X[..., perm]))
    np.testing.assert_allclose(q.numpy(), p.numpy(), atol=1e-6)
    order = [other_layout.entity_ids.index(e) for e in layout.entity_ids] + [layout.n_entities]
    np.testing.assert_allclose(att2.numpy()[:, order], att.numpy(), atol=1e-6)


def test_it_learns_the_learnable_rule(taught):
    net, _, X, target = taught
    with torch.no_grad():
        acc = float((net(X).argmax(1).numpy() == target).mean())
    assert acc > 0.8


def _door_opening(sc: Scenario) -> np.ndarray:
    """One window of an otherwise empty scene (nobody present, nothing on) where the door opens 0.5 s ago."""
    x = np.zeros((1, WINDOW, len(sc.features)), np.float32)
    x[0, -5:, sc.feature_names.index("door_open")] = 1.0
    return x


def _mean_yaw(proba: np.ndarray, edges) -> float:
    centres = (np.asarray(edges[:-1]) + np.asarray(edges[1:])) / 2
    return float(proba[0] @ centres)


def test_a_door_opening_in_an_empty_scene_turns_the_head_to_the_door(taught, params):
    net, sc, _, _ = taught
    edges = _edges(params)
    empty = np.zeros_like(_door_opening(sc))
    with torch.no_grad():
        p_door, att = (t.numpy() for t in net.proba_and_attention(torch.from_numpy(_door_opening(sc))))
        p_empty = net.proba_and_attention(torch.from_numpy(empty))[0].numpy()
    door = net.layout.entity_ids.index("door")
    assert att[0].argmax() == door
    assert _mean_yaw(p_door, edges) > _mean_yaw(p_empty, edges) + 30  # the door is at +72 deg
    assert p_door[0].argmax() >= 5  # one of the two classes right of +38 deg


def test_moving_an_object_in_the_scenario_moves_the_predicted_class(taught, params):
    net, sc, _, _ = taught
    edges = _edges(params)
    mirrored = _moved_object(sc, "door", -72.0)
    layout = PointerLayout.from_scenario(mirrored, edges)
    moved = EntityPointer(layout).eval()
    moved.load_state_dict(retarget_state(net.state_dict(), net.layout, layout), strict=False)
    x = torch.from_numpy(_door_opening(sc))
    with torch.no_grad():
        right = net.proba_and_attention(x)[0].numpy()
        left = moved.proba_and_attention(x)[0].numpy()
    assert _mean_yaw(left, edges) < -30 < 30 < _mean_yaw(right, edges)
    assert left[0].argmax() == len(edges) - 2 - right[0].argmax()  # symmetric edges: the mirrored class


def test_an_absent_person_gets_no_attention(taught):
    net, sc, X, _ = taught
    state = scene_state(sc)
    steps = np.arange(WINDOW - 1, sc.n_steps, 2)
    with torch.no_grad():
        att = net.attention(X).numpy()
    for e, ent in enumerate(sc.entities):
        if ent.kind == "person":
            absent = ~state.present[e, steps]
            assert absent.any()
            assert att[absent, e].max() < 1e-4


def test_the_memory_recalls_seen_windows_and_leaves_unseen_ones_alone(taught):
    net, sc, X, _ = taught
    net = EntityPointer(net.layout).eval()
    seen, unseen = X[:200:10], X[400:]
    rng = np.random.default_rng(0)
    q = torch.from_numpy(rng.dirichlet(np.ones(net.layout.n_classes), size=len(seen)).astype(np.float32))
    with torch.no_grad():
        before = net(unseen)
        net.build_memory(seen, q)
        got = net(seen).exp()
        after = net(unseen)
    # a stored window gives (nearly) the stored distribution, smoothing aside
    np.testing.assert_allclose(got.numpy(), 0.98 * q.numpy() + 0.02 / net.layout.n_classes, atol=0.02)
    # windows 40+ s away share no stored window: the pointer alone decides there
    assert torch.allclose(after, before, atol=1e-5)
    net.clear_memory()
    with torch.no_grad():
        assert torch.allclose(net(seen).exp(), net.proba_and_attention(seen)[0], atol=1e-5)
