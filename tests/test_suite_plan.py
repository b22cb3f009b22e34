"""How `make test` shares the suite between its workers (tests/conftest.py): every module that builds
a real image is on the one worker of the image builds, and a module goes to a worker whole."""

from __future__ import annotations

import re

from tests.conftest import ONE_WORKER, REPO, _unit

# what builds an image for real: the packaging fixtures, or the builder that works here (a DVC run of the
# package stage asks for it first, so that it is skipped where none works)
BUILDS_AN_IMAGE = re.compile(r"\bpackaged(_ros2)?\b|builder_or_none\(\)")


def test_every_module_that_builds_an_image_shares_the_image_worker():
    building = {
        p.relative_to(REPO).as_posix()
        for p in (REPO / "tests").rglob("test_*.py")
        if BUILDS_AN_IMAGE.search(p.read_text(encoding="utf-8"))
    }
    assert "tests/packaging/test_image.py" in building and "tests/test_dvc_params.py" in building
    assert building <= set(ONE_WORKER["image"]), sorted(building - set(ONE_WORKER["image"]))


def test_a_module_is_one_unit_and_the_image_modules_are_one():
    assert _unit("tests/runtime/test_loop.py::test_a[x::y]") == _unit("tests/runtime/test_loop.py::test_b")
    assert _unit("tests/runtime/test_loop.py::test_a") != _unit("tests/runtime/test_udp.py::test_a")
    assert {_unit(f"{m}::test_x") for m in ONE_WORKER["image"]} == {"image"}
