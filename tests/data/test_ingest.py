"""The ingest stage: each cleaning rule on a tiny damaged file, quarantine, failure, the real Quest 2 log, the CLI."""

from __future__ import annotations

import gzip
import json
import logging
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gazemimic.cli import main
from gazemimic.config import FormatColumns, FormatProfile, load_format_profile
from gazemimic.data.angles import circular_difference, quaternion_from_yaw_pitch_roll
from gazemimic.data.ingest import RULES, SAMPLES_SCHEMA, ingest_bytes, run_ingest
from gazemimic.data.ingest.files import participant_id
from gazemimic.data.ingest.layout import sniff_delimiter
from gazemimic.errors import GazemimicError

REPO = Path(__file__).resolve().parents[2]
REAL = REPO / "tests" / "fixtures" / "real"
QUEST2_PROFILE = REPO / "data" / "formats" / "quest2_center_eye.yaml"
SEMICOLON_PROFILE = REPO / "data" / "formats" / "example_semicolon_ms_rad.yaml"
HEADER = "time_s,yaw_deg,pitch_deg,roll_deg,tracked"


def make_profile(columns: FormatColumns, **keys: object) -> FormatProfile:
    """A profile with every required key: the simulated format's values unless given."""
    base = {
        "delimiter": "auto",
        "header": True,
        "skip_rows": 0,
        "time_unit": "s",
        "angle_unit": "deg",
        "time_origin": "first_sample",
        "yaw_offset_deg": 0.0,
    }
    return FormatProfile(columns=columns, **{**base, **keys})


DEFAULT = make_profile(
    FormatColumns(time="time_s", yaw="yaw_deg", pitch="pitch_deg", roll="roll_deg", tracked="tracked")
)
QUATERNION = make_profile(FormatColumns(time="t", qx="qx", qy="qy", qz="qz", qw="qw"))


def good_row(i: int, t0: float = 0.0) -> str:
    """A distinct, tracked sample every 0.1 s (yaw in Unity's [0, 360))."""
    return f"{t0 + 0.1 * i:.3f},{(350 + 3 * i) % 360:.4f},{1 + 0.01 * i:.4f},{0.02 * i:.4f},1"


def good_log(n: int, t0: float = 0.0) -> str:
    return HEADER + "\n" + "".join(good_row(i, t0) + "\n" for i in range(n))


def ingest(
    tmp_path: Path, files: dict[str, str | bytes], profile: FormatProfile = DEFAULT, max_bad_fraction: float = 0.5
):
    """Run the stage on a folder of these files; return (report, samples table as a dict of lists)."""
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir(exist_ok=True)
    for name, content in files.items():
        (src / name).write_bytes(content.encode() if isinstance(content, str) else content)
    run_ingest(src, out, profile, max_bad_fraction=max_bad_fraction)
    report = json.loads((out / "ingest_report.json").read_text())
    assert_accounting(report)
    return report, pq.read_table(out / "samples.parquet").to_pydict()


def assert_accounting(report: dict) -> None:
    for f in report["files"]:
        assert set(f["dropped"]) == set(RULES)
        assert f["rows_kept"] + sum(f["dropped"].values()) + f["rows_quarantined"] == f["rows_read"], f
        assert f["rows_quarantined"] == 0 or f["status"] == "quarantined", f
    t = report["totals"]
    assert t["rows_kept"] + sum(t["dropped"].values()) + t["rows_quarantined"] == t["rows_read"]


def file_entry(report: dict, name: str) -> dict:
    return next(f for f in report["files"] if f["file"] == name)


def rows_of(samples: dict, participant: str) -> list[int]:
    return [r for p, r in zip(samples["participant"], samples["source_row"]) if p == participant]


def only(**expected: int) -> dict[str, int]:
    """Drop counts per rule: the given ones, 0 for the rest."""
    return {rule: expected.get(rule, 0) for rule in RULES}


# --- each cleaning rule ---------------------------------------------------------------------------------

# Each case: the damaged file's lines after the header (physical line 1), the rule counts, and the
# physical lines that must be missing from samples.parquet. Good rows are good_row(i) on line i + 2.
GOOD = [good_row(i) for i in range(12)]

