"""The `ingest` stage: raw head-tracking logs (one file per participant) -> validated samples.parquet.

Every `*.csv`, `*.txt` and `*.csv.gz` in the input folder is one participant (the id is the file name
without those endings). Each file is read with pyarrow's CSV reader as laid out by a `FormatProfile`,
cleaned row by row, and the kept rows of all files go to one `samples.parquet`:

    participant (string), time_s (float64), yaw_deg, pitch_deg, roll_deg (float64, signed degrees in
    (-180, 180], 0 = straight ahead, + = right / Unity's sign for pitch and roll), tracked (bool, always
    true for kept rows), source_row (int64, the 1-based physical line in the source file).

When the profile maps no pitch or roll column, those columns are written as 0.0.

Cleaning rules. Each dropped row is attributed to the FIRST rule it fails, in this fixed order
(`RULES`), and counted per file in ingest_report.json:

1. truncated_final_line  the last physical line has no newline terminator and has the wrong number of
                         fields or a field that does not parse (a logger stopped mid-write).
2. unparseable           the wrong number of fields, an empty line, or a mapped field that is empty,
                         not a number (an integer for ns / dotnet_ticks times; 0/1 or true/false for
                         `tracked`) or not finite.
3. duplicate_timestamp   the same time as an earlier row (the first one is kept).
4. backwards_timestamp   a time not after the latest earlier row's (the out-of-order rows are dropped,
                         the rows after them are kept once time passes the latest again).
5. tracking_lost         `tracked` false, a quaternion whose norm is off 1 by more than 1e-3, or an
                         orientation repeated bit-for-bit over 0.5 s or more (the first row of such a run
                         is the last real pose and is kept; its held copies are dropped).

Rules 3-5 only look at the rows that passed the rules before them, so for example a frozen run is
measured on rows that are already in time order. For every file, rows kept + rows dropped = rows read
(every physical line after `skip_rows` and the header), checked in code.

A file that cannot be used at all (empty, not text, a column the profile maps is missing, no row
survives the rules) is quarantined: copied to OUTPUT/quarantine/ with its reason in the report. The
stage fails, after writing the report, only when no file is usable or more than `max_bad_fraction`
of the files are quarantined.
"""

from __future__ import annotations

import csv
import gzip
import json
import logging
import os
import re
import shutil
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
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
    "truncated_final_line",
    "unparseable",
    "duplicate_timestamp",
    "backwards_timestamp",
    "tracking_lost",
)
# Row codes: 0 = kept, i + 1 = dropped by RULES[i].
_KEPT = 0
_TRUNCATED, _UNPARSEABLE, _DUPLICATE, _BACKWARDS, _TRACKING = range(1, len(RULES) + 1)

SAMPLES_FILE = "samples.parquet"
REPORT_FILE = "ingest_report.json"
QUARANTINE_DIR = "quarantine"
INPUT_SUFFIXES: tuple[str, ...] = (".csv.gz", ".csv", ".txt")

EXAMPLES_PER_RULE = 3
FROZEN_MIN_S = 0.5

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
    status: str  # "ok" | "quarantined"
    reason: str | None
    rows_read: int
    rows_kept: int
    dropped: dict[str, int]
    examples: list[DropExample] = field(default_factory=list)

    def __post_init__(self) -> None:
        # The accounting promise of the stage: nothing is dropped without being counted.
        if self.rows_kept + sum(self.dropped.values()) != self.rows_read:
            raise AssertionError(
                f"{self.file}: rows kept {self.rows_kept} + dropped {self.dropped} != rows read {self.rows_read}"
            )

    @property
    def rows_dropped(self) -> int:
        return sum(self.dropped.values())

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
        }


def _no_drops() -> dict[str, int]:
    return dict.fromkeys(RULES, 0)


def quarantined_report(file: str, participant: str, reason: str) -> FileReport:
    return FileReport(file, participant, "quarantined", reason, 0, 0, _no_drops())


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


def list_input_files(input_dir: Path) -> list[Path]:
    """The logs in a folder, sorted by name so the output order does not depend on the file system."""
    return sorted(p for p in input_dir.iterdir() if p.is_file() and p.name.lower().endswith(INPUT_SUFFIXES))


