"""Shared fixtures: the repository, its params, and studies simulated and models trained once per test
run, whichever of pytest-xdist's workers (`make test` runs two) asks first; and the order and grouping
in which the workers get the tests."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from gazemimic.config import Params, load_params

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("scenario1", "scenario2")


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def params() -> Params:
    return load_params(REPO / "params.yaml")


@pytest.fixture(scope="session")
def venv_env() -> dict[str, str]:
    """Environment whose PATH finds this interpreter's `gazemimic` and `dvc` first."""
    import sys

    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def _run_study(root: Path, participants: int, params: Params) -> Path:
    from gazemimic.data.frames import run_frames
    from gazemimic.data.ingest import run_ingest
    from gazemimic.data.simulate import run_simulate

    for name in SCENARIOS:
        scenario = REPO / "data" / "scenarios" / f"{name}.yaml"
        raw, interim, processed = root / "raw" / name, root / "interim" / name, root / "processed" / name
        run_simulate(scenario, raw, participants=participants, seed=params.simulate.seed)
        run_ingest(raw, interim, params.ingest.profile(), max_bad_fraction=params.ingest.max_bad_fraction)
        run_frames(scenario, interim / "samples.parquet", processed, params)
    return root


def refused_within_memory(call: Callable[[], object], match: str | None = None):
    """call() must raise a GazemimicError (matching `match`); returns (that error, the peak bytes allocated
    until it). A cap that refuses before it builds anything shows in memory, not in time (#28 §2)."""
    import tracemalloc

    from gazemimic.errors import GazemimicError

    tracemalloc.start()
    try:
        with pytest.raises(GazemimicError, match=match) as err:
            call()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return err.value, peak


# --- made once per run, shared by the workers ---------------------------------------------------------


def made_once(tmp_path_factory, name: str, make: Callable[[Path], object]) -> Path:
    """A folder `make` fills once per test run: under pytest-xdist the first worker to ask makes it (the
    others wait on its lock) in the folder the workers' temporary folders share; alone, in this run's.
    What is made there is read only: a test that writes gets its own copy (`trained_tiny`)."""
    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    folder, done = shared / f"once-{name}", shared / f"once-{name}.done"
    with FileLock(str(shared / f"once-{name}.lock")):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            make(folder)
            done.touch()
    return folder


@pytest.fixture(scope="session")
def default_study(tmp_path_factory, params) -> Path:
    """The embedded default: 41 simulated participants of both scenarios, simulated, ingested, framed."""
    return made_once(tmp_path_factory, "default_study", lambda d: _run_study(d, params.simulate.participants, params))


@pytest.fixture(scope="session")
def small_study(tmp_path_factory, params) -> Path:
    """A 10-participant study (damaged files included) for fast end-to-end checks."""
    return made_once(tmp_path_factory, "small_study", lambda d: _run_study(d, 10, params))


def first_seconds(scenario: str, seconds: float = 30.0, **changes) -> dict:
    """data/scenarios/<scenario>.yaml cut to its first `seconds` (the events that end by then), with
    `changes` (a new name, say): a tiny profile's room for the DVC runs, where each stage's start, not its
    data, is most of the time."""
    room = yaml.safe_load((REPO / "data" / "scenarios" / f"{scenario}.yaml").read_text())
    room.update(duration_s=seconds, **changes)
    room["events"] = [ev for ev in room["events"] if ev["t"] + ev.get("duration_s", 0.0) <= seconds]
    return room


@pytest.fixture
def repo_copy(tmp_path) -> Path:
    """A throwaway git + DVC copy of the pipeline definition, for running `dvc repro` for real."""
    dst = tmp_path / "repo"
    dst.mkdir()
    for item in ("dvc.yaml", "params.yaml", ".dvcignore", "data/scenarios", "data/rooms", "data/formats", "src"):
        src = REPO / item
        if src.is_dir():
            shutil.copytree(src, dst / item, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        elif src.exists():
            (dst / item).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / item)
    shutil.copytree(REPO / ".dvc", dst / ".dvc", ignore=shutil.ignore_patterns("cache", "tmp", "config.local"))
    return dst


