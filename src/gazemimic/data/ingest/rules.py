"""The cleaning rules on a parsed log, in the spec's order (see the package docstring): which rows each
one drops and why, and then the kept rows as a samples table with the file's report (`clean_log`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from gazemimic.config import FormatProfile
from gazemimic.data.angles import QUATERNION_NORM_TOLERANCE, quaternion_norm
from gazemimic.data.ingest.convert import SECONDS_DIVISOR, orientation_degrees, samples_table, time_seconds
from gazemimic.data.ingest.files import participant_id
from gazemimic.data.ingest.parse import (
    MAX_LINE_BYTES,
    InvalidRow,
    ParsedField,
    ParsedLog,
    describe_bad_value,
    physical_lines,
)
from gazemimic.data.ingest.report import RULES, DropExample, FileReport, Unusable

# Row codes: 0 = kept, i + 1 = dropped by RULES[i].
_KEPT = 0
_OVERLONG, _TRUNCATED, _UNPARSEABLE, _OUTLIER, _DUPLICATE, _BACKWARDS, _TRACKING = range(1, len(RULES) + 1)

EXAMPLES_PER_RULE = 3
FROZEN_MIN_S = 0.5
# A time this far outside the times around it is a glitch or a restart, not clock jitter.
TIME_JUMP_S = 1.0
MAX_OUTLIER_RUN = 3  # at most this many glitched rows in a row are dropped as outliers
LAST_ROW_GAP_S = 3600.0  # a last row this long after the one before it is a glitch, not a pause
RESTART_MIN_ROWS = 10  # a jump back followed by at least this many rows is a logger restart


@dataclass
class _Drops:
    """Row codes over the table rows plus the examples collected so far (per rule, in rule order)."""

    code: npt.NDArray[np.int8]
    examples: dict[int, list[DropExample]] = field(default_factory=dict)

    def alive(self) -> npt.NDArray[np.intp]:
        return np.flatnonzero(self.code == _KEPT)

    def mark(
        self, rows: npt.NDArray[np.intp], rule: int, explain: Callable[[int], tuple[int, str | None, str]]
    ) -> None:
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


def find_restart(s: npt.NDArray[np.float64], pose: Sequence[np.ndarray] = ()) -> int | None:
    """The first row where time goes back by more than TIME_JUMP_S and goes on from there with at least
    RESTART_MIN_ROWS rows never seen before, before passing the earlier maximum again (a logger restart),
    or None. A row is seen when an earlier row has its time and its `pose` (orientation columns aligned
    with `s`): rows that repeat earlier rows are duplicates however many (a block written twice)."""
    prev_max = np.maximum.accumulate(s)
    for i in np.flatnonzero(s[1:] < prev_max[:-1] - TIME_JUMP_S)[:100] + 1:
        back_again = np.flatnonzero(s[i:] > prev_max[i - 1])
        end = i + (int(back_again[0]) if back_again.size else s.size - i)
        if end - i >= RESTART_MIN_ROWS and end - i - _repeats(s, pose, i, end) >= RESTART_MIN_ROWS:
            return int(i)
    return None


def _repeats(s: npt.NDArray[np.float64], pose: Sequence[np.ndarray], i: int, end: int) -> int:
    """How many of rows i..end-1 repeat a row before i: the same time and the same pose, bit for bit."""
    order = np.argsort(s[:i], kind="stable")
    at = np.minimum(np.searchsorted(s[:i], s[i:end], sorter=order), i - 1)
    earlier = order[at]  # the first earlier row with each time, where there is one
    same = s[:i][earlier] == s[i:end]
    for column in pose:
        same &= _bits(column[:i][earlier]) == _bits(column[i:end])
    return int(np.count_nonzero(same))


class Restarted(Unusable):
    """The log's clock was reset mid-file: two timelines that cannot be joined without guessing the gap."""