CASES = {
    "not_a_number": (GOOD[:3] + ["0.300,abc,1,0,1"] + GOOD[4:], {"unparseable": 1}, [5]),
    "empty_field": (GOOD[:3] + ["0.300,,1,0,1"] + GOOD[4:], {"unparseable": 1}, [5]),
    "non_finite": (GOOD[:3] + ["0.300,inf,1,0,1", "0.400,nan,1,0,1"] + GOOD[5:], {"unparseable": 2}, [5, 6]),
    "empty_line": (GOOD[:3] + [""] + GOOD[4:], {"unparseable": 1}, [5]),
    "wrong_field_count": (GOOD[:3] + ["0.300,1,2", "0.400,1,2,3,1,9"] + GOOD[5:], {"unparseable": 2}, [5, 6]),
    "bad_tracked_flag": (GOOD[:3] + ["0.300,5,1,0,maybe"] + GOOD[4:], {"unparseable": 1}, [5]),
    "bad_time": (GOOD[:3] + ["0.3s,5,1,0,1"] + GOOD[4:], {"unparseable": 1}, [5]),
    "duplicate_timestamp": (GOOD[:4] + ["0.300,99,1,0,1"] + GOOD[4:], {"duplicate_timestamp": 1}, [6]),
    "backwards_timestamp": (
        GOOD[:4] + ["0.150,99,1,0,1", "0.250,98,1,0,1"] + GOOD[4:],
        {"backwards_timestamp": 2},
        [6, 7],
    ),
    "duplicate_before_backwards": (GOOD[:4] + ["0.100,99,1,0,1"] + GOOD[4:], {"duplicate_timestamp": 1}, [6]),
    "tracked_false": (GOOD[:3] + ["0.300,5,1,0,0", "0.400,6,1,0,false"] + GOOD[5:], {"tracking_lost": 2}, [5, 6]),
    # a pose repeated bit-for-bit from 0.3 s to 0.9 s: the first row is the last real pose, 6 copies go
    "frozen_pose": (
        [*GOOD[:3], *[f"{0.1 * i:.3f},5.0,1.0,0.0,1" for i in range(3, 10)], *GOOD[10:]],
        {"tracking_lost": 6},
        [6, 7, 8, 9, 10, 11],
    ),
    # repeated for only 0.2 s: a still head, kept
    "short_repeat_kept": ([*GOOD[:3], *[f"{0.1 * i:.3f},5.0,1.0,0.0,1" for i in range(3, 6)], *GOOD[6:]], {}, []),
}


@pytest.mark.parametrize("case", list(CASES))
def test_cleaning_rule(tmp_path: Path, case: str) -> None:
    lines, expected, missing = CASES[case]
    damaged = HEADER + "\n" + "\n".join(lines) + "\n"
    report, samples = ingest(tmp_path, {"P01.csv": damaged, "P02.csv": good_log(20)})
    p1 = file_entry(report, "P01.csv")
    assert p1["status"] == "ok"
    assert p1["rows_read"] == len(lines)
    assert p1["dropped"] == only(**expected)
    kept_rows = rows_of(samples, "P01")
    assert kept_rows == [line for line in range(2, len(lines) + 2) if line not in missing]
    assert [e["row"] for e in p1["examples"]] == missing[:3]  # a few examples, not every row
    # the other file in the folder is untouched
    assert rows_of(samples, "P02") == list(range(2, 22))
    assert file_entry(report, "P02.csv")["rows_kept"] == 20


def test_examples_name_row_field_and_reason(tmp_path: Path) -> None:
    lines = GOOD[:3] + ["0.300,abc,1,0,1", "0.400,5,1,0,0"] + [f"0.{i}00,5,1,0,1" for i in range(5, 9)] + GOOD[9:]
    report, _ = ingest(tmp_path, {"P01.csv": HEADER + "\n" + "\n".join(lines) + "\n", "P02.csv": good_log(5)})
    ex = {e["rule"]: e for e in file_entry(report, "P01.csv")["examples"]}
    assert ex["unparseable"] == {"row": 5, "rule": "unparseable", "field": "yaw_deg", "reason": "not a number: 'abc'"}
    assert ex["tracking_lost"]["row"] == 6 and ex["tracking_lost"]["field"] == "tracked"


