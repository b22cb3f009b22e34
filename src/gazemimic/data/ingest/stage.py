"""The stage: one log file through parsing, the rules and conversion (`ingest_file`), and a folder of them
into samples.parquet, ingest_report.json and quarantine/ (`run_ingest`)."""

from __future__ import annotations

import errno
import hashlib
import logging
import os
import shutil
import tempfile
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from gazemimic.artifacts import FolderLock, fsync_file, write_json
from gazemimic.config import FormatProfile
from gazemimic.data.ingest.convert import SAMPLES_TABLE_SCHEMA
from gazemimic.data.ingest.files import InputEntry, list_inputs, participant_id, read_source
from gazemimic.data.ingest.parse import parse_log
from gazemimic.data.ingest.report import FileReport, Unusable, build_report, quarantined_report, totals
from gazemimic.data.ingest.rules import clean_log
from gazemimic.errors import GazemimicError, located

log = logging.getLogger("gazemimic.ingest")

SAMPLES_FILE = "samples.parquet"
REPORT_FILE = "ingest_report.json"
QUARANTINE_DIR = "quarantine"


def ingest_bytes(
    data: bytes, file_name: str, profile: FormatProfile, *, max_drop_fraction: float | None = None
) -> tuple[pa.Table | None, FileReport]:
    """Clean one log's (decompressed) bytes: the kept rows as a samples table, and the file's report.

    The table is None when the file is quarantined (its reason is in the report). The table's
    participant column is dictionary-encoded (SAMPLES_TABLE_SCHEMA). A file that loses more than
    max_drop_fraction of its rows (None: no limit) is kept but `degraded`. The report carries the
    bytes' sha256.
    """
    return _cleaned(lambda: data, file_name, profile, max_drop_fraction)


def ingest_file(
    path: Path, profile: FormatProfile, *, max_drop_fraction: float | None = None, max_bytes: int | None = None
) -> tuple[pa.Table | None, FileReport]:
    """Read and clean one log file (see `ingest_bytes`). The file's bytes live only while it is parsed."""
    return _cleaned(lambda: read_source(path, max_bytes), path.name, profile, max_drop_fraction)


def _cleaned(
    read: Callable[[], bytes], file_name: str, profile: FormatProfile, max_drop_fraction: float | None
) -> tuple[pa.Table | None, FileReport]:
    digest: list[str] = []

    def read_and_hash() -> bytes:
        data = read()
        digest.append(hashlib.sha256(data).hexdigest())
        return data

    table: pa.Table | None = None
    try:
        parsed = parse_log(read_and_hash, profile)
    except Unusable as exc:
        rep = quarantined_report(file_name, participant_id(file_name), str(exc))
    else:
        table, rep = clean_log(parsed, file_name, profile, max_drop_fraction=max_drop_fraction)
    rep.sha256 = digest[0] if digest else None
    return table, rep


def copy_of_another(rep: FileReport, digests: dict[str, str]) -> FileReport:
    """A log byte-identical to an earlier one (a copy under another name) is skipped: one recording would
    count as two participants (#27 case 16). `digests` (sha256 -> file) is updated. Unusable files are
    left to say why they are (two empty files are two empty files, not a copy)."""
    if rep.sha256 is None or not rep.usable:
        return rep
    first = digests.setdefault(rep.sha256, rep.file)
    if first == rep.file:
        return rep
    skipped = quarantined_report(
        rep.file, rep.participant, f"byte-identical to {first}: a copy, not read twice", "skipped"
    )
    skipped.sha256 = rep.sha256
    return skipped


def duplicate_participant(rep: FileReport, owners: dict[str, str]) -> FileReport:
    """Two files for one participant (P01.csv and P01.txt) would merge silently: the first by name wins.

    `owners` (participant -> file) is updated with the files that stay usable.
    """
    if not rep.usable:
        return rep
    if rep.participant in owners:
        reason = f"duplicate participant id '{rep.participant}' (also {owners[rep.participant]})"
        return replace(
            rep, status="quarantined", reason=reason, rows_kept=0, rows_quarantined=rep.rows_kept, warnings=[]
        )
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


