"""The ingest stage against hostile input (#12 cases 4-10): one bad value, name or entry must not cost a
good row of a good file, and every refusal is one line or one report entry with its reason."""

from __future__ import annotations

import gzip
import json
import logging
import os
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from gazemimic.cli import main
from gazemimic.config import load_format_profile
from gazemimic.data.ingest import run_ingest
from gazemimic.data.ingest.parse import MAX_LINE_BYTES
from gazemimic.errors import GazemimicError
from tests.data.test_ingest import DEFAULT, HEADER, REPO, assert_accounting, file_entry, good_log, good_row, only

N = 2000  # rows of a good log: 200 s at 10 Hz


def lines_of(n: int = N) -> list[str]:
    return [good_row(i) for i in range(n)]


def text(rows: list[str]) -> str:
    return HEADER + "\n" + "".join(r + "\n" for r in rows)


def run(
    tmp_path: Path,
    files: dict[str, str | bytes],
    *,
    max_drop_fraction: float = 0.2,
    max_file_mb: float | None = None,
    max_bad_fraction: float = 0.5,
) -> tuple[dict, dict]:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir(exist_ok=True)
    for name, content in files.items():
        (src / name).write_bytes(content.encode() if isinstance(content, str) else content)
    run_ingest(
        src,
        out,
        DEFAULT,
        max_bad_fraction=max_bad_fraction,
        max_drop_fraction=max_drop_fraction,
        max_file_mb=max_file_mb,
    )
    report = json.loads((out / "ingest_report.json").read_text(encoding="utf-8"))
    assert_accounting(report)
    return report, pq.read_table(out / "samples.parquet").to_pydict()


def kept_rows(samples: dict, participant: str) -> int:
    return sum(p == participant for p in samples["participant"])


