"""Analysis test fixtures: the runtime tests' small pointer model (tests/runtime/pointer_model.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

RUNTIME_TESTS = Path(__file__).resolve().parents[1] / "runtime"


@pytest.fixture(scope="session")
def pointer_model(tmp_path_factory) -> Path:
    """An untrained pointer for scenario 2 with its `attention` output and card (built once per session)."""
    pytest.importorskip("torch")
    if str(RUNTIME_TESTS) not in sys.path:
        sys.path.insert(0, str(RUNTIME_TESTS))
    import pointer_model as pm

    return pm.build(tmp_path_factory.mktemp("pointer_model"))
