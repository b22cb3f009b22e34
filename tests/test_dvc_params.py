"""Each stage declares exactly the params.yaml sections its code reads (issue #25 §1).

The whole graph runs once for real (`dvc repro`, every stage, on a tiny profile of a 30 s room that
takes every branch that reads a setting: two seeds, all three models, a second study for the transfer and
pooled fits, a robustness study) with
GAZEMIMIC_PARAMS_TRACE set: the typed params record each key a stage's code reads (`config.ParamsTrace`,
from every process of the stage). Then, per stage of dvc.yaml: every key read is declared (the key or a
section above it), and every declared key or section is read (itself or a key below it).
`machine` is read but never declared, on purpose (config.MachineParams: threads, processes and progress
bars rerun nothing).
"""

from __future__ import annotations

import json
import os
from collections import defaultdict

import pytest
import yaml

from gazemimic.imports import builds_image
from tests.conftest import REPO, builder_or_none, first_seconds
from tests.test_dvc_graph import _load
from tests.test_dvc_pipeline import _run

UNTRACKED = ("machine",)
# a lab's room that is not the paper's shape (1 person, 2 objects, 6 columns, 3 classes): the same run
# shows that every stage, the image included, takes a room's own column count (issue #24 §1)
ROOM = "smallroom"
ROOM_FILE = REPO / "tests/fixtures/rooms/smallroom.yaml"
# a second study, only the pointer's transfer and pooled fits learn from (a study-only room, #24 §2)
STUDY = "tinyroom"


def _tiny_room() -> str:
    return yaml.safe_dump(
        first_seconds("scenario2", name=STUDY, description="scenario 2's first 30 s"), sort_keys=False
    )


