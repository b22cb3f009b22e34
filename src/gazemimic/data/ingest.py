"""The `ingest` stage: raw head-tracking logs (one file per participant) -> validated samples.parquet.

Every `*.csv`, `*.txt` and `*.csv.gz` in the input folder is one participant (the id is the file name
without those endings). Each file is read with pyarrow's CSV reader as laid out by a `FormatProfile`,
cleaned row by row, and the kept rows of all files go to one `samples.parquet`:

    participant (string), time_s (float64), yaw_deg, pitch_deg, roll_deg (float64, signed degrees in
    (-180, 180], 0 = straight ahead, + = right / Unity's sign for pitch and roll), tracked (bool, always
    true for kept rows), source_row (int64, the 1-based physical line in the source file).

When the profile maps no pitch or roll column, those columns are written as 0.0.

Which entries are read. Every entry is looked at without being opened: a symbolic link that resolves
outside the input folder is quarantined by name, never read or copied; a dangling link, a folder, a
FIFO or a device named like a log is listed as `skipped` with its reason (and does not count as a
file); a file whose participant id is not SAFE_PARTICIPANT (1-64 ASCII letters, digits, `_ . -`) is
quarantined. A file over `ingest.max_file_mb` (decompressed; a .gz is inflated only that far) is
quarantined unread. Names are shown escaped (`display_name`), so a newline or a byte that is not
UTF-8 in a name cannot break a log line or the report.

Cleaning rules. Each dropped row is attributed to the FIRST rule it fails, in this fixed order
(`RULES`), and counted per file in ingest_report.json:

1. overlong_line         a line over MAX_LINE_BYTES (64 KiB; a log line is well under 1 KiB).
2. truncated_final_line  the last physical line has no newline terminator and has the wrong number of
                         fields or a field that does not parse (a logger stopped mid-write).
3. unparseable           the wrong number of fields, an empty line, or a mapped field that is empty,
                         not a number (an integer for ns / dotnet_ticks times; 0/1 or true/false for
                         `tracked`), not finite, or an angle beyond +-MAX_ABS_ANGLE (1e4).
4. outlier_timestamp     a glitched time: up to MAX_OUTLIER_RUN rows more than TIME_JUMP_S (1 s) outside
                         the times of the rows around them, or a last row an hour after the one before.
5. duplicate_timestamp   the same time as an earlier row (the first one is kept).
6. backwards_timestamp   a time not after the latest earlier row's (the out-of-order rows are dropped,
                         the rows after them are kept once time passes the latest again).
7. tracking_lost         `tracked` false, a quaternion whose norm is off 1 by more than 1e-3, or an
                         orientation repeated bit-for-bit over 0.5 s or more (the first row of such a run
                         is the last real pose and is kept; its held copies are dropped).

Rules 4-7 only look at the rows that passed the rules before them, so for example a frozen run is
measured on rows that are already in time order. For every file, rows kept + rows dropped = rows read
(every physical line after `skip_rows` and the header), checked in code.

A logger restart (time goes back by more than 1 s and goes on from there for RESTART_MIN_ROWS rows)
quarantines the file: its two parts cannot be placed on one timeline without guessing the gap. A file
that keeps rows but loses more than `ingest.max_drop_fraction` of them is `degraded`: written, and
named with its main rule in a WARNING and in the report. A file of euler yaw that all lies within
+-2 pi under `angle_unit: deg` gets a "looks like radians" warning in the report.

A file that cannot be used at all (empty, not text, a column the profile maps is missing, no row
survives the rules) is quarantined: copied to OUTPUT/quarantine/ with its reason in the report. The
stage fails, after writing the report, only when no file is usable or more than `max_bad_fraction`
of the files are quarantined. An output folder that cannot be written is refused before any work.
"""

from __future__ import annotations

import csv
import gzip
import json
import logging
import math
import os
import re
import shutil
import stat
import tempfile
import zlib
from collections import Counter, deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from gazemimic.config import FormatProfile
from gazemimic.data.angles import QUATERNION_NORM_TOLERANCE, quaternion_norm, wrap180, yaw_pitch_roll_from_quaternion
from gazemimic.errors import GazemimicError, located

log = logging.getLogger("gazemimic.ingest")

RULES: tuple[str, ...] = (
    "overlong_line",
    "truncated_final_line",
    "unparseable",
    "outlier_timestamp",
    "duplicate_timestamp",
    "backwards_timestamp",
    "tracking_lost",
)
# Row codes: 0 = kept, i + 1 = dropped by RULES[i].
_KEPT = 0
_OVERLONG, _TRUNCATED, _UNPARSEABLE, _OUTLIER, _DUPLICATE, _BACKWARDS, _TRACKING = range(1, len(RULES) + 1)

SAMPLES_FILE = "samples.parquet"
REPORT_FILE = "ingest_report.json"
QUARANTINE_DIR = "quarantine"
INPUT_SUFFIXES: tuple[str, ...] = (".csv.gz", ".csv", ".txt")

EXAMPLES_PER_RULE = 3
FROZEN_MIN_S = 0.5
# A log line is well under 1 KiB; a longer one is damage (and would straddle pyarrow's read blocks).
MAX_LINE_BYTES = 1 << 16
# |angle| beyond this is no head pose in any unit (Unity writes [0, 360) degrees, or radians).
MAX_ABS_ANGLE = 1e4
# A time this far outside the times around it is a glitch or a restart, not clock jitter.
TIME_JUMP_S = 1.0
MAX_OUTLIER_RUN = 3  # at most this many glitched rows in a row are dropped as outliers
LAST_ROW_GAP_S = 3600.0  # a last row this long after the one before it is a glitch, not a pause
RESTART_MIN_ROWS = 10  # a jump back followed by at least this many rows is a logger restart
# Participant ids become file names, log lines and Parquet values downstream.
SAFE_PARTICIPANT = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")

SAMPLES_SCHEMA = pa.schema(
    [
        ("participant", pa.string()),
        ("time_s", pa.float64()),
        ("yaw_deg", pa.float64()),
        ("pitch_deg", pa.float64()),
        ("roll_deg", pa.float64()),
        ("tracked", pa.bool_()),
        ("source_row", pa.int64()),
    ]
)
# The same in memory, with the participant dictionary-encoded: one id per file, so building and writing
# it never touches millions of strings. samples.parquet still reads back as SAMPLES_SCHEMA.
SAMPLES_TABLE_SCHEMA = SAMPLES_SCHEMA.set(0, pa.field("participant", pa.dictionary(pa.int32(), pa.string())))

# Divisors rather than factors: x / 1000 is correctly rounded, x * 0.001 is not.
_SECONDS_DIVISOR: dict[str, float] = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9, "dotnet_ticks": 1e7}
# 18-19 digit counts do not survive float64, so they are read and subtracted as integers.
_INTEGER_TIME_UNITS = frozenset({"ns", "dotnet_ticks"})

_BINARY_CHECK_BYTES = 1 << 16
_SNIFF_BYTES = 1 << 14
_SNIFF_LINES = 32
_SNIFF_CANDIDATES = ("\t", ";", ",")  # tab and semicolon first: a comma may be a decimal comma
_CONTROL_BYTES = bytes(sorted(set(range(0, 32)) - {9, 10, 12, 13} | {127}))
_UTF8_BOM = b"\xef\xbb\xbf"
_SPACE_EDGES = re.compile(rb"(?m)^ +| +(?=\r?$)")
_SPACE_RUNS = re.compile(rb" {2,}")
_INTEGER_TEXT = re.compile(r"[+-]?\d{1,18}")
_TRUE_TEXT = frozenset({"1", "true"})
_FALSE_TEXT = frozenset({"0", "false"})


