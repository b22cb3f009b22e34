"""`gazemimic retarget`: a trained pointer laid out on another room's scenario file, without retraining.

The pointer holds no room in its weights: its scorer reads cue channels every scenario shares, and
the room (which column is which cue of which entity, where each object is, the class edges) is a
constant of the model built from the scenario file. Re-targeting keeps the scorer, the "ahead"
option, the head gain and spread, and carries the per-entity residual over by entity id (zero for an
entity the training study did not have), then exports with the same parity check as `export`. The
card says which study trained it (`trained_on`) and which room it is laid out for (`targeted_to`).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gazemimic.config import Params
from gazemimic.errors import GazemimicError

if TYPE_CHECKING:  # importing gazemimic.models imports torch
    from gazemimic.models.checkpoint import Checkpoint

log = logging.getLogger("gazemimic.retarget")


def retarget_network(net, ckpt: Checkpoint, sc, edges: list[float]) -> tuple[Any, Checkpoint]:
    """(network laid out on scenario `sc` with class `edges`, its checkpoint)."""
    from gazemimic.models import LAYOUT_MODELS, PointerLayout, build_model
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.models.pointer import retarget_state

    if ckpt.model not in LAYOUT_MODELS or ckpt.layout is None:
        raise GazemimicError(
            f"retarget needs a pointer checkpoint; this one is a {ckpt.model} (the paper's networks "
            "read anonymous columns and cannot be re-targeted)"
        )
    source = PointerLayout.from_dict(ckpt.layout)
    target = PointerLayout.from_scenario(sc, edges)
    new = build_model(
        "pointer", target.n_classes, n_features=len(sc.features), window=ckpt.window, layout=target, hidden=ckpt.hidden
    )
    missing, unexpected = new.load_state_dict(retarget_state(net.state_dict(), source, target), strict=False)
    learned = {n for n, _ in new.named_parameters()}
    if unexpected or learned & set(missing):
        raise GazemimicError(
            f"retarget: parameters that do not carry over: missing {sorted(learned & set(missing))}, "
            f"unexpected {sorted(unexpected)}"
        )
    new.eval()
    centres = [(a + b) / 2 for a, b in zip(edges, edges[1:])]
    out = dataclasses.replace(
        ckpt,
        scenario=sc.name,
        trained_on=ckpt.training_rooms,
        n_classes=target.n_classes,
        state_dict=new.state_dict(),
        feature_names=list(sc.feature_names),
        # the pointer reads raw cues (an identity scaler) and the room has its own column count
        scaler=Scaler.identity(len(sc.features)),
        step_s=float(sc.step_s),
        class_edges_deg=[float(e) for e in edges],
        class_centres_deg=centres,
        layout=target.to_dict(),
    )
    return new, out


def run_retarget(
    checkpoint: Path, scenario_path: Path, out_dir: Path, params: Params, *, exporter: str | None = None
) -> dict:
    from gazemimic.data.scenario import load_scenario
    from gazemimic.export.stage import export_network
    from gazemimic.models.checkpoint import Checkpoint

    ckpt = Checkpoint.load(Path(checkpoint))
    net = ckpt.network()
    sc = load_scenario(scenario_path)
    edges = params.label_spec(sc).edges
    new, new_ckpt = retarget_network(net, ckpt, sc, edges)
    result = export_network(
        new, new_ckpt, sc, Path(out_dir), exporter=exporter, source=f"{checkpoint} -> {scenario_path}"
    )
    log.info("%s (trained on %s) re-targeted to %s -> %s", checkpoint, new_ckpt.trained_on, sc.name, result["onnx"])
    return {**result, "trained_on": new_ckpt.trained_on, "targeted_to": sc.name}
