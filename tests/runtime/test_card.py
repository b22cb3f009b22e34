"""The card beside a model must be the card its export embedded in it (#27 case 2): the sha256 in
model.json protects the ONNX file only, so an edited, self-consistent card (every class edge and centre
moved by 25 deg) steered the head to -26..102 deg instead of -51..77."""

from __future__ import annotations

import shutil
from dataclasses import replace

import onnx
import pytest
from rt_helpers import SCENARIO2

from gazemimic.cli import main
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import (
    METADATA_KEY,
    ModelCard,
    card_path_for,
    onnx_metadata,
    seal,
    sha256_file,
    verified_card,
)


def _copy(model, folder):
    folder.mkdir(parents=True, exist_ok=True)
    for path in (model, card_path_for(model)):
        shutil.copy(path, folder / path.name)
    return folder / model.name


def test_an_edited_self_consistent_card_is_refused_in_one_line(salience_model, tmp_path, capsys):
    onnx_path = _copy(salience_model, tmp_path / "m")
    card = ModelCard.load(card_path_for(onnx_path))
    shifted = replace(
        card,
        class_edges_deg=[e + 25 for e in card.class_edges_deg],
        class_centres_deg=[c + 25 for c in card.class_centres_deg],
    )
    card_path_for(onnx_path).write_text(shifted.to_json())  # the sha256 still matches the ONNX file
    with pytest.raises(
        GazemimicError, match="differs from the card embedded in model.onnx in class_edges_deg, class_centres_deg"
    ):
        verified_card(onnx_path)
    argv = [
        "robot",
        "--model",
        str(onnx_path),
        "--perception",
        f"replay:{SCENARIO2}",
        "--robot",
        "sim",
        "--duration",
        "2",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"gazemimic robot: error: {card_path_for(onnx_path)}: differs")


def test_a_model_without_an_embedded_card_is_refused(salience_model, tmp_path):
    """An ONNX file that never carried its card (not our export) cannot prove its card is its own."""
    onnx_path = _copy(salience_model, tmp_path / "m")
    proto = onnx.load(str(onnx_path))
    del proto.metadata_props[:]
    onnx.save(proto, str(onnx_path))
    card = ModelCard.load(card_path_for(onnx_path))
    card_path_for(onnx_path).write_text(replace(card, onnx_sha256=sha256_file(onnx_path)).to_json())
    with pytest.raises(GazemimicError, match=f"no model card embedded in the file \\(metadata '{METADATA_KEY}'\\)"):
        verified_card(onnx_path)


def test_the_metadata_reader_and_sealing_agree_with_the_onnx_package(salience_model, tmp_path):
    onnx_path = _copy(salience_model, tmp_path / "m")
    assert onnx_metadata(onnx_path) == {p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}
    card = ModelCard.load(card_path_for(onnx_path))
    resealed = seal(onnx_path, replace(card, git_commit="re-sealed"))  # replaces the embedded copy
    proto = onnx.load(str(onnx_path))
    onnx.checker.check_model(proto, full_check=True)
    assert [p.key for p in proto.metadata_props] == [METADATA_KEY]
    assert verified_card(onnx_path) == resealed and resealed.git_commit == "re-sealed"
    (tmp_path / "junk.onnx").write_bytes(b"\xff" * 40)
    with pytest.raises(GazemimicError, match="junk.onnx: not a readable ONNX file"):
        onnx_metadata(tmp_path / "junk.onnx")
