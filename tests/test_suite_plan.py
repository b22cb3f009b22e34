"""How `make test` shares the suite between its workers (tests/conftest.py): the modules that read the
packaging fixtures' images share one worker (each image is built once), and a module goes to a worker
whole."""

from __future__ import annotations

import re
from pathlib import Path

from tests.conftest import ONE_WORKER, REPO, _unit

# the session-scoped images of tests/packaging/conftest.py
READS_THE_PACKAGED_IMAGES = re.compile(r"\bpackaged(_ros2)?\b")


def test_every_module_that_reads_the_packaged_images_shares_one_worker():
    reading = {
        p.relative_to(REPO).as_posix()
        for p in (REPO / "tests").rglob("test_*.py")
        if p.name != Path(__file__).name and READS_THE_PACKAGED_IMAGES.search(p.read_text(encoding="utf-8"))
    }
    assert "tests/packaging/test_image.py" in reading and "tests/packaging/test_image_ros2.py" in reading
    assert reading <= set(ONE_WORKER["packaged"]), sorted(reading - set(ONE_WORKER["packaged"]))


def test_a_module_is_one_unit_and_the_packaged_modules_are_one():
    assert _unit("tests/runtime/test_loop.py::test_a[x::y]") == _unit("tests/runtime/test_loop.py::test_b")
    assert _unit("tests/runtime/test_loop.py::test_a") != _unit("tests/runtime/test_udp.py::test_a")
    assert {_unit(f"{m}::test_x") for m in ONE_WORKER["packaged"]} == {"packaged"}
    assert _unit("tests/test_dvc_params.py::test_x") != _unit("tests/packaging/test_image.py::test_x")


def test_the_longest_units_are_units_of_this_suite_and_go_out_first():
    from tests.conftest import LONGEST_FIRST, pytest_collection_modifyitems

    modules = {p.relative_to(REPO).as_posix() for p in (REPO / "tests").rglob("test_*.py")}
    assert set(LONGEST_FIRST) <= modules | set(ONE_WORKER), sorted(set(LONGEST_FIRST) - modules - set(ONE_WORKER))

    class Item:
        def __init__(self, nodeid: str, slow: bool = False):
            self.nodeid, self.slow = nodeid, slow

        def get_closest_marker(self, name: str):
            return name == "slow" and self.slow or None

    items = [
        Item("tests/data/test_frames.py::test_a"),
        Item("tests/data/test_simulate_race.py::test_a", slow=True),
        Item("tests/packaging/test_image.py::test_a"),
        Item("tests/test_dvc_params.py::test_b"),
        Item("tests/test_dvc_params.py::test_a"),
    ]
    pytest_collection_modifyitems(None, items)
    assert [i.nodeid for i in items] == [
        "tests/test_dvc_params.py::test_b",  # the longest first, its own tests in their order
        "tests/test_dvc_params.py::test_a",
        "tests/packaging/test_image.py::test_a",
        "tests/data/test_simulate_race.py::test_a",  # then the slow ones
        "tests/data/test_frames.py::test_a",
    ]
