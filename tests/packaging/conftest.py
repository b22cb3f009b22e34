"""Fixtures of the packaging tests: the hand-made test model (tests/runtime/salience_model.py) exported
as models/scenario2/lstm/, and for the `image` tests a real build with the builder found here.

The image tests skip when no builder works, unless GAZEMIMIC_IMAGE_TESTS=require (.ci/run and the
test workflow set it), where that is a failure. GAZEMIMIC_TEST_BASE_IMAGE picks the base (default:
the local Debian base, made with debootstrap when the builder's store lacks it). `packaged` is the
default image (extras `runtime`); `packaged_ros2` the ROS 2 variant (`--extras runtime,ros2`), built
after it on the same base."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RUNTIME_TESTS = REPO / "tests" / "runtime"
# image_helpers beside this file; salience_model, rt_helpers and naoqi_standin in tests/runtime
for _path in (Path(__file__).resolve().parent, RUNTIME_TESTS):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))


@pytest.fixture(scope="session")
def test_models(tmp_path_factory) -> Path:
    """A models/ folder with scenario2/lstm/model.onnx + model.json (the salience test model)."""
    import salience_model

    root = tmp_path_factory.mktemp("pkg_models") / "models"
    salience_model.build(root / "scenario2" / "lstm")
    return root


@pytest.fixture(scope="session")
def image_builder():
    from gazemimic.errors import GazemimicError
    from gazemimic.packaging.builders import find_builder

    try:
        return find_builder()
    except GazemimicError as exc:
        if os.environ.get("GAZEMIMIC_IMAGE_TESTS") == "require":
            pytest.fail(f"GAZEMIMIC_IMAGE_TESTS=require: {exc}")
        pytest.skip(str(exc))


def _package(
    tmp_path_factory,
    test_models,
    image_builder,
    *,
    extras: str = "runtime",
    base_image: str | None = None,
    name: str = "package",
):
    """`gazemimic package` for real (run_package): image.json's content, plus the runner builder (the image is
    removed again after the session)."""
    import time

    from image_helpers import image_runner

    from gazemimic.config import load_params
    from gazemimic.packaging.base_image import LOCAL_BASE
    from gazemimic.packaging.stage import run_package

    root = tmp_path_factory.mktemp(name)
    lines: list[str] = []
    t0 = time.monotonic()
    info = run_package(
        load_params(REPO / "params.yaml"),
        root / "image",
        scenario="scenario2",
        model="lstm",
        models_dir=test_models,
        base_image=base_image or os.environ.get("GAZEMIMIC_TEST_BASE_IMAGE") or LOCAL_BASE,
        base_dir=root / "base",
        tag_prefix=f"localhost/gazemimic-runtime-test-{os.getpid()}",
        source=REPO,
        builder=image_builder,
        extras=extras,
        echo=lines.append,
    )
    info["_seconds"] = time.monotonic() - t0
    info["_lines"] = lines
    info["_out"] = root / "image"
    info["_runner"] = image_runner(image_builder)
    print("\n".join(lines), file=sys.stderr)
    return info


@pytest.fixture(scope="session")
def packaged(tmp_path_factory, test_models, image_builder):
    """The default image (extras `runtime`), as the dvc stage builds it."""
    from gazemimic.packaging.builders import run

    info = _package(tmp_path_factory, test_models, image_builder)
    yield info
    run(image_builder.remove_cmd(info["tag"]), 120)


@pytest.fixture(scope="session")
def packaged_ros2(tmp_path_factory, test_models, image_builder, packaged):
    """The ROS 2 variant (`--extras runtime,ros2`), on the base the default image was built on (found in
    the builder's store, not made again); built after it, so that both tags are in the store together."""
    from gazemimic.packaging.builders import run

    info = _package(
        tmp_path_factory,
        test_models,
        image_builder,
        extras="runtime,ros2",
        base_image=packaged["base_image"],
        name="package_ros2",
    )
    yield info
    run(image_builder.remove_cmd(info["tag"]), 120)
