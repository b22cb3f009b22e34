"""The model card of an export: model.json beside model.onnx, its copy in the ONNX metadata, the
markdown page of `gazemimic model-card`, and the sha256 that ties the card to its file."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest

from gazemimic.cli import main
from gazemimic.errors import GazemimicError
from gazemimic.export.model_card import embedded_card, render
from gazemimic.runtime.card import ModelCard, sha256_file, verified_card

pytestmark = pytest.mark.filterwarnings("ignore")

METRICS = {
    "scenario": "scenario2",
    "model": "lstm",
    "default_protocol": "time_block",
    "test_top1": 0.4123,
    "protocols": {
        "time_block": {
            "folds": 4,
            "test_top1": {"mean": 0.4123, "sd": 0.03},
            "test_top2": {"mean": 0.61, "sd": 0.02},
            "test_top3": {"mean": 0.75, "sd": 0.02},
            "ceiling_top1": {"mean": 0.5871, "sd": 0.04},
            "top1_of_ceiling": {"mean": 0.70, "sd": 0.05},
        },
        "participant": {
            "folds": 4,
            "test_top1": {"mean": 0.45, "sd": 0.02},
            "ceiling_top1": {"mean": 0.60, "sd": 0.01},
            "top1_of_ceiling": {"mean": 0.75, "sd": 0.03},
        },
    },
}


def lstm_checkpoint(model_dir: Path, params, repo: Path, *, fit: dict, git_commit: str):
    """A scenario2 (7 classes) lstm checkpoint with seeded weights and scaler in model_dir/model.ckpt;
    returns the params with the repository's scenarios folder, for run_export."""
    import torch

    from gazemimic.data.scenario import load_scenario
    from gazemimic.models import build_model
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.train import final_checkpoint

    params = params.model_copy(
        update={"data": params.data.model_copy(update={"scenarios_dir": str(repo / "data/scenarios")})}
    )
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    spec = params.label_spec(sc)
    torch.manual_seed(0)
    holder = type("Module", (), {})()
    holder.net = build_model("lstm", spec.n_classes)
    rng = np.random.default_rng(0)
    scaler = Scaler(rng.uniform(-1, 1, 24).astype(np.float32), rng.uniform(0.5, 2, 24).astype(np.float32))
    model_dir.mkdir(parents=True)
    final_checkpoint(
        holder,
        scaler,
        sc,
        spec,
        params,
        "lstm",
        fit,
        {"git_commit": git_commit, "data.frames_md5": "1" * 32, "data.augmented_md5": "2" * 32},
    ).save(model_dir / "model.ckpt")
    return params


@pytest.fixture(scope="module")
def exported(tmp_path_factory, params, repo) -> Path:
    """An lstm export for scenario2 (7 classes) whose model folder holds an evaluate metrics.json."""
    from gazemimic.export.stage import run_export

    model_dir = tmp_path_factory.mktemp("card") / "models/scenario2/lstm"
    params = lstm_checkpoint(model_dir, params, repo, fit={"best_epoch": 3}, git_commit="c0ffee")
    (model_dir / "metrics.json").write_text(json.dumps(METRICS))
    run_export(model_dir / "model.ckpt", None, model_dir, params)
    return model_dir / "model.onnx"


def test_card_round_trips_and_its_sha256_matches(exported, repo):
    from gazemimic.data.scenario import load_scenario

    card = ModelCard.load(exported.with_name("model.json"))
    assert card.onnx_sha256 == sha256_file(exported)
    assert verified_card(exported) == card
    assert ModelCard.from_dict(json.loads(card.to_json())) == card
    assert ModelCard.from_dict(asdict(card)) == card
    assert embedded_card(exported) == card.without_hash() and embedded_card(exported).onnx_sha256 == ""
    # what the runtime needs, from the card alone
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    assert card.scenario == "scenario2" and card.model == "lstm" and card.n_classes == 7
    assert card.feature_names == sc.feature_names and card.window == 30 and card.step_s == sc.step_s
    assert card.scenario_spec == sc.model_dump(mode="json", by_alias=True)
    assert card.scenario_definition() == sc
    assert card.class_edges_deg == [-90, -64, -38, -13, 13, 38, 64, 90] and len(card.class_centres_deg) == 7
    assert (card.input_name, card.output_name, card.exporter, card.opset) == ("x", "proba", "legacy", 17)
    assert card.training_data == {"frames_md5": "1" * 32, "augmented_md5": "2" * 32}
    assert card.cv_results == METRICS["protocols"]
    assert card.git_commit == "c0ffee" and card.package_version
    assert set(card.params) >= {"windows", "augment", "cv", "train"}


def test_a_card_of_another_file_is_refused(exported, tmp_path):
    other = tmp_path / "model.onnx"
    shutil.copy(exported, other)
    card = ModelCard.load(exported.with_name("model.json"))
    (tmp_path / "model.json").write_text(replace(card, onnx_sha256="0" * 64).to_json())
    with pytest.raises(GazemimicError, match="does not match its model card"):
        verified_card(other)