class Unusable(Exception):
    """A file that cannot be used at all; the message is the quarantine reason."""


class LineTooLong(Exception):
    """pyarrow met a line longer than its read block: blank the over-long lines and read again."""


# --- report ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DropExample:
    row: int
    rule: str
    field: str | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"row": self.row, "rule": self.rule, "field": self.field, "reason": self.reason}


@dataclass
class FileReport:
    file: str
    participant: str
    status: str  # "ok" | "degraded" (kept, but lost more than max_drop_fraction) | "quarantined" | "skipped"
    reason: str | None
    rows_read: int
    rows_kept: int
    dropped: dict[str, int]
    examples: list[DropExample] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        # The accounting promise of the stage: nothing is dropped without being counted.
        if self.rows_kept + sum(self.dropped.values()) != self.rows_read:
            raise AssertionError(
                f"{self.file}: rows kept {self.rows_kept} + dropped {self.dropped} != rows read {self.rows_read}"
            )

    @property
    def rows_dropped(self) -> int:
        return sum(self.dropped.values())

    @property
    def usable(self) -> bool:
        return self.status in ("ok", "degraded")

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.file,
            "participant": self.participant,
            "status": self.status,
            "reason": self.reason,
            "rows_read": self.rows_read,
            "rows_kept": self.rows_kept,
            "dropped": dict(self.dropped),
            "examples": [e.to_json() for e in self.examples],
            "warnings": list(self.warnings),
        }


def _no_drops() -> dict[str, int]:
    return dict.fromkeys(RULES, 0)


def quarantined_report(file: str, participant: str, reason: str, status: str = "quarantined") -> FileReport:
    return FileReport(file, participant, status, reason, 0, 0, _no_drops())


# --- files ------------------------------------------------------------------------------------------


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
        return quarantined_report(self.name, display_name(participant_id(self.path.name)), self.problem or "", self.status)


_NOT_REGULAR = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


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
                return InputEntry(path, name, f"a symbolic link to {display_name(str(target))}, outside the input "
                                              "folder: not read", "quarantined", False)
            st = target.stat()
    except OSError as exc:
        return InputEntry(path, name, f"cannot inspect: {exc.strerror or exc}", "skipped", False)
    kind = next((what for test, what in _NOT_REGULAR if test(st.st_mode)), None)
    if kind is not None or not stat.S_ISREG(st.st_mode):
        return InputEntry(path, name, f"{kind or 'not a regular file'}, not a log file", "skipped", False)
    pid = participant_id(path.name)
    if not SAFE_PARTICIPANT.fullmatch(pid):
        return InputEntry(path, name, f"participant id '{display_name(pid)}' is not safe: an id is 1-64 ASCII letters, "
                                      "digits, '_', '.' or '-', starting with a letter or digit (rename the file)")
    return InputEntry(path, name)


def list_inputs(input_dir: Path) -> list[InputEntry]:
    """The log entries of a folder, sorted by name so the output order does not depend on the file system."""
    root = input_dir.resolve()
    paths = sorted(p for p in input_dir.iterdir() if p.name.lower().endswith(INPUT_SUFFIXES))
    return [input_entry(p, root) for p in paths]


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


def looks_binary(head: bytes) -> bool:
    """NUL bytes or many control characters: not a text log (whatever its extension says)."""
    if not head:
        return False
    if b"\0" in head:
        return True
    control = len(head) - len(head.translate(None, _CONTROL_BYTES))
    return control > 0.05 * len(head)


def normalise_spaces(data: bytes) -> bytes:
    """Runs of spaces -> one space, and none at either end of a line, so ' ' works as a delimiter.

    Newlines are untouched, so physical line numbers stay the same.
    """
    return _SPACE_RUNS.sub(b" ", _SPACE_EDGES.sub(b"", data))


def _offset_after_lines(data: bytes, n: int) -> int:
    """The byte offset just after the first n physical lines (len(data) when there are fewer)."""
    pos = 0
    for _ in range(n):
        j = data.find(b"\n", pos)
        if j < 0:
            return len(data)
        pos = j + 1
    return pos


def _sample_lines(data: bytes, start: int) -> list[bytes]:
    """Up to _SNIFF_LINES + 1 complete lines from `start`, without line terminators."""
    end = min(len(data), start + _SNIFF_BYTES)
    lines = data[start:end].split(b"\n")
    if end < len(data) or lines[-1] == b"":
        lines.pop()  # a partial line cut by the sample window, or the empty piece after the last "\n"
    elif len(lines) > 1:
        lines.pop()  # the file's unterminated last line may be truncated: it would mislead the sniffing
    return [line.rstrip(b"\r") for line in lines[: _SNIFF_LINES + 1]]


def _field_counts(lines: Sequence[bytes], delimiter: str) -> list[int]:
    if delimiter == " ":
        return [len(line.split()) for line in lines if line.strip()]
    d = delimiter.encode()
    return [line.count(d) + 1 for line in lines if line.strip()]


def _modal(counts: Sequence[int]) -> tuple[int, float]:
    """The most common value and the share of entries that have it."""
    if not counts:
        return 0, 0.0
    value, n = Counter(counts).most_common(1)[0]
    return value, n / len(counts)


def sniff_delimiter(lines: Sequence[bytes]) -> str:
    """The delimiter that splits (nearly) every sample line into the same number (> 1) of fields.

    Nearly, because a damaged line may be among the samples. Tab and semicolon win over comma, runs of
    spaces come last; a file with one column gets "," (and then fails on its missing columns).
    """
    best, best_share = ",", 0.0
    for delimiter in (*_SNIFF_CANDIDATES, " "):
        fields, share = _modal(_field_counts(lines, delimiter))
        if fields > 1 and share >= 0.9:
            return delimiter
        if fields > 1 and share > best_share:
            best, best_share = delimiter, share
    return best


def _split_header(line: bytes, delimiter: str) -> list[str]:
    text = line.decode("utf-8", errors="replace")
    if delimiter == " ":
        return text.split()
    return [name.strip() for name in next(csv.reader([text], delimiter=delimiter), [])]


# --- layout -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Layout:
    """Where the data is in one file, as found from its first lines."""

    data: bytes  # the bytes to parse (runs of spaces already collapsed for delimiter " ")
    delimiter: str
    names: tuple[str, ...] | None  # the header's column names; None without a header
    n_fields: int
    first_data_line: int  # 1-based physical line number of the first data row
    unterminated: bool  # the last line has no newline: it may be truncated


