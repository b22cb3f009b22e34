"""Where runs and versions go, and who may move `champion` (issue #13 §2), with the real tools:

- the default store is the project's: `DVC_ROOT` (set by DVC for every stage, the queuing repository for
  an experiment) or the repository above a `.dvc/tmp/exps/` workspace, never a temporary copy;
- the dvc.yaml `register` stage, run for real by `dvc repro` / `dvc exp run` in a small project of its
  own (the exports are untrained networks, exported for real): it always runs, does nothing while
  registry.json records these exports in this store, registers on a new store when
  MLFLOW_TRACKING_URI changes, and in an experiment moves `challenger` at most;
- `gazemimic register --promote` as the one explicit way to move the champion.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from gazemimic import tracking
from gazemimic.cli import main
from gazemimic.errors import GazemimicError
from tests.conftest import with_models
from tests.export.test_registry import build_round, reg_params, variants, write_manifest  # noqa: F401 (fixtures)

pytestmark = pytest.mark.filterwarnings("ignore")

REPO = Path(__file__).resolve().parents[2]
NAME = "gazemimic-scenario2"
GIT_ENV = {
    "GIT_AUTHOR_NAME": "t",
    "GIT_AUTHOR_EMAIL": "t@example.invalid",
    "GIT_COMMITTER_NAME": "t",
    "GIT_COMMITTER_EMAIL": "t@example.invalid",
}


# --- where the store is ----------------------------------------------------------------------------------


def test_the_default_store_is_the_project_root_never_an_experiment_workspace(tmp_path, monkeypatch):
    for key in ("DVC_ROOT", "MLFLOW_TRACKING_URI", *tracking.EXPERIMENT_ENV):
        monkeypatch.delenv(key, raising=False)
    main_repo = tmp_path / "lab"
    workspace = main_repo / ".dvc" / "tmp" / "exps" / "tmpab12cd"
    (workspace / "models").mkdir(parents=True)

    monkeypatch.chdir(main_repo)  # by hand, at the root: the root, as before
    assert tracking.tracking_uri() == f"sqlite:///{main_repo.resolve()}/mlflow.db"
    # in a queued/temp experiment's workspace (also without DVC_ROOT, e.g. a command run there by hand)
    monkeypatch.chdir(workspace / "models")
    assert tracking.project_root() == main_repo.resolve()
    assert tracking.tracking_uri() == f"sqlite:///{main_repo.resolve()}/mlflow.db"
    assert tracking.artifacts_root() == main_repo.resolve() / "mlartifacts"
    # DVC_ROOT (what DVC gives every stage; for an experiment: the repository it was queued from) wins
    other = tmp_path / "other"
    other.mkdir()
    monkeypatch.setenv("DVC_ROOT", str(other))
    assert tracking.tracking_uri() == f"sqlite:///{other.resolve()}/mlflow.db"
    # a relative sqlite path of one's own is anchored there too; absolute ones and servers are left alone
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///stores/lab.db")
    assert tracking.tracking_uri() == f"sqlite:///{other.resolve()}/stores/lab.db"
    for uri in (f"sqlite:///{tmp_path}/x.db", "http://127.0.0.1:5000", "sqlite:///:memory:", "postgresql://h/db"):
        monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
        assert tracking.tracking_uri() == uri

    assert tracking.dvc_experiment() is None
    monkeypatch.setenv("DVC_EXP_NAME", "sober-kite")
    monkeypatch.setenv("DVC_EXP_BASELINE_REV", "abc123")
    assert tracking.dvc_experiment() == {"name": "sober-kite", "baseline_rev": "abc123"}
    assert tracking.commit_sha("0123abcd" * 5 + "-dirty") == "0123abcd" * 5 and tracking.commit_sha("unknown") == ""


# --- promote ----------------------------------------------------------------------------------------------


def test_an_experiment_takes_challenger_at_most_and_promote_moves_the_champion(
    tmp_path, monkeypatch, variants, reg_params, capsys, repo
):
    from mlflow.tracking import MlflowClient

    from gazemimic.export.promote import promote
    from gazemimic.export.register import run_register

    monkeypatch.chdir(tmp_path)
    for key in ("DVC_ROOT", *tracking.EXPERIMENT_ENV):
        monkeypatch.delenv(key, raising=False)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(tracking_uri=uri, registry_uri=uri)

    def aliases():
        return {a: str(client.get_model_version_by_alias(NAME, a).version) for a in ("champion", "challenger")}

    params = reg_params.model_copy(update={"models": ["lstm"]})
    first = run_register(build_round(tmp_path / "r1", {"lstm": ("lstm0", 0.50)}, variants), params)
    assert first["mode"] == "main" and first["experiment"] is None and aliases() == {"champion": "1", "challenger": "1"}

    # experiments: far better than the champion, still only the challenger; a worse one moves nothing
    monkeypatch.setenv("DVC_EXP_NAME", "keen-lark")
    monkeypatch.setenv("DVC_EXP_BASELINE_REV", "f" * 40)
    better = run_register(build_round(tmp_path / "r2", {"lstm": ("lstm2", 0.70)}, variants), params)["scenarios"][
        "scenario2"
    ]
    assert aliases() == {"champion": "1", "challenger": "2"} == better["aliases"]
    assert any(
        "champion stays version 1: DVC experiment keen-lark registers as challenger at most" in d
        for d in better["decisions"]
    )
    assert client.get_model_version(NAME, "2").tags["dvc.experiment"] == "keen-lark"
    worse = run_register(build_round(tmp_path / "r3", {"lstm": ("lstm1", 0.60)}, variants), params)["scenarios"][
        "scenario2"
    ]
    assert aliases() == {"champion": "1", "challenger": "2"}
    assert any("challenger stays version 2" in d and "does not beat it" in d for d in worse["decisions"])
    monkeypatch.delenv("DVC_EXP_NAME")
    monkeypatch.delenv("DVC_EXP_BASELINE_REV")

    # --promote: the challenger (the best experiment) becomes champion, recorded in registry.json
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw = with_models({**raw, "scenarios": ["scenario2"]}, ["lstm"])
    raw["data"]["scenarios_dir"] = str(repo / "data/scenarios")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    before = json.loads((tmp_path / "r1/registry.json").read_text())
    capsys.readouterr()
    argv = ["--params", str(tmp_path / "params.yaml"), "register", "--promote", "--models", str(tmp_path / "r1")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert (
        f"{NAME}: champion -> version 2 (lstm, test_top1 0.7): promoted by gazemimic register --promote "
        "(was version 1 (lstm, test_top1 0.5))" in out
    )
    assert aliases() == {"champion": "2", "challenger": "2"}
    after = json.loads((tmp_path / "r1/registry.json").read_text())
    assert after["scenarios"]["scenario2"]["aliases"] == {"champion": "2", "challenger": "2"}
    assert after["scenarios"]["scenario2"]["decisions"][-1].startswith("champion -> version 2")
    assert after["scenarios"]["scenario2"]["versions"] == before["scenarios"]["scenario2"]["versions"]
    assert main(argv) == 0 and "it is the champion already" in capsys.readouterr().out

    # a version by number; the errors are one line each
    assert promote(params, scenarios=["scenario2"], version="3", echo=lambda s: None)["scenario2"]["was"] == "2"
    assert aliases()["champion"] == "3"
    with pytest.raises(GazemimicError, match=f"{NAME}: no version 9 at sqlite"):
        promote(params, scenarios=["scenario2"], version="9")
    with pytest.raises(GazemimicError, match="--version names one version: give one --scenario"):
        promote(params.model_copy(update={"scenarios": ["scenario1", "scenario2"]}), version="1")
    with pytest.raises(GazemimicError, match="gazemimic-scenario1: no challenger at sqlite"):
        promote(params, scenarios=["scenario1"])
    capsys.readouterr()
    assert main(["--params", str(tmp_path / "params.yaml"), "register", "--promote", "--manifests", "x"]) == 2
    assert "--promote moves the champion alias and registers nothing" in capsys.readouterr().err
    assert main(["--params", str(tmp_path / "params.yaml"), "register", "--version", "1"]) == 2
    assert "--version and --scenario go with --promote" in capsys.readouterr().err


def test_a_store_that_is_missing_locked_or_damaged_is_one_line(
    tmp_path, monkeypatch, variants, reg_params, capsys, repo
):
    """#27 case 18: register against a locked or damaged mlflow.db printed SQLAlchemy's traceback, and
    --promote with no store created an empty mlflow.db."""
    import sqlite3

    from gazemimic.export.register import run_register

    monkeypatch.chdir(tmp_path)
    for key in ("DVC_ROOT", *tracking.EXPERIMENT_ENV):
        monkeypatch.delenv(key, raising=False)
    raw = yaml.safe_load((repo / "params.yaml").read_text())
    raw = with_models({**raw, "scenarios": ["scenario2"]}, ["lstm"])
    raw["data"]["scenarios_dir"] = str(repo / "data/scenarios")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    models = build_round(tmp_path / "r1", {"lstm": ("lstm0", 0.50)}, variants)
    base = ["--params", str(tmp_path / "params.yaml"), "register", "--models", str(models)]

    def one_line(argv: list[str], store: Path) -> str:
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{store}")
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        return err

    missing = tmp_path / "missing.db"
    err = one_line([*base, "--promote"], missing)
    assert f"gazemimic register: error: no MLflow store at sqlite:///{missing}: nothing was registered there" in err
    assert not missing.exists()  # was: an empty store, made by asking it

    damaged = tmp_path / "damaged.db"
    damaged.write_bytes(bytes(range(256)) * 20)
    err = one_line(base, damaged)
    assert f"the MLflow store sqlite:///{damaged} cannot be used: file is not a database" in err

    good = tmp_path / "good.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{good}")
    run_register(models, reg_params.model_copy(update={"models": ["lstm"]}))
    holder = sqlite3.connect(good)
    holder.execute("BEGIN EXCLUSIVE")  # another process writing the store
    try:
        err = one_line([*base, "--promote"], good)
    finally:
        holder.rollback()
        holder.close()
    assert f"the MLflow store sqlite:///{good} cannot be used: database is locked: another process holds it" in err


# --- the dvc stage, for real -----------------------------------------------------------------------------


def _run(cmd: list[str], cwd: Path, env: dict) -> str:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout + out.stderr


def _put(root: Path, variants, model: str, key: str, top1: float, run_id: str) -> None:
    """models/scenario2/<model>/ from a variant, its train.json naming a final-fit run, and its export manifest."""
    dst = root / "models" / "scenario2" / model
    shutil.rmtree(dst, ignore_errors=True)
    tmp = root / ".round"
    shutil.rmtree(tmp, ignore_errors=True)
    build_round(tmp, {model: (key, top1)}, variants)
    shutil.move(str(tmp / "scenario2" / model), dst)
    shutil.rmtree(tmp)
    (dst / "train.json").write_text(json.dumps({"runs": {"final": {"run_id": run_id}}}))
    write_manifest(root / "models" / "exports", "scenario2", model, dst, base=root)


def _register_project(root: Path, variants) -> Path:
    """A git + DVC project whose dvc.yaml is the real `register` stage and a stand-in for `package`
    (a stage that depends on models/registry.json), with lstm (0.50) and transformer (0.40) exported."""
    root.mkdir()
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    dvc_yaml = {
        "stages": {
            "register": stages["register"],
            "downstream": {
                "cmd": "cp models/registry.json downstream.json",
                "deps": ["models/registry.json"],
                "outs": ["downstream.json"],
            },
        }
    }
    (root / "dvc.yaml").write_text(yaml.safe_dump(dvc_yaml, sort_keys=False))
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    (root / "params.yaml").write_text(
        yaml.safe_dump(with_models({**raw, "scenarios": ["scenario2"]}, ["lstm", "transformer"]), sort_keys=False)
    )
    shutil.copytree(REPO / "data" / "scenarios", root / "data" / "scenarios")
    shutil.copytree(REPO / "src", root / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    (root / ".gitignore").write_text("mlflow.db\nother.db\nmlartifacts/\n.round/\n")
    _put(root, variants, "lstm", "lstm0", 0.50, "run-of-lstm0")
    _put(root, variants, "transformer", "tr1", 0.40, "run-of-tr1")
    return root


@pytest.mark.slow
def test_the_register_stage_follows_the_store_and_experiments_take_challenger_at_most(tmp_path, variants, venv_env):
    from mlflow.tracking import MlflowClient

    from gazemimic.tracking import file_md5

    root = _register_project(tmp_path / "project", variants)
    env = {k: v for k, v in venv_env.items() if k not in ("MLFLOW_TRACKING_URI", "DVC_ROOT", *tracking.EXPERIMENT_ENV)}
    env.update(GIT_ENV, DVC_NO_ANALYTICS="1")
    for cmd in (
        ["git", "init", "-q", "-b", "main"],
        ["dvc", "init", "-q"],
        ["git", "add", "-A"],
        ["git", "commit", "-q", "-m", "baseline"],
    ):
        _run(cmd, root, env)
    head = _run(["git", "rev-parse", "HEAD"], root, env).strip()
    store = root.resolve() / "mlflow.db"

    def client(db: Path = store):
        return MlflowClient(tracking_uri=f"sqlite:///{db}", registry_uri=f"sqlite:///{db}")

    def aliases(db: Path = store):
        c = client(db)
        return {a: str(c.get_model_version_by_alias(NAME, a).version) for a in ("champion", "challenger")}

    registry = root / "models" / "registry.json"

    # 1. dvc repro: the project's own store (not the working directory's idea of one), champion by the rule
    out = _run(["dvc", "repro"], root, env)
    assert "Running stage 'register'" in out and "Running stage 'downstream'" in out
    reg = json.loads(registry.read_text())
    assert reg["tracking_uri"] == f"sqlite:///{store}" and reg["mode"] == "main"
    assert aliases() == {"champion": "1", "challenger": "1"} and (root / "mlartifacts").is_dir()
    mv = client().get_model_version(NAME, "1")
    onnx_md5 = file_md5(root / "models/scenario2/lstm/model.onnx")
    assert mv.tags["training_run_id"] == "run-of-lstm0" and mv.tags["onnx_md5"] == onnx_md5
    assert (
        "training run run-of-lstm0" in mv.description
        and f"git log --all --reverse -S {onnx_md5} -- dvc.lock" in mv.description
    )
    run = client().get_run(mv.run_id)
    assert run.data.tags["mlflow.source.git.commit"] == head and run.data.tags["training_run_id"] == "run-of-lstm0"
    assert run.data.tags["kind"] == "register" and run.data.tags["onnx_sha256"] == mv.tags["onnx_sha256"]
    assert reg["scenarios"]["scenario2"]["versions"][0]["training_run_id"] == "run-of-lstm0"

    # 2. again: the stage always runs (DVC cannot see the store) but asks nothing and rewrites nothing
    lock, text = (root / "dvc.lock").read_text(), registry.read_text()
    out = _run(["dvc", "repro"], root, env)
    assert "Running stage 'register'" in out and "nothing to do" in out and "Running stage 'downstream'" not in out
    assert registry.read_text() == text and (root / "dvc.lock").read_text() == lock
    assert "always changed" in _run(["dvc", "status", "register"], root, env)

    # 3. another store (a relative sqlite path: anchored at the project root): registered there for real
    other_env = dict(env, MLFLOW_TRACKING_URI="sqlite:///other.db")
    out = _run(["dvc", "repro"], root, other_env)
    assert "registered lstm as version 1" in out and "Running stage 'downstream'" in out
    assert json.loads(registry.read_text())["tracking_uri"] == f"sqlite:///{root.resolve()}/other.db"
    assert len(client(root.resolve() / "other.db").search_model_versions(f"name='{NAME}'")) == 2
    assert "nothing to do" in _run(["dvc", "repro"], root, other_env)
    # and back: the first store already has them, nothing new is registered, the champion stays
    out = _run(["dvc", "repro"], root, env)
    assert "already registered lstm as version 1" in out and "already registered transformer as version 2" in out
    assert len(client().search_model_versions(f"name='{NAME}'")) == 2 and aliases() == {
        "champion": "1",
        "challenger": "1",
    }

    # 4. experiments (dvc exp run): a far better model takes challenger only; a worse one moves nothing
    _put(root, variants, "lstm", "lstm2", 0.70, "run-of-lstm2")
    out = _run(["dvc", "exp", "run"], root, env)
    assert "registered lstm as version 3" in out and "registers as challenger at most" in out
    assert aliases() == {"champion": "1", "challenger": "3"}
    reg = json.loads(registry.read_text())
    assert reg["mode"] == "experiment" and reg["experiment"]["name"] and reg["experiment"]["baseline_rev"] == head
    assert client().get_model_version(NAME, "3").tags["dvc.experiment"] == reg["experiment"]["name"]
    _put(root, variants, "lstm", "lstm1", 0.45, "run-of-lstm1")
    out = _run(["dvc", "exp", "run"], root, env)
    assert "registered lstm as version 4" in out and "challenger stays version 3" in out
    assert aliases() == {"champion": "1", "challenger": "3"}

    # 5. the explicit way: --promote makes the best experiment champion (and registry.json says so); the
    #    next dvc repro outside an experiment applies the rule again, and nothing here beats version 3
    out = _run(["gazemimic", "register", "--promote"], root, env)
    assert "champion -> version 3 (lstm, test_top1 0.7): promoted by gazemimic register --promote" in out
    assert json.loads(registry.read_text())["scenarios"]["scenario2"]["aliases"]["champion"] == "3"
    out = _run(["dvc", "repro"], root, env)
    assert "already registered lstm as version 4" in out and "champion stays version 3" in out
    assert json.loads(registry.read_text())["mode"] == "main"
    assert aliases()["champion"] == "3"