def builder_or_none():
    """The image builder that works here, or None where none does: then a test builds no image, unless
    GAZEMIMIC_IMAGE_TESTS=require (.ci/run), where that is a failure."""
    from gazemimic.errors import GazemimicError
    from gazemimic.packaging.builders import find_builder

    try:
        return find_builder()
    except GazemimicError as exc:
        if os.environ.get("GAZEMIMIC_IMAGE_TESTS") == "require":
            pytest.fail(f"GAZEMIMIC_IMAGE_TESTS=require: {exc}")
        return None


def with_models(raw: dict, models: list[str]) -> dict:
    """A raw params mapping with `models` and the settings that must name one of them (replay, transfer,
    robustness: the models of robustness.models that are trained, else the first one)."""
    robust = {**raw.get("robustness", {})}
    robust["models"] = [m for m in robust.get("models", ["lstm", "pointer"]) if m in models] or models[:1]
    return {
        **raw,
        "models": models,
        "replay": {"model": "pointer" if "pointer" in models else models[0]},
        "transfer": {"models": [m for m in models if m == "pointer"]},
        "robustness": robust,
    }


def tiny_training_params(params: Params, **train) -> Params:
    """The smoke profile the tests train with: few windows, 2 folds, 2 epochs, no progress bars; two
    training seeds under the default protocol (params' cv.one_seed models keep one), so that every stage
    downstream sees both kinds of rows."""
    return params.model_copy(
        update={
            "windows": params.windows.model_copy(update={"stride": 30}),
            "cv": params.cv.model_copy(update={"k": 2, "seeds": 2}),
            "train": params.train.model_copy(
                update={
                    "max_epochs": 2,
                    "patience": 1,
                    "batch_size": 64,
                    "pointer": params.train.pointer.model_copy(update={"max_epochs": 8, "patience": 4}),
                    **train,
                }
            ),
            # fits in the test's own process: monkeypatched training code reaches them (test_fits.py runs workers)
            "machine": params.machine.model_copy(update={"progress_bar": False, "processes": 1}),
        }
    )


@pytest.fixture(scope="session")
def tiny_params(params) -> Params:
    return tiny_training_params(params)


def _train_tiny(root: Path, small_study: Path, tiny_params: Params) -> None:
    from gazemimic.training.augment import run_augment
    from gazemimic.training.train import run_train

    old = os.environ.get("MLFLOW_TRACKING_URI")
    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{root / 'mlflow.db'}"
    try:
        for name in SCENARIOS:
            scenario = REPO / "data" / "scenarios" / f"{name}.yaml"
            frames = small_study / "processed" / name / "frames.parquet"
            aug = root / "augment" / name
            run_augment(scenario, frames, aug, tiny_params)
            for model in ("lstm", "transformer", "pointer"):
                run_train(scenario, frames, aug / "augmented.npz", root / "models" / name / model, tiny_params, model)
    finally:
        if old is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)
        else:
            os.environ["MLFLOW_TRACKING_URI"] = old


@pytest.fixture(scope="session")
def trained_tiny(tmp_path_factory, small_study, tiny_params) -> dict:
    """Every model trained on both scenarios of the small study with the smoke profile, tracked in sqlite:
    trained once per run, and copied for each worker, whose tests log to its own copy of the store."""
    import json

    made = made_once(tmp_path_factory, "trained_tiny", lambda d: _train_tiny(d, small_study, tiny_params))
    root = tmp_path_factory.mktemp("trained")
    shutil.copytree(made, root, dirs_exist_ok=True)
    uri = f"sqlite:///{root / 'mlflow.db'}"
    for train_json in root.glob("models/*/*/train.json"):  # where evaluate logs the fold runs' scores
        record = json.loads(train_json.read_text())
        record["tracking_uri"] = uri
        train_json.write_text(json.dumps(record, indent=2) + "\n")
    return {"root": root, "uri": uri, "models": root / "models", "params": tiny_params}


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def mlflow_server(tmp_path_factory, venv_env):
    """A real `mlflow server --workers 1` on loopback, with its own sqlite store and proxied artifacts."""
    import subprocess
    import sys
    import time
    import urllib.request

    root = tmp_path_factory.mktemp("mlflow_server")
    port = _free_port()
    cmd = [
        str(Path(sys.executable).parent / "mlflow"),
        "server",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        "1",
        "--backend-store-uri",
        f"sqlite:///{root / 'server.db'}",
        "--artifacts-destination",
        str(root / "artifacts"),
    ]
    log = (root / "server.log").open("wb")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=venv_env, cwd=root)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as resp:
                if resp.status == 200:
                    break
        except OSError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"mlflow server did not start: {(root / 'server.log').read_text()[-2000:]}")
        time.sleep(0.5)
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