def test_examples_are_capped(tmp_path: Path) -> None:
    lines = [good_row(i) if i % 2 else f"{0.1 * i:.3f},x,1,0,1" for i in range(200)]
    report, _ = ingest(tmp_path, {"P01.csv": HEADER + "\n" + "\n".join(lines) + "\n", "P02.csv": good_log(5)})
    p1 = file_entry(report, "P01.csv")
    assert p1["dropped"]["unparseable"] == 100
    assert len(p1["examples"]) == 3


@pytest.mark.parametrize(
    ("last", "expected"),
    [
        ("1.200,5.5", {"truncated_final_line": 1}),  # cut mid-line: too few fields
        ("1.200,5.5,1,0,", {"truncated_final_line": 1}),  # right count, last field cut off
        ("1.200,5.5,1,0,1", {}),  # no newline but complete: kept
    ],
)
def test_truncated_final_line(tmp_path: Path, last: str, expected: dict[str, int]) -> None:
    text = HEADER + "\n" + "\n".join(GOOD) + "\n" + last  # no newline at the end
    report, samples = ingest(tmp_path, {"P01.csv": text, "P02.csv": good_log(5)})
    p1 = file_entry(report, "P01.csv")
    assert p1["dropped"] == only(**expected)
    assert p1["rows_read"] == 13
    assert rows_of(samples, "P01") == list(range(2, 14 if expected else 15))


def test_same_damage_mid_file_is_unparseable_not_truncated(tmp_path: Path) -> None:
    text = HEADER + "\n" + "\n".join(GOOD[:5] + ["0.500,5.5"] + GOOD[6:]) + "\n"
    report, _ = ingest(tmp_path, {"P01.csv": text, "P02.csv": good_log(5)})
    assert file_entry(report, "P01.csv")["dropped"] == only(unparseable=1)


def test_every_rule_in_one_file_with_crlf(tmp_path: Path) -> None:
    lines = [
        good_row(0),
        good_row(1),
        "0.200,abc,1,0,1",  # unparseable, line 4
        good_row(3),
        "0.300,7,1,0,1",  # duplicate, line 6
        "0.250,7,1,0,1",  # backwards, line 7
        good_row(4),
        "0.500,5,1,0,0",  # tracking lost, line 9
        "x" * 70_000,  # overlong, line 10
        *[good_row(i) for i in range(6, 8)],
        "1e308,5,1,0,1",  # outlier timestamp, line 13
        *[good_row(i) for i in range(8, 10)],
        "1.0,3",  # truncated final line, line 16
    ]
    text = (HEADER + "\r\n" + "\r\n".join(lines)).encode()
    report, samples = ingest(tmp_path, {"P01.csv": text, "P02.csv": good_log(5)})
    p1 = file_entry(report, "P01.csv")
    assert p1["rows_read"] == 15 and p1["rows_kept"] == 8
    assert p1["dropped"] == {rule: 1 for rule in RULES}
    assert [e["rule"] for e in p1["examples"]] == list(RULES)
    assert rows_of(samples, "P01") == [2, 3, 5, 8, 11, 12, 14, 15]


def test_quaternion_norm_off_is_tracking_lost(tmp_path: Path) -> None:
    rows = []
    for i in range(10):
        q = [float(c) for c in quaternion_from_yaw_pitch_roll(10.0 * i)]
        if i == 4:
            q = [0.0, 0.0, 0.0, 0.0]  # what a logger writes with no pose
        if i == 6:
            q = [c * 1.01 for c in q]
        rows.append(f"{0.1 * i:.2f}," + ",".join(repr(c) for c in q))
    text = "t,qx,qy,qz,qw\n" + "\n".join(rows) + "\n"
    report, samples = ingest(tmp_path, {"Q.csv": text, "R.csv": text}, QUATERNION)
    entry = file_entry(report, "Q.csv")
    assert entry["dropped"] == only(tracking_lost=2)
    assert rows_of(samples, "Q") == [2, 3, 4, 5, 7, 9, 10, 11]
    yaws = [y for p, y in zip(samples["participant"], samples["yaw_deg"]) if p == "Q"]
    np.testing.assert_allclose(yaws, [0, 10, 20, 30, 50, 70, 80, 90], atol=1e-9)
    assert max(abs(v) for v in samples["pitch_deg"] + samples["roll_deg"]) < 1e-9