def find_layout(data: bytes, profile: FormatProfile) -> Layout:
    if data.startswith(_UTF8_BOM):
        data = data[len(_UTF8_BOM) :]  # same line numbers, and the first header name stays clean
    if not data or data.isspace():  # not data.strip(): that would copy the whole file
        raise Unusable("empty file")
    if looks_binary(data[:_BINARY_CHECK_BYTES]):
        raise Unusable("not a text file (binary data)")
    start = _offset_after_lines(data, profile.skip_rows)
    if start >= len(data):
        raise Unusable(f"empty file: nothing after the {profile.skip_rows} skipped lines (profile skip_rows)")
    delimiter = profile.delimiter
    if delimiter == "auto":
        delimiter = sniff_delimiter(_sample_lines(data, start))
    if delimiter == " ":
        data = normalise_spaces(data)
        start = _offset_after_lines(data, profile.skip_rows)
    sample = _sample_lines(data, start)
    names: tuple[str, ...] | None = None
    if profile.header:
        if not sample:  # the header is the file's only, unterminated line
            sample = [data[start:].rstrip(b"\r\n")]
        names = tuple(_split_header(sample[0], delimiter))
        n_fields = len(names)
    else:
        n_fields, _ = _modal(_field_counts(sample, delimiter))
        if n_fields == 0:  # only an unterminated line: count its fields
            n_fields = _field_counts([data[start:]], delimiter)[0]
    first_data_line = profile.skip_rows + int(profile.header) + 1
    if _offset_after_lines(data, first_data_line - 1) >= len(data):
        raise Unusable("no data rows after the header" if profile.header else "no data rows")
    return Layout(data, delimiter, names, n_fields, first_data_line, not data.endswith(b"\n"))


def resolve_columns(mapped: dict[str, str | int], layout: Layout) -> dict[str, int]:
    """Canonical field -> 0-based column index; a mapped column that is not there makes the file unusable."""
    found: dict[str, int] = {}
    for name, ref in mapped.items():
        if isinstance(ref, int):
            if ref >= layout.n_fields:
                raise Unusable(f"no column {ref} (profile columns.{name}): the file has {layout.n_fields} columns")
            found[name] = ref
        elif layout.names is None or ref not in layout.names:
            raise Unusable(f"no column '{ref}' (profile columns.{name})")
        else:
            found[name] = layout.names.index(ref)
    seen: dict[int, str] = {}
    for name, index in found.items():
        if index in seen:
            raise Unusable(f"profile columns.{seen[index]} and columns.{name} both name column {index}")
        seen[index] = name
    return found


def used_fields(profile: FormatProfile) -> list[str]:
    """The canonical fields the stage reads, in a fixed order (the first failing one names a bad row)."""
    c = profile.columns
    fields = ["time"]
    if c.uses_quaternion:
        fields += ["qx", "qy", "qz", "qw"]
    else:
        fields += [f for f in ("yaw", "pitch", "roll") if getattr(c, f) is not None]
    if c.tracked is not None:
        fields.append("tracked")
    return fields


# --- parsing ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InvalidRow:
    line: int  # 1-based physical line number
    fields: int  # how many fields it had
    text: str


@dataclass(frozen=True)
class ParsedField:
    values: np.ndarray  # float64, int64 or bool; the value for a bad row is meaningless
    bad: npt.NDArray[np.bool_]
    # what was read, typed (fast path) or binary text (fallback), to explain bad rows; None when no row
    # is bad, so a clean file's parsed columns are freed once they are numpy arrays
    raw: pa.ChunkedArray | None
    kind: str  # "float" | "angle" (a float within MAX_ABS_ANGLE) | "int" | "bool"


def _arrow_type(kind: str) -> pa.DataType:
    return {"float": pa.float64(), "angle": pa.float64(), "int": pa.int64(), "bool": pa.bool_()}[kind]


def field_kinds(fields: Sequence[str], profile: FormatProfile) -> dict[str, str]:
    def kind(name: str) -> str:
        if name == "tracked":
            return "bool"
        if name == "time" and profile.time_unit in _INTEGER_TIME_UNITS:
            return "int"
        return "angle" if name in ("yaw", "pitch", "roll") else "float"

    return {name: kind(name) for name in fields}


def read_table(layout: Layout, columns: dict[str, int], types: dict[str, pa.DataType]) -> tuple[pa.Table, list[InvalidRow]]:
    """Parse the data rows with pyarrow, one row per physical line; rows with the wrong field count are
    handed back as InvalidRow (with their line number) instead of in the table.

    Single-threaded per file on purpose: pyarrow only passes the line number to the invalid-row handler
    without threads, and source_row needs it. The stage parallelises across files instead.
    """
    invalid: list[InvalidRow] = []

    def on_invalid(row: Any) -> str:
        invalid.append(InvalidRow(row.number, row.actual_columns, row.text))
        return "skip"

    by_index = {index: name for name, index in columns.items()}
    names = [by_index.get(i, f"_unused{i}") for i in range(layout.n_fields)]
    table = pacsv.read_csv(
        pa.py_buffer(layout.data),
        read_options=pacsv.ReadOptions(use_threads=False, skip_rows=layout.first_data_line - 1, column_names=names),
        parse_options=pacsv.ParseOptions(
            delimiter=layout.delimiter, invalid_row_handler=on_invalid, ignore_empty_lines=False
        ),
        convert_options=pacsv.ConvertOptions(
            column_types=types,
            include_columns=list(columns),
            # Only an empty field is missing: "nan" must parse (and fail as non-finite), "NA" must fail.
            null_values=[""],
            strings_can_be_null=True,
            true_values=["1", "true", "True", "TRUE"],
            false_values=["0", "false", "False", "FALSE"],
        ),
    )
    return table, invalid


def _numbers(raw: pa.ChunkedArray | pa.Array, kind: str) -> tuple[np.ndarray, npt.NDArray[np.bool_]]:
    """(values, bad) of a typed column: nulls, non-finite floats and implausible angles are bad."""
    if kind in ("float", "angle"):
        values = _float_values(raw)
        bad = ~np.isfinite(values)
        if kind == "angle":
            with np.errstate(invalid="ignore"):
                bad |= np.abs(values) > MAX_ABS_ANGLE  # 1e308 is no pose; wrapping would make it look like one
        return values, bad
    missing = pc.is_null(raw).to_numpy(zero_copy_only=False)
    fill: Any = 0 if kind == "int" else False
    # writable: the cleaning moves kept rows to the front in place (a zero-copy view of Arrow memory is not)
    return np.require(pc.fill_null(raw, fill).to_numpy(zero_copy_only=False), requirements="W"), missing


def _float_values(raw: pa.ChunkedArray | pa.Array) -> npt.NDArray[np.float64]:
    """One float64 copy of a column (nulls as NaN): each block is viewed, not copied, on the way."""
    chunks = raw.chunks if isinstance(raw, pa.ChunkedArray) else [raw]
    if len(chunks) == 1:
        return chunks[0].to_numpy(zero_copy_only=False).astype(np.float64)
    return np.concatenate([c.to_numpy(zero_copy_only=False) for c in chunks]).astype(np.float64, copy=False)


def _typed_field(raw: pa.ChunkedArray, kind: str) -> ParsedField:
    values, bad = _numbers(raw, kind)
    return ParsedField(values, bad, raw if bad.any() else None, kind)


def _text_chunk(chunk: pa.Array, kind: str) -> tuple[np.ndarray, npt.NDArray[np.bool_]]:
    """Convert one block of a text column row by row: only the rows that do not convert become bad."""
    texts = [None if b is None else b.decode("utf-8", errors="replace").strip() for b in chunk.to_pylist()]
    if kind in ("float", "angle"):
        import pandas as pd  # the fallback only; the fast path never needs pandas

        values = np.asarray(pd.to_numeric(pd.Series(texts, dtype=object), errors="coerce"), dtype=np.float64)
        return _numbers(pa.array(values), kind)
    if kind == "int":
        ok = np.array([t is not None and _INTEGER_TEXT.fullmatch(t) is not None for t in texts], dtype=bool)
        return np.array([int(t) if good else 0 for t, good in zip(texts, ok)], dtype=np.int64), ~ok
    lowered = [None if t is None else t.lower() for t in texts]
    ok = np.array([t in _TRUE_TEXT or t in _FALSE_TEXT for t in lowered], dtype=bool)
    return np.array([t in _TRUE_TEXT for t in lowered], dtype=bool), ~ok