def mark_time_order(
    drops: _Drops, time: np.ndarray, unit: str, lines: np.ndarray, label: str, pose: Sequence[np.ndarray] = ()
) -> None:
    """Rules 4-6 on the rows still kept: glitched times go alone, then a row must be later than every kept
    row before it. A logger restart (told from a repeated block by `pose`, the orientation columns) raises
    Restarted."""
    rows = drops.alive()
    t = _pick(time, rows)
    if t.size < 2 or bool(np.all(t[1:] > t[:-1])):
        return  # the common case: already strictly increasing
    seconds = t / SECONDS_DIVISOR[unit]  # float seconds (coarse for ticks) are enough to see a jump of 1 s
    glitch = time_outliers(seconds)
    if glitch.any():
        shown = np.flatnonzero(glitch)[:EXAMPLES_PER_RULE]
        around = {int(rows[i]): (seconds[max(i - 1, 0)], seconds[i]) for i in shown}

        def explain_outlier(i: int) -> tuple[int, str | None, str]:
            before, value = around[i]
            reason = f"time {value:.6g} s is an outlier (the rows around it are near {before:.6g} s)"
            return int(lines[i]), label, reason

        drops.mark(rows[glitch], _OUTLIER, explain_outlier)
        rows, t, seconds = rows[~glitch], t[~glitch], seconds[~glitch]
    restart = find_restart(seconds, [_pick(column, rows) for column in pose])
    if restart is not None:
        raise Restarted(
            f"logger restart at row {int(lines[rows[restart]])}: time went back from "
            f"{seconds[restart - 1]:.6g} s to {seconds[restart]:.6g} s and went on from there; the two "
            "parts cannot be placed on one timeline (split the file there, one part per file)"
        )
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
    rows = drops.alive()  # kept up to date below as rows are dropped, rather than recomputed
    if "tracked" in fields:
        on = _pick(fields["tracked"].values, rows)
        off = rows[~on]
        drops.mark(off, _TRACKING, lambda i: (int(lines[i]), labels["tracked"], "tracked is false"))
        if off.size:
            rows = rows[on]
    if "qw" in fields:
        q = [_pick(fields[c].values, rows) for c in ("qx", "qy", "qz", "qw")]
        norm = quaternion_norm(*q)
        off_norm = np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE
        norm_at = dict(zip(rows[off_norm].tolist(), norm[off_norm].tolist()))
        tol = QUATERNION_NORM_TOLERANCE
        drops.mark(
            rows[off_norm],
            _TRACKING,
            lambda i: (int(lines[i]), None, f"quaternion norm {norm_at[i]:.6g} is off 1 by more than {tol:g}"),
        )
        if norm_at:
            rows = rows[~off_norm]
    if rows.size < 2:
        return
    # Bit-for-bit: a live tracker's float output never repeats exactly; a lost one repeats its last pose.
    same = np.ones(rows.size - 1, dtype=bool)
    alive = slice(None) if rows.size == drops.code.size else drops.code == _KEPT  # a mask picks cheaper than rows
    for name in orientation:
        b = _bits(fields[name].values[alive])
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


def merge_examples(*by_rule: dict[int, list[DropExample]]) -> list[DropExample]:
    """The first few examples of each rule, in rule order and then row order."""
    out: list[DropExample] = []
    for code in range(1, len(RULES) + 1):
        merged = sorted((e for d in by_rule for e in d.get(code, [])), key=lambda e: e.row)
        out += merged[:EXAMPLES_PER_RULE]
    return out


# A head tracker samples between 10 kHz and one pose every 10 s; a median step outside is another unit
PLAUSIBLE_INTERVAL_S = (1e-4, 10.0)


def interval_warning(seconds: np.ndarray, profile: FormatProfile) -> str | None:
    """Epoch nanoseconds read under `time_unit: s` come out 1e8 s apart: nothing is dropped, but every
    sample would land in its own resampling step. Warn, as for radians (#27 case 16)."""
    if seconds.size < 20:
        return None
    step = float(np.median(np.diff(seconds)))
    lo, hi = PLAUSIBLE_INTERVAL_S
    if lo <= step <= hi:
        return None
    return (
        f"implausible sample interval: the median step is {step:.3g} s (a head tracker's is {lo:g} to {hi:g} s), "
        f"but the profile says time_unit: {profile.time_unit}"
    )


def radians_warning(fields: dict[str, ParsedField], rows: np.ndarray | slice, profile: FormatProfile) -> str | None:
    """Unity writes degrees in [0, 360); a whole file inside +-2 pi that still moves is radians."""
    if profile.columns.uses_quaternion or profile.angle_unit != "deg":
        return None
    yaw = fields["yaw"].values[rows]
    if yaw.size < 20:
        return None
    lo, hi = float(yaw.min()), float(yaw.max())
    if -2 * math.pi - 1e-9 <= lo and hi <= 2 * math.pi + 1e-9 and hi - lo >= 0.5:
        return (
            f"looks like radians: every yaw lies within +-2 pi ({lo:.3g} to {hi:.3g}) with a spread radians "
            "have, but the profile says angle_unit: deg"
        )
    return None


