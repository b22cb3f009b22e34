"""Opening an exported model with onnxruntime: the one place that builds an `InferenceSession`.

The runtime's decision loop (`loop.Decider`, which the offline replays drive too), the export stage's
parity and held-out checks, the transfer scores and the model card's metadata read all open their
sessions here. onnxruntime is imported when a session is opened, not with this module, so importing
the runtime's modules stays cheap.
"""

from __future__ import annotations

from pathlib import Path

PROVIDERS = ["CPUExecutionProvider"]  # the CPU on any onnxruntime build (a GPU build requires the providers named)


def open_session(path: Path | str, *, batch: bool = False):
    """An onnxruntime CPU session of the ONNX file at `path`; onnxruntime's own errors propagate.

    By default with the options the robot loop has always used: it scores one window per step at
    10 Hz, where a pool of threads would only spin between steps and take the CPU from perception,
    so one thread, sequential, no spinning, and onnxruntime's log at errors only. `batch=True` keeps
    onnxruntime's defaults (an intra-op thread per core, warnings logged), which the pipeline's checks
    (export parity, held-out and transfer scores, thousands of windows a call) and the model card's
    metadata read have always used.
    """
    import onnxruntime as ort

    if batch:
        return ort.InferenceSession(str(path), providers=PROVIDERS)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return ort.InferenceSession(str(path), opts, providers=PROVIDERS)