# --- 4. timestamps ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["1e308", "-1e308", "0.000", "99999"])
def test_an_isolated_outlier_timestamp_costs_one_row(tmp_path: Path, value: str) -> None:
    rows = lines_of()
    rows[1000] = f"{value},5,1,0,1"  # mid-file: before, the rows after a forward glitch were all "backwards"
    report, samples = run(tmp_path, {"P01.csv": text(rows)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "ok"
    assert p1["dropped"] == only(outlier_timestamp=1)
    assert [e["row"] for e in p1["examples"]] == [1002]  # physical line: header + 1001
    assert kept_rows(samples, "P01") == N - 1


def test_a_short_glitch_run_and_a_glitched_first_row_are_outliers(tmp_path: Path) -> None:
    rows = lines_of()
    rows[0] = "5e9,5,1,0,1"  # a first row from another clock: before, every row after it was dropped
    rows[500:503] = ["1e12,5,1,0,1", "1e12,6,1,0,1", "-3,7,1,0,1"]
    report, samples = run(tmp_path, {"P01.csv": text(rows)})
    p1 = file_entry(report, "P01.csv")
    assert p1["dropped"] == only(outlier_timestamp=4)
    assert kept_rows(samples, "P01") == N - 4
    assert min(samples["time_s"]) == 0.0  # time 0 is the first kept row, not the glitch


def test_a_short_excursion_back_in_time_is_still_backwards(tmp_path: Path) -> None:
    rows = lines_of()
    rows[800:806] = [f"{10.005 + 0.01 * i:.3f},5,1,0,1" for i in range(6)]  # 6 rows from 10 s in the middle of 80 s
    report, _ = run(tmp_path, {"P01.csv": text(rows)})
    assert file_entry(report, "P01.csv")["dropped"] == only(backwards_timestamp=6)


def test_a_logger_restart_quarantines_the_file_with_that_reason(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # the clock starts again from 0 at line 1202, on the same times as before but with other poses
    rows = lines_of(1200) + [f"{0.1 * i:.3f},{(10 + 7 * i) % 360},1,0,1" for i in range(800)]
    with caplog.at_level(logging.WARNING, logger="gazemimic.ingest"):
        report, samples = run(tmp_path, {"P01.csv": text(rows), "P02.csv": good_log(50), "P03.csv": good_log(50)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "quarantined"
    assert p1["reason"].startswith("logger restart at row 1202: time went back from 119.9 s to 0 s")
    assert (p1["rows_read"], p1["rows_kept"], p1["rows_quarantined"]) == (2000, 0, 2000)  # was rows_read 0
    assert "P01" not in samples["participant"] and kept_rows(samples, "P02") == 50
    assert (tmp_path / "out" / "quarantine" / "P01.csv").read_text() == text(rows)
    assert any("P01.csv: quarantined: logger restart" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("repeated", [10, 100, 600])
def test_a_block_written_twice_is_duplicates_at_any_length_not_a_restart(tmp_path: Path, repeated: int) -> None:
    """#27 case 20: 100 rows written again after themselves (time back 10 s, the same rows) quarantined the
    whole file as a logger restart; with 10 they were duplicates. Repeats are duplicates at any length."""
    rows = lines_of(1440)
    rows = rows[:700] + rows[700 - repeated : 700] + rows[700:]
    report, samples = run(tmp_path, {"P01.csv": text(rows)}, max_drop_fraction=0.5)
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] in ("ok", "degraded") and p1["dropped"] == only(duplicate_timestamp=repeated)
    assert (p1["rows_read"], p1["rows_kept"]) == (1440 + repeated, 1440)
    assert kept_rows(samples, "P01") == 1440 and samples["source_row"][:700] == list(range(2, 702))


def test_a_restart_that_repeats_some_times_is_still_a_restart(tmp_path: Path) -> None:
    """Time that goes back and goes on with rows never seen is a restart, even when it starts on seen times."""
    rows = lines_of(1200) + [good_row(i) for i in range(5)] + [f"{0.05 + 0.1 * i:.3f},5,1,0,1" for i in range(300)]
    report, _ = run(tmp_path, {"P01.csv": text(rows), "P02.csv": good_log(50), "P03.csv": good_log(50)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "quarantined" and p1["reason"].startswith("logger restart at row 1202")
    assert p1["rows_read"] == p1["rows_quarantined"] == 1505


def test_a_file_that_loses_most_rows_is_degraded_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    rows = [f"{1e17 + 0.1 * i!r},{(3 * i) % 360},1,0,1" for i in range(N)]  # float64 has 16 s steps at 1e17
    with caplog.at_level(logging.WARNING, logger="gazemimic.ingest"):
        report, samples = run(tmp_path, {"P01.csv": text(rows), "P02.csv": good_log(50)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "degraded" and p1["rows_kept"] < 0.1 * N
    assert "more than ingest.max_drop_fraction 0.2), most to duplicate_timestamp" in p1["reason"]
    assert "float64 resolution" in p1["reason"]
    assert report["degraded"] == ["P01.csv"] and report["totals"]["degraded"] == 1
    assert kept_rows(samples, "P01") == p1["rows_kept"]  # degraded rows are still written
    warning = next(r for r in caplog.records if "P01.csv: degraded" in r.getMessage())
    assert warning.levelno == logging.WARNING and "duplicate_timestamp" in warning.getMessage()


def test_the_cli_takes_max_drop_fraction_from_params(tmp_path: Path) -> None:
    src = tmp_path / "in"
    src.mkdir()
    rows = lines_of(100)
    rows[10:40] = [f"{0.1 * 10:.3f},{i},1,0,1" for i in range(30)]  # 29 duplicates: 29% lost
    (src / "P01.csv").write_text(text(rows))
    params = tmp_path / "params.yaml"
    params.write_text((REPO / "params.yaml").read_text().replace("max_drop_fraction: 0.2", "max_drop_fraction: 0.5"))
    for path, expected in ((REPO / "params.yaml", "degraded"), (params, "ok")):
        out = tmp_path / f"out-{expected}"
        assert main(["--params", str(path), "ingest", "--input", str(src), "--output", str(out)]) == 0
        assert json.loads((out / "ingest_report.json").read_text())["files"][0]["status"] == expected


# --- 5. angles ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["1e308", "-20000", "1e5"])
def test_an_implausible_angle_is_an_unparseable_field(tmp_path: Path, value: str) -> None:
    rows = lines_of(100)
    rows[30] = f"3.000,{value},1,0,1"
    rows[60] = f"6.000,5,{value},0,1"
    report, samples = run(tmp_path, {"P01.csv": text(rows)})
    p1 = file_entry(report, "P01.csv")
    assert p1["dropped"] == only(unparseable=2)
    assert [(e["row"], e["field"]) for e in p1["examples"]] == [(32, "yaw_deg"), (62, "pitch_deg")]
    assert all("implausible angle" in e["reason"] for e in p1["examples"])
    assert kept_rows(samples, "P01") == 98 and max(abs(y) for y in samples["yaw_deg"]) <= 180


def test_radians_under_a_deg_profile_get_a_warning(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    rad = [f"{0.1 * i:.3f},{(0.02 * i) % 6.283:.4f},0.01,0.0,1" for i in range(N)]
    still = [f"{0.1 * i:.3f},{0.1 + 0.0001 * (i % 7):.4f},0.01,0.0,1" for i in range(N)]  # a still head, in degrees
    with caplog.at_level(logging.WARNING, logger="gazemimic.ingest"):
        report, _ = run(tmp_path, {"P01.csv": text(rad), "P02.csv": text(still), "P03.csv": text(lines_of())})
    assert file_entry(report, "P01.csv")["warnings"] == [
        "looks like radians: every yaw lies within +-2 pi (0 to 6.28) with a spread radians have, "
        "but the profile says angle_unit: deg"
    ]
    assert file_entry(report, "P01.csv")["status"] == "ok"  # a warning, not a refusal
    assert file_entry(report, "P02.csv")["warnings"] == [] and file_entry(report, "P03.csv")["warnings"] == []
    assert any(r.levelno == logging.WARNING and "P01.csv: looks like radians" in r.getMessage() for r in caplog.records)


# --- 6. profiles -----------------------------------------------------------------------------------------

PROFILE = (REPO / "data" / "formats" / "example_semicolon_ms_rad.yaml").read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("yaw_offset_deg: 0", "yaw_offset_deg: .nan"), "yaw_offset_deg: Input should be a finite number"),
        (("yaw_offset_deg: 0", "yaw_offset_deg: .inf"), "yaw_offset_deg: Input should be a finite number"),
        (("yaw_offset_deg: 0", "yaw_offset_deg: 1e9"), "yaw_offset_deg: Input should be less than or equal to 360"),
        (("yaw_offset_deg: 0", "yaw_offset_deg: true"), "yaw_offset_deg: Value error, a number is required"),
        (("time_unit: ms\n", ""), "time_unit: Field required"),
        (("angle_unit: rad\n", ""), "angle_unit: Field required"),
        (("skip_rows: 2", "skip_rows: true"), "skip_rows: Value error, a number is required, not true/false"),
        (("header: true", "header: 1"), "header: Input should be a valid boolean"),
        (("time: t_ms", "time: true"), "columns.time"),
        (("time: t_ms", "time: -1"), "columns.time"),
    ],
)
def test_a_profile_value_out_of_range_or_missing_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str], message: str
) -> None:
    assert edit[0] in PROFILE
    bad = tmp_path / "bad.yaml"
    bad.write_text(PROFILE.replace(*edit))
    with pytest.raises(GazemimicError, match=message.replace(".", r"\.")):
        load_format_profile(bad)
    src = tmp_path / "in"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(5))
    rc = main(["ingest", "--input", str(src), "--output", str(tmp_path / "out"), "--format", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and str(bad) in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()


# --- 7. symlinks, FIFOs, folders -----------------------------------------------------------------------------


def test_links_out_of_the_folder_are_quarantined_unread_and_odd_entries_skipped(tmp_path: Path) -> None:
    src, out, elsewhere = tmp_path / "in", tmp_path / "out", tmp_path / "elsewhere"
    src.mkdir()
    elsewhere.mkdir()
    (elsewhere / "secret.csv").write_text(good_log(20))
    (src / "P01.csv").write_text(good_log(20))
    (src / "P02.csv").symlink_to(elsewhere / "secret.csv")
    (src / "P06.csv").symlink_to("/etc/passwd")
    (src / "P03.csv").symlink_to(tmp_path / "nothing-here.csv")  # dangling
    (src / "sub").mkdir()
    (src / "sub" / "real.csv").write_text(good_log(7))
    (src / "P04.csv").symlink_to(src / "sub" / "real.csv")  # inside the input folder: read
    os.mkfifo(src / "P05.csv")  # opening it would block the stage for ever
    (src / "P07.csv").mkdir()
    run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    report = json.loads((out / "ingest_report.json").read_text())
    by_name = {f["file"]: f for f in report["files"]}
    assert by_name["P02.csv"]["status"] == by_name["P06.csv"]["status"] == "quarantined"
    assert (
        "symbolic link to" in by_name["P02.csv"]["reason"]
        and "outside the input folder: not read" in by_name["P02.csv"]["reason"]
    )
    assert (by_name["P03.csv"]["status"], by_name["P03.csv"]["reason"]) == ("skipped", "a dangling symbolic link")
    assert by_name["P05.csv"]["status"] == "skipped" and by_name["P05.csv"]["reason"] == "a FIFO, not a log file"
    assert by_name["P07.csv"]["status"] == "skipped" and by_name["P07.csv"]["reason"] == "a folder, not a log file"
    assert by_name["P04.csv"]["status"] == "ok" and by_name["P04.csv"]["rows_kept"] == 7
    assert sorted(os.listdir(out / "quarantine")) == []  # neither /etc/passwd nor secret.csv was copied
    samples = pq.read_table(out / "samples.parquet").to_pydict()
    assert sorted(set(samples["participant"])) == ["P01", "P04"]
    assert report["skipped"] == ["P03.csv", "P05.csv", "P07.csv"]
    assert report["totals"]["skipped"] == 3 and report["totals"]["quarantined"] == 2


def test_only_skipped_entries_fail_the_stage_as_no_usable_file(tmp_path: Path) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "P01.csv").mkdir()
    with pytest.raises(GazemimicError, match="no usable file"):
        run_ingest(src, tmp_path / "out", DEFAULT, max_bad_fraction=1.0)


def test_copies_and_links_of_a_log_in_the_folder_are_skipped_not_new_participants(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """#27 case 16: a log copied or linked into its own folder was ingested as one more participant."""
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(30))
    (src / "P02.csv").write_text(good_log(40, t0=5.0))
    (src / "P01_copy.csv").write_text(good_log(30))
    (src / "P09.csv.gz").write_bytes(gzip.compress(good_log(40, t0=5.0).encode()))  # the same bytes, inflated
    (src / "A00.csv").symlink_to("P02.csv")  # sorts before its target: the target is still the one read
    (src / "P08.csv").symlink_to(src / "P01.csv")
    (src / "P10.csv").write_text(good_log(30) + "\n")  # one byte more: not a copy
    with caplog.at_level(logging.WARNING, logger="gazemimic.ingest"):
        run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    report = json.loads((out / "ingest_report.json").read_text())
    assert_accounting(report)
    by_name = {f["file"]: f for f in report["files"]}
    assert by_name["A00.csv"]["reason"] == "a symbolic link to the same file as P02.csv, which is read: not read twice"
    assert by_name["P08.csv"]["reason"] == "a symbolic link to the same file as P01.csv, which is read: not read twice"
    assert by_name["P01_copy.csv"]["reason"] == "byte-identical to P01.csv: a copy, not read twice"
    assert by_name["P09.csv.gz"]["reason"] == "byte-identical to P02.csv: a copy, not read twice"
    assert report["skipped"] == ["A00.csv", "P01_copy.csv", "P08.csv", "P09.csv.gz"]
    assert by_name["P09.csv.gz"]["sha256"] == by_name["P02.csv"]["sha256"] != by_name["P01.csv"]["sha256"]
    samples = pq.read_table(out / "samples.parquet").to_pydict()
    assert sorted(set(samples["participant"])) == ["P01", "P02", "P10"]
    assert kept_rows(samples, "P01") == 30 and kept_rows(samples, "P02") == 40
    assert os.listdir(out / "quarantine") == []
    assert any("P01_copy.csv: skipped: byte-identical to P01.csv" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("cut", ["after a newline", "mid-row"])
def test_a_nul_tail_from_power_loss_is_one_dropped_line_and_the_rows_are_kept(tmp_path: Path, cut: str) -> None:
    """#27 case 16: 600 good rows and 4,096 NUL bytes were quarantined whole as binary."""
    body = text(lines_of(600)) + ("" if cut == "after a newline" else "60.000,3")
    report, samples = run(tmp_path, {"P01.csv": body.encode() + b"\0" * 4096, "P02.csv": good_log(50)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "ok" and p1["dropped"] == only(truncated_final_line=1)
    assert (p1["rows_read"], p1["rows_kept"]) == (601, 600) and kept_rows(samples, "P01") == 600
    assert p1["examples"][0]["row"] == 602 and "<4096 NUL bytes>" in p1["examples"][0]["reason"]


def test_a_file_of_only_nul_bytes_is_quarantined_as_binary(tmp_path: Path) -> None:
    report, _ = run(tmp_path, {"P01.csv": b"\0" * 4096, "P02.csv": good_log(50), "P03.csv": good_log(50)})
    assert file_entry(report, "P01.csv")["reason"] == "not a text file (only NUL bytes)"


def test_epoch_nanoseconds_under_time_unit_s_get_an_interval_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """#27 case 16: epoch-ns times read as seconds came out `ok`, 1e8 s apart, without a word."""
    ns = [f"{1_766_000_000_000_000_000 + 100_000_000 * i},{(3 * i) % 360},1,0,1" for i in range(200)]
    with caplog.at_level(logging.WARNING, logger="gazemimic.ingest"):
        report, _ = run(tmp_path, {"P01.csv": text(ns), "P02.csv": text(lines_of(200))})
    (warning,) = file_entry(report, "P01.csv")["warnings"]
    assert warning.startswith("implausible sample interval: the median step is 1.02e+08 s") or warning.startswith(
        "implausible sample interval: the median step is 1e+08 s"
    ), warning
    assert warning.endswith("but the profile says time_unit: s")
    assert file_entry(report, "P02.csv")["warnings"] == []
    assert any("P01.csv: implausible sample interval" in r.getMessage() for r in caplog.records)


# --- 8. names that are not UTF-8, unreadable files, output paths ----------------------------------------------


def test_a_name_that_is_not_utf8_is_quarantined_and_the_others_go_on(tmp_path: Path) -> None:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(20))
    bad = os.fsdecode(b"P\xff.csv")
    (src / bad).write_text(good_log(20))
    run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    raw = (out / "ingest_report.json").read_bytes()
    report = json.loads(raw.decode("utf-8"))  # valid UTF-8, no lone surrogates
    entry = file_entry(report, "P\\xff.csv")
    assert entry["status"] == "quarantined" and "participant id 'P\\xff' is not safe" in entry["reason"]
    assert (out / "quarantine" / "P\\xff.csv").read_text() == good_log(20)  # under its printable name
    assert set(pq.read_table(out / "samples.parquet").column("participant").to_pylist()) == {"P01"}


def test_an_unreadable_file_is_quarantined_with_its_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(20))
    locked = src / "P02.csv"
    locked.write_text(good_log(20))
    locked.chmod(0)
    if os.geteuid() == 0:  # root reads any file: make this one fail the way it does for everybody else
        real_read, real_copy = Path.read_bytes, shutil.copyfile

        def read_bytes(self: Path) -> bytes:
            if self.name == "P02.csv":
                raise PermissionError(13, "Permission denied", str(self))
            return real_read(self)

        def copyfile(a, b, **kw):
            if Path(a).name == "P02.csv":
                raise PermissionError(13, "Permission denied", str(a))
            return real_copy(a, b, **kw)

        monkeypatch.setattr(Path, "read_bytes", read_bytes)
        monkeypatch.setattr(shutil, "copyfile", copyfile)
    run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    entry = file_entry(json.loads((out / "ingest_report.json").read_text()), "P02.csv")
    assert entry["status"] == "quarantined"
    assert entry["reason"] == "cannot read: Permission denied (not copied to quarantine/: Permission denied)"
    locked.chmod(0o644)


def test_an_unusable_output_path_is_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(5))
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for out, message in (
        (a_file, "the output path is a file, not a folder"),
        (a_file / "sub", "cannot write the output folder"),
    ):
        rc = main(["ingest", "--input", str(src), "--output", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc != 0 and len(err) == 1 and message in err[0], err
    assert a_file.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_one_line(tmp_path: Path) -> None:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    (src / "P01.csv").write_text(good_log(5))
    out.chmod(0o555)
    with pytest.raises(GazemimicError, match="cannot write the output folder"):
        run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    out.chmod(0o755)


# --- 9. long lines and big files ---------------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["trailing", "middle", "unterminated last"])
def test_an_overlong_line_is_one_dropped_row(tmp_path: Path, where: str) -> None:
    rows = lines_of()
    junk = "7" * (2 * 1024 * 1024)  # over pyarrow's 1 MiB read block: it used to quarantine the file
    if where == "middle":
        rows.insert(1000, junk)
        data = text(rows)
    elif where == "trailing":
        data = text(rows + [junk])
    else:
        data = text(rows) + junk
    report, samples = run(tmp_path, {"P01.csv": data})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "ok" and p1["rows_read"] == N + 1
    assert p1["dropped"] == only(overlong_line=1)
    assert p1["examples"][0]["reason"] == f"a line of {len(junk)} bytes (over {MAX_LINE_BYTES})"
    assert kept_rows(samples, "P01") == N


def test_a_file_over_max_file_mb_is_quarantined_unread(tmp_path: Path) -> None:
    bomb = gzip.compress(b"time_s,yaw_deg,pitch_deg,roll_deg,tracked\n" + b"0" * 30_000_000, compresslevel=9)
    assert len(bomb) < 100_000
    big = text(lines_of(60_000))  # ~2 MB
    report, samples = run(
        tmp_path, {"P01.csv": good_log(20), "P02.csv.gz": bomb, "P03.csv": big}, max_file_mb=1.0, max_bad_fraction=1.0
    )
    for name in ("P02.csv.gz", "P03.csv"):
        entry = file_entry(report, name)
        assert (
            entry["status"] == "quarantined"
            and entry["reason"] == "more than 1 MB of data (ingest.max_file_mb): not read"
        )
    assert set(samples["participant"]) == {"P01"}


# --- 10. participant ids -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["P0\n1.csv", "P 01.csv", "-rf.csv", "Müller.csv", ".hidden.csv", ("P" * 65) + ".csv"])
def test_an_unsafe_participant_id_is_quarantined_with_the_reason(
    tmp_path: Path, name: str, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="gazemimic.ingest"):
        report, samples = run(tmp_path, {"P01.csv": good_log(20), name: good_log(20)})
    entry = next(f for f in report["files"] if f["file"] != "P01.csv")
    assert entry["status"] == "quarantined" and "is not safe" in entry["reason"]
    assert "\n" not in entry["file"] and entry["file"].isprintable()
    assert set(samples["participant"]) == {"P01"}
    assert all("\n" not in r.getMessage() for r in caplog.records)  # one log line per entry


# --- outputs never half-written (#27 cases 6 and 7) ----------------------------------------------------------


def test_a_second_ingest_into_a_folder_in_use_is_refused_naming_the_first(tmp_path: Path, capsys) -> None:
    """Two ingests into one folder once blended their samples. The first run (here a process holding the
    folder's lock, as a running ingest does) keeps it; the second is one line naming its PID."""
    import subprocess
    import sys

    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(50))
    assert main(["ingest", "--input", str(src), "--output", str(out)]) == 0
    before = (out / "samples.parquet").read_bytes(), (out / "ingest_report.json").read_bytes()
    (src / "P02.csv").write_text(good_log(50))
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom gazemimic.artifacts import FolderLock\n"
            f"with FolderLock({str(out)!r}, 'ingest'):\n    print('held', flush=True)\n    time.sleep(120)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        capsys.readouterr()
        assert main(["ingest", "--input", str(src), "--output", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert f"another ingest is writing this folder (pid {holder.pid})" in err, err
        assert ((out / "samples.parquet").read_bytes(), (out / "ingest_report.json").read_bytes()) == before
    finally:
        holder.kill()
        holder.wait(timeout=30)
    # the first run gone (killed: the kernel released its lock), the folder is free again
    assert main(["ingest", "--input", str(src), "--output", str(out)]) == 0
    assert json.loads((out / "ingest_report.json").read_text())["totals"]["files"] == 2
    assert not (out / ".gazemimic.lock").exists()


def test_the_samples_are_in_place_before_the_report_is_written(tmp_path: Path, monkeypatch) -> None:
    """A kill between the two writes once left a new report beside the old samples. The report is the last
    thing a run writes: a kill before it leaves the old report whole, never a new one whose samples are
    not on disk (DVC records neither: the stage did not end)."""
    from gazemimic.data.ingest import stage

    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(50))
    assert main(["ingest", "--input", str(src), "--output", str(out)]) == 0
    old_samples = (out / "samples.parquet").read_bytes()
    old_report = (out / "ingest_report.json").read_bytes()
    (src / "P02.csv").write_text(good_log(80))
    real = stage.write_json

    def killed_at_the_report(path, value, **kw):
        if Path(path).name == "ingest_report.json":
            raise KeyboardInterrupt  # the kill, as the report is about to be written
        return real(path, value, **kw)

    monkeypatch.setattr(stage, "write_json", killed_at_the_report)
    with pytest.raises(KeyboardInterrupt):
        run_ingest(src, out, DEFAULT, max_bad_fraction=0.5)
    assert (out / "ingest_report.json").read_bytes() == old_report, "the old report is whole"
    new = pq.read_table(out / "samples.parquet").to_pydict()
    assert (out / "samples.parquet").read_bytes() != old_samples and set(new["participant"]) == {"P01", "P02"}
    assert not list(out.glob("*.partial")) and not (out / ".gazemimic.lock").exists()
