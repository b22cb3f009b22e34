"""A small deterministic test model: hand-written weights, no training.

It reads the last step of the window only: each scenario entity gets a salience from its active
features (a talking person, a pointing or waving person, a door opening, a phone ringing ...), a
pseudo-entity "ahead" gets a little, and the model puts (nearly) all probability on the class whose
bin holds the azimuth of the most salient entity (persons: their azimuth feature x 90 deg; objects:
their place in the scenario). Exported with the project's own `export_onnx` (legacy exporter) and
carded with `ModelCard` and sealed (`card.seal`), exactly as a trained model would be, so the runtime's checks
apply to it unchanged. Used by the runtime tests and, when no trained model exists, by the benchmark.

    python tests/runtime/salience_model.py OUT_DIR   # writes OUT_DIR/model.onnx and OUT_DIR/model.json
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

if TYPE_CHECKING:  # importing gazemimic.models imports torch
    from gazemimic.models.onnx_export import Exporter

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "data" / "scenarios" / "scenario2.yaml"
# scenario2.yaml class_edges_deg (copied, so that the test model does not depend on the file)
EDGES_SCENARIO2 = [-90.0, -64.0, -38.0, -13.0, 13.0, 38.0, 64.0, 90.0]

PERSON_WEIGHTS = {"talking": 3.0, "action": 2.0, "pointed_at": 1.5}  # action: code / 6, so pointing 2.0
STIMULUS_WEIGHTS = {
    "open": 4.0,
    "fall": 4.0,
    "knock": 3.5,
    "ring": 3.5,
    "alert": 3.5,
    "static": 3.2,
    "news": 3.2,
    "close": 2.5,
}
OBJECT_DEFAULT = 3.0
AHEAD_SALIENCE = 0.5
SHARPNESS = 20.0  # softmax temperature: the most salient entity takes (nearly) all


def build_module(scenario, edges):
    import torch
    from torch import nn

    ents = [e.id for e in scenario.entities]
    n_f, n_e = len(scenario.features), len(ents) + 1  # + "ahead"
    w_sal = torch.zeros(n_f, n_e)
    w_az = torch.zeros(n_f, n_e)
    b_az = torch.zeros(n_e)
    for e in scenario.entities:
        if e.kind == "object":
            b_az[ents.index(e.id)] = e.azimuth_deg
    for j, feat in enumerate(scenario.features):
        i = ents.index(feat.entity)
        if feat.kind == "azimuth":
            w_az[j, i] = 90.0
        elif feat.kind == "stimulus":
            w_sal[j, i] = max(STIMULUS_WEIGHTS.get(s, OBJECT_DEFAULT) for s in feat.stimuli)
        else:
            w_sal[j, i] = PERSON_WEIGHTS.get(feat.kind, 0.0)
    b_sal = torch.zeros(n_e)
    b_sal[-1] = AHEAD_SALIENCE
    lo = torch.tensor([-1e6] + list(edges[1:-1]), dtype=torch.float32)
    hi = torch.tensor(list(edges[1:-1]) + [1e6], dtype=torch.float32)

    class Salience(nn.Module):
        def __init__(self):
            super().__init__()
            for name, value in (
                ("w_sal", w_sal),
                ("b_sal", b_sal),
                ("w_az", w_az),
                ("b_az", b_az),
                ("lo", lo),
                ("hi", hi),
            ):
                self.register_buffer(name, value)

        def forward(self, x):
            last = x[:, -1, :]
            sal = last @ self.w_sal + self.b_sal
            az = (last @ self.w_az + self.b_az).unsqueeze(-1)
            w = torch.softmax(sal * SHARPNESS, dim=1).unsqueeze(-1)
            member = ((az >= self.lo) & (az < self.hi)).float()
            p = (w * member).sum(dim=1) + 1e-4
            return p / p.sum(dim=1, keepdim=True)

    return Salience().eval()


def build(out_dir: Path, scenario_path: Path = SCENARIO, edges=EDGES_SCENARIO2, exporter: Exporter = "legacy") -> Path:
    """Write out_dir/model.onnx and its card out_dir/model.json; returns the ONNX path."""
    from gazemimic.data.scenario import load_scenario
    from gazemimic.models.onnx_export import export_onnx
    from gazemimic.runtime.card import ModelCard, seal

    sc = load_scenario(scenario_path)
    out_dir = Path(out_dir)
    with warnings.catch_warnings():  # the legacy exporter's deprecation notices
        warnings.simplefilter("ignore", DeprecationWarning)
        onnx_path = export_onnx(
            build_module(sc, edges), out_dir / "model.onnx", exporter=exporter, window=30, n_features=len(sc.features)
        )
    centres = [(a + b) / 2 for a, b in zip(edges, edges[1:])]
    card = ModelCard(
        scenario=sc.name,
        model="salience-test",
        feature_names=sc.feature_names,
        window=30,
        step_s=sc.step_s,
        class_edges_deg=list(edges),
        class_centres_deg=centres,
        scenario_spec=yaml.safe_load(Path(scenario_path).read_text(encoding="utf-8")),
        exporter=exporter,
    )
    seal(onnx_path, card)  # embedded in the ONNX and beside it, as the export stage does
    return onnx_path


if __name__ == "__main__":
    print(build(Path(sys.argv[1])))