def _text_field(raw: pa.ChunkedArray, kind: str) -> ParsedField:
    """Convert one column read as text, block by block: a block that casts is as fast as the typed read,
    one that does not goes row by row (Python objects for one block, never for the whole file).

    The slow path, taken only for a file where pyarrow's typed read failed on some value.
    """
    parts = []
    for chunk in raw.chunks:
        try:
            parts.append(_numbers(pc.cast(chunk, _arrow_type(kind)), kind))
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
            parts.append(_text_chunk(chunk, kind))
    if not parts:
        parts.append(_numbers(pa.array([], _arrow_type(kind)), kind))
    values, bad = np.concatenate([v for v, _ in parts]), np.concatenate([b for _, b in parts])
    return ParsedField(values, bad, raw if bad.any() else None, kind)


def read_fields(layout: Layout, columns: dict[str, int], kinds: dict[str, str]
                ) -> tuple[pa.Table, list[InvalidRow], set[str]]:
    """Read the mapped columns: typed (fast), or as text where a value does not convert. pyarrow fails the
    whole read naming the column, so the file is read again with that column as binary text (converted
    per block later, and per row only in a block that does not convert), the others still typed.
    Returns the table, the rows with the wrong field count, and the columns read as text."""
    by_index = {index: name for name, index in columns.items()}
    as_text: set[str] = set()
    while True:
        types = {n: pa.binary() if n in as_text else _arrow_type(k) for n, k in kinds.items()}
        try:
            table, invalid = read_table(layout, columns, types)
            return table, invalid, as_text
        except pa.ArrowInvalid as exc:
            if "straddl" in str(exc):  # a line longer than pyarrow's read block
                raise LineTooLong() from None
            found = _FAILED_COLUMN.search(str(exc))
            name = by_index.get(int(found.group(1))) if found else None
            if name is None or name in as_text:
                if len(as_text) == len(kinds):
                    raise Unusable(f"cannot parse: {exc}") from None
                as_text = set(kinds)
            else:
                as_text.add(name)


_FAILED_COLUMN = re.compile(r"CSV column #(\d+)")


def convert_fields(columns: dict[str, pa.ChunkedArray], kinds: dict[str, str], as_text: set[str]) -> dict[str, ParsedField]:
    """Each column to numpy. Columns are taken out of `columns` one by one, so each one's Arrow memory is
    released before the next is converted."""
    parsed = {}
    for name, kind in kinds.items():
        column = columns.pop(name)
        parsed[name] = (_text_field if name in as_text else _typed_field)(column, kind)
        del column
    return parsed


def describe_bad_value(f: ParsedField, i: int) -> str:
    assert f.raw is not None, "only a field with bad rows is described"
    value = f.raw[i].as_py()
    if value is None or value == b"":
        return "empty field"
    if not isinstance(value, bytes):
        return f"non-finite value {value}" if not math.isfinite(value) else _implausible(value)
    text = value.decode("utf-8", errors="replace").strip()
    shown = text if len(text) <= 40 else text[:40] + "..."
    if f.kind == "int":
        return f"not an integer: '{shown}'"
    if f.kind == "bool":
        return f"not 0/1 or true/false: '{shown}'"
    try:
        number = float(text)
    except ValueError:
        return f"not a number: '{shown}'"
    return f"non-finite value '{shown}'" if not math.isfinite(number) else _implausible(number)


def _implausible(value: float) -> str:
    return f"implausible angle {value:g} (|angle| > {MAX_ABS_ANGLE:g})"


def radians_warning(fields: dict[str, ParsedField], rows: np.ndarray | slice, profile: FormatProfile) -> str | None:
    """Unity writes degrees in [0, 360); a whole file inside +-2 pi that still moves is radians."""
    if profile.columns.uses_quaternion or profile.angle_unit != "deg":
        return None
    yaw = fields["yaw"].values[rows]
    if yaw.size < 20:
        return None
    lo, hi = float(yaw.min()), float(yaw.max())
    if -2 * math.pi - 1e-9 <= lo and hi <= 2 * math.pi + 1e-9 and hi - lo >= 0.5:
        return (f"looks like radians: every yaw lies within +-2 pi ({lo:.3g} to {hi:.3g}) with a spread radians "
                "have, but the profile says angle_unit: deg")
    return None


def degraded_reason(dropped: dict[str, int], rows_read: int, max_drop_fraction: float, time: ParsedField,
                    kept_time: np.ndarray) -> str | None:
    """Why a file that keeps rows is still suspect: it lost more than max_drop_fraction of them."""
    lost = sum(dropped.values())
    if rows_read == 0 or lost <= max_drop_fraction * rows_read:
        return None
    top = max(dropped, key=lambda rule: dropped[rule])
    reason = (f"lost {lost} of {rows_read} rows ({lost / rows_read:.0%}, more than ingest.max_drop_fraction "
              f"{max_drop_fraction:g}), most to {top} ({dropped[top]})")
    if top == "duplicate_timestamp" and time.kind == "float" and kept_time.size:
        step = float(np.spacing(np.abs(kept_time).max()))
        if step >= 1e-3:
            reason += (f": times near {np.abs(kept_time).max():.3g} have a float64 resolution of {step:.3g} "
                       "(log times from the session start, or an integer unit: ns, dotnet_ticks)")
    return reason


# --- cleaning ----------------------------------------------------------------------------------------------


@dataclass
class _Drops:
    """Row codes over the table rows plus the examples collected so far (per rule, in rule order)."""

    code: npt.NDArray[np.int8]
    examples: dict[int, list[DropExample]] = field(default_factory=dict)

    def alive(self) -> npt.NDArray[np.intp]:
        return np.flatnonzero(self.code == _KEPT)

    def mark(self, rows: npt.NDArray[np.intp], rule: int, explain: Callable[[int], tuple[int, str | None, str]]) -> None:
        """Drop table rows `rows` (all still kept) under `rule`; explain(i) -> (line, field, reason)."""
        if rows.size == 0:
            return
        self.code[rows] = rule
        have = self.examples.setdefault(rule, [])
        for i in rows[: EXAMPLES_PER_RULE - len(have)]:
            line, fld, reason = explain(int(i))
            have.append(DropExample(line, RULES[rule - 1], fld, reason))


def _column_label(name: str, mapped: dict[str, str | int]) -> str:
    ref = mapped[name]
    return ref if isinstance(ref, str) else f"column {ref} ({name})"


