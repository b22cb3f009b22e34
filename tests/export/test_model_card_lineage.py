"""The card names the training run (issue #13 §5): `gazemimic export` takes it from the checkpoint's final
fit, and `gazemimic model-card` prints the chain back from the file: registered version, training run,
commit, and the md5 by which dvc.lock records it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from gazemimic.cli import main
from gazemimic.export.model_card import registration, render
from gazemimic.runtime.card import ModelCard
from gazemimic.tracking import file_md5
from tests.export.test_model_card import lstm_checkpoint

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.fixture(scope="module")
def exported(tmp_path_factory, params, repo) -> Path:
    from gazemimic.export import onnx_model
    from gazemimic.export.stage import run_export

    model_dir = tmp_path_factory.mktemp("lineage") / "models" / "scenario2" / "lstm"
    params = lstm_checkpoint(
        model_dir,
        params,
        repo,
        fit={"best_epoch": 1, "run_id": "0123456789abcdef0123456789abcdef"},
        git_commit="c0ffee" * 6 + "abcd",
    )
    patch = pytest.MonkeyPatch()
    patch.setattr(onnx_model, "N_RANDOM", 100)
    run_export(model_dir / "model.ckpt", None, model_dir, params)
    patch.undo()
    return model_dir / "model.onnx"


def test_the_card_names_the_final_fit_run_and_the_page_leads_back(exported, tmp_path, capsys):
    card = ModelCard.load(exported.with_name("model.json"))
    assert card.training_run_id == "0123456789abcdef0123456789abcdef" and card.git_commit == "c0ffee" * 6 + "abcd"
    md5 = file_md5(exported)
    assert main(["model-card", str(exported)]) == 0
    page = capsys.readouterr().out
    assert "## Lineage" in page and "| training run | `0123456789abcdef0123456789abcdef`" in page
    assert f"git commit `{card.git_commit}`" in page and f"`git log --all --reverse -S {md5} -- dvc.lock`" in page
    assert "registered as" not in page  # nothing beside it says so

    # the models/registry.json two folders up lists its sha256: that version
    registry = exported.parent.parent.parent / "registry.json"
    registry.write_text(
        json.dumps(
            {
                "tracking_uri": "http://mlflow.lab:5000",
                "scenarios": {
                    "scenario2": {
                        "registered_model": "gazemimic-scenario2",
                        "versions": [
                            {"version": "3", "onnx_sha256": "0" * 64, "run_id": "other"},
                            {"version": "5", "onnx_sha256": card.onnx_sha256, "run_id": "reg-run-5"},
                        ],
                    }
                },
            }
        )
    )
    assert registration(exported, card.onnx_sha256) == {
        "registered_model": "gazemimic-scenario2",
        "version": "5",
        "run_id": "reg-run-5",
        "tracking_uri": "http://mlflow.lab:5000",
    }
    assert (
        "| registered as | `gazemimic-scenario2` version 5 at http://mlflow.lab:5000 (its run `reg-run-5`) |"
        in render(exported)
    )
    registry.unlink()

    # a pulled model: pull-model's record beside it (as in the runtime's model folder)
    pulled = tmp_path / "pulled"
    pulled.mkdir()
    for name in ("model.onnx", "model.json"):
        shutil.copy2(exported.with_name(name), pulled / name)
    (pulled / "pulled.json").write_text(
        json.dumps(
            {
                "registered_model": "gazemimic-scenario2",
                "alias": "champion",
                "version": "8",
                "run_id": "reg-run-8",
                "onnx_sha256": card.onnx_sha256,
                "tracking_uri": "http://mlflow.lab:5000",
            }
        )
    )
    assert "`gazemimic-scenario2` version 8 at http://mlflow.lab:5000 (its run `reg-run-8`)" in render(
        pulled / "model.onnx"
    )
    # a record of another file does not count
    (pulled / "pulled.json").write_text(json.dumps({"version": "8", "onnx_sha256": "f" * 64}))
    assert "registered as" not in render(pulled / "model.onnx")
