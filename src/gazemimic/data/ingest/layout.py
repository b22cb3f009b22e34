"""Where the data is in one log, found from its first lines: the delimiter (sniffed when the profile says
`auto`), the header's names, the field count and the first data line; and which column each field the
profile maps is."""

from __future__ import annotations

import csv
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from gazemimic.config import FormatProfile
from gazemimic.data.ingest.report import Unusable

_BINARY_CHECK_BYTES = 1 << 16
_SNIFF_BYTES = 1 << 14
_SNIFF_LINES = 32
_SNIFF_CANDIDATES = ("\t", ";", ",")  # tab and semicolon first: a comma may be a decimal comma
_CONTROL_BYTES = bytes(sorted(set(range(0, 32)) - {9, 10, 12, 13} | {127}))
_UTF8_BOM = b"\xef\xbb\xbf"
_SPACE_EDGES = re.compile(rb"(?m)^ +| +(?=\r?$)")
_SPACE_RUNS = re.compile(rb" {2,}")


def looks_binary(head: bytes) -> bool:
    """NUL bytes or many control characters: not a text log (whatever its extension says)."""
    if not head:
        return False
    if b"\0" in head:
        return True
    control = len(head) - len(head.translate(None, _CONTROL_BYTES))
    return control > 0.05 * len(head)


def mark_nul_tail(data: bytes) -> bytes:
    """A file that ends in NUL bytes (power lost while the logger wrote: the file system had already made
    it longer) with the NUL run as one short unterminated last line, so that the run is one dropped line
    (truncated_final_line) and the rows before it are kept (#27 case 16). A file of only NULs is binary."""
    if not data.endswith(b"\0"):
        return data
    text = data.rstrip(b"\0")
    if not text.strip():
        raise Unusable("not a text file (only NUL bytes)")
    # however a profile splits the mark, no field of it is a number: the line is never a kept row
    return text + b"<%d NUL bytes>" % (len(data) - len(text))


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
    data = mark_nul_tail(data)
    if looks_binary(data[:_BINARY_CHECK_BYTES]):
        raise Unusable("not a text file (binary data)")
    start = _offset_after_lines(data, profile.skip_rows)
    if start >= len(data):
        raise Unusable(f"empty file: nothing after the {profile.skip_rows} skipped lines (profile skip_rows)")
    delimiter: str = profile.delimiter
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
