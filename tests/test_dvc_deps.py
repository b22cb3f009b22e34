"""dvc.yaml's code deps are exactly the code each stage runs (issue #25 §1).

A stage's command is `gazemimic <subcommand>`, which runs `gazemimic.cli` and the subcommand's module
in `gazemimic.stages`: the static import closure of those two (`gazemimic.imports`) is the code the
stage runs. Its `src/` deps in dvc.yaml must cover that closure and nothing more (a folder only where
every module in it is in the closure), so that a change to any of it reruns the stage and a change to
anything else does not. `package` also ships the runtime's closure in its image. Then DVC itself, on a
pipeline run with a stand-in `gazemimic`, is asked which stages an edit marks changed.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gazemimic.cli import COMMANDS
from gazemimic.imports import builds_image, files_under, image_sources, shortest_listing, stage_code
from tests.test_dvc_graph import _load, _paths, _pipeline_copy, _stand_in_env

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"


def _rel(paths) -> set[str]:
    return {p.relative_to(REPO).as_posix() for p in paths}


def expected_code(command: str, stage_name: str) -> set[str]:
    return _rel(stage_code(command, image=builds_image(stage_name)))


def _declared(stage) -> list[str]:
    return [d for d in _paths(stage)[0] if d.startswith("src/")]


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    root = _pipeline_copy(tmp_path_factory.mktemp("deps") / "repo", ["scenario1", "scenario2"], None)
    raw = yaml.safe_load((root / "params.yaml").read_text())
    raw["package"]["variants"] = ["ros2"]  # the image variant's stage too (none while `variants` is [])
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    found, _ = _load(root)
    assert "package-variant@ros2" in found
    return found


def test_every_stage_lists_exactly_the_code_it_runs(stages):
    wrong = []
    for name, stage in sorted(stages.items()):
        argv = shlex.split(stage.cmd)
        assert argv[0] == "gazemimic" and argv[1] in COMMANDS, name
        declared = set().union(set(), *(files_under(REPO, d) for d in _declared(stage)))
        expected = expected_code(argv[1], name.split("@")[0])
        if declared != expected:
            wrong.append(
                f"{name} (gazemimic {argv[1]}): runs but does not list {sorted(expected - declared)}; "
                f"lists but does not run {sorted(declared - expected)}"
            )
    assert not wrong, "run scripts/dvc-code-deps:\n" + "\n".join(wrong)


def test_the_listing_is_the_shortest_one(stages):
    """A folder stands for its files only where the stage runs all of them, and no file is listed twice."""
    for name, stage in stages.items():
        declared = _declared(stage)
        expected = expected_code(shlex.split(stage.cmd)[1], name.split("@")[0])
        assert declared == shortest_listing(expected, REPO), name


def test_the_generator_agrees_with_the_test():
    out = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "dvc-code-deps"), "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr


def test_the_runtime_image_ships_no_training_code():
    shipped = _rel(image_sources(SRC))
    for heavy in ("training", "models", "evaluation", "export", "analysis", "packaging"):
        assert not [f for f in shipped if f.startswith(f"src/gazemimic/{heavy}/")], heavy
    assert "src/gazemimic/stages/robot.py" in shipped and "src/gazemimic/runtime/health.py" in shipped


def test_an_edit_marks_exactly_the_stages_that_run_the_edited_code(tmp_path):
    """After a whole `dvc repro` (stand-in commands), one comment line appended to a file: `dvc status`
    names the stages whose closure holds it, and none for README.md."""
    root = _pipeline_copy(tmp_path / "repo", ["scenario2"], None, with_src=True)
    found, _ = _load(root)
    env, _ = _stand_in_env(tmp_path, root, found)
    out = subprocess.run(["dvc", "repro"], cwd=root, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]

    def changed() -> set[str]:
        status = subprocess.run(
            ["dvc", "status", "--json"], cwd=root, env=env, capture_output=True, text=True, timeout=300
        )
        assert status.returncode == 0, status.stderr[-3000:]
        return set(json.loads(status.stdout)) - {"register"}  # always_changed: DVC cannot see the MLflow store

    assert changed() == set()
    readme = root / "README.md"
    readme.write_text(readme.read_text() + "\nan edit\n")
    assert changed() == set()
    for rel in ("src/gazemimic/data/frames.py", "src/gazemimic/data/scene.py", "src/gazemimic/config.py"):
        path = root / rel
        before = path.read_text()
        path.write_text(before + "# an edit\n")
        marked = changed()
        runs = {n for n, s in found.items() if rel in expected_code(shlex.split(s.cmd)[1], n.split("@")[0])}
        runs.discard("register")
        assert marked == runs, rel
        for kind in ("augment", "train", "export"):
            assert any(n.startswith(f"{kind}@") for n in marked), (rel, kind)
        path.write_text(before)
    assert changed() == set()
