"""The package stage's parts that need no builder: model choice, pip/CA settings for the build, the
build context, params and CLI, and the one-line failure when no builder works."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from gazemimic.cli import build_parser, main
from gazemimic.config import PackageParams, load_params
from gazemimic.errors import GazemimicError
from gazemimic.packaging import stage

REPO = Path(__file__).resolve().parents[2]

PIP_CONFIG_LIST = """\
:env:.cert='/etc/ssl/certs/ca-certificates.crt'
:env:.default-timeout='180'
:env:.find-links='/opt/wheels'
global.cert='/etc/ssl/certs/other.crt'
global.constraint='/etc/xdg/pip/constraints.txt'
global.extra-index-url='file:///opt/pypi/simple https://mirror.example/simple'
global.index-url='https://user:secret@proxy.example/pypi/simple'
global.trusted-host='proxy.example'
site.no-index='false'
"""


def test_pip_settings_keep_only_what_reaches_an_index():
    settings = stage.parse_pip_config(PIP_CONFIG_LIST)
    assert settings["cert"] == "/etc/ssl/certs/ca-certificates.crt"  # the environment wins, as in pip
    assert settings["timeout"] == "180"
    text, kept = stage.pip_conf_for_build(settings)
    assert text.startswith("[global]\n")
    assert "index-url = https://user:secret@proxy.example/pypi/simple" in text
    assert "extra-index-url = https://mirror.example/simple" in text and "file://" not in text
    assert "trusted-host = proxy.example" in text and "timeout = 180" in text
    assert "constraint" not in text and "/opt/wheels" not in text and "cert" not in text
    assert kept == ["index-url", "extra-index-url", "trusted-host", "timeout"]
    assert stage.pip_conf_for_build({}) == ("", [])


def test_ca_bundle_for_the_build(tmp_path):
    bundle = tmp_path / "bundle.crt"
    bundle.write_text("-----BEGIN CERTIFICATE-----\n")
    none_dir = tmp_path / "none"
    assert stage.host_ca_bundle({"cert": str(bundle)}, env={}, local_ca_dir=none_dir) == bundle
    assert stage.host_ca_bundle({}, env={"REQUESTS_CA_BUNDLE": str(bundle)}, local_ca_dir=none_dir) == bundle
    assert stage.host_ca_bundle({}, env={}, local_ca_dir=none_dir, system_bundle=bundle) is None
    extra = tmp_path / "local-ca"
    extra.mkdir()
    (extra / "proxy.crt").write_text("x")
    assert stage.host_ca_bundle({}, env={}, local_ca_dir=extra, system_bundle=bundle) == bundle


def test_explicit_model_folder(test_models, tmp_path):
    choice = stage.select_model(test_models, "scenario2", "lstm", tmp_path)
    assert choice.onnx == test_models / "scenario2" / "lstm" / "model.onnx"
    assert choice.card.scenario == "scenario2"
    with pytest.raises(GazemimicError, match="not found"):
        stage.select_model(test_models, "scenario2", "transformer", tmp_path)
    with pytest.raises(GazemimicError, match="of scenario 'scenario2', not 'scenario1'"):
        bad = tmp_path / "m"
        shutil.copytree(test_models / "scenario2", bad / "scenario1")
        stage.select_model(bad, "scenario1", "lstm", tmp_path)


def test_a_tampered_model_is_refused(test_models, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(test_models, models)
    onnx = models / "scenario2" / "lstm" / "model.onnx"
    onnx.write_bytes(onnx.read_bytes() + b"\0")
    with pytest.raises(GazemimicError, match="does not match its model card"):
        stage.select_model(models, "scenario2", "lstm", tmp_path)


def _registry(models: Path, version: str, sha: str, onnx: str = "") -> None:
    (models / "registry.json").write_text(
        json.dumps(
            {
                "scenarios": {
                    "scenario2": {
                        "registered_model": "gazemimic-scenario2",
                        "versions": [{"version": "1", "model": "lstm", "onnx": onnx, "onnx_sha256": sha}],
                        "aliases": {"champion": version, "challenger": "1"},
                    }
                }
            }
        )
    )


def test_champion_from_registry_json(test_models, tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    models = tmp_path / "models"
    shutil.copytree(test_models, models)
    onnx = models / "scenario2" / "lstm" / "model.onnx"
    sha = json.loads(onnx.with_name("model.json").read_text())["onnx_sha256"]
    with pytest.raises(GazemimicError, match="registry.json: not found: run gazemimic register first"):
        stage.select_model(models, "scenario2", "champion", tmp_path)

    _registry(models, "1", sha, str(onnx))
    choice = stage.select_model(models, "scenario2", "champion", tmp_path, pull=lambda *a: pytest.fail("pulled"))
    assert choice.onnx == onnx and choice.registry_version == "1" and "champion v1" in choice.source

    # the champion is an older version than the local files: it is pulled from the registry
    pulled = []

    def pull(scenario, alias, out):
        pulled.append((scenario, alias))
        out.mkdir(parents=True)
        for name in ("model.onnx", "model.json"):
            shutil.copy2(onnx.with_name(name), out / name)
        return out / "model.onnx"

    _registry(models, "7", sha, str(onnx))
    choice = stage.select_model(models, "scenario2", "champion", tmp_path, pull=pull)
    assert pulled == [("scenario2", "champion")] and choice.registry_version == "7"

    (models / "registry.json").write_text(json.dumps({"scenarios": {"scenario2": {"aliases": {}}}}))
    with pytest.raises(GazemimicError, match="has no champion yet"):
        stage.select_model(models, "scenario2", "champion", tmp_path)
    with pytest.raises(GazemimicError, match="no scenario 'scenario1'"):
        stage.select_model(models, "scenario1", "champion", tmp_path)


def test_build_context_holds_only_what_the_dockerfile_needs(test_models, tmp_path):
    ctx = stage.stage_context(REPO, test_models / "scenario2" / "lstm" / "model.onnx", tmp_path / "ctx")
    top = sorted(p.name for p in ctx.iterdir())
    assert top == sorted([*stage.CONTEXT_FILES, "src", "model"])
    assert sorted(p.name for p in (ctx / "model").iterdir()) == ["model.json", "model.onnx"]
    assert not list(ctx.rglob("__pycache__")) and (ctx / "src" / "gazemimic" / "cli.py").is_file()


def test_dockerfile_and_dockerignore():
    text = (REPO / "Dockerfile").read_text()
    assert "ARG BASE_IMAGE=python:3.11-slim" in text and "FROM ${BASE_IMAGE}" in text
    assert 'ENTRYPOINT ["gazemimic", "robot"]' in text and "HEALTHCHECK" in text
    assert "--mount=type=secret,id=ca_bundle" in text and "--mount=type=secret,id=pip_conf" in text
    assert "USER 10001" in text and "[runtime]" in text
    for name in ("MODEL", "PERCEPTION", "NAO_URL", "STATUS_FILE"):
        assert f"{name}=" in text
    for key in ("io.gazemimic.model.sha256", "io.gazemimic.scenario", "org.opencontainers.image.revision"):
        assert key in text
    ignore = (REPO / ".dockerignore").read_text().splitlines()
    for item in (".venv/", "data/", "mlruns/", ".dvc/cache/"):
        assert item in ignore


def test_tag_build_args_and_params():
    assert stage.image_tag("gazemimic-runtime", "0.1.0", "scenario2") == "gazemimic-runtime:0.1.0-scenario2"
    assert stage.image_tag("x", "0.1.0+g1", "s") == "x:0.1.0-g1-s"

    class Card:
        onnx_sha256, scenario, model = "ab" * 32, "scenario2", "lstm"

    from gazemimic.packaging.builders import Builder

    env = {"HTTPS_PROXY": "http://proxy:3128"}
    args = stage.build_args(
        base_image="b", card=Card, version="0.1.0", commit="c0ffee", env=env, builder=Builder("docker")
    )
    assert (
        args["MODEL_SHA256"] == "ab" * 32
        and args["GIT_COMMIT"] == "c0ffee"
        and args["HTTPS_PROXY"] == "http://proxy:3128"
    )
    assert "HTTPS_PROXY" not in stage.build_args(
        base_image="b", card=Card, version="0.1.0", commit="", env=env, builder=Builder("podman")
    )
    params = load_params(REPO / "params.yaml")
    assert params.package.base_image == "auto" and params.package.scenario == "scenario2"
    assert PackageParams().model == "champion"
    with pytest.raises(ValidationError):
        PackageParams(model="../x")


def test_cli_subcommands_and_robot_environment_defaults(monkeypatch):
    parser = build_parser()
    args = parser.parse_args(["package", "--scenario", "scenario2", "--model", "lstm", "--out", "models/image"])
    assert (args.scenario, args.model, args.out, args.models) == ("scenario2", "lstm", "models/image", "models")
    assert parser.parse_args(["base-image", "--out", "build/base"]).ref is None
    with pytest.raises(SystemExit):
        parser.parse_args(["robot", "--perception", "replay:x.yaml"])  # --model and --robot required
    monkeypatch.setenv("MODEL", "/opt/gazemimic/model/model.onnx")
    monkeypatch.setenv("NAO_URL", "nao://10.0.0.2:9559")
    monkeypatch.setenv("PERCEPTION", "udp://0.0.0.0:5005")
    monkeypatch.setenv("BIND", "0.0.0.0")
    args = build_parser().parse_args(["robot"])
    assert (args.model, args.robot, args.perception, args.bind) == (
        "/opt/gazemimic/model/model.onnx",
        "nao://10.0.0.2:9559",
        "udp://0.0.0.0:5005",
        "0.0.0.0",
    )
    args = build_parser().parse_args(["robot", "--robot", "sim"])  # a flag still wins
    assert args.robot == "sim"


def test_no_builder_fails_the_stage_with_one_line(test_models, tmp_path, capsys, monkeypatch):
    import gazemimic.packaging.builders as builders

    monkeypatch.setattr(builders.shutil, "which", lambda name: None)
    rc = main(
        [
            "--params",
            str(REPO / "params.yaml"),
            "package",
            "--scenario",
            "scenario2",
            "--model",
            "lstm",
            "--models",
            str(test_models),
            "--out",
            str(tmp_path / "image"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "no image builder works here" in err
    for name in ("docker: not installed", "podman: not installed", "buildah: not installed"):
        assert name in err


def test_builders_module_reports_like_make_expects(tmp_path):
    """`python -m gazemimic.packaging.builders` (the Makefile's check): rc 1 and the reason without builders."""
    env = {"PATH": str(tmp_path), "HOME": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-m", "gazemimic.packaging.builders"], capture_output=True, text=True, env=env, timeout=60
    )
    assert out.returncode == 1 and "no image builder works here" in out.stderr
