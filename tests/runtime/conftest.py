"""Runtime test fixtures: the hand-made salience model, a small pointer model (two outputs), a
stand-in NAOqi in its own process (real libqi on loopback). Helpers live in rt_helpers.py."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # rt_helpers, kinect_synth, salience_model, pointer_model, naoqi_standin

from rt_helpers import StandIn, free_port  # noqa: E402


@pytest.fixture(scope="session")
def salience_model(tmp_path_factory) -> Path:
    """tests/runtime/salience_model.py exported to ONNX with its card (built once per session)."""
    import salience_model as sm

    return sm.build(tmp_path_factory.mktemp("salience_model"))


@pytest.fixture(scope="session")
def pointer_model(tmp_path_factory) -> Path:
    """tests/runtime/pointer_model.py: an untrained pointer with its `attention` output and card."""
    pytest.importorskip("torch")
    import pointer_model as pm

    return pm.build(tmp_path_factory.mktemp("pointer_model"))


@pytest.fixture
def standin(tmp_path):
    s = StandIn(free_port(), tmp_path)
    s.start()
    yield s
    s.kill()
