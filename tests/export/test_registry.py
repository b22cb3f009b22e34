"""The MLflow model registry: register exports, champion/challenger promotion, pull-model.

The same promotion sequence runs against the embedded sqlite store and against a real
`mlflow server` on loopback:

1. the first version becomes challenger and champion (there is no champion);
2. of two new versions the better one becomes challenger; it beats the champion by less than
   `min_gain` (the other one is worse), so the champion stays;
3. a version better by more than `min_gain` takes both aliases;
4. registering the same files again adds no version and moves nothing (through the CLI).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import cast

import numpy as np
import pytest
import yaml

from gazemimic.cli import main
from gazemimic.config import Params
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard, sha256_file
from tests.conftest import with_models

pytestmark = pytest.mark.filterwarnings("ignore")

NAME = "gazemimic-scenario2"


@pytest.fixture(scope="module")
def reg_params(params, repo) -> Params:
    return params.model_copy(
        update={
            "scenarios": ["scenario2"],
            "data": params.data.model_copy(update={"scenarios_dir": str(repo / "data/scenarios")}),
            # the registered models of scenario2 alone (the pooled pointer's own: tests/test_dvc_params.py)
            "transfer": params.transfer.model_copy(update={"models": []}),
        }
    )


@pytest.fixture(scope="module")
def variants(tmp_path_factory, reg_params, repo) -> dict[str, Path]:
    """Four exports for scenario2 with different weights: lstm seeds 0, 1, 2 and a transformer."""
    import torch

    from gazemimic.data.scenario import load_scenario
    from gazemimic.export import onnx_model
    from gazemimic.export.stage import run_export
    from gazemimic.models import ModelName, build_model
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.train import final_checkpoint

    root = tmp_path_factory.mktemp("variants")
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    spec = reg_params.label_spec(sc)
    out = {}
    patch = pytest.MonkeyPatch()
    patch.setattr(onnx_model, "N_RANDOM", 100)  # parity is tested in test_onnx_model; these only need to exist
    for key, model, seed in (
        ("lstm0", "lstm", 0),
        ("lstm1", "lstm", 1),
        ("lstm2", "lstm", 2),
        ("tr1", "transformer", 1),
    ):
        torch.manual_seed(seed)
        holder = type("Module", (), {})()
        holder.net = build_model(cast(ModelName, model), spec.n_classes)
        rng = np.random.default_rng(seed)
        scaler = Scaler(rng.uniform(-1, 1, 24).astype(np.float32), rng.uniform(0.5, 2, 24).astype(np.float32))
        d = root / key
        d.mkdir()
        final_checkpoint(
            holder,
            scaler,
            sc,
            spec,
            reg_params,
            model,
            {},
            {"git_commit": "abc", "data.frames_md5": "1" * 32, "data.augmented_md5": "2" * 32},
        ).save(d / "model.ckpt")
        run_export(d / "model.ckpt", None, d, reg_params, exporter="legacy")
        out[key] = d
    patch.undo()
    return out


def build_round(root: Path, models: dict[str, tuple[str, float]], variants: dict[str, Path]) -> Path:
    """models_dir/scenario2/<model>/{model.onnx, model.json, parity.json, metrics.json}."""
    for model, (key, top1) in models.items():
        d = root / "scenario2" / model
        d.mkdir(parents=True)
        for name in ("model.onnx", "model.json", "parity.json"):
            shutil.copy(variants[key] / name, d / name)
        (d / "metrics.json").write_text(
            json.dumps(
                {
                    "test_top1": top1,
                    "protocols": {
                        "time_block": {
                            "test_top1": {"mean": top1, "sd": 0.01},
                            "ceiling_top1": {"mean": 0.7, "sd": 0.01},
                        },
                        "participant": {"test_top1": {"mean": top1 - 0.02, "sd": 0.01}},
                    },
                }
            )
        )
    return root


def sha(variants, key) -> str:
    return ModelCard.load(variants[key] / "model.json").onnx_sha256


def promotion_rounds(tmp_path: Path, variants, reg_params: Params, capsys, repo: Path, *, again: bool = True) -> None:
    from mlflow.tracking import MlflowClient

    from gazemimic.export.register import run_register
    from gazemimic.tracking import tracking_uri

    client = MlflowClient(tracking_uri=tracking_uri(), registry_uri=tracking_uri())

    def aliases():
        return {a: str(client.get_model_version_by_alias(NAME, a).version) for a in ("champion", "challenger")}

    r1 = run_register(build_round(tmp_path / "r1", {"lstm": ("lstm0", 0.50)}, variants), reg_params)
    s1 = r1["scenarios"]["scenario2"]
    assert [v["version"] for v in s1["versions"]] == ["1"] and s1["aliases"] == {"champion": "1", "challenger": "1"}
    assert s1["aliases_before"] == {"champion": None, "challenger": None}
    assert any("there was no champion" in d for d in s1["decisions"])
    assert aliases() == {"champion": "1", "challenger": "1"}
    assert json.loads((tmp_path / "r1/registry.json").read_text()) == r1

    mv = client.get_model_version(NAME, "1")
    assert mv.tags["model"] == "lstm" and mv.tags["onnx_sha256"] == sha(variants, "lstm0")
    assert mv.tags["card_sha256"] == sha256_file(variants["lstm0"] / "model.json")
    assert float(mv.tags["time_block.test_top1"]) == 0.5 and float(mv.tags["participant.test_top1"]) == pytest.approx(
        0.48
    )
    assert float(mv.tags["promote.test_top1"]) == 0.5 and mv.tags["exporter"] == "legacy"
    assert mv.run_id is not None  # registered from the run that logged the ONNX model
    assert {"model.json", "parity.json"} <= {a.path for a in client.list_artifacts(mv.run_id)}

    # worse (lstm) and better by less than min_gain (transformer): challenger moves, champion stays
    r2 = run_register(
        build_round(tmp_path / "r2", {"lstm": ("lstm1", 0.45), "transformer": ("tr1", 0.505)}, variants), reg_params
    )
    s2 = r2["scenarios"]["scenario2"]
    assert [(v["model"], v["version"]) for v in s2["versions"]] == [("lstm", "2"), ("transformer", "3")]
    assert s2["aliases"] == {"champion": "1", "challenger": "3"} == aliases()
    assert any("champion stays version 1" in d and "short of min_gain" in d for d in s2["decisions"])

    # better by more than min_gain: the champion moves
    r3 = run_register(build_round(tmp_path / "r3", {"lstm": ("lstm2", 0.56)}, variants), reg_params)
    s3 = r3["scenarios"]["scenario2"]
    assert s3["aliases_before"] == {"champion": "1", "challenger": "3"}
    assert s3["aliases"] == {"champion": "4", "challenger": "4"} == aliases()
    assert any("champion -> version 4" in d and "beats version 1" in d for d in s3["decisions"])

    if not again:
        return
    # the same files again, through the CLI: no new version, nothing moves, every decision printed
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw["scenarios"] = ["scenario2"]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    capsys.readouterr()
    assert main(["--params", str(tmp_path / "params.yaml"), "register", "--models", str(tmp_path / "r3")]) == 0
    out = capsys.readouterr().out
    assert "already registered lstm as version 4" in out and "champion stays version 4" in out
    assert f"{NAME}: challenger -> version 4" in out
    assert len(client.search_model_versions(f"name='{NAME}'")) == 4
    assert aliases() == {"champion": "4", "challenger": "4"}


def test_promotion_and_pull_with_sqlite(tmp_path, monkeypatch, variants, reg_params, capsys, repo):
    from gazemimic.export.pull import pull_model

    monkeypatch.chdir(tmp_path)  # the sqlite store's artifacts go to ./mlartifacts
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    promotion_rounds(tmp_path, variants, reg_params, capsys, repo)

    path = pull_model("scenario2", "champion", tmp_path / "pulled")
    assert path == tmp_path / "pulled/model.onnx"
    assert sha256_file(path) == sha(variants, "lstm2") == ModelCard.load(tmp_path / "pulled/model.json").onnx_sha256
    assert json.loads((tmp_path / "pulled/pulled.json").read_text())["version"] == "4"

    with pytest.raises(GazemimicError, match="no such registered model version"):
        pull_model("scenario2", "nobody", tmp_path / "none")

    # tamper with the stored ONNX files: pull-model refuses them, in one line, and writes nothing
    stored = list((tmp_path / "mlartifacts").rglob("model.onnx"))
    assert stored
    for f in stored:
        data = bytearray(f.read_bytes())
        data[len(data) // 2] ^= 0x01
        f.write_bytes(bytes(data))
    capsys.readouterr()
    rc = main(["pull-model", "--scenario", "scenario2", "--alias", "champion", "--out", str(tmp_path / "tampered")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"gazemimic pull-model: error: {NAME}@champion (version 4): model.onnx: sha256 ")
    assert "does not match its model card" in err and "refusing" in err
    assert not (tmp_path / "tampered").exists()


def test_promotion_and_pull_against_a_server(mlflow_server, tmp_path, monkeypatch, variants, reg_params, capsys, repo):
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    try:  # the server lives for the whole session: start this registered model afresh
        MlflowClient(tracking_uri=mlflow_server).delete_registered_model(NAME)
    except MlflowException:
        pass
    promotion_rounds(tmp_path, variants, reg_params, capsys, repo, again=False)  # (the CLI round: sqlite only)
    assert not (tmp_path / "mlartifacts").exists()  # artifacts went to the server's proxied store

    capsys.readouterr()
    assert (
        main(["pull-model", "--scenario", "scenario2", "--alias", "challenger", "--out", str(tmp_path / "pulled")]) == 0
    )
    assert "verified" in capsys.readouterr().out
    assert sha256_file(tmp_path / "pulled/model.onnx") == sha(variants, "lstm2")


# --- the export manifests (dvc stage `register --manifests models/exports`) -------------------------------


def write_manifest(manifests: Path, scenario: str, model: str, model_dir: Path, *, base: Path | None = None) -> Path:
    """models/exports/<scenario>-<model>.json as `gazemimic export --manifest` writes it (paths relative to
    `base`, the directory the stage runs in, when given)."""
    import os

    onnx, card = model_dir / "model.onnx", model_dir / "model.json"

    def name(p: Path) -> str:
        return os.path.relpath(p, base) if base is not None else str(p)

    path = manifests / f"{scenario}-{model}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "scenario": scenario,
                "model": model,
                "onnx": name(onnx),
                "card": name(card),
                "onnx_sha256": sha256_file(onnx),
                "card_sha256": sha256_file(card),
            },
            indent=2,
        )
    )
    return path


def test_manifest_check_refuses_stale_missing_and_foreign_exports(tmp_path, variants, monkeypatch):
    from gazemimic.export.register import checked_export

    models = build_round(tmp_path / "models", {"lstm": ("lstm0", 0.5), "transformer": ("tr1", 0.4)}, variants)
    manifests = tmp_path / "models" / "exports"
    for model in ("lstm", "transformer"):
        write_manifest(manifests, "scenario2", model, models / "scenario2" / model)
    export = checked_export(manifests, "scenario2", "lstm")
    assert (export.scenario, export.model) == ("scenario2", "lstm")
    assert (export.onnx, export.card) == (models / "scenario2/lstm/model.onnx", models / "scenario2/lstm/model.json")

    # re-exported by hand after the stage ran: a valid model and card, but not the files the manifest recorded
    for name in ("model.onnx", "model.json"):
        shutil.copy(variants["lstm1"] / name, models / "scenario2/lstm" / name)
    with pytest.raises(GazemimicError) as err:
        checked_export(manifests, "scenario2", "lstm")
    text = str(err.value)
    assert len(text.splitlines()) == 1 and text.startswith(f"{models / 'scenario2/lstm/model.onnx'}: stale: sha256 ")
    assert "run dvc repro export@scenario2-lstm" in text
    shutil.copy(variants["lstm0"] / "model.onnx", models / "scenario2/lstm/model.onnx")  # only the card differs now
    with pytest.raises(GazemimicError, match=r"lstm/model.json: stale: .*export@scenario2-lstm"):
        checked_export(manifests, "scenario2", "lstm")

    with pytest.raises(
        GazemimicError,
        match=r"scenario2-pointer.json: no export manifest for scenario2/pointer "
        r"\(run dvc repro export@scenario2-pointer\)",
    ):
        checked_export(manifests, "scenario2", "pointer")
    foreign = json.loads((manifests / "scenario2-transformer.json").read_text())
    (manifests / "scenario2-lstm.json").write_text(json.dumps(foreign))
    with pytest.raises(GazemimicError, match="the manifest of scenario2/transformer, not scenario2/lstm"):
        checked_export(manifests, "scenario2", "lstm")
    del foreign["card_sha256"]
    (manifests / "scenario2-transformer.json").write_text(json.dumps(foreign))
    with pytest.raises(
        GazemimicError, match=r"not an export manifest \(no card_sha256; run dvc repro export@scenario2-transformer\)"
    ):
        checked_export(manifests, "scenario2", "transformer")
    (manifests / "scenario2-transformer.json").write_text("{not json")
    with pytest.raises(GazemimicError, match="unreadable export manifest"):
        checked_export(manifests, "scenario2", "transformer")

    # paths as the dvc stage writes them: relative to the repository root, where the stage runs
    write_manifest(manifests, "scenario2", "transformer", models / "scenario2" / "transformer", base=tmp_path)
    assert (
        json.loads((manifests / "scenario2-transformer.json").read_text())["onnx"]
        == "models/scenario2/transformer/model.onnx"
    )
    monkeypatch.chdir(tmp_path)
    assert checked_export(manifests, "scenario2", "transformer").onnx == Path("models/scenario2/transformer/model.onnx")
    monkeypatch.chdir(models)
    with pytest.raises(GazemimicError, match="model.onnx: not found, named by its export manifest"):
        checked_export(manifests, "scenario2", "transformer")


def test_the_export_stage_manifest_passes_the_check(tmp_path, variants):
    """The manifest `gazemimic export --manifest` writes is what register reads."""
    from gazemimic.export import stage
    from gazemimic.export.register import checked_export

    if not hasattr(stage, "write_manifest"):
        pytest.skip("gazemimic export has no --manifest yet")
    d = build_round(tmp_path / "models", {"lstm": ("lstm0", 0.5)}, variants) / "scenario2" / "lstm"
    stage.write_manifest(
        tmp_path / "exports" / "scenario2-lstm.json",
        ModelCard.load(d / "model.json"),
        d / "model.onnx",
        d / "model.json",
    )
    assert checked_export(tmp_path / "exports", "scenario2", "lstm").onnx == d / "model.onnx"


def test_register_with_manifests_takes_params_models_and_refuses_a_stale_one_first(
    tmp_path, monkeypatch, variants, reg_params, capsys, repo
):
    from mlflow.tracking import MlflowClient

    from gazemimic.export.register import run_register

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    models = build_round(tmp_path / "models", {"lstm": ("lstm0", 0.50), "transformer": ("tr1", 0.55)}, variants)
    manifests = models / "exports"
    for model in ("lstm", "transformer"):
        write_manifest(manifests, "scenario2", model, models / "scenario2" / model)
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw = with_models({**raw, "scenarios": ["scenario2"]}, ["lstm", "transformer"])
    raw["data"]["scenarios_dir"] = str(repo / "data/scenarios")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))

    # the transformer's files were replaced after its export stage (its card still matches its ONNX):
    # refused in one line, before anything at all is registered (the lstm is fine)
    for name in ("model.onnx", "model.json"):
        shutil.copy(variants["lstm2"] / name, models / "scenario2/transformer" / name)
    capsys.readouterr()
    argv = [
        "--params",
        str(tmp_path / "params.yaml"),
        "register",
        "--models",
        str(models),
        "--manifests",
        str(manifests),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"gazemimic register: error: {models / 'scenario2/transformer/model.onnx'}: stale: ")
    assert err.endswith("run dvc repro export@scenario2-transformer)")
    assert client.search_registered_models() == [] and not (models / "registry.json").exists()

    # re-exported: both registered, in params order; the champion is the best of all the scenario's models
    for name in ("model.onnx", "model.json"):
        shutil.copy(variants["tr1"] / name, models / "scenario2/transformer" / name)
    write_manifest(manifests, "scenario2", "transformer", models / "scenario2" / "transformer")
    params = reg_params.model_copy(update={"models": ["lstm", "transformer"]})
    out = run_register(models, params, manifests=manifests)["scenarios"]["scenario2"]
    assert [(v["model"], v["version"]) for v in out["versions"]] == [("lstm", "1"), ("transformer", "2")]
    assert out["aliases"] == {"champion": "2", "challenger": "2"} and out["missing_models"] == []
    assert json.loads((models / "registry.json").read_text())["scenarios"]["scenario2"]["aliases"] == out["aliases"]

    # params lists one model: only its manifest is read, whatever else lies in the folder
    (manifests / "scenario2-transformer.json").write_text("{stale")
    out = run_register(models, reg_params.model_copy(update={"models": ["lstm"]}), manifests=manifests)["scenarios"][
        "scenario2"
    ]
    assert [(v["model"], v["new"]) for v in out["versions"]] == [("lstm", False)]
    # a model of params without a manifest is an error, not a silent skip
    with pytest.raises(GazemimicError, match=r"scenario2-pointer.json: no export manifest .*export@scenario2-pointer"):
        run_register(models, reg_params.model_copy(update={"models": ["lstm", "pointer"]}), manifests=manifests)


def test_register_without_manifests_takes_the_exported_models_of_params(tmp_path, monkeypatch, variants, reg_params):
    from gazemimic.export.register import run_register

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    models = build_round(tmp_path / "models", {"lstm": ("lstm0", 0.50), "transformer": ("tr1", 0.55)}, variants)
    # a model of params that was never exported is listed as missing; one not in params is left alone
    out = run_register(models, reg_params.model_copy(update={"models": ["transformer", "pointer"]}))["scenarios"][
        "scenario2"
    ]
    assert [v["model"] for v in out["versions"]] == ["transformer"] and out["missing_models"] == ["pointer"]
    out = run_register(models, reg_params.model_copy(update={"models": ["lstm", "transformer", "pointer"]}))[
        "scenarios"
    ]["scenario2"]
    assert [v["model"] for v in out["versions"]] == ["lstm", "transformer"] and out["missing_models"] == ["pointer"]
    assert out["aliases"]["challenger"] == out["versions"][1]["version"]  # the transformer: the best of the models