def mark_unparseable(
    drops: _Drops, fields: dict[str, ParsedField], lines: np.ndarray, last_line: int | None, labels: dict[str, str]
) -> None:
    """Rules 1-2 for table rows: a bad field in the unterminated last line is a truncation, elsewhere unparseable."""
    bad_any = np.zeros(drops.code.size, dtype=bool)
    for f in fields.values():
        bad_any |= f.bad

    def explain(i: int) -> tuple[int, str | None, str]:
        if all(f.raw is not None and f.raw[i].as_py() in (None, b"") for f in fields.values()):
            return int(lines[i]), None, "empty line (no values)"
        name = next(n for n, f in fields.items() if f.bad[i])
        return int(lines[i]), labels[name], describe_bad_value(fields[name], i)

    def explain_truncated(i: int) -> tuple[int, str | None, str]:
        line, name, reason = explain(i)
        return line, name, f"no newline at end of file and {reason}"

    bad = np.flatnonzero(bad_any & (drops.code == _KEPT))
    if last_line is not None and bad.size and lines[bad[-1]] == last_line:
        drops.mark(bad[-1:], _TRUNCATED, explain_truncated)
        bad = bad[:-1]
    drops.mark(bad, _UNPARSEABLE, explain)


def time_outliers(s: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Glitched times: runs of up to MAX_OUTLIER_RUN rows more than TIME_JUMP_S outside the interval of
    the rows on either side of them (themselves in order), and a last row more than LAST_ROW_GAP_S after
    the one before it. Dropping the glitch keeps the rows after it, which the backwards rule would lose.

    Shortest runs first, each pass on the rows left by the one before, so that the rows after a
    one-row glitch are never taken for a run behind it."""
    out = np.zeros(s.size, dtype=bool)
    for k in range(1, MAX_OUTLIER_RUN + 1):
        left = np.flatnonzero(~out)
        v = s[left]
        n = v.size
        if n < k + 1:
            break
        padded = np.concatenate([[-np.inf], v, [np.inf]])
        prev, nxt = padded[: n - k + 1], padded[k + 1 :]  # the neighbours of the run starting at row i
        run = np.lib.stride_tricks.sliding_window_view(v, k)
        outside = (run > nxt[:, None] + TIME_JUMP_S) | (run < prev[:, None] - TIME_JUMP_S)
        hit = np.flatnonzero((prev < nxt) & outside.all(axis=1))
        for j in range(k):
            out[left[hit + j]] = True
    left = np.flatnonzero(~out)
    if left.size >= 2 and s[left[-1]] > s[left[-2]] + LAST_ROW_GAP_S:
        out[left[-1]] = True
    return out


def find_restart(s: npt.NDArray[np.float64]) -> int | None:
    """The first row where time goes back by more than TIME_JUMP_S and goes on from there for at least
    RESTART_MIN_ROWS rows before passing the earlier maximum again (a logger restart), or None."""
    prev_max = np.maximum.accumulate(s)
    for i in np.flatnonzero(s[1:] < prev_max[:-1] - TIME_JUMP_S)[:100] + 1:
        back_again = np.flatnonzero(s[i:] > prev_max[i - 1])
        if (back_again[0] if back_again.size else s.size - i) >= RESTART_MIN_ROWS:
            return int(i)
    return None


class Restarted(Unusable):
    """The log's clock was reset mid-file: two timelines that cannot be joined without guessing the gap."""


def mark_time_order(drops: _Drops, time: np.ndarray, unit: str, lines: np.ndarray, label: str) -> None:
    """Rules 4-6 on the rows still kept: glitched times go alone, then a row must be later than every kept
    row before it. A logger restart raises Restarted."""
    rows = drops.alive()
    t = _pick(time, rows)
    if t.size < 2 or bool(np.all(t[1:] > t[:-1])):
        return  # the common case: already strictly increasing
    seconds = t / _SECONDS_DIVISOR[unit]  # float seconds (coarse for ticks) are enough to see a jump of 1 s
    glitch = time_outliers(seconds)
    if glitch.any():
        around = {int(rows[i]): (seconds[max(i - 1, 0)], seconds[i]) for i in np.flatnonzero(glitch)[:EXAMPLES_PER_RULE]}

        def explain_outlier(i: int) -> tuple[int, str | None, str]:
            before, value = around[i]
            return int(lines[i]), label, f"time {value:.6g} s is an outlier (the rows around it are near {before:.6g} s)"

        drops.mark(rows[glitch], _OUTLIER, explain_outlier)
        rows, t, seconds = rows[~glitch], t[~glitch], seconds[~glitch]
    restart = find_restart(seconds)
    if restart is not None:
        raise Restarted(f"logger restart at row {int(lines[rows[restart]])}: time went back from "
                        f"{seconds[restart - 1]:.6g} s to {seconds[restart]:.6g} s and went on from there; the two "
                        "parts cannot be placed on one timeline (split the file there, one part per file)")
    if t.size < 2 or bool(np.all(t[1:] > t[:-1])):
        return
    prev_max = np.maximum.accumulate(t)[:-1]
    late = np.concatenate([[False], t[1:] <= prev_max])
    _, first, inverse = np.unique(t, return_index=True, return_inverse=True)
    duplicate = first[inverse] != np.arange(t.size)  # implies `late`: an equal time was seen before
    backwards = late & ~duplicate

    def explain_dup(i: int) -> tuple[int, str | None, str]:
        j = rows[first[inverse[np.searchsorted(rows, i)]]]
        return int(lines[i]), label, f"same time as row {int(lines[j])}"

    def explain_back(i: int) -> tuple[int, str | None, str]:
        k = np.searchsorted(rows, i)
        return int(lines[i]), label, f"time {t[k]} is before the earlier maximum {prev_max[k - 1]}"

    drops.mark(rows[duplicate], _DUPLICATE, explain_dup)
    drops.mark(rows[backwards], _BACKWARDS, explain_back)


def _pick(values: np.ndarray, rows: npt.NDArray[np.intp]) -> np.ndarray:
    """values[rows] for sorted distinct row indices, without the copy when `rows` is every row."""
    return values if rows.size == values.size else values[rows]


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.int64)


def mark_tracking_lost(
    drops: _Drops,
    fields: dict[str, ParsedField],
    time: np.ndarray,
    time_unit: str,
    lines: np.ndarray,
    orientation: Sequence[str],
    labels: dict[str, str],
) -> None:
    """Rule 5 on the rows still kept: the tracker's own flag, an impossible quaternion, a frozen pose."""
    if "tracked" in fields:
        rows = drops.alive()
        off = rows[~_pick(fields["tracked"].values, rows)]
        drops.mark(off, _TRACKING, lambda i: (int(lines[i]), labels["tracked"], "tracked is false"))
    if "qw" in fields:
        rows = drops.alive()
        q = [_pick(fields[c].values, rows) for c in ("qx", "qy", "qz", "qw")]
        norm = quaternion_norm(*q)
        off_norm = np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE
        norm_at = dict(zip(rows[off_norm].tolist(), norm[off_norm].tolist()))
        tol = QUATERNION_NORM_TOLERANCE
        drops.mark(
            rows[off_norm], _TRACKING, lambda i: (int(lines[i]), None, f"quaternion norm {norm_at[i]:.6g} is off 1 by more than {tol:g}")
        )
    rows = drops.alive()
    if rows.size < 2:
        return
    # Bit-for-bit: a live tracker's float output never repeats exactly; a lost one repeats its last pose.
    same = np.ones(rows.size - 1, dtype=bool)
    for name in orientation:
        b = _bits(_pick(fields[name].values, rows))
        same &= b[1:] == b[:-1]
        if not same.any():
            return  # usually after the first component already
    run = np.concatenate([[0], np.cumsum(~same)])
    t = time_seconds(time[rows], time_unit, 0)
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    ends = np.concatenate([starts[1:], [rows.size]]) - 1
    duration = t[ends] - t[starts]
    frozen = (duration[run] >= FROZEN_MIN_S) & np.concatenate([[False], same])

    def explain(i: int) -> tuple[int, str | None, str]:
        r = run[np.searchsorted(rows, i)]
        a, b = int(lines[rows[starts[r]]]), int(lines[rows[ends[r]]])
        return int(lines[i]), None, f"orientation frozen for {duration[r]:.3f} s (rows {a}-{b})"

    drops.mark(rows[frozen], _TRACKING, explain)