# --- output columns and conventions ----------------------------------------------------------------------


def test_output_schema_and_conventions(tmp_path: Path) -> None:
    text = HEADER + "\n" + "10.0,0,0,0,1\n10.5,90,350,10,1\n11.0,180,0,0,true\n11.5,270.5,0,0,1\n12.0,359.9,0,0,1\n"
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "P07.csv").write_text(text)
    run_ingest(src, out, DEFAULT, max_bad_fraction=0.0)
    table = pq.read_table(out / "samples.parquet")
    assert table.schema.equals(SAMPLES_SCHEMA)
    s = table.to_pydict()
    assert s["participant"] == ["P07"] * 5
    assert s["time_s"] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])  # time 0 at the first valid row
    assert s["yaw_deg"] == pytest.approx([0.0, 90.0, 180.0, -89.5, -0.1])
    assert s["pitch_deg"] == pytest.approx([0.0, -10.0, 0.0, 0.0, 0.0])
    assert s["roll_deg"] == pytest.approx([0.0, 10.0, 0.0, 0.0, 0.0])
    assert s["tracked"] == [True] * 5
    assert s["source_row"] == [2, 3, 4, 5, 6]
    assert (out / "quarantine").is_dir() and not any((out / "quarantine").iterdir())


def test_first_sample_origin_skips_dropped_first_rows_and_offset_wraps(tmp_path: Path) -> None:
    text = HEADER + "\n" + "5.0,x,0,0,1\n5.5,170,0,0,0\n6.0,170,0,0,1\n6.5,175,0,0,1\n"
    profile = DEFAULT.model_copy(update={"yaw_offset_deg": 20.0})
    _, s = ingest(tmp_path, {"P01.csv": text, "P02.csv": text}, profile)
    assert s["time_s"][:2] == pytest.approx([0.0, 0.5])
    assert s["yaw_deg"][:2] == pytest.approx([-170.0, -165.0])


def test_file_time_origin_and_unmapped_pitch_roll_are_zero(tmp_path: Path) -> None:
    profile = make_profile(FormatColumns(time="time_s", yaw="yaw_deg"), time_origin="file")
    _, s = ingest(tmp_path, {"P01.csv": good_log(4, t0=100.0), "P02.csv": good_log(3)}, profile)
    assert s["time_s"][:4] == pytest.approx([100.0, 100.1, 100.2, 100.3])
    assert set(s["pitch_deg"]) == {0.0} and set(s["roll_deg"]) == {0.0}


def test_csv_gz_and_txt_are_read_and_other_files_ignored(tmp_path: Path) -> None:
    files: dict[str, str | bytes] = {
        "P01.csv.gz": gzip.compress(good_log(6).encode()),
        "P02.txt": good_log(4),
        "P03.csv": good_log(2),
        "P03.json": "{}",
        "README.md": "# notes",
    }
    report, s = ingest(tmp_path, files)
    assert [f["participant"] for f in report["files"]] == ["P01", "P02", "P03"]
    assert rows_of(s, "P01") == list(range(2, 8))
    assert participant_id("P01.csv.gz") == "P01" and participant_id("lab.v2.txt") == "lab.v2"


