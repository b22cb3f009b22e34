"""A small pointer test model: an untrained `EntityPointer` (seeded) for scenario 2, exported with the
project's own `export_proba_model` (two outputs: `proba` and `attention`) and carded the way the export
stage cards a pointer (attention_output, attention_names, layout). Its attention is not meaningful,
only well-formed: (batch, E + 1) probabilities over the scenario's entities and "ahead".

Used by tests/runtime and tests/analysis (which put this folder on sys.path to import it).

    python tests/runtime/pointer_model.py OUT_DIR   # writes OUT_DIR/model.onnx and OUT_DIR/model.json
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "data" / "scenarios" / "scenario2.yaml"
# scenario2.yaml class_edges_deg (copied, so that the test model does not depend on the file)
EDGES_SCENARIO2 = [-90.0, -64.0, -38.0, -13.0, 13.0, 38.0, 64.0, 90.0]


def build(
    out_dir: Path, scenario_path: Path = SCENARIO, edges=EDGES_SCENARIO2, seed: int = 0, ahead_bias: float = 0.0
) -> Path:
    """Write out_dir/model.onnx and its card out_dir/model.json; returns the ONNX path. `ahead_bias` is
    added to the "ahead" logit (negative: the attention goes to the entities)."""
    import torch

    from gazemimic.data.scenario import load_scenario
    from gazemimic.export.onnx_model import export_proba_model
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.models.pointer import EntityPointer, PointerLayout
    from gazemimic.runtime.card import ModelCard, seal

    sc = load_scenario(scenario_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    layout = PointerLayout.from_scenario(sc, edges)
    torch.manual_seed(seed)
    net = EntityPointer(layout, n_features=len(sc.features), window=30).eval()
    with torch.no_grad():
        last = net.ahead[-1]
        assert isinstance(last, torch.nn.Linear)
        last.bias.add_(ahead_bias)
    with warnings.catch_warnings():  # the legacy exporter's deprecation notices
        warnings.simplefilter("ignore")
        onnx_path = export_proba_model(
            net,
            Scaler.identity(len(sc.features)),
            out_dir / "model.onnx",
            exporter="legacy",
            window=30,
            n_features=len(sc.features),
        )
    centres = [(a + b) / 2 for a, b in zip(edges, edges[1:])]
    spec = layout.to_dict()
    card = ModelCard(
        scenario=sc.name,
        model="pointer",
        feature_names=sc.feature_names,
        window=30,
        step_s=sc.step_s,
        class_edges_deg=[float(e) for e in edges],
        class_centres_deg=centres,
        scenario_spec=sc.model_dump(mode="json", by_alias=True),
        exporter="legacy",
        attention_output="attention",
        attention_names=list(spec["attention"]),
        layout=spec,
        trained_on=[sc.name],
        targeted_to=sc.name,
    )
    seal(onnx_path, card)  # embedded in the ONNX and beside it, as the export stage does
    return onnx_path


if __name__ == "__main__":
    print(build(Path(sys.argv[1])))
