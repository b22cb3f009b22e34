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

import numpy as np
import pytest
import yaml

from gazemimic.cli import main
from gazemimic.config import Params
from gazemimic.errors import GazemimicError
from gazemimic.runtime.card import ModelCard, sha256_file

pytestmark = pytest.mark.filterwarnings("ignore")

NAME = "gazemimic-scenario2"


@pytest.fixture(scope="module")
def reg_params(params, repo) -> Params:
    return params.model_copy(update={
        "scenarios": ["scenario2"],
        "data": params.data.model_copy(update={"scenarios_dir": str(repo / "data/scenarios")}),
    })


@pytest.fixture(scope="module")
def variants(tmp_path_factory, reg_params, repo) -> dict[str, Path]:
    """Four exports for scenario2 with different weights: lstm seeds 0, 1, 2 and a transformer."""
    import torch

    from gazemimic.data.scenario import load_scenario
    from gazemimic.export.stage import run_export
    from gazemimic.models import build_model
    from gazemimic.training.datamodule import Scaler
    from gazemimic.training.train import save_checkpoint

    from gazemimic.export import onnx_model

    root = tmp_path_factory.mktemp("variants")
    sc = load_scenario(repo / "data/scenarios/scenario2.yaml")
    spec = reg_params.label_spec("scenario2")
    out = {}
    patch = pytest.MonkeyPatch()
    patch.setattr(onnx_model, "N_RANDOM", 100)  # parity is tested in test_onnx_model; these only need to exist
    for key, model, seed in (("lstm0", "lstm", 0), ("lstm1", "lstm", 1), ("lstm2", "lstm", 2), ("tr1", "transformer", 1)):
        torch.manual_seed(seed)
        holder = type("Module", (), {})()
        holder.net = build_model(model, spec.n_classes)
        rng = np.random.default_rng(seed)
        scaler = Scaler(rng.uniform(-1, 1, 24).astype(np.float32), rng.uniform(0.5, 2, 24).astype(np.float32))
        d = root / key
        d.mkdir()
        save_checkpoint(d / "model.ckpt", holder, scaler, sc, spec, reg_params, model, {},
                        {"git_commit": "abc", "data.frames_md5": "1" * 32, "data.augmented_md5": "2" * 32})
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
        (d / "metrics.json").write_text(json.dumps({
            "test_top1": top1,
            "protocols": {"time_block": {"test_top1": {"mean": top1, "sd": 0.01}, "ceiling_top1": {"mean": 0.7, "sd": 0.01}},
                          "participant": {"test_top1": {"mean": top1 - 0.02, "sd": 0.01}}},
        }))
    return root


def sha(variants, key) -> str:
    return ModelCard.load(variants[key] / "model.json").onnx_sha256


def promotion_rounds(tmp_path: Path, variants, reg_params: Params, capsys, repo: Path, *, again: bool = True) -> None:
    from mlflow.tracking import MlflowClient

    from gazemimic.export.registry import run_register
    from gazemimic.training.tracking import tracking_uri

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
    assert float(mv.tags["time_block.test_top1"]) == 0.5 and float(mv.tags["participant.test_top1"]) == pytest.approx(0.48)
    assert float(mv.tags["promote.test_top1"]) == 0.5 and mv.tags["exporter"] == "legacy"
    assert {"model.json", "parity.json"} <= {a.path for a in client.list_artifacts(mv.run_id)}

    # worse (lstm) and better by less than min_gain (transformer): challenger moves, champion stays
    r2 = run_register(build_round(tmp_path / "r2", {"lstm": ("lstm1", 0.45), "transformer": ("tr1", 0.505)}, variants), reg_params)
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
    from gazemimic.export.registry import pull_model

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

    from gazemimic.export.registry import pull_model

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    try:  # the server lives for the whole session: start this registered model afresh
        MlflowClient(tracking_uri=mlflow_server).delete_registered_model(NAME)
    except MlflowException:
        pass
    promotion_rounds(tmp_path, variants, reg_params, capsys, repo, again=False)  # (the CLI round: sqlite only)
    assert not (tmp_path / "mlartifacts").exists()  # artifacts went to the server's proxied store

    capsys.readouterr()
    assert main(["pull-model", "--scenario", "scenario2", "--alias", "challenger", "--out", str(tmp_path / "pulled")]) == 0
    assert "verified" in capsys.readouterr().out
    assert sha256_file(tmp_path / "pulled/model.onnx") == sha(variants, "lstm2")