def test_semicolon_ms_rad_profile(tmp_path: Path) -> None:
    profile = load_format_profile(SEMICOLON_PROFILE)
    lines = ["# exported by HeadLogger 2.1", "# session 12", "t_ms;head_yaw;head_pitch;head_roll;is_tracked"]
    for i, yaw in enumerate([0.0, 45.0, 90.0, 200.0, 359.0]):
        lines.append(f"{1000 + 250 * i};{math.radians(yaw)!r};{math.radians(5)!r};0;{'true' if i != 2 else 'false'}")
    report, s = ingest(tmp_path, {"S1.txt": "\n".join(lines) + "\n", "S2.txt": "\n".join(lines[:6]) + "\n"}, profile)
    assert file_entry(report, "S1.txt")["dropped"] == only(tracking_lost=1)
    assert rows_of(s, "S1") == [4, 5, 7, 8]
    n = 4
    assert s["time_s"][:n] == pytest.approx([0.0, 0.25, 0.75, 1.0])
    assert np.max(np.abs(circular_difference(s["yaw_deg"][:n], [0.0, 45.0, -160.0, -1.0]))) < 1e-9
    assert s["pitch_deg"][:n] == pytest.approx([5.0] * n)


def test_tab_and_space_runs_without_header(tmp_path: Path) -> None:
    profile = make_profile(FormatColumns(time=0, yaw=2), header=False)
    spaced = "  0.0   99   10.5\n 0.1  99    20.25  \n0.2 99 30\n"
    tabbed = "0.0\t99\t10.5\n0.1\t99\t20.25\n0.2\t99\t30\n"
    _, s = ingest(tmp_path, {"A.txt": spaced, "B.txt": tabbed}, profile)
    assert s["yaw_deg"] == pytest.approx([10.5, 20.25, 30.0] * 2)
    assert sniff_delimiter([b"1;2,5;3", b"4;5,25;6"]) == ";"
    assert sniff_delimiter([b"1 2  3", b" 4 5 6"]) == " "


def test_dotnet_ticks_keep_100ns_resolution(tmp_path: Path) -> None:
    profile = make_profile(FormatColumns(time=0, yaw=1), header=False, time_unit="dotnet_ticks")
    base = 638423032246286780
    text = "".join(f"{base + k},{i}\n" for i, k in enumerate([0, 1, 3, 10_000_001]))
    _, s = ingest(tmp_path, {"A.txt": text, "B.txt": text}, profile)
    assert s["time_s"][:4] == [0.0, 1e-7, 3e-7, 1.0000001]


def test_bad_value_in_integer_time_falls_back_per_row(tmp_path: Path) -> None:
    profile = make_profile(FormatColumns(time=0, yaw=1), header=False, time_unit="ns")
    text = "1000000000,1\n1000000001.5,2\n1000000002,3\nnope,4\n1000000004,5\n"
    report, s = ingest(tmp_path, {"A.txt": text, "B.txt": "1,1\n2,2\n"}, profile)
    a = file_entry(report, "A.txt")
    assert a["dropped"] == only(unparseable=2)
    assert a["examples"][0]["reason"] == "not an integer: '1000000001.5'"
    assert rows_of(s, "A") == [1, 3, 5]
    assert s["time_s"][:3] == pytest.approx([0.0, 2e-9, 4e-9], abs=1e-15)


def test_skip_rows_and_source_row_is_the_physical_line(tmp_path: Path) -> None:
    profile = DEFAULT.model_copy(update={"skip_rows": 3})
    text = "lab: A\n\nversion 2\n" + HEADER + "\n" + good_row(0) + "\n\n" + good_row(1) + "\n"
    report, s = ingest(tmp_path, {"P01.csv": text, "P02.csv": text}, profile)
    assert file_entry(report, "P01.csv")["rows_read"] == 3
    assert rows_of(s, "P01") == [5, 7]