# --- conversion -------------------------------------------------------------------------------------------


def time_seconds(time: np.ndarray, unit: str, origin_row: int | None) -> npt.NDArray[np.float64]:
    """Seconds, relative to row `origin_row` (None: as written). Integer times are subtracted as
    integers before the division, so 18-digit tick counts keep their 100 ns resolution."""
    if origin_row is not None:
        time = time - time[origin_row]
    divisor = _SECONDS_DIVISOR[unit]
    return time / divisor if divisor != 1.0 else time.astype(np.float64, copy=False)


def orientation_degrees(
    fields: dict[str, ParsedField], rows: np.ndarray | slice, profile: FormatProfile
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed (yaw, pitch, roll) in degrees for the given rows (indices or a slice), yaw_offset_deg
    applied; unmapped pitch/roll are 0.0."""
    if profile.columns.uses_quaternion:
        yaw, pitch, roll = yaw_pitch_roll_from_quaternion(*(fields[c].values[rows] for c in ("qx", "qy", "qz", "qw")))
        return wrap180(np.add(yaw, profile.yaw_offset_deg, out=yaw), in_place=True), pitch, roll

    def degrees(name: str) -> np.ndarray:
        v = fields[name].values[rows]
        return np.degrees(v) if profile.angle_unit == "rad" else v

    # yaw is wrapped once, after the offset: wrapping is the costly part of this function
    yaw = wrap180(degrees("yaw") + profile.yaw_offset_deg, in_place=True)  # the sum is already a new array
    pitch, roll = (wrap180(degrees(n)) if n in fields else np.zeros(yaw.size) for n in ("pitch", "roll"))
    return yaw, pitch, roll


def samples_table(
    participant: str, seconds: np.ndarray, yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray, lines: np.ndarray
) -> pa.Table:
    n = len(seconds)
    return pa.Table.from_arrays(
        [
            pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)), pa.array([participant], pa.string())),
            pa.array(seconds, pa.float64()),
            pa.array(yaw, pa.float64()),
            pa.array(pitch, pa.float64()),
            pa.array(roll, pa.float64()),
            pa.repeat(pa.scalar(True), n),
            pa.array(lines, pa.int64()),
        ],
        schema=SAMPLES_TABLE_SCHEMA,
    )


# --- one file ------------------------------------------------------------------------------------------------


def physical_lines(first: int, n_table: int, invalid: Sequence[InvalidRow]) -> npt.NDArray[np.int64]:
    """The physical line of each table row: every data line in order, less those pyarrow set aside."""
    every_line = np.arange(first, first + n_table + len(invalid), dtype=np.int64)
    if not invalid:
        return every_line
    lines = every_line[~np.isin(every_line, [r.line for r in invalid])]
    if lines.size != n_table:
        raise AssertionError(f"{n_table} parsed rows do not match {every_line.size} lines minus {len(invalid)} set aside")
    return lines


def classify_invalid_rows(
    invalid: Sequence[InvalidRow], unterminated_last: int | None, n_fields: int, overlong: dict[int, int]
) -> tuple[npt.NDArray[np.int8], dict[int, list[DropExample]]]:
    """Rows with the wrong field count never reach the table, so only rules 1-3 can apply to them.
    `overlong`: physical line -> length of the lines blanked before parsing."""

    def code(r: InvalidRow) -> int:
        if r.line in overlong or len(r.text) > MAX_LINE_BYTES:
            return _OVERLONG
        return _TRUNCATED if r.line == unterminated_last else _UNPARSEABLE

    codes = np.array([code(r) for r in invalid], dtype=np.int8)
    examples: dict[int, list[DropExample]] = {}
    for r, c in zip(invalid, codes.tolist()):
        have = examples.setdefault(c, [])
        if len(have) < EXAMPLES_PER_RULE:
            if c == _OVERLONG:
                reason = _overlong_reason(overlong.get(r.line, len(r.text)))
            else:
                shown = r.text if len(r.text) <= 60 else r.text[:60] + "..."
                prefix = "no newline at end of file and " if c == _TRUNCATED else ""
                body = f"{r.fields} fields instead of {n_fields}: '{shown}'" if r.text.strip() else "a blank line"
                reason = prefix + body
            have.append(DropExample(r.line, RULES[c - 1], None, reason))
    return codes, examples


def _overlong_reason(length: int) -> str:
    return f"a line of {length} bytes (over {MAX_LINE_BYTES})"


def blank_overlong_lines(layout: Layout) -> tuple[Layout, dict[int, int]]:
    """The layout with every data line over MAX_LINE_BYTES emptied (its newline kept, so line numbers stay),
    and those lines' numbers -> lengths. An over-long header or skipped line makes the file unusable."""
    data = layout.data
    newlines = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == 10)  # only for the rare damaged file
    starts = np.concatenate([[0], newlines + 1])
    ends = np.concatenate([newlines, [len(data)]])
    long = np.flatnonzero(ends - starts > MAX_LINE_BYTES)
    if long.size and long[0] + 1 < layout.first_data_line:
        raise Unusable(f"line {long[0] + 1} ({ends[long[0]] - starts[long[0]]} bytes) is too long for a header or preamble")
    pieces, pos = [], 0
    for i in long.tolist():
        pieces.append(data[pos : starts[i]])
        pos = int(ends[i])
    pieces.append(data[pos:])
    blanked = b"".join(pieces)
    lengths = {int(i) + 1: int(ends[i] - starts[i]) for i in long}
    return replace(layout, data=blanked, unterminated=not blanked.endswith(b"\n")), lengths


def merge_examples(*by_rule: dict[int, list[DropExample]]) -> list[DropExample]:
    """The first few examples of each rule, in rule order and then row order."""
    out: list[DropExample] = []
    for code in range(1, len(RULES) + 1):
        merged = sorted((e for d in by_rule for e in d.get(code, [])), key=lambda e: e.row)
        out += merged[:EXAMPLES_PER_RULE]
    return out


@dataclass(frozen=True)
class ParsedLog:
    """One log's mapped columns, without its bytes: they are freed before the cleaning starts."""

    fields: dict[str, ParsedField]
    invalid: list[InvalidRow]
    n_table: int
    first_data_line: int
    n_fields: int
    unterminated: bool
    overlong: dict[int, int]  # physical line -> length, for the lines blanked before parsing


