"""The image's lineage labels (issue #13 §5): which registered version it holds and that version's run, the
training run that made the weights and the commit it ran at, beside org.opencontainers.image.revision. The
build itself (the labels in a real image) is tests/test_dvc_pipeline.py's lineage test."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from gazemimic.packaging import stage
from gazemimic.packaging.builders import Builder, BuildSpec
from gazemimic.runtime.card import ModelCard, seal

LINEAGE = {
    "io.gazemimic.registry.model": "gazemimic-scenario2",
    "io.gazemimic.registry.version": "4",
    "io.gazemimic.registry.run_id": "reg-run-4",
}


def _with_training_run(models: Path, run_id: str = "train-run-9", commit: str = "c0ffee" * 6 + "abcd") -> Path:
    """The test model's card naming its training run and commit (sealed again: embedded and beside it)."""
    card_path = models / "scenario2" / "lstm" / "model.json"
    card = ModelCard.load(card_path)
    seal(card_path.with_name("model.onnx"), replace(card, training_run_id=run_id, git_commit=commit))
    return models / "scenario2" / "lstm" / "model.onnx"


def _registry(models: Path, onnx: Path, champion: str = "4") -> None:
    sha = json.loads(onnx.with_name("model.json").read_text())["onnx_sha256"]
    (models / "registry.json").write_text(
        json.dumps(
            {
                "tracking_uri": "sqlite:////lab/mlflow.db",
                "scenarios": {
                    "scenario2": {
                        "registered_model": "gazemimic-scenario2",
                        "versions": [
                            {
                                "version": "4",
                                "model": "lstm",
                                "onnx": str(onnx),
                                "onnx_sha256": sha,
                                "run_id": "reg-run-4",
                                "training_run_id": "train-run-9",
                            }
                        ],
                        "aliases": {"champion": champion, "challenger": "4"},
                    }
                },
            }
        )
    )


@pytest.mark.parametrize("name", ["docker", "podman", "buildah"])
def test_every_builder_puts_the_labels_on_the_image(name):
    argv = Builder(name).build_cmd(BuildSpec(context=Path("/ctx"), tag="t:1", labels=LINEAGE))
    for key, value in LINEAGE.items():
        assert argv[argv.index(f"{key}={value}") - 1] == "--label"
    assert argv[-1] == "/ctx"  # the context stays last
    assert "--label" not in Builder(name).build_cmd(BuildSpec(context=Path("/ctx"), tag="t:1"))


def test_the_champion_from_registry_json_names_its_version_run_and_training(test_models, tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    models = tmp_path / "models"
    shutil.copytree(test_models, models)
    onnx = _with_training_run(models)
    _registry(models, onnx)
    choice = stage.select_model(models, "scenario2", "champion", tmp_path, pull=lambda *a: pytest.fail("pulled"))
    assert choice.registry == {"registered_model": "gazemimic-scenario2", "version": "4", "run_id": "reg-run-4"}
    assert stage.image_labels(choice) == {
        **LINEAGE,
        "io.gazemimic.training.run_id": "train-run-9",
        "io.gazemimic.training.git_commit": "c0ffee" * 6 + "abcd",
    }

    # a model named by folder is labelled as the version too when registry.json lists its sha256
    assert (
        stage.image_labels(stage.select_model(models, "scenario2", "lstm", tmp_path))["io.gazemimic.registry.version"]
        == "4"
    )
    # ... and not when it does not (nothing is made up: the training labels come from the card alone)
    (models / "registry.json").unlink()
    labels = stage.image_labels(stage.select_model(models, "scenario2", "lstm", tmp_path))
    assert labels == {
        "io.gazemimic.training.run_id": "train-run-9",
        "io.gazemimic.training.git_commit": "c0ffee" * 6 + "abcd",
    }


def test_a_pulled_champion_takes_its_version_and_run_from_the_pull_record(test_models, tmp_path, monkeypatch):
    models = tmp_path / "models"
    shutil.copytree(test_models, models)
    onnx = _with_training_run(models)

    def pull(scenario, alias, out):  # what registry.pull_model leaves: model.onnx, model.json, pulled.json
        out.mkdir(parents=True)
        for name in ("model.onnx", "model.json"):
            shutil.copy2(onnx.with_name(name), out / name)
        (out / "pulled.json").write_text(
            json.dumps(
                {"registered_model": "gazemimic-scenario2", "alias": "champion", "version": "7", "run_id": "reg-run-7"}
            )
        )
        return out / "model.onnx"

    # without registry.json, from the registry itself (CI)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://mlflow.invalid")
    choice = stage.select_model(models, "scenario2", "champion", tmp_path / "w1", pull=pull)
    assert choice.registry_version == "7"
    assert stage.image_labels(choice)["io.gazemimic.registry.run_id"] == "reg-run-7"
    # registry.json names a champion whose files are not the local ones: pulled, labelled from the pull
    _registry(models, onnx, champion="7")
    choice = stage.select_model(models, "scenario2", "champion", tmp_path / "w2", pull=pull)
    assert {k: stage.image_labels(choice)[k] for k in LINEAGE} == {
        **LINEAGE,
        "io.gazemimic.registry.version": "7",
        "io.gazemimic.registry.run_id": "reg-run-7",
    }