def degraded_reason(
    dropped: dict[str, int], rows_read: int, max_drop_fraction: float, time: ParsedField, kept_time: np.ndarray
) -> str | None:
    """Why a file that keeps rows is still suspect: it lost more than max_drop_fraction of them."""
    lost = sum(dropped.values())
    if rows_read == 0 or lost <= max_drop_fraction * rows_read:
        return None
    top = max(dropped, key=lambda rule: dropped[rule])
    reason = (
        f"lost {lost} of {rows_read} rows ({lost / rows_read:.0%}, more than ingest.max_drop_fraction "
        f"{max_drop_fraction:g}), most to {top} ({dropped[top]})"
    )
    if top == "duplicate_timestamp" and time.kind == "float" and kept_time.size:
        step = float(np.spacing(np.abs(kept_time).max()))
        if step >= 1e-3:
            reason += (
                f": times near {np.abs(kept_time).max():.3g} have a float64 resolution of {step:.3g} "
                "(log times from the session start, or an integer unit: ns, dotnet_ticks)"
            )
    return reason


def _dropped(
    drops: _Drops, invalid_codes: npt.NDArray[np.int8], invalid_examples: dict[int, list[DropExample]]
) -> tuple[dict[str, int], list[DropExample]]:
    """The rows dropped so far, per rule, and their first examples."""
    lost = np.concatenate([drops.code[drops.code != _KEPT], invalid_codes])  # few: bincount casts to intp
    counts = np.bincount(lost, minlength=len(RULES) + 1)
    return {rule: int(counts[i + 1]) for i, rule in enumerate(RULES)}, merge_examples(invalid_examples, drops.examples)


def clean_log(
    parsed: ParsedLog, file_name: str, profile: FormatProfile, *, max_drop_fraction: float | None = None
) -> tuple[pa.Table | None, FileReport]:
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
    invalid_codes, invalid_examples = classify_invalid_rows(
        [*invalid, *gone], unterminated_last, parsed.n_fields, parsed.overlong
    )

    drops = _Drops(np.zeros(n_table, dtype=np.int8))
    if parsed.overlong:  # a blanked line reads as a row of empty fields: rule 1, not 3
        blanked = np.flatnonzero(np.isin(lines, list(parsed.overlong)))
        drops.mark(
            blanked, _OVERLONG, lambda i: (int(lines[i]), None, _overlong_reason(parsed.overlong[int(lines[i])]))
        )
    last_in_table = unterminated_last if n_table and lines[-1] == unterminated_last else None
    mark_unparseable(drops, fields, lines, last_in_table, labels)
    time = fields["time"].values
    euler = [n for n in ("yaw", "pitch", "roll") if n in fields]
    orientation = ("qx", "qy", "qz", "qw") if profile.columns.uses_quaternion else euler
    try:
        pose = [fields[n].values for n in orientation]
        mark_time_order(drops, time, profile.time_unit, lines, labels["time"], pose)
    except Restarted as exc:  # the rows read still count, as read and quarantined (#27 case 20)
        dropped, examples = _dropped(drops, invalid_codes, invalid_examples)
        quarantined = rows_read - sum(dropped.values())
        return None, FileReport(
            file_name, participant, "quarantined", str(exc), rows_read, 0, dropped, examples, [], quarantined
        )
    mark_tracking_lost(drops, fields, time, profile.time_unit, lines, orientation, labels)

    keep = drops.code == _KEPT
    n_kept = int(np.count_nonzero(keep))
    dropped, examples = _dropped(drops, invalid_codes, invalid_examples)
    if n_kept == 0:
        why = ", ".join(f"{rule} {n}" for rule, n in dropped.items() if n)
        reason = f"no usable rows: all {rows_read} rows dropped ({why})"
        return None, FileReport(file_name, participant, "quarantined", reason, rows_read, 0, dropped, examples)

    # The kept rows moved to the front of each column used below (picked by mask, which numpy does with
    # fewer instructions than an index array's gather): views from here on.
    if n_kept < n_table:
        for name in ("time", *orientation):
            f = fields[name]
            if f.values.flags.writeable:  # its own copy: moved in place, no second column
                f.values[:n_kept] = f.values[keep]
            else:  # a read-only view of Arrow memory (see parse._numbers): the kept rows replace it
                fields[name] = replace(f, values=f.values[keep])
        time = fields["time"].values
        lines = lines[keep]
    del keep
    rows = slice(0, n_kept)
    kept_time = time[rows]
    degraded = (
        None
        if max_drop_fraction is None
        else degraded_reason(dropped, rows_read, max_drop_fraction, fields["time"], kept_time)
    )
    seconds = time_seconds(kept_time, profile.time_unit, 0 if profile.time_origin == "first_sample" else None)
    warnings = [w for w in (radians_warning(fields, rows, profile), interval_warning(seconds, profile)) if w]
    yaw, pitch, roll = orientation_degrees(fields, rows, profile)
    table = samples_table(participant, seconds, yaw, pitch, roll, lines)
    status = "degraded" if degraded else "ok"
    return table, FileReport(file_name, participant, status, degraded, rows_read, n_kept, dropped, examples, warnings)
