"""`dvc repro` for real, in a throwaway copy of the repository, on a small study."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml


def _run(cmd: list[str], cwd, env, timeout: float = 900) -> str:
    """`cmd`'s output; `timeout` only guards against a hang (a machine under load takes several times longer)."""
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout + out.stderr


def test_data_stages_reproduce_and_a_second_run_does_nothing(repo_copy, venv_env):
    from tests.conftest import SCENARIOS, first_seconds

    for name in SCENARIOS:  # their first 30 s: the same stages and files at a fraction of the simulation
        room = first_seconds(name, description=f"{name}'s first 30 s")
        (repo_copy / f"data/scenarios/{name}.yaml").write_text(yaml.safe_dump(room, sort_keys=False))
    params = yaml.safe_load((repo_copy / "params.yaml").read_text())
    params["simulate"]["participants"] = 9
    (repo_copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    _run(["git", "init", "-q"], repo_copy, venv_env)

    first = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    for name in ("scenario1", "scenario2"):
        assert f"Running stage 'frames@{name}'" in first
        summary = json.loads((repo_copy / f"data/processed/{name}/summary.json").read_text())
        assert len(summary["participants_kept"]) == 8  # one of the 9 logs lacks its yaw column
        report = json.loads((repo_copy / f"data/interim/{name}/ingest_report.json").read_text())
        assert report["quarantined"] and (repo_copy / f"data/interim/{name}/quarantine").is_dir()
    lock = yaml.safe_load((repo_copy / "dvc.lock").read_text())
    assert {"simulate@scenario1", "ingest@scenario2", "frames@scenario1"} <= set(lock["stages"])
    # outputs are DVC's, ignored by git
    ignored = _run(
        ["git", "check-ignore", "data/processed/scenario1/frames.parquet", "data/raw/sim/scenario1"],
        repo_copy,
        venv_env,
    )
    assert "frames.parquet" in ignored

    second = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    assert "Running stage" not in second
    status = _run(["dvc", "status", "frames"], repo_copy, venv_env)
    assert "up to date" in status

    # a lab's change of one params section reruns only the stages that read it
    params["frames"]["min_coverage"] = 0.5
    (repo_copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    third = _run(["dvc", "repro", "frames"], repo_copy, venv_env)
    assert "Running stage 'frames@scenario1'" in third and "Running stage 'ingest@scenario1'" not in third


def test_bytecode_caches_do_not_change_a_code_dependency(repo_copy, venv_env):
    """A clone has no __pycache__ where the machine that wrote dvc.lock had one: it must not make the
    stages that depend on src/ look changed."""
    _run(["git", "init", "-q"], repo_copy, venv_env)
    stage = [
        "dvc",
        "stage",
        "add",
        "-n",
        "code",
        "-d",
        "src/gazemimic/runtime",
        "-o",
        "out.txt",
        "python -c \"open('out.txt', 'w').write('x')\"",
    ]
    _run(stage, repo_copy, venv_env)
    _run(["dvc", "repro", "code"], repo_copy, venv_env)
    cache = repo_copy / "src" / "gazemimic" / "runtime" / "__pycache__"
    cache.mkdir(exist_ok=True)
    (cache / "loop.cpython-311.pyc").write_bytes(b"\x00bytecode")
    assert "up to date" in _run(["dvc", "status", "code"], repo_copy, venv_env)
    (repo_copy / "src" / "gazemimic" / "runtime" / "loop.py").write_text("# changed\n", encoding="utf-8")
    assert "modified" in _run(["dvc", "status", "code"], repo_copy, venv_env)


# --- experiments and lineage (issue #13 §2 and §5): a tiny project, run for real -------------------------

GIT_ENV = {
    "GIT_AUTHOR_NAME": "t",
    "GIT_AUTHOR_EMAIL": "t@example.invalid",
    "GIT_COMMITTER_NAME": "t",
    "GIT_COMMITTER_EMAIL": "t@example.invalid",
}
PROJECT_FILES = (
    "dvc.yaml",
    "params.yaml",
    ".dvcignore",
    ".gitignore",
    "Dockerfile",
    ".dockerignore",
    "pyproject.toml",
    "README.md",
    "constraints.txt",
)
NAME = "gazemimic-scenario2"


def _store(root):
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{root.resolve() / 'mlflow.db'}"  # the project's own store: no MLFLOW_TRACKING_URI anywhere
    return MlflowClient(tracking_uri=uri, registry_uri=uri)


def _aliases(client) -> dict:
    return {a: str(client.get_model_version_by_alias(NAME, a).version) for a in ("champion", "challenger")}


@pytest.fixture(scope="module")
def tiny_project(tmp_path_factory, venv_env):
    """A git + DVC copy of the project (scenario2, lstm, one protocol, 2 folds, 1 epoch) after `dvc repro
    register` and a commit of its dvc.lock: what a lab has before it tries an experiment."""
    import os
    import shutil
    from pathlib import Path

    from tests.conftest import REPO, first_seconds, with_models

    root = tmp_path_factory.mktemp("tiny_project") / "repo"
    root.mkdir()
    for item in PROJECT_FILES:
        shutil.copy2(REPO / item, root / item)
    for item in ("data/scenarios", "data/rooms", "data/formats", "src"):
        shutil.copytree(REPO / item, root / item, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc"))
    shutil.copytree(REPO / ".dvc", root / ".dvc", ignore=shutil.ignore_patterns("cache", "tmp", "config.local"))
    # scenario 2's first 30 s: what the lineage and the queued experiment read is there, on a quarter of the data
    room = first_seconds("scenario2", description="scenario 2's first 30 s")
    (root / "data/scenarios/scenario2.yaml").write_text(yaml.safe_dump(room, sort_keys=False))
    raw = with_models(yaml.safe_load((root / "params.yaml").read_text()), ["lstm"])
    raw["scenarios"] = raw["studies"] = ["scenario2"]
    raw["simulate"]["participants"] = 9
    raw["windows"]["stride"] = 30
    raw["cv"].update(k=2, protocols=[raw["cv"]["default"]])
    raw["train"].update(max_epochs=1, patience=1, batch_size=64)
    raw["machine"]["progress_bar"] = False
    from gazemimic.packaging.base_image import LOCAL_BASE

    # its own image name (never the shipped pipeline's tag), on the base the image tests use
    raw["package"].update(
        tag_prefix=f"localhost/gazemimic-lineage-test-{os.getpid()}",
        base_image=os.environ.get("GAZEMIMIC_TEST_BASE_IMAGE") or LOCAL_BASE,
    )
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    env = {
        k: v
        for k, v in venv_env.items()
        if k not in ("MLFLOW_TRACKING_URI", "DVC_ROOT", "DVC_EXP_NAME", "DVC_EXP_BASELINE_REV")
    }
    env.update(GIT_ENV, DVC_NO_ANALYTICS="1")
    _run(["git", "init", "-q", "-b", "main"], root, env)
    _run(["git", "add", "-A"], root, env)
    _run(["git", "commit", "-q", "-m", "baseline"], root, env)
    _run(["dvc", "repro", "register"], root, env)
    _run(["git", "add", "-A"], root, env)
    _run(["git", "commit", "-q", "-m", "dvc repro register"], root, env)
    return {"root": Path(root), "env": env}


def _wait_for_queue(root, env, name: str, timeout: float = 480) -> str:
    import time

    deadline = time.monotonic() + timeout
    while True:
        status = _run(["dvc", "queue", "status"], root, env)
        rows = [line for line in status.splitlines() if name in line]
        if rows and any(word in rows[0] for word in ("Success", "Failed")):
            return rows[0]
        assert time.monotonic() < deadline, f"the queued experiment did not finish:\n{status}"
        time.sleep(3)


@pytest.mark.slow
def test_a_queued_experiment_logs_to_the_project_store_and_leaves_the_champion(tiny_project):
    """`dvc exp run --queue` + `dvc queue start`: the experiment runs in a temporary workspace without the
    git-ignored mlflow.db; its runs and its version land in the project's store, and only as challenger."""
    root, env = tiny_project["root"], tiny_project["env"]
    client = _store(root)
    before = _aliases(client)
    versions = len(client.search_model_versions(f"name='{NAME}'"))
    exp_id = client.get_experiment_by_name("gazemimic-scenario2").experiment_id
    finals = len(client.search_runs([exp_id], "tags.kind = 'final'"))

    _run(["dvc", "exp", "run", "--queue", "-n", "seed8", "-S", "train.seed=8", "register"], root, env)
    try:
        _run(["dvc", "queue", "start", "-j", "1"], root, env)
        row = _wait_for_queue(root, env, "seed8")
        logs = _run(["dvc", "queue", "logs", "seed8"], root, env)
    finally:
        subprocess.run(["dvc", "queue", "stop"], cwd=root, env=env, capture_output=True, timeout=120)
    assert "Success" in row, f"{row}\n{logs[-4000:]}"

    # its training runs (a new final fit) and its version are in the project's one store
    runs = client.search_runs([exp_id], "tags.kind = 'final'", order_by=["attributes.start_time DESC"])
    assert len(runs) == finals + 1 and runs[0].data.params["train.seed"] == "8"
    assert len(client.search_model_versions(f"name='{NAME}'")) == versions + 1
    new = client.get_model_version(NAME, str(versions + 1))
    assert new.tags["dvc.experiment"] == "seed8" and new.tags["training_run_id"] == runs[0].info.run_id
    register_run = client.get_run(new.run_id)
    assert register_run.info.artifact_uri.startswith((root.resolve() / "mlartifacts").as_uri())
    assert {"model.json"} <= {a.path for a in client.list_artifacts(new.run_id)}
    # the experiment's workspace is gone, and no store was left in it or beside it
    assert not list((root / ".dvc" / "tmp").rglob("mlflow.db"))
    # the champion did not move; the challenger moved only if the experiment beat it
    after = _aliases(client)
    assert after["champion"] == before["champion"]
    assert after["challenger"] in (before["challenger"], str(new.version))  # the version, as the aliases give it
    assert "registers as challenger at most" in logs
    # the main line's registry.json is untouched by the experiment
    assert json.loads((root / "models/registry.json").read_text())["mode"] == "main"


@pytest.mark.slow
def test_lineage_from_the_image_back_to_the_training_run_commit_and_dvc_lock(tiny_project, tmp_path):
    """image -> registered version -> training run -> git commit -> dvc.lock, in four steps, as the README
    shows them. The image is built for real where a builder works; elsewhere its labels are those that
    `gazemimic package` would give it (the same function)."""
    import os

    from gazemimic.packaging.builders import run
    from gazemimic.packaging.stage import image_labels, select_model
    from tests.conftest import builder_or_none

    root, env = tiny_project["root"], tiny_project["env"]
    client = _store(root)
    builder = builder_or_none()
    if builder is not None:
        _run(["dvc", "repro", "package"], root, env)
        image = json.loads((root / "models/image/image.json").read_text())
        try:
            rc, out, err = run(builder.inspect_cmd(image["tag"]), 120)
            assert rc == 0, err
            labels = builder.parse_inspect(out)["labels"]  # from the image itself
        finally:
            run(builder.remove_cmd(image["tag"]), 120)
        assert image["lineage"]["version"] == labels["io.gazemimic.registry.version"]
        print(f"\nlineage: labels read from the image {image['tag']} ({builder.name})")
    else:
        old = os.getcwd()
        os.chdir(root)
        try:
            choice = select_model(root / "models", "scenario2", "champion", tmp_path)
        finally:
            os.chdir(old)
        from gazemimic import tracking

        labels = {
            **image_labels(choice),
            "org.opencontainers.image.revision": tracking.commit_sha(tracking.git_commit(root)),
        }
    head = _run(["git", "rev-parse", "HEAD"], root, env).strip()
    assert labels["org.opencontainers.image.revision"] == head

    # 1. image -> the registered version (and its run)
    name, version = labels["io.gazemimic.registry.model"], labels["io.gazemimic.registry.version"]
    assert name == NAME and version == _aliases(client)["champion"]
    mv = client.get_model_version(name, version)
    assert mv.run_id == labels["io.gazemimic.registry.run_id"]
    assert client.get_run(mv.run_id).data.tags["training_run_id"] == mv.tags["training_run_id"]
    # 2. version -> the training run (the final fit that made these weights)
    training = client.get_run(mv.tags["training_run_id"])
    assert training.info.run_id == labels["io.gazemimic.training.run_id"] and training.data.tags["kind"] == "final"
    assert training.info.status == "FINISHED"
    # 3. training run -> the git commit it ran at
    commit = training.data.tags.get("mlflow.source.git.commit") or training.data.params["git_commit"].removesuffix(
        "-dirty"
    )
    assert (
        commit
        == mv.tags["git_commit"].removesuffix("-dirty")
        == labels["io.gazemimic.training.git_commit"].removesuffix("-dirty")
    )
    assert _run(["git", "cat-file", "-t", commit], root, env).strip() == "commit"
    # 4. commit -> dvc.lock: the commit whose dvc.lock recorded this model.onnx (by the md5 DVC keeps)
    md5 = mv.tags["onnx_md5"]
    # (as the README says: the first commit listed added it; later ones, e.g. an experiment's, replaced it)
    found = _run(["git", "log", "--all", "--reverse", "--format=%H", "-S", md5, "--", "dvc.lock"], root, env).split()
    assert found, f"no commit's dvc.lock records {md5}"
    lock = yaml.safe_load(_run(["git", "show", f"{found[0]}:dvc.lock"], root, env))
    outs = {o["path"]: o["md5"] for o in lock["stages"]["export@scenario2-lstm"]["outs"]}
    assert outs["models/scenario2/lstm/model.onnx"] == md5
    assert subprocess.run(["git", "merge-base", "--is-ancestor", commit, found[0]], cwd=root, env=env).returncode == 0

    # and `gazemimic model-card` says all of it
    card = _run(["gazemimic", "model-card", "models/scenario2/lstm/model.onnx"], root, env)
    for text in (
        f"`{NAME}` version {version}",
        training.info.run_id,
        commit,
        f"git log --all --reverse -S {md5} -- dvc.lock",
    ):
        assert text in card, text


# --- a lab's own room (issue #14 §4): one scenario file and its params lines, nothing else ---------------


def _third_room() -> str:
    """scenario2's people and objects in a mirrored room (every azimuth negated), its first 30 s only, with
    its own gaze classes."""
    from tests.conftest import first_seconds

    room = first_seconds("scenario2", name="scenario3", description="a lab's own room: scenario 2 mirrored, 30 s")
    room["class_edges_deg"] = THIRD_ROOM_EDGES
    for ent in room["entities"]:
        ent["azimuth_deg"] = -ent["azimuth_deg"]
    for ev in room["events"]:
        for key in ("from_deg", "to_deg"):
            if key in ev:
                ev[key] = -ev[key]
    return yaml.safe_dump(room, sort_keys=False)


THIRD_ROOM_EDGES = [-90, -45, -15, 15, 45, 90]


def test_a_new_room_goes_into_dvc_repro_with_its_scenario_file_and_two_params_lines(repo_copy, venv_env):
    """A new room (another room: other directions, another timeline, its own classes) added as a file in
    data/scenarios plus its name in `studies` and `scenarios`, the two lines of params a lab changes: in
    DVC's own graph, `dvc repro` of its scores and exports simulates, trains, scores and exports it, and
    nothing of the other rooms is upstream. (That a room of its own size and classes goes through those
    stages for real, its card carrying its file's class edges, is test_dvc_params' whole-graph run, on a
    6-column room.)"""
    from tests.conftest import with_models
    from tests.test_dvc_graph import _load

    (repo_copy / "data/scenarios/scenario3.yaml").write_text(_third_room())
    tiny = with_models(yaml.safe_load((repo_copy / "params.yaml").read_text()), ["lstm", "pointer"])
    # the lines a lab adds
    raw = {**tiny, "scenarios": [*tiny["scenarios"], "scenario3"], "studies": [*tiny["studies"], "scenario3"]}
    assert [k for k in raw if raw[k] != tiny[k]] == ["scenarios", "studies"]
    (repo_copy / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    env = {k: v for k, v in venv_env.items() if k not in ("MLFLOW_TRACKING_URI", "DVC_ROOT")}
    _run(["git", "init", "-q"], repo_copy, env)

    stages = _run(["dvc", "stage", "list"], repo_copy, env)
    assert "train@scenario3-pointer" in stages and "export@scenario3-lstm" in stages
    targets = [f"{kind}@scenario3-{m}" for kind in ("evaluate", "export") for m in ("lstm", "pointer")]
    found, upstream = _load(repo_copy)
    would, todo = set(), list(targets)
    while todo:  # the targets and everything upstream of them: what `dvc repro` of the targets runs
        name = todo.pop()
        if name not in would:
            would.add(name)
            todo += upstream[name]
    for stage in ("simulate@scenario3", "ingest@scenario3", "frames@scenario3", "augment@scenario3"):
        assert stage in would, (stage, sorted(would))
    assert {"train@scenario3-lstm", "train@scenario3-pointer"} <= would
    assert all("scenario3" in name for name in would), sorted(would)
    assert "--scenario data/scenarios/scenario3.yaml" in found["train@scenario3-pointer"].cmd
