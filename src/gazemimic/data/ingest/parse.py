"""A log's mapped columns read by pyarrow, one row per physical line, into numpy with a bad-row mask per
field (`parse_log`). Only what fails to parse is judged here; the cleaning rules come after."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from gazemimic.config import FormatProfile
from gazemimic.data.ingest.layout import Layout, find_layout, resolve_columns, used_fields
from gazemimic.data.ingest.report import Unusable

# A log line is well under 1 KiB; a longer one is damage (and would straddle pyarrow's read blocks).
MAX_LINE_BYTES = 1 << 16
# |angle| beyond this is no head pose in any unit (Unity writes [0, 360) degrees, or radians).
MAX_ABS_ANGLE = 1e4

# 18-19 digit counts do not survive float64, so they are read and subtracted as integers.
_INTEGER_TIME_UNITS = frozenset({"ns", "dotnet_ticks"})

_INTEGER_TEXT = re.compile(r"[+-]?\d{1,18}")
_TRUE_TEXT = frozenset({"1", "true"})
_FALSE_TEXT = frozenset({"0", "false"})


class LineTooLong(Exception):
    """pyarrow met a line longer than its read block: blank the over-long lines and read again."""


@dataclass(frozen=True)
class InvalidRow:
    line: int  # 1-based physical line number
    fields: int  # how many fields it had
    text: str


@dataclass(frozen=True)
class ParsedField:
    values: np.ndarray  # float64, int64 or bool, often a read-only view; the value for a bad row is meaningless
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


def read_table(
    layout: Layout, columns: dict[str, int], types: dict[str, pa.DataType]
) -> tuple[pa.Table, list[InvalidRow]]:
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
    """(values, bad) of a typed column: nulls, non-finite floats and implausible angles are bad.

    A null is NaN in a float column, 0 in an int one and False in a bool one. The values of a column
    without nulls in one block are a read-only view of its Arrow memory: nothing writes to them."""
    values, valid = _column_values(raw, kind)
    if valid is not None:
        values = values.copy()  # the nulls are filled in below, never in Arrow memory (rare: empty fields)
    if kind in ("float", "angle"):
        if valid is not None:
            values[~valid] = np.nan
        limit = MAX_ABS_ANGLE if kind == "angle" else math.inf
        if values.size and -limit < values.min() and values.max() < limit:  # NaN fails both
            return values, np.zeros(values.size, dtype=bool)  # the usual column: no bad value, two passes
        bad = ~np.isfinite(values)
        if kind == "angle":
            with np.errstate(invalid="ignore"):
                bad |= np.abs(values) > MAX_ABS_ANGLE  # 1e308 is no pose; wrapping would make it look like one
        return values, bad
    if valid is None:
        return values, np.zeros(values.size, dtype=bool)
    if kind == "int":
        values[~valid] = 0
    else:
        values &= valid
    return values, ~valid


_NUMPY_TYPES = {"float": np.float64, "angle": np.float64, "int": np.int64}


def _column_values(raw: pa.ChunkedArray | pa.Array, kind: str) -> tuple[np.ndarray, npt.NDArray[np.bool_] | None]:
    """(values, valid) of a typed column, read straight from its Arrow buffers: the values (meaningless
    where null; a view of Arrow memory for one block), `valid` None when there is no null.

    Not Array.to_numpy: each call goes through pyarrow's pandas conversion, which costs a pandas import
    (0.7 s) the first time and a null fill and copy per block after."""
    chunks = raw.chunks if isinstance(raw, pa.ChunkedArray) else [raw]
    parts = [_chunk_values(c, kind) for c in chunks]
    if len(parts) == 1:
        return parts[0]
    dtype = _NUMPY_TYPES.get(kind, np.bool_)
    values = np.concatenate([v for v, _ in parts]) if parts else np.zeros(0, dtype=dtype)
    if all(m is None for _, m in parts):
        return values, None
    return values, np.concatenate([np.ones(v.size, dtype=bool) if m is None else m for v, m in parts])


def _chunk_values(chunk: pa.Array, kind: str) -> tuple[np.ndarray, npt.NDArray[np.bool_] | None]:
    """One block's values (a read-only view of Arrow memory, unpacked for bool) and validity (None: no null)."""
    n, offset = len(chunk), chunk.offset
    validity, data = chunk.buffers()[:2]
    dtype = np.dtype(_NUMPY_TYPES.get(kind, np.bool_))
    if n == 0 or data is None:  # no rows, or (in principle) no values buffer
        values = np.zeros(n, dtype=dtype)
    elif kind == "bool":
        values = _unpack_bits(data, offset, n)
    else:
        values = np.frombuffer(data, dtype=dtype, count=n, offset=offset * dtype.itemsize)
        values.flags.writeable = False  # Arrow's memory, which `raw` may still show in a report
    return values, (_unpack_bits(validity, offset, n) if chunk.null_count else None)


def _unpack_bits(bitmap: pa.Buffer, offset: int, n: int) -> npt.NDArray[np.bool_]:
    """An Arrow bitmap (least significant bit first) as n bools, a new array."""
    if n == 0:
        return np.zeros(0, dtype=bool)
    bits = np.unpackbits(np.frombuffer(bitmap, dtype=np.uint8), count=offset + n, bitorder="little")
    return bits[offset:].view(np.bool_)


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
        return np.array([int(cast(str, t)) if good else 0 for t, good in zip(texts, ok)], dtype=np.int64), ~ok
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


def read_fields(
    layout: Layout, columns: dict[str, int], kinds: dict[str, str]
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


def convert_fields(
    columns: dict[str, pa.ChunkedArray], kinds: dict[str, str], as_text: set[str]
) -> dict[str, ParsedField]:
    """Each column to numpy. Columns are taken out of `columns` one by one, so the Arrow memory of one that
    is copied (several blocks, nulls, bools, text) is released before the next is converted; a column in
    one block without nulls stays in its Arrow memory, viewed."""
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


def physical_lines(first: int, n_table: int, invalid: Sequence[InvalidRow]) -> npt.NDArray[np.int64]:
    """The physical line of each table row: every data line in order, less those pyarrow set aside."""
    every_line = np.arange(first, first + n_table + len(invalid), dtype=np.int64)
    if not invalid:
        return every_line
    lines = every_line[~np.isin(every_line, [r.line for r in invalid])]
    if lines.size != n_table:
        raise AssertionError(
            f"{n_table} parsed rows do not match {every_line.size} lines minus {len(invalid)} set aside"
        )
    return lines


def blank_overlong_lines(layout: Layout) -> tuple[Layout, dict[int, int]]:
    """The layout with every data line over MAX_LINE_BYTES emptied (its newline kept, so line numbers stay),
    and those lines' numbers -> lengths. An over-long header or skipped line makes the file unusable."""
    data = layout.data
    newlines = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == 10)  # only for the rare damaged file
    starts = np.concatenate([[0], newlines + 1])
    ends = np.concatenate([newlines, [len(data)]])
    long = np.flatnonzero(ends - starts > MAX_LINE_BYTES)
    if long.size and long[0] + 1 < layout.first_data_line:
        raise Unusable(
            f"line {long[0] + 1} ({ends[long[0]] - starts[long[0]]} bytes) is too long for a header or preamble"
        )
    pieces, pos = [], 0
    for i in long.tolist():
        pieces.append(data[pos : starts[i]])
        pos = int(ends[i])
    pieces.append(data[pos:])
    blanked = b"".join(pieces)
    lengths = {int(i) + 1: int(ends[i] - starts[i]) for i in long}
    return replace(layout, data=blanked, unterminated=not blanked.endswith(b"\n")), lengths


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