def read_source(path: Path) -> bytes:
    """The file's bytes, decompressed for .gz."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise Unusable(f"cannot read: {exc.strerror or exc}") from None
    if path.name.lower().endswith(".gz"):
        try:
            return gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as exc:
            raise Unusable(f"not a valid gzip file: {exc}") from None
    return raw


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
    if not data.strip():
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
    raw: pa.ChunkedArray  # what was read: typed (fast path) or binary text (fallback), for reasons
    kind: str  # "float" | "int" | "bool"


def _arrow_type(kind: str) -> pa.DataType:
    return {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_()}[kind]


def field_kinds(fields: Sequence[str], profile: FormatProfile) -> dict[str, str]:
    def kind(name: str) -> str:
        if name == "tracked":
            return "bool"
        if name == "time" and profile.time_unit in _INTEGER_TIME_UNITS:
            return "int"
        return "float"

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


def _typed_field(raw: pa.ChunkedArray, kind: str) -> ParsedField:
    if kind == "float":
        values = raw.to_numpy().astype(np.float64, copy=False)  # nulls come out as NaN
        return ParsedField(values, ~np.isfinite(values), raw, kind)
    missing = pc.is_null(raw).to_numpy(zero_copy_only=False)
    fill: Any = 0 if kind == "int" else False
    values = pc.fill_null(raw, fill).to_numpy()
    return ParsedField(values, missing, raw, kind)


def _texts(raw: pa.ChunkedArray) -> list[str | None]:
    return [None if b is None else b.decode("utf-8", errors="replace").strip() for b in raw.to_pylist()]


def _text_field(raw: pa.ChunkedArray, kind: str) -> ParsedField:
    """Convert one column read as text, row by row: only the rows that do not convert become bad.

    The slow path, taken only for a file where pyarrow's typed read failed on some value.
    """
    texts = _texts(raw)
    if kind == "float":
        import pandas as pd  # the fallback only; the fast path never needs pandas

        values = np.asarray(pd.to_numeric(pd.Series(texts, dtype=object), errors="coerce"), dtype=np.float64)
        return ParsedField(values, ~np.isfinite(values), raw, kind)
    if kind == "int":
        ok = np.array([t is not None and _INTEGER_TEXT.fullmatch(t) is not None for t in texts], dtype=bool)
        values = np.array([int(t) if good else 0 for t, good in zip(texts, ok)], dtype=np.int64)
        return ParsedField(values, ~ok, raw, kind)
    lowered = [None if t is None else t.lower() for t in texts]
    values = np.array([t in _TRUE_TEXT for t in lowered], dtype=bool)
    ok = np.array([t in _TRUE_TEXT or t in _FALSE_TEXT for t in lowered], dtype=bool)
    return ParsedField(values, ~ok, raw, kind)


def parse_fields(
    layout: Layout, columns: dict[str, int], kinds: dict[str, str]
) -> tuple[dict[str, ParsedField], list[InvalidRow], int]:
    """Read the mapped columns: typed (fast), or as text when a value does not convert (pyarrow fails the
    whole file then, so the file is read again as text and converted per row). Returns the fields, the
    rows with the wrong field count, and the number of table rows."""
    try:
        table, invalid = read_table(layout, columns, {n: _arrow_type(k) for n, k in kinds.items()})
        parsed = {n: _typed_field(table.column(n), k) for n, k in kinds.items()}
    except pa.ArrowInvalid:
        try:
            table, invalid = read_table(layout, columns, dict.fromkeys(kinds, pa.binary()))
        except pa.ArrowInvalid as exc:
            raise Unusable(f"cannot parse: {exc}") from None
        parsed = {n: _text_field(table.column(n), k) for n, k in kinds.items()}
    return parsed, invalid, table.num_rows


def describe_bad_value(f: ParsedField, i: int) -> str:
    value = f.raw[i].as_py()
    if value is None or value == b"":
        return "empty field"
    if not isinstance(value, bytes):
        return f"non-finite value {value}"
    text = value.decode("utf-8", errors="replace").strip()
    shown = text if len(text) <= 40 else text[:40] + "..."
    if f.kind == "int":
        return f"not an integer: '{shown}'"
    if f.kind == "bool":
        return f"not 0/1 or true/false: '{shown}'"
    try:
        float(text)
    except ValueError:
        return f"not a number: '{shown}'"
    return f"non-finite value '{shown}'"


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
        if all(f.raw[i].as_py() in (None, b"") for f in fields.values()):
            return int(lines[i]), None, "empty line (no values)"
        name = next(n for n, f in fields.items() if f.bad[i])
        return int(lines[i]), labels[name], describe_bad_value(fields[name], i)

    def explain_truncated(i: int) -> tuple[int, str | None, str]:
        line, name, reason = explain(i)
        return line, name, f"no newline at end of file and {reason}"

    bad = np.flatnonzero(bad_any)
    if last_line is not None and bad.size and lines[bad[-1]] == last_line:
        drops.mark(bad[-1:], _TRUNCATED, explain_truncated)
        bad = bad[:-1]
    drops.mark(bad, _UNPARSEABLE, explain)


def mark_time_order(drops: _Drops, time: np.ndarray, lines: np.ndarray, label: str) -> None:
    """Rules 3-4 on the rows still kept: a row must be later than every kept row before it."""
    rows = drops.alive()
    t = _pick(time, rows)
    if t.size < 2 or bool(np.all(t[1:] > t[:-1])):
        return  # the common case: already strictly increasing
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
        return wrap180(yaw + profile.yaw_offset_deg), pitch, roll

    def degrees(name: str) -> np.ndarray:
        v = fields[name].values[rows]
        return np.degrees(v) if profile.angle_unit == "rad" else v

    # yaw is wrapped once, after the offset: wrapping is the costly part of this function
    yaw = wrap180(degrees("yaw") + profile.yaw_offset_deg)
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


def physical_lines(layout: Layout, n_table: int, invalid: Sequence[InvalidRow]) -> npt.NDArray[np.int64]:
    """The physical line of each table row: every data line in order, less those pyarrow set aside."""
    first = layout.first_data_line
    every_line = np.arange(first, first + n_table + len(invalid), dtype=np.int64)
    if not invalid:
        return every_line
    lines = every_line[~np.isin(every_line, [r.line for r in invalid])]
    if lines.size != n_table:
        raise AssertionError(f"{n_table} parsed rows do not match {every_line.size} lines minus {len(invalid)} set aside")
    return lines


def classify_invalid_rows(
    invalid: Sequence[InvalidRow], unterminated_last: int | None, n_fields: int
) -> tuple[npt.NDArray[np.int8], dict[int, list[DropExample]]]:
    """Rows with the wrong field count never reach the table, so only rules 1-2 can apply to them."""
    codes = np.array([_TRUNCATED if r.line == unterminated_last else _UNPARSEABLE for r in invalid], dtype=np.int8)
    examples: dict[int, list[DropExample]] = {}
    for r, code in zip(invalid, codes.tolist()):
        have = examples.setdefault(code, [])
        if len(have) < EXAMPLES_PER_RULE:
            shown = r.text if len(r.text) <= 60 else r.text[:60] + "..."
            prefix = "no newline at end of file and " if code == _TRUNCATED else ""
            body = f"{r.fields} fields instead of {n_fields}: '{shown}'" if r.text.strip() else "a blank line"
            reason = prefix + body
            have.append(DropExample(r.line, RULES[code - 1], None, reason))
    return codes, examples


def merge_examples(*by_rule: dict[int, list[DropExample]]) -> list[DropExample]:
    """The first few examples of each rule, in rule order and then row order."""
    out: list[DropExample] = []
    for code in range(1, len(RULES) + 1):
        merged = sorted((e for d in by_rule for e in d.get(code, [])), key=lambda e: e.row)
        out += merged[:EXAMPLES_PER_RULE]
    return out


def ingest_bytes(data: bytes, file_name: str, profile: FormatProfile) -> tuple[pa.Table | None, FileReport]:
    """Clean one log's (decompressed) bytes: the kept rows as a samples table, and the file's report.

    The table is None when the file is quarantined (its reason is in the report). The table's
    participant column is dictionary-encoded (SAMPLES_TABLE_SCHEMA).
    """
    participant = participant_id(file_name)
    mapped = profile.columns.mapped()
    fields_used = used_fields(profile)
    try:
        layout = find_layout(data, profile)
        columns_all = resolve_columns(mapped, layout)
        columns = {name: columns_all[name] for name in fields_used}
        fields, invalid, n_table = parse_fields(layout, columns, field_kinds(fields_used, profile))
    except Unusable as exc:
        return None, quarantined_report(file_name, participant, str(exc))

    lines = physical_lines(layout, n_table, invalid)
    rows_read = n_table + len(invalid)
    last_line = layout.first_data_line + rows_read - 1
    unterminated_last = last_line if layout.unterminated else None
    labels = {name: _column_label(name, mapped) for name in fields_used}
    invalid_codes, invalid_examples = classify_invalid_rows(invalid, unterminated_last, layout.n_fields)

    drops = _Drops(np.zeros(n_table, dtype=np.int8))
    last_in_table = unterminated_last if n_table and lines[-1] == unterminated_last else None
    mark_unparseable(drops, fields, lines, last_in_table, labels)
    time = fields["time"].values
    mark_time_order(drops, time, lines, labels["time"])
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

    # a view instead of a copy of every column when nothing was dropped (the common case)
    rows: np.ndarray | slice = kept if kept.size < n_table else slice(None)
    seconds = time_seconds(time[rows], profile.time_unit, 0 if profile.time_origin == "first_sample" else None)
    yaw, pitch, roll = orientation_degrees(fields, rows, profile)
    table = samples_table(participant, seconds, yaw, pitch, roll, lines[rows])
    return table, FileReport(file_name, participant, "ok", None, rows_read, int(kept.size), dropped, examples)


def ingest_file(path: Path, profile: FormatProfile) -> tuple[pa.Table | None, FileReport]:
    """Read and clean one log file (see `ingest_bytes`)."""
    try:
        data = read_source(path)
    except Unusable as exc:
        return None, quarantined_report(path.name, participant_id(path.name), str(exc))
    return ingest_bytes(data, path.name, profile)


# --- the stage ------------------------------------------------------------------------------------------------


def duplicate_participant(rep: FileReport, owners: dict[str, str]) -> FileReport:
    """Two files for one participant (P01.csv and P01.txt) would merge silently: the first by name wins.

    `owners` (participant -> file) is updated with the files that stay ok.
    """
    if rep.status != "ok":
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
        "quarantined": sum(r.status != "ok" for r in reports),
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
        "quarantined": [r.file for r in reports if r.status != "ok"],
    }


def _log_file(rep: FileReport) -> None:
    drops = ", ".join(f"{rule} {n}" for rule, n in rep.dropped.items() if n)
    detail = f" ({drops})" if drops else ""
    log.info("%s: %d rows read, %d kept, %d dropped%s", rep.file, rep.rows_read, rep.rows_kept, rep.rows_dropped, detail)
    if rep.status != "ok":
        log.warning("%s: quarantined: %s", rep.file, rep.reason)


def failure_message(reports: Sequence[FileReport], max_bad_fraction: float) -> str | None:
    """Why the stage fails, or None when it succeeds."""
    bad = [r for r in reports if r.status != "ok"]
    if not reports:
        return "no *.csv, *.txt or *.csv.gz files"
    if len(bad) < len(reports) and len(bad) <= max_bad_fraction * len(reports):
        return None
    if len(bad) == len(reports):
        why = "no usable file"
    else:
        why = f"more than max_bad_fraction {max_bad_fraction:g} of the files quarantined"
    listed = "; ".join(f"{r.file}: {r.reason}" for r in bad)
    return f"{why} ({len(bad)} of {len(reports)} quarantined): {listed}"


def run_ingest(input_dir: Path, output_dir: Path, profile: FormatProfile, *, max_bad_fraction: float) -> int:
    """The stage: every log in `input_dir` -> output_dir/samples.parquet, ingest_report.json, quarantine/.

    Raises GazemimicError (after writing the report) when no file is usable or too many are quarantined;
    samples.parquet is then not written (and a stale one is removed).
    """
    if not input_dir.is_dir():
        raise GazemimicError(located(input_dir, "input folder not found"))
    paths = list_input_files(input_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    samples_path = output_dir / SAMPLES_FILE
    partial = output_dir / (SAMPLES_FILE + ".partial")
    reports: list[FileReport] = []
    owners: dict[str, str] = {}
    writer: pq.ParquetWriter | None = None
    workers = max(1, min(len(paths), os.cpu_count() or 1, 8))
    try:
        # Files parse in parallel (pyarrow and numpy release the GIL; each file stays single-threaded,
        # see read_table) while this thread writes the finished ones, in name order, as row groups.
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for table, rep in pool.map(lambda p: ingest_file(p, profile), paths):
                rep = duplicate_participant(rep, owners)
                reports.append(rep)
                _log_file(rep)
                if rep.status == "ok" and table is not None:
                    writer = writer or pq.ParquetWriter(partial, SAMPLES_TABLE_SCHEMA, **_PARQUET_OPTIONS)
                    writer.write_table(table)
        if writer is not None:
            writer.close()
            writer = None

        quarantine = output_dir / QUARANTINE_DIR
        shutil.rmtree(quarantine, ignore_errors=True)  # only this run's quarantined files belong there
        quarantine.mkdir()
        for path, rep in zip(paths, reports):
            if rep.status != "ok":
                shutil.copy2(path, quarantine / path.name)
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
        "%s: %d rows from %d files (%d quarantined) -> %s", input_dir, t["rows_kept"], t["ok"], t["quarantined"], samples_path
    )
    return 0