def parse_log(read: Callable[[], bytes], profile: FormatProfile) -> ParsedLog:
    """Find the layout and parse the mapped columns; Unusable when the file cannot be used at all.

    `read` gives the bytes, so that the layout holds their only reference and they are freed as soon as
    pyarrow has read them, before the columns become numpy arrays (peak memory).
    """
    layout = find_layout(read(), profile)
    columns_all = resolve_columns(profile.columns.mapped(), layout)
    fields_used = used_fields(profile)
    columns = {name: columns_all[name] for name in fields_used}
    kinds = field_kinds(fields_used, profile)
    overlong: dict[int, int] = {}
    try:
        table, invalid, as_text = read_fields(layout, columns, kinds)
    except LineTooLong:
        layout, overlong = blank_overlong_lines(layout)
        try:
            table, invalid, as_text = read_fields(layout, columns, kinds)
        except LineTooLong:
            raise Unusable("cannot parse: a line longer than the read block remains") from None
    layout = replace(layout, data=b"")
    n_table = table.num_rows
    arrow_columns = {name: table.column(name) for name in kinds}
    del table
    fields = convert_fields(arrow_columns, kinds, as_text)
    return ParsedLog(fields, invalid, n_table, layout.first_data_line, layout.n_fields, layout.unterminated, overlong)


def ingest_bytes(data: bytes, file_name: str, profile: FormatProfile, *,
                 max_drop_fraction: float | None = None) -> tuple[pa.Table | None, FileReport]:
    """Clean one log's (decompressed) bytes: the kept rows as a samples table, and the file's report.

    The table is None when the file is quarantined (its reason is in the report). The table's
    participant column is dictionary-encoded (SAMPLES_TABLE_SCHEMA). A file that loses more than
    max_drop_fraction of its rows (None: no limit) is kept but `degraded`.
    """
    try:
        parsed = parse_log(lambda: data, profile)
    except Unusable as exc:
        return None, quarantined_report(file_name, participant_id(file_name), str(exc))
    return clean_log(parsed, file_name, profile, max_drop_fraction=max_drop_fraction)


def clean_log(parsed: ParsedLog, file_name: str, profile: FormatProfile, *,
              max_drop_fraction: float | None = None) -> tuple[pa.Table | None, FileReport]:
    """The cleaning rules on a parsed log, then the samples table and the report (see `ingest_bytes`)."""
    participant = participant_id(file_name)
    mapped = profile.columns.mapped()
    fields, invalid, n_table = parsed.fields, parsed.invalid, parsed.n_table
    lines = physical_lines(parsed.first_data_line, n_table, invalid)
    # an over-long unterminated last line leaves no row behind once blanked; it was still read
    last_line = parsed.first_data_line + n_table + len(invalid) - 1
    vanished = sorted(line for line in parsed.overlong if line > last_line)
    rows_read = n_table + len(invalid) + len(vanished)
    unterminated_last = last_line if parsed.unterminated else None
    labels = {name: _column_label(name, mapped) for name in fields}
    gone = [InvalidRow(line, 0, "") for line in vanished]
    invalid_codes, invalid_examples = classify_invalid_rows([*invalid, *gone], unterminated_last, parsed.n_fields, parsed.overlong)

    drops = _Drops(np.zeros(n_table, dtype=np.int8))
    if parsed.overlong:  # a blanked line reads as a row of empty fields: rule 1, not 3
        blanked = np.flatnonzero(np.isin(lines, list(parsed.overlong)))
        drops.mark(blanked, _OVERLONG, lambda i: (int(lines[i]), None, _overlong_reason(parsed.overlong[int(lines[i])])))
    last_in_table = unterminated_last if n_table and lines[-1] == unterminated_last else None
    mark_unparseable(drops, fields, lines, last_in_table, labels)
    time = fields["time"].values
    try:
        mark_time_order(drops, time, profile.time_unit, lines, labels["time"])
    except Restarted as exc:
        return None, quarantined_report(file_name, participant, str(exc))
    euler = [n for n in ("yaw", "pitch", "roll") if n in fields]
    orientation = ("qx", "qy", "qz", "qw") if profile.columns.uses_quaternion else euler
    mark_tracking_lost(drops, fields, time, profile.time_unit, lines, orientation, labels)

    counts = np.bincount(drops.code, minlength=len(RULES) + 1) + np.bincount(invalid_codes, minlength=len(RULES) + 1)
    dropped = {rule: int(counts[i + 1]) for i, rule in enumerate(RULES)}
    examples = merge_examples(invalid_examples, drops.examples)
    kept = drops.alive()
    if kept.size == 0:
        why = ", ".join(f"{rule} {n}" for rule, n in dropped.items() if n)
        reason = f"no usable rows: all {rows_read} rows dropped ({why})"
        return None, FileReport(file_name, participant, "quarantined", reason, rows_read, 0, dropped, examples)

    if kept.size < n_table:  # the kept rows moved to the front of each column, in place: views from here on
        for f in fields.values():
            f.values[: kept.size] = f.values[kept]
        lines = lines[kept]
    rows = slice(0, kept.size)
    warnings = [w for w in (radians_warning(fields, rows, profile),) if w]
    kept_time = time[rows]
    degraded = None if max_drop_fraction is None else degraded_reason(dropped, rows_read, max_drop_fraction, fields["time"], kept_time)
    seconds = time_seconds(kept_time, profile.time_unit, 0 if profile.time_origin == "first_sample" else None)
    yaw, pitch, roll = orientation_degrees(fields, rows, profile)
    table = samples_table(participant, seconds, yaw, pitch, roll, lines)
    status = "degraded" if degraded else "ok"
    return table, FileReport(file_name, participant, status, degraded, rows_read, int(kept.size), dropped, examples, warnings)


def ingest_file(path: Path, profile: FormatProfile, *, max_drop_fraction: float | None = None,
                max_bytes: int | None = None) -> tuple[pa.Table | None, FileReport]:
    """Read and clean one log file (see `ingest_bytes`). The file's bytes live only while it is parsed."""
    try:
        parsed = parse_log(lambda: read_source(path, max_bytes), profile)
    except Unusable as exc:
        return None, quarantined_report(path.name, participant_id(path.name), str(exc))
    return clean_log(parsed, path.name, profile, max_drop_fraction=max_drop_fraction)


# --- the stage ------------------------------------------------------------------------------------------------


def duplicate_participant(rep: FileReport, owners: dict[str, str]) -> FileReport:
    """Two files for one participant (P01.csv and P01.txt) would merge silently: the first by name wins.

    `owners` (participant -> file) is updated with the files that stay usable.
    """
    if not rep.usable:
        return rep
    if rep.participant in owners:
        reason = f"duplicate participant id '{rep.participant}' (also {owners[rep.participant]})"
        return quarantined_report(rep.file, rep.participant, reason)
    owners[rep.participant] = rep.file
    return rep


# Written without the Arrow schema, so readers see the participant as the plain string column of
# SAMPLES_SCHEMA although it is dictionary-encoded in memory. Only the participant is dictionary-encoded
# in the file too: the float columns never repeat, and trying costs time for nothing. Byte-stream-split
# floats let snappy find the repeated exponent bytes: faster to write and smaller than plain floats.
_PARQUET_OPTIONS: dict[str, Any] = {
    "store_schema": False,
    "use_dictionary": ["participant"],
    "column_encoding": {
        "time_s": "BYTE_STREAM_SPLIT",
        "yaw_deg": "BYTE_STREAM_SPLIT",
        "pitch_deg": "BYTE_STREAM_SPLIT",
        "roll_deg": "BYTE_STREAM_SPLIT",
        "source_row": "DELTA_BINARY_PACKED",
    },
}