def _log_file(rep: FileReport) -> None:
    if rep.status == "skipped":
        log.warning("%s: skipped: %s", rep.file, rep.reason)
        return
    drops = ", ".join(f"{rule} {n}" for rule, n in rep.dropped.items() if n)
    detail = f" ({drops})" if drops else ""
    log.info(
        "%s: %d rows read, %d kept, %d dropped%s", rep.file, rep.rows_read, rep.rows_kept, rep.rows_dropped, detail
    )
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
    """Copy each quarantined log (under its display name) into a new `quarantine` folder, which replaces
    the old one only once it is complete (a full disk leaves the old one whole); one that cannot be
    copied says why in its report."""
    fresh = quarantine.with_name(f".{quarantine.name}.{os.getpid()}.tmp")
    shutil.rmtree(fresh, ignore_errors=True)
    fresh.mkdir()
    try:
        for entry, rep in zip(entries, reports):
            if rep.status != "quarantined" or not entry.copyable:
                continue
            try:
                shutil.copyfile(entry.path, fresh / entry.name)
            except OSError as exc:
                if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                    raise  # the disk, not the file: the run fails, the old folder stays
                rep.reason = f"{rep.reason} (not copied to {QUARANTINE_DIR}/: {exc.strerror or exc})"
        old = quarantine.with_name(f".{quarantine.name}.{os.getpid()}.old")
        if quarantine.exists():
            quarantine.rename(old)  # only this run's quarantined files belong there
        fresh.rename(quarantine)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(fresh, ignore_errors=True)


def run_ingest(
    input_dir: Path,
    output_dir: Path,
    profile: FormatProfile,
    *,
    max_bad_fraction: float,
    max_drop_fraction: float = 1.0,
    max_file_mb: float | None = None,
) -> None:
    """The stage: every log in `input_dir` -> output_dir/samples.parquet, ingest_report.json, quarantine/.

    Raises GazemimicError (after writing the report) when no file is usable or too many are quarantined;
    samples.parquet is then not written (and a stale one is removed). An output folder that cannot be
    written is refused before any log is read.
    """
    if not input_dir.is_dir():
        raise GazemimicError(located(input_dir, "input folder not found"))
    prepare_output(output_dir)
    with FolderLock(output_dir, "ingest"):
        _ingest(input_dir, output_dir, profile, max_bad_fraction, max_drop_fraction, max_file_mb)


def _ingest(
    input_dir: Path,
    output_dir: Path,
    profile: FormatProfile,
    max_bad_fraction: float,
    max_drop_fraction: float,
    max_file_mb: float | None,
) -> None:
    entries = list_inputs(input_dir)
    readable = [e for e in entries if e.problem is None]
    max_bytes = None if max_file_mb is None else int(max_file_mb * 1e6)
    samples_path = output_dir / SAMPLES_FILE
    partial = output_dir / (SAMPLES_FILE + ".partial")
    by_entry: dict[InputEntry, FileReport] = {e: e.report() for e in entries if e.problem is not None}
    owners: dict[str, str] = {}
    digests: dict[str, str] = {}
    writer: pq.ParquetWriter | None = None
    workers = max(1, min(len(readable), os.cpu_count() or 1, 8))

    def one(entry: InputEntry) -> tuple[pa.Table | None, FileReport]:
        return ingest_file(entry.path, profile, max_drop_fraction=max_drop_fraction, max_bytes=max_bytes)

    for rep in by_entry.values():
        _log_file(rep)
    try:
        # Files parse in parallel (pyarrow and numpy release the GIL; each file stays single-threaded,
        # see parse.read_table) while this thread writes the finished ones, in name order, as row groups.
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for entry, (table, rep) in zip(readable, _in_order(pool, one, readable, 2 * workers)):
                rep = duplicate_participant(copy_of_another(rep, digests), owners)
                by_entry[entry] = rep
                _log_file(rep)
                if rep.usable and table is not None:
                    writer = writer or pq.ParquetWriter(partial, SAMPLES_TABLE_SCHEMA, **_PARQUET_OPTIONS)
                    writer.write_table(table)
                del table
        if writer is not None:
            writer.close()
            writer = None
            fsync_file(partial)
        reports = [by_entry[e] for e in entries]
        quarantine_copies(entries, reports, output_dir / QUARANTINE_DIR)
        report_path = output_dir / REPORT_FILE
        problem = failure_message(reports, max_bad_fraction)
        # the samples first, the report last (#27 case 7): a run killed between the two leaves the old
        # report, never a new one describing samples that were not written
        if problem is not None:
            samples_path.unlink(missing_ok=True)  # a stale samples.parquet beside a failed report would mislead
        else:
            partial.replace(samples_path)
        write_json(report_path, build_report(input_dir, profile, reports))
        if problem is not None:
            raise GazemimicError(located(input_dir, f"{problem} (see {report_path})"))
    except OSError as exc:  # a full disk while the samples or the quarantine copies are written
        raise GazemimicError(located(output_dir, f"cannot write: {exc.strerror or exc}")) from None
    finally:
        if writer is not None:
            writer.close()
        partial.unlink(missing_ok=True)
    t = totals(reports)
    log.info(
        "%s: %d rows from %d files (%d degraded, %d quarantined, %d skipped) -> %s",
        input_dir,
        t["rows_kept"],
        t["ok"] + t["degraded"],
        t["degraded"],
        t["quarantined"],
        t["skipped"],
        samples_path,
    )
