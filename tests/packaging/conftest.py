"""Fixtures of the packaging tests: the hand-made test model (tests/runtime/salience_model.py) exported
as models/scenario2/lstm/, and for the `image` tests a real build with the builder found here.

The image tests skip when no builder works, unless GAZEMIMIC_IMAGE_TESTS=require (.ci/run and the
test workflow set it), where that is a failure. GAZEMIMIC_TEST_BASE_IMAGE picks the base (default:
the local Debian base, made with debootstrap when the builder's store lacks it)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RUNTIME_TESTS = REPO / "tests" / "runtime"
if str(RUNTIME_TESTS) not in sys.path:
    sys.path.insert(0, str(RUNTIME_TESTS))  # salience_model, rt_helpers, naoqi_standin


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


@pytest.fixture(scope="session")
def packaged(tmp_path_factory, test_models, image_builder):
    """`gazemimic package` for real (run_package): image.json's content, plus the runner builder."""
    import time

    from gazemimic.config import load_params
    from gazemimic.packaging.base_image import LOCAL_BASE
    from gazemimic.packaging.builders import image_runner, run
    from gazemimic.packaging.stage import run_package

    root = tmp_path_factory.mktemp("package")
    lines: list[str] = []
    t0 = time.monotonic()
    info = run_package(load_params(REPO / "params.yaml"), root / "image", scenario="scenario2", model="lstm",
                       models_dir=test_models, base_image=os.environ.get("GAZEMIMIC_TEST_BASE_IMAGE") or LOCAL_BASE,
                       base_dir=root / "base", tag_prefix=f"localhost/gazemimic-runtime-test-{os.getpid()}", source=REPO,
                       builder=image_builder, echo=lines.append)
    info["_seconds"] = time.monotonic() - t0
    info["_lines"] = lines
    info["_out"] = root / "image"
    runner = image_runner(image_builder)
    info["_runner"] = runner
    print("\n".join(lines), file=sys.stderr)
    yield info
    run(image_builder.remove_cmd(info["tag"]), 120)