def totals(reports: Sequence[FileReport]) -> dict[str, Any]:
    dropped = _no_drops()
    for r in reports:
        for rule, n in r.dropped.items():
            dropped[rule] += n
    return {
        "files": len(reports),
        "ok": sum(r.status == "ok" for r in reports),
        "degraded": sum(r.status == "degraded" for r in reports),
        "quarantined": sum(r.status == "quarantined" for r in reports),
        "skipped": sum(r.status == "skipped" for r in reports),
        "rows_read": sum(r.rows_read for r in reports),
        "rows_kept": sum(r.rows_kept for r in reports),
        "dropped": dropped,
    }


def build_report(input_dir: Path, profile: FormatProfile, reports: Sequence[FileReport]) -> dict[str, Any]:
    return {
        "input": str(input_dir),
        "profile": profile.model_dump(mode="json"),
        "files": [r.to_json() for r in reports],
        "totals": totals(reports),
        "quarantined": [r.file for r in reports if r.status == "quarantined"],
        "degraded": [r.file for r in reports if r.status == "degraded"],
        "skipped": [r.file for r in reports if r.status == "skipped"],
    }


def _log_file(rep: FileReport) -> None:
    if rep.status == "skipped":
        log.warning("%s: skipped: %s", rep.file, rep.reason)
        return
    drops = ", ".join(f"{rule} {n}" for rule, n in rep.dropped.items() if n)
    detail = f" ({drops})" if drops else ""
    log.info("%s: %d rows read, %d kept, %d dropped%s", rep.file, rep.rows_read, rep.rows_kept, rep.rows_dropped, detail)
    if rep.status != "ok":
        log.warning("%s: %s: %s", rep.file, rep.status, rep.reason)
    for warning in rep.warnings:
        log.warning("%s: %s", rep.file, warning)


def failure_message(reports: Sequence[FileReport], max_bad_fraction: float) -> str | None:
    """Why the stage fails, or None when it succeeds. Skipped entries (not logs) do not count."""
    if not reports:
        return "no *.csv, *.txt or *.csv.gz files"
    skipped = [r for r in reports if r.status == "skipped"]
    reports = [r for r in reports if r.status != "skipped"]
    if not reports:
        return "no usable file, only entries that are not logs: " + "; ".join(f"{r.file}: {r.reason}" for r in skipped)
    bad = [r for r in reports if not r.usable]
    if len(bad) < len(reports) and len(bad) <= max_bad_fraction * len(reports):
        return None
    if len(bad) == len(reports):
        why = "no usable file"
    else:
        why = f"more than max_bad_fraction {max_bad_fraction:g} of the files quarantined"
    listed = "; ".join(f"{r.file}: {r.reason}" for r in bad)
    return f"{why} ({len(bad)} of {len(reports)} quarantined): {listed}"


def prepare_output(output_dir: Path) -> None:
    """An output folder the stage can write, or one line before any log is read."""
    if output_dir.exists() and not output_dir.is_dir():
        raise GazemimicError(located(output_dir, "the output path is a file, not a folder"))
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=output_dir):
            pass
    except OSError as exc:
        raise GazemimicError(located(output_dir, f"cannot write the output folder: {exc.strerror or exc}")) from None


def _in_order(pool: ThreadPoolExecutor, fn: Callable[[Any], Any], items: Sequence[Any], ahead: int):
    """pool.map with at most `ahead` results waiting: finished tables must not pile up in memory while
    the writer is behind (pool.map would run every file at once). Two per worker keep every worker busy
    while this thread writes (one per worker measured ~20% slower in bench/ingest.py's study)."""
    pending: deque = deque(pool.submit(fn, item) for item in items[:ahead])
    for item in items[ahead:]:
        yield pending.popleft().result()
        pending.append(pool.submit(fn, item))
    while pending:
        yield pending.popleft().result()


def quarantine_copies(entries: Sequence[InputEntry], reports: list[FileReport], quarantine: Path) -> None:
    """Copy each quarantined log (under its display name); one that cannot be copied says why in its report."""
    shutil.rmtree(quarantine, ignore_errors=True)  # only this run's quarantined files belong there
    quarantine.mkdir()
    for entry, rep in zip(entries, reports):
        if rep.status != "quarantined" or not entry.copyable:
            continue
        try:
            shutil.copyfile(entry.path, quarantine / entry.name)
        except OSError as exc:
            rep.reason = f"{rep.reason} (not copied to {QUARANTINE_DIR}/: {exc.strerror or exc})"


def run_ingest(input_dir: Path, output_dir: Path, profile: FormatProfile, *, max_bad_fraction: float,
               max_drop_fraction: float = 1.0, max_file_mb: float | None = None) -> int:
    """The stage: every log in `input_dir` -> output_dir/samples.parquet, ingest_report.json, quarantine/.

    Raises GazemimicError (after writing the report) when no file is usable or too many are quarantined;
    samples.parquet is then not written (and a stale one is removed). An output folder that cannot be
    written is refused before any log is read.
    """
    if not input_dir.is_dir():
        raise GazemimicError(located(input_dir, "input folder not found"))
    prepare_output(output_dir)
    entries = list_inputs(input_dir)
    readable = [e for e in entries if e.problem is None]
    max_bytes = None if max_file_mb is None else int(max_file_mb * 1e6)
    samples_path = output_dir / SAMPLES_FILE
    partial = output_dir / (SAMPLES_FILE + ".partial")
    by_entry: dict[InputEntry, FileReport] = {e: e.report() for e in entries if e.problem is not None}
    owners: dict[str, str] = {}
    writer: pq.ParquetWriter | None = None
    workers = max(1, min(len(readable), os.cpu_count() or 1, 8))

    def one(entry: InputEntry) -> tuple[pa.Table | None, FileReport]:
        return ingest_file(entry.path, profile, max_drop_fraction=max_drop_fraction, max_bytes=max_bytes)

    for rep in by_entry.values():
        _log_file(rep)
    try:
        # Files parse in parallel (pyarrow and numpy release the GIL; each file stays single-threaded,
        # see read_table) while this thread writes the finished ones, in name order, as row groups.
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for entry, (table, rep) in zip(readable, _in_order(pool, one, readable, 2 * workers)):
                rep = duplicate_participant(rep, owners)
                by_entry[entry] = rep
                _log_file(rep)
                if rep.usable and table is not None:
                    writer = writer or pq.ParquetWriter(partial, SAMPLES_TABLE_SCHEMA, **_PARQUET_OPTIONS)
                    writer.write_table(table)
                del table
        if writer is not None:
            writer.close()
            writer = None
        reports = [by_entry[e] for e in entries]
        quarantine_copies(entries, reports, output_dir / QUARANTINE_DIR)
        report_path = output_dir / REPORT_FILE
        report_path.write_text(json.dumps(build_report(input_dir, profile, reports), indent=2) + "\n", encoding="utf-8")

        problem = failure_message(reports, max_bad_fraction)
        if problem is not None:
            samples_path.unlink(missing_ok=True)  # a stale samples.parquet beside a failed report would mislead
            raise GazemimicError(located(input_dir, f"{problem} (see {report_path})"))
        partial.replace(samples_path)
    finally:
        if writer is not None:
            writer.close()
        partial.unlink(missing_ok=True)
    t = totals(reports)
    log.info(
        "%s: %d rows from %d files (%d degraded, %d quarantined, %d skipped) -> %s",
        input_dir, t["rows_kept"], t["ok"] + t["degraded"], t["degraded"], t["quarantined"], t["skipped"], samples_path,
    )
    return 0
