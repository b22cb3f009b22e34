"""The one onnxruntime session opener: the loop's options by default, onnxruntime's own for batch work."""

from __future__ import annotations

import subprocess
import sys

from gazemimic.runtime.card import verified_card
from gazemimic.runtime.loop import Decider
from gazemimic.runtime.onnx_session import open_session


def _options(session) -> tuple:
    o = session.get_session_options()
    try:
        spinning = o.get_session_config_entry("session.intra_op.allow_spinning")
    except RuntimeError:  # not set: onnxruntime's default (spinning allowed)
        spinning = None
    return (o.intra_op_num_threads, o.inter_op_num_threads, str(o.execution_mode), o.log_severity_level, spinning)


def test_the_runtime_options_and_the_batch_defaults(salience_model):
    runtime = open_session(salience_model)
    assert _options(runtime) == (1, 1, "ExecutionMode.ORT_SEQUENTIAL", 3, "0")
    assert runtime.get_providers() == ["CPUExecutionProvider"]
    batch = open_session(salience_model, batch=True)
    assert _options(batch) == (0, 0, "ExecutionMode.ORT_SEQUENTIAL", -1, None)  # onnxruntime's own
    assert batch.get_providers() == ["CPUExecutionProvider"]
    decider = Decider(salience_model, verified_card(salience_model))
    assert _options(decider.session) == _options(runtime)


def test_importing_the_module_does_not_load_onnxruntime():
    code = "import sys, gazemimic.runtime.onnx_session; print('onnxruntime' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"
