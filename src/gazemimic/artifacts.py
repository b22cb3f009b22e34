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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for open()
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
        finally:
            os.close(fd)
    return Path(path)


def fsync_file(path: Path | str) -> None:
    """Flush a written file to disk (before it is renamed over an output)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path beside `path`, for a library that writes a file by name (matplotlib, pyarrow,
    numpy, torch): when the block ends without error the file is flushed to disk and renamed over
    `path`; when it fails, the temporary file is removed and `path` stays as it was. The temporary name
    keeps the suffix (matplotlib picks the format by it) and starts with a dot (no glob of outputs sees it)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise GazemimicError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: Path | str, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: Path | str, value: Any, *, indent: int = 2) -> Path:
    """`value` as JSON (the layout every stage's JSON has had: `indent` spaces, a final newline)."""
    return write_text(path, json.dumps(value, indent=indent) + "\n")


def output_folder(path: Path | str) -> Path:
    """An output folder, made if missing; one line for a path that is a file, or a folder that cannot
    be made (#27 case 18: `simulate --out FILE` ended in a FileExistsError traceback)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise GazemimicError(f"{path}: is a file, not a folder: give an output folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GazemimicError(f"{path}: cannot make the output folder: {exc.strerror or exc}") from None
    return path


LOCK_FILE = ".gazemimic.lock"


class FolderLock:
    """`with FolderLock(folder, "ingest"):` one run at a time writes `folder` (#27 case 6: two ingests into
    one folder blended their samples). A second run is refused at once, in one line naming the first
    one's PID; the lock is the kernel's (flock), so a run that is killed releases it, and the lock file is
    removed when the run ends. Where flock does not exist (Windows), the folder is not locked.

    `waiting`: a second run waits its turn instead, after calling `waiting(the first one's PID)` once (the
    image store's turns: packaging.builders.store_lock). `name`: the lock file's name in `folder`."""

    def __init__(
        self,
        folder: Path | str,
        what: str,
        *,
        name: str = LOCK_FILE,
        waiting: Callable[[str], None] | None = None,
    ):
        self.path = Path(folder) / name
        self.what = what
        self.waiting = waiting
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        said = False
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise GazemimicError(f"{self.path}: cannot lock the folder: {exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode("ascii", "replace").strip() or "unknown"
                if self.waiting is None:
                    os.close(fd)
                    raise GazemimicError(
                        f"{self.path.parent}: another {self.what} is writing this folder (pid {holder}); "
                        "wait for it to end, or write elsewhere"
                    ) from None
                if not said:
                    self.waiting(holder)
                    said = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            # the file may have been removed by the run that held it between our open and our lock: then
            # this lock is on a file nobody else sees, and the newest file is tried instead
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:  # a full disk: the lock holds all the same; a second run just cannot name this one
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)  # while still held: a run that opens it now sees another inode
        os.close(self._fd)
        self._fd = None