def test_model_card_page(exported, capsys):
    assert main(["model-card", str(exported)]) == 0
    page = capsys.readouterr().out
    assert page == render(exported)
    assert page.startswith("# gazemimic model card: scenario2 / lstm")
    for text in (
        "## Intended use",
        "## Limits",
        "Scene-only model",
        "consensus ceiling",
        "## Cross-validated results",
        "## Export parity",
        "sha256 of model.onnx verified",
        ModelCard.load(exported.with_name("model.json")).onnx_sha256,
        "float32 (batch, 30, 24)",
        "`proba`: float32 (batch, 7)",
        "legacy exporter",
    ):
        assert text in page, text
    # the default protocol's score against its ceiling
    assert "top-1 0.412 ± 0.030 against a consensus ceiling of 0.587 ± 0.040" in page
    assert "| 6 | 64 | 90 | 77 |" in page  # the last class row: from, to, centre


def test_model_card_from_the_embedded_copy_and_a_tampered_file(exported, tmp_path, capsys):
    alone = tmp_path / "alone" / "model.onnx"
    alone.parent.mkdir()
    shutil.copy(exported, alone)
    assert main(["model-card", str(alone)]) == 0
    page = capsys.readouterr().out
    assert "sha256 not verified" in page and "(not recorded in this copy)" in page

    tampered = tmp_path / "tampered"
    shutil.copytree(exported.parent, tampered)
    data = bytearray((tampered / "model.onnx").read_bytes())
    data[-1] ^= 0xFF
    (tampered / "model.onnx").write_bytes(bytes(data))
    assert main(["model-card", str(tampered / "model.onnx")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "does not match its model card" in err and "refusing" in err


def test_a_sha256_mismatch_names_both_full_digests(exported, tmp_path):
    from gazemimic.runtime.card import sha256_file

    other = tmp_path / "model.onnx"
    shutil.copy(exported, other)
    actual = sha256_file(other)
    # a digest that differs from the file's only in its last hex digit: short prefixes would look identical
    near = actual[:-1] + ("0" if actual[-1] != "0" else "1")
    card = ModelCard.load(exported.with_name("model.json"))
    (tmp_path / "model.json").write_text(replace(card, onnx_sha256=near).to_json())
    with pytest.raises(GazemimicError) as exc:
        verified_card(other)
    assert actual in str(exc.value) and near in str(exc.value)


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [
        ("class_centres_deg", "centre 1000", "class_centres_deg.0"),
        ("class_centres_deg", "centre nan", "class_centres_deg.0"),
        ("class_edges_deg", "edges unsorted", "class_edges_deg must increase strictly"),
        ("window", True, "window"),
        ("step_s", float("inf"), "step_s"),
        ("step_s", 0, "step_s"),
        ("feature_names", [], "feature_names"),
        ("onnx_sha256", "abc", "onnx_sha256"),
    ],
)
def test_a_card_with_a_bad_value_is_refused_in_one_line_naming_the_field(exported, tmp_path, field, value, says):
    import json

    data = json.loads(exported.with_name("model.json").read_text())
    if value == "centre 1000":
        data[field] = [1000.0, *data[field][1:]]
    elif value == "centre nan":
        data[field] = [float("nan"), *data[field][1:]]
    elif value == "edges unsorted":
        data[field] = list(reversed(data[field]))
    else:
        data[field] = value
    path = tmp_path / "model.json"
    path.write_text(json.dumps(data))  # json writes NaN/Infinity as a lab's tool might
    with pytest.raises(GazemimicError) as exc:
        ModelCard.load(path)
    text = str(exc.value)
    assert text.startswith(f"{path}: ") and says in text and len(text.splitlines()) == 1, text


@pytest.mark.parametrize(
    ("model", "says", "never"),
    [
        ("lstm", "A bidirectional LSTM (the paper's network) that predicts", "entity pointer"),
        ("transformer", "A Transformer encoder (the paper's network) that predicts", "LSTM"),
        ("pointer", "An entity pointer (one scorer shared by the room's entities", "Transformer"),
    ],
)
def test_each_models_page_says_what_it_is(exported, model, says, never):
    """#27 case 15: the pointer's page called it a Transformer encoder."""
    from dataclasses import replace

    from gazemimic.export.model_card import card_markdown

    card = ModelCard.load(exported.with_name("model.json"))
    if model == "pointer":
        card = replace(card, model=model, attention_output="attention", attention_names=["w1", "door", "ahead"])
    else:
        card = replace(card, model=model)
    page = card_markdown(card)
    assert says in page and never not in page.split("## Interface")[0]
    assert ("`attention`: float32 (batch, 3)" in page) == (model == "pointer")
    assert ("gazemimic retarget" in page) == (model == "pointer")


def test_a_pooled_pointers_page_names_the_rooms_that_trained_it(exported):
    from dataclasses import replace

    from gazemimic.export.model_card import card_markdown

    card = replace(
        ModelCard.load(exported.with_name("model.json")),
        model="pointer",
        scenario="lab",
        trained_on=["scenario1", "scenario2", "kitchen"],
        targeted_to="lab",
    )
    page = card_markdown(card)
    assert "Trained on the studies of `scenario1`, `scenario2`, `kitchen` and laid out" in page
    assert "for `lab`." in page
