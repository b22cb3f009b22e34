"""The input folder: which entries are logs to read (without opening them), participant ids, names
shown escaped, and a log's bytes (decompressed, bounded)."""

from __future__ import annotations

import gzip
import os
import re
import stat
import zlib
from dataclasses import dataclass
from pathlib import Path

from gazemimic.data.ingest.report import FileReport, Unusable, quarantined_report

INPUT_SUFFIXES: tuple[str, ...] = (".csv.gz", ".csv", ".txt")
# Participant ids become file names, log lines and Parquet values downstream.
SAFE_PARTICIPANT = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def participant_id(file_name: str) -> str:
    """`P01.csv.gz` -> `P01`: the name without its .csv / .txt / .gz endings."""
    name = file_name
    while True:
        stem, dot, ext = name.rpartition(".")
        if dot and stem and ext.lower() in {"csv", "txt", "gz"}:
            name = stem
        else:
            return name


def display_name(name: str) -> str:
    """A file name as one printable UTF-8 line: bytes that are not UTF-8 as \\xNN, control characters
    escaped. The report, the log and the quarantine copy all use it."""
    text = os.fsencode(name).decode("utf-8", "backslashreplace")
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


@dataclass(frozen=True)
class InputEntry:
    """One `*.csv`, `*.txt` or `*.csv.gz` entry of the input folder, and what the stage does with it."""

    path: Path
    name: str  # display_name(path.name)
    problem: str | None = None  # why it is not read; None: read it
    status: str = "quarantined"  # for a problem: "quarantined" (a log that is refused) or "skipped" (not a log)
    copyable: bool = True  # may be copied into quarantine/ (never a link out of the input folder)

    def report(self) -> FileReport:
        participant = display_name(participant_id(self.path.name))
        return quarantined_report(self.name, participant, self.problem or "", self.status)


_NOT_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def input_entry(path: Path, root: Path) -> InputEntry:
    """Decide, without opening it, whether an entry is read: a FIFO would block, a link may lead anywhere."""
    name = display_name(path.name)
    try:
        st = path.lstat()
        if stat.S_ISLNK(st.st_mode):
            target = Path(os.path.realpath(path))
            if not target.exists():
                return InputEntry(path, name, "a dangling symbolic link", "skipped", False)
            if not target.is_relative_to(root):
                return InputEntry(
                    path,
                    name,
                    f"a symbolic link to {display_name(str(target))}, outside the input folder: not read",
                    "quarantined",
                    False,
                )
            st = target.stat()
    except OSError as exc:
        return InputEntry(path, name, f"cannot inspect: {exc.strerror or exc}", "skipped", False)
    kind = next((what for test, what in _NOT_REGULAR if test(st.st_mode)), None)
    if kind is not None or not stat.S_ISREG(st.st_mode):
        return InputEntry(path, name, f"{kind or 'not a regular file'}, not a log file", "skipped", False)
    pid = participant_id(path.name)
    if not SAFE_PARTICIPANT.fullmatch(pid):
        return InputEntry(
            path,
            name,
            f"participant id '{display_name(pid)}' is not safe: an id is 1-64 ASCII letters, "
            "digits, '_', '.' or '-', starting with a letter or digit (rename the file)",
        )
    return InputEntry(path, name)


def list_inputs(input_dir: Path) -> list[InputEntry]:
    """The log entries of a folder, sorted by name so the output order does not depend on the file system.

    A symbolic link to a file that another entry already reads (a log of the folder itself, or the
    target of an earlier link) is skipped: one recording would count as two participants (#27 case 16).
    """
    root = input_dir.resolve()
    paths = sorted(p for p in input_dir.iterdir() if p.name.lower().endswith(INPUT_SUFFIXES))
    entries = [input_entry(p, root) for p in paths]
    readers: dict[str, str] = {}  # resolved path -> the name of the entry that reads it
    for e in sorted(entries, key=lambda e: e.path.is_symlink()):  # the files themselves first, then links
        if e.problem is None:
            readers.setdefault(os.path.realpath(e.path), e.name)
    return [_link_to_another(e, readers) for e in entries]


def _link_to_another(entry: InputEntry, readers: dict[str, str]) -> InputEntry:
    if entry.problem is not None or not entry.path.is_symlink():
        return entry
    reader = readers[os.path.realpath(entry.path)]
    if reader == entry.name:
        return entry
    why = f"a symbolic link to the same file as {reader}, which is read: not read twice"
    return InputEntry(entry.path, entry.name, why, "skipped", False)


def _too_big(limit: int) -> Unusable:
    return Unusable(f"more than {limit / 1e6:g} MB of data (ingest.max_file_mb): not read")


def read_source(path: Path, max_bytes: int | None = None) -> bytes:
    """The file's bytes, decompressed for .gz, refused unread beyond max_bytes (decompressed)."""
    gz = path.name.lower().endswith(".gz")
    try:
        if max_bytes is not None and not gz and path.stat().st_size > max_bytes:
            raise _too_big(max_bytes)
        if not gz:
            return path.read_bytes()
        with gzip.open(path, "rb") as f:
            # a bounded read: a 2 MB bomb that inflates to 4 GB never gets its 4 GB
            data = f.read(max_bytes + 1) if max_bytes is not None else f.read()
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise Unusable(f"not a valid gzip file: {exc}") from None
    except OSError as exc:
        raise Unusable(f"cannot read: {exc.strerror or exc}") from None
    if max_bytes is not None and len(data) > max_bytes:
        raise _too_big(max_bytes)
    return data