@pytest.fixture
def torch_one_thread():
    """Run a test with one torch intra-op thread, restoring the previous setting afterwards."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# --- how pytest-xdist's workers share the tests (`make test`: -n 3 --dist loadgroup) ---------------------

# Modules that run on one worker, one after the other: those that read the packaging fixtures' images
# (`packaged`, `packaged_ros2`, session-scoped: built once for the group, not once per worker). Other image
# builds (the DVC runs of test_dvc_params and test_dvc_pipeline) run on any worker beside them: `package`
# takes its turn in the builder's store (packaging.builders.store_lock). Named here, not by xdist_group
# marks: under pytest 9, pytest-xdist 3.8 no longer adds a mark's group to the test ids it schedules by.
ONE_WORKER = {
    "packaged": (
        "tests/packaging/test_deploy.py",
        "tests/packaging/test_image.py",
        "tests/packaging/test_image_ros2.py",
    ),
}
_GROUP_OF = {module: group for group, modules in ONE_WORKER.items() for module in modules}


def _unit(nodeid: str) -> str:
    """What goes to one worker whole: a module (its module-scoped fixtures, a DVC run or a trained model,
    are made once), or a group of ONE_WORKER."""
    module = nodeid.split("::", 1)[0]
    return _GROUP_OF.get(module, module)


def pytest_xdist_make_scheduler(config, log):
    """With --dist loadgroup: each unit (`_unit`) to one worker, sent out in the collection's order
    (`pytest_collection_modifyitems`)."""
    if config.getvalue("dist") != "loadgroup":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class ByUnit(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _unit(nodeid)

    config.option.loadscopereorder = False
    return ByUnit(config, log)


# The longest units, longest first: their worker-seconds in `make test` on three workers at bdd7116 and
# 6bdfff7 (2026-12-25, one 2-core machine). A worker is handed its next unit when it starts one, so the
# longest must go out first, or one of them starts late and leaves a worker running alone at the end.
LONGEST_FIRST = (
    "tests/test_dvc_params.py",  # 640 s, 590 s: the whole graph
    "packaged",  # 270 s (the local base image made), 190 s: three image builds
    "tests/test_workflows.py",  # 300 s (scenario 2 whole), 250 s (its first 30 s)
    "tests/test_dvc_pipeline.py",  # 210 s, 260 s
    "tests/runtime/test_ros2.py",  # 170 s, 380 s (beside the DVC runs): ROS 2 round trips in real time
    "tests/evaluation/test_evaluate.py",  # 145 s, 125 s
    "tests/export/test_register_stage.py",  # 125 s, 100 s
    "tests/training/test_ddp.py",  # 105 s, 80 s
    "tests/test_hostile_numbers.py",  # 90 s, 75 s
)


def pytest_collection_modifyitems(config, items):
    """LONGEST_FIRST in its order, then the other units that hold a `slow` test, then the rest (the
    sort is stable: within a unit, the collection's order)."""
    slow = {_unit(item.nodeid) for item in items if item.get_closest_marker("slow")}

    def rank(item) -> int:
        unit = _unit(item.nodeid)
        if unit in LONGEST_FIRST:
            return LONGEST_FIRST.index(unit)
        return len(LONGEST_FIRST) + (unit not in slow)

    items.sort(key=rank)