# its whole-graph run builds an image, beside the other image builds: package takes its turn in the store
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def traced_pipeline(tmp_path_factory, venv_env):
    """A git + DVC copy of the project with one 30 s room after a whole `dvc repro` (the image too where a
    builder works), and the params keys each stage read."""
    import shutil

    from gazemimic.packaging.base_image import LOCAL_BASE

    root = tmp_path_factory.mktemp("traced") / "repo"
    root.mkdir()
    for item in ("dvc.yaml", ".dvcignore", "Dockerfile", ".dockerignore", "pyproject.toml", "constraints.txt"):
        shutil.copy2(REPO / item, root / item)
    for item in ("data/formats", "data/rooms", "src"):
        shutil.copytree(REPO / item, root / item, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc"))
    (root / "data/scenarios").mkdir(parents=True)
    shutil.copy2(ROOM_FILE, root / f"data/scenarios/{ROOM}.yaml")
    (root / f"data/scenarios/{STUDY}.yaml").write_text(_tiny_room())
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["scenarios"] = [ROOM]
    raw["studies"] = [ROOM, STUDY]
    raw["simulate"]["participants"] = 9
    raw["windows"]["stride"] = 30
    # two seeds: what reads cv.one_seed and cv.default's seed count runs only with more than one
    raw["cv"].update(k=2, protocols=[raw["cv"]["default"]], seeds=2, paper_leaky=False)
    raw["train"].update(max_epochs=1, patience=1, batch_size=64)
    raw["train"]["pointer"].update(max_epochs=2, patience=1)
    raw["machine"].update(progress_bar=False, processes=1)
    raw["package"].update(
        scenario="pooled",  # the image ships the pointer fit on both studies, laid out for a room with none
        # the image of this run is the ROS 2 variant's (package-variant@ros2, #26 §4): it runs the package
        # command as the default image's stage does, and test_dvc_pipeline builds that one through dvc
        variants=["ros2"],
        tag_prefix=f"localhost/gazemimic-params-test-{os.getpid()}",
        base_image=os.environ.get("GAZEMIMIC_TEST_BASE_IMAGE") or LOCAL_BASE,
    )
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    trace = root.parent / "trace.jsonl"
    env = {k: v for k, v in venv_env.items() if k not in ("MLFLOW_TRACKING_URI", "DVC_ROOT", "DVC_STAGE")}
    env.update(GAZEMIMIC_PARAMS_TRACE=str(trace), DVC_NO_ANALYTICS="1")
    _run(["git", "init", "-q"], root, env)
    _run(["dvc", "init", "-q"], root, env)
    stages, _ = _load(root)
    builder = builder_or_none()
    targets = [n for n in stages if n != "package" and (builder is not None or not builds_image(n))]
    # every stage of the graph: 342 s on a quiet 2-core machine, over 900 s beside two CPU burners and two
    # other workers (scripts/test-under-load), so its hang guard is an hour
    _run(["dvc", "repro", *targets], root, env, timeout=3600)
    if builder is not None:
        from gazemimic.packaging.builders import run

        tag = json.loads((root / "models/image-ros2/image.json").read_text())["tag"]
        run(builder.remove_cmd(tag), 120)
    reads: dict[str, set[str]] = defaultdict(set)
    for line in trace.read_text().splitlines():
        row = json.loads(line)
        reads[row["stage"]].add(row["key"])
    return {"root": root, "stages": {n: stages[n] for n in targets}, "reads": reads}


def _covers(outer: str, inner: str) -> bool:
    """Whether declaring `outer` declares `inner` (the same key, or a section above it)."""
    return inner == outer or inner.startswith(f"{outer}.")


def _templates(found: dict) -> dict[str, tuple[set[str], set[str]]]:
    """stage template (train, frames, ...) -> (keys it declares, keys its instances read)."""
    out: dict[str, tuple[set[str], set[str]]] = {}
    for name, stage in found["stages"].items():
        template = name.split("@")[0]
        declared = {str(p) for d in stage.deps if d.def_path == "params.yaml" for p in d.params}
        read = {k for k in found["reads"].get(name, set()) if k.split(".")[0] not in UNTRACKED}
        old = out.get(template, (set(), set()))
        out[template] = (old[0] | declared, old[1] | read)
    return out


def test_every_stage_ran_and_read_its_params(traced_pipeline):
    assert set(traced_pipeline["stages"]) <= set(traced_pipeline["reads"]) | {"register", "package"}
    assert "*" not in set().union(*traced_pipeline["reads"].values()), "a whole Params dumped: say which keys"


def test_every_key_a_stage_reads_is_declared(traced_pipeline):
    wrong = []
    for template, (declared, read) in sorted(_templates(traced_pipeline).items()):
        missing = sorted(k for k in read if not any(_covers(d, k) for d in declared))
        if missing:
            wrong.append(f"{template}: reads {missing} but does not declare them (declares {sorted(declared)})")
    assert not wrong, "\n".join(wrong)


def test_every_declared_key_is_read(traced_pipeline):
    wrong = []
    for template, (declared, read) in sorted(_templates(traced_pipeline).items()):
        unread = sorted(d for d in declared if not any(_covers(d, k) or _covers(k, d) for k in read))
        if unread:
            wrong.append(f"{template}: declares {unread} but never reads them (reads {sorted(read)})")
    assert not wrong, "\n".join(wrong)


def test_a_six_column_room_went_through_every_stage(traced_pipeline):
    """#24 §1: the room's own width, 6 columns and 3 classes, from the frames to every exported model."""
    import pandas as pd

    from gazemimic.runtime.card import ModelCard
    from gazemimic.runtime.onnx_session import open_session

    root = traced_pipeline["root"]
    frames = pd.read_parquet(root / f"data/processed/{ROOM}/frames.parquet")
    names = ["host_present", "host_azimuth", "host_action", "host_talking", "kettle_sound", "lamp_light"]
    assert [c for c in frames.columns if c in names] == names
    for model in ("lstm", "transformer", "pointer"):
        out = root / "models" / ROOM / model
        card = ModelCard.load(out / "model.json")
        assert card.feature_names == names and card.n_classes == 3
        assert card.class_edges_deg == yaml.safe_load(ROOM_FILE.read_text())["class_edges_deg"]  # its file's
        shape = open_session(out / "model.onnx", batch=True).get_inputs()[0].shape
        assert shape[1:] == [30, 6]
        scores = json.loads((root / "reports/scores" / f"{ROOM}-{model}.json").read_text())
        assert scores
    assert json.loads((root / "models/transfer.json").read_text())


def test_the_pooled_pointer_is_registered_and_shipped_for_a_room_with_no_study(traced_pipeline):
    """#24 §3: the pointer fit on both studies, laid out for data/rooms/lab.yaml (no study), registered as its
    own model with the champion rule on its leave-one-room-out mean, and in the image; the runtime runs it."""
    from gazemimic.config import RuntimeParams
    from gazemimic.runtime.app import build_loop, run_loop
    from gazemimic.runtime.card import ModelCard

    root = traced_pipeline["root"]
    served = root / "models/pooled/pointer"
    card = ModelCard.load(served / "model.json")
    assert card.trained_on == [ROOM, STUDY] and card.targeted_to == card.scenario == "lab"
    metrics = json.loads((served / "metrics.json").read_text())
    rooms = metrics["leave_one_out"]
    assert set(rooms) == {ROOM, STUDY} and rooms[ROOM]["trained_on"] == [STUDY]
    mean = (rooms[ROOM]["test_top1"] + rooms[STUDY]["test_top1"]) / 2
    assert metrics["test_top1"] == pytest.approx(mean, abs=1e-4)
    registry = json.loads((root / "models/registry.json").read_text())["scenarios"]["pooled"]
    assert registry["registered_model"] == "gazemimic-pooled" and registry["aliases"]["champion"] == "1"
    assert registry["versions"][0]["value"] == metrics["test_top1"]
    if builder_or_none() is not None:
        # params package.variants: [ros2] made dvc repro build the ROS 2 image, in its own folder
        image = json.loads((root / "models/image-ros2/image.json").read_text())
        assert image["extras"] == "runtime,ros2" and image["tag"].endswith("-pooled-ros2"), image["tag"]
        assert (root / "models/image-ros2/pooled-ros2.oci.tar").stat().st_size == image["archive_bytes"]
        assert not (root / "models/image").exists(), "the default image's stage was not asked for"
        assert (image["scenario"], image["trained_on"], image["targeted_to"]) == ("pooled", [ROOM, STUDY], "lab")
        assert image["model_sha256"] == card.onnx_sha256 and image["lineage"]["registered_model"] == "gazemimic-pooled"
    log_path = root.parent / "lab.jsonl"
    loop = build_loop(
        served / "model.onnx", "replay:", "sim", RuntimeParams(), duration_s=20.0, speed=500, log_path=log_path
    )
    summary = run_loop(loop)
    recs = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines()]
    assert summary.steps == len(recs) == 200
    assert {r["attended"] for r in recs if r["state"] == "model"} <= {"a", "b", "c", "door", "phone", "ahead"}