# --- quarantine and failure ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"", "empty file"),
        (b"\n \n", "empty file"),
        (bytes(range(256)) * 8, "not a text file (binary data)"),
        (b"time_s,pitch_deg,roll_deg,tracked\n0.0,1,2,1\n", "no column 'yaw_deg' (profile columns.yaw)"),
        (b"t,yaw_deg,pitch_deg,roll_deg,tracked\n0.0,1,2,3,1\n", "no column 'time_s' (profile columns.time)"),
        (HEADER.encode() + b"\n", "no data rows after the header"),
        ((HEADER + "\n0.0,x,1,1,1\n0.1,,1,1,1\n").encode(), "no usable rows: all 2 rows dropped (unparseable 2)"),
    ],
)
def test_quarantine_reasons(tmp_path: Path, content: bytes, reason: str, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="gazemimic.ingest"):
        report, s = ingest(tmp_path, {"BAD.csv": content, "P01.csv": good_log(3)})
    bad = file_entry(report, "BAD.csv")
    assert (bad["status"], bad["reason"]) == ("quarantined", reason)
    assert report["quarantined"] == ["BAD.csv"]
    assert (tmp_path / "out" / "quarantine" / "BAD.csv").read_bytes() == content
    assert set(s["participant"]) == {"P01"}
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert warnings == [f"BAD.csv: quarantined: {reason}"]
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert any(m.startswith("P01.csv: 3 rows read, 3 kept, 0 dropped") for m in infos)


def test_not_a_gzip_file_and_duplicate_participant(tmp_path: Path) -> None:
    report, _ = ingest(
        tmp_path,
        {"P01.csv": good_log(3), "P01.txt": good_log(4), "P02.csv.gz": b"plain", "P03.csv": good_log(3, t0=9)},
        max_bad_fraction=0.5,
    )
    reasons = {f["file"]: f["reason"] for f in report["files"]}
    assert reasons["P01.txt"] == "duplicate participant id 'P01' (also P01.csv)"
    assert reasons["P02.csv.gz"].startswith("not a valid gzip file")


def test_fails_when_no_file_is_usable(tmp_path: Path) -> None:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "A.csv").write_bytes(b"")
    (src / "B.csv").write_text("time_s,pitch_deg\n1,2\n")
    with pytest.raises(GazemimicError) as exc:
        run_ingest(src, out, DEFAULT, max_bad_fraction=1.0)
    msg = str(exc.value)
    assert "no usable file" in msg and "A.csv: empty file" in msg and "B.csv: no column 'yaw_deg'" in msg
    report = json.loads((out / "ingest_report.json").read_text())
    assert report["quarantined"] == ["A.csv", "B.csv"]
    assert not (out / "samples.parquet").exists()
    assert sorted(p.name for p in (out / "quarantine").iterdir()) == ["A.csv", "B.csv"]


@pytest.mark.parametrize(("max_bad_fraction", "fails"), [(0.25, True), (0.5, False)])
def test_fails_over_max_bad_fraction(tmp_path: Path, max_bad_fraction: float, fails: bool) -> None:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    for i, name in enumerate(("P1", "P2")):
        (src / f"{name}.csv").write_text(good_log(3, t0=i))  # two recordings: not byte-identical
    for name in ("Q1", "Q2"):
        (src / f"{name}.csv").write_bytes(b"")
    if fails:
        with pytest.raises(
            GazemimicError,
            match=r"more than max_bad_fraction 0.25 .*2 of 4 quarantined.*Q1.csv: empty file; Q2.csv: empty file",
        ):
            run_ingest(src, out, DEFAULT, max_bad_fraction=max_bad_fraction)
        assert (out / "ingest_report.json").exists()
    else:
        run_ingest(src, out, DEFAULT, max_bad_fraction=max_bad_fraction)
        assert pq.read_table(out / "samples.parquet").num_rows == 6


