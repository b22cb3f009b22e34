"""The files the stages write: their names, and the one way they are written.

Every output goes to a temporary file beside its target, is flushed to disk and then renamed over the
target (`os.replace`, atomic on POSIX): a stage that fails or is killed half-way leaves the previous
file whole, and a reader never sees half of one. A failed write (a full disk, a read-only folder) is
one GazemimicError naming the file, and the temporary file is removed. Standard library only.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

from gazemimic.errors import GazemimicError

# a model folder models/<scenario>/<model>/ (and a re-targeted one, models/transfer/<from>-<to>/)
CHECKPOINT = "model.ckpt"
ONNX = "model.onnx"
CARD = "model.json"
PARITY = "parity.json"
TRAIN_SUMMARY = "train.json"
METRICS = "metrics.json"
PREDICTIONS = "predictions.parquet"
# models/registry.json: what `register` decided, and what `package` reads
REGISTRY = "registry.json"


def write_bytes(path: Path | str, data: bytes) -> Path:
    """`data` as the whole content of `path`, atomically (temp file + fsync + rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for open()
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise GazemimicError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: Path | str, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: Path | str, value: Any, *, indent: int = 2) -> Path:
    """`value` as JSON (the layout every stage's JSON has had: `indent` spaces, a final newline)."""
    return write_text(path, json.dumps(value, indent=indent) + "\n")