def test_no_input_files(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    with pytest.raises(GazemimicError, match="no \\*.csv"):
        run_ingest(tmp_path / "in", tmp_path / "out", DEFAULT, max_bad_fraction=0.25)
    with pytest.raises(GazemimicError, match="input folder not found"):
        run_ingest(tmp_path / "nope", tmp_path / "out", DEFAULT, max_bad_fraction=0.25)


# --- the real Quest 2 log ----------------------------------------------------------------------------------


def test_profiles_are_valid() -> None:
    q = load_format_profile(QUEST2_PROFILE)
    assert (q.header, q.time_unit, q.columns.uses_quaternion, q.columns.time) == (False, "dotnet_ticks", True, 1)
    s = load_format_profile(SEMICOLON_PROFILE)
    assert (s.delimiter, s.skip_rows, s.time_unit, s.angle_unit) == (";", 2, "ms", "rad")


def test_real_quest2_fixture(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_ingest(REAL, out, load_format_profile(QUEST2_PROFILE), max_bad_fraction=0.25)
    report = json.loads((out / "ingest_report.json").read_text())
    assert_accounting(report)
    (f,) = report["files"]  # README.md and LICENSE.head_trajectory are not logs
    assert (f["file"], f["participant"], f["status"]) == (
        "quest2_center_eye_traj1.txt",
        "quest2_center_eye_traj1",
        "ok",
    )
    assert (f["rows_read"], f["rows_kept"]) == (9875, 9874)
    assert f["dropped"] == only(truncated_final_line=1)
    assert f["examples"][0]["row"] == 9875
    s = pq.read_table(out / "samples.parquet").to_pydict()
    assert s["source_row"] == list(range(1, 9875))
    t = np.array(s["time_s"])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[1] == pytest.approx(0.021439, abs=1e-9)  # 214390 ticks after the first row
    assert t[-1] == pytest.approx(137.134698, abs=1e-9)
    assert 60 < len(t) / t[-1] < 80  # Quest 2 at about 72 Hz
    # The headset starts facing ahead, level: a quaternion of about (0.0036, 0.00004, -0.0041, -1).
    assert s["yaw_deg"][0] == pytest.approx(-0.00627, abs=1e-4)
    assert s["pitch_deg"][0] == pytest.approx(-0.4137, abs=1e-3)
    assert s["roll_deg"][0] == pytest.approx(0.4717, abs=1e-3)
    yaw = np.array(s["yaw_deg"])
    assert -75 < yaw.min() < -70 and 70 < yaw.max() < 72  # the robot arm swept the head about ±70°


def test_real_fixture_bytes_in_a_function_call() -> None:
    data = (REAL / "quest2_center_eye_traj1.txt").read_bytes()
    table, rep = ingest_bytes(data, "traj1.txt", load_format_profile(QUEST2_PROFILE))
    assert table is not None and table.num_rows == rep.rows_kept == 9874


def test_ingest_of_logs_that_parse_does_not_import_pandas(tmp_path: Path) -> None:
    """pyarrow's Array.to_numpy, pa.array and pa.scalar import pandas (0.7 s) on first use; the stage needs
    none for logs that parse (only the text fallback for a value that does not is pandas')."""
    src = tmp_path / "in"
    src.mkdir()
    (src / "P01.csv").write_text(good_log(300))
    lines = good_log(300).splitlines()
    lines[5] = ",".join(lines[5].split(",")[:4] + [""])  # an empty field: a null in a typed column
    (src / "P02.csv").write_text("\n".join(lines) + "\n")
    code = (
        "import sys; from pathlib import Path; from gazemimic.cli import main; "
        f"main(['--params', {str(REPO / 'params.yaml')!r}, 'ingest', '--input', {str(src)!r}, "
        f"'--output', {str(tmp_path / 'out')!r}]); print('pandas' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert pq.read_table(tmp_path / "out" / "samples.parquet").num_rows == 599


# --- the CLI ---------------------------------------------------------------------------------------------------


def test_cli_all_bad_prints_one_line_and_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "A.csv").write_bytes(b"")
    (src / "B.txt").write_bytes(b"\0\1\2\3" * 100)
    rc = main(["--params", str(REPO / "params.yaml"), "ingest", "--input", str(src), "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1
    assert (
        lines[0].startswith("gazemimic ingest: error: ")
        and "A.csv: empty file" in lines[0]
        and "B.txt: not a text file" in lines[0]
    )


def test_cli_real_fixture_with_format(tmp_path: Path) -> None:
    src = tmp_path / "in"
    shutil.copytree(REAL, src)
    argv = [
        "--params",
        str(REPO / "params.yaml"),
        "ingest",
        "--input",
        str(src),
        "--output",
        str(tmp_path / "out"),
        "--format",
        str(QUEST2_PROFILE),
    ]
    assert main(argv) == 0
    assert pq.read_table(tmp_path / "out" / "samples.parquet").num_rows == 9874
