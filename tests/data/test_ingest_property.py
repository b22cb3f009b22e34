"""Property: any yaw trajectory, written in any layout a profile accepts, comes back as written."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gazemimic.config import FormatColumns, FormatProfile
from gazemimic.data.angles import circular_difference, quaternion_from_yaw_pitch_roll, wrap180
from gazemimic.data.ingest import ingest_bytes

TICKS_BASE = 638423032246286780  # a real 2024 .NET tick count: 18 digits, beyond float64's precision


@st.composite
def variants(draw: st.DrawFn) -> dict:
    samples = draw(
        st.lists(
            st.tuples(st.floats(-180, 180, allow_nan=False), st.floats(0.001, 0.4)),
            min_size=1,
            max_size=40,
            # a pose repeated for 0.5 s would rightly be dropped as frozen tracking: keep poses distinct
            unique_by=lambda s: round(s[0] % 360, 6),
        )
    )
    return {
        "yaws": [y for y, _ in samples],
        "steps": [dt for _, dt in samples],
        "t0": draw(st.floats(0, 1000)),
        "quaternion": draw(st.booleans()),
        "angle_unit": draw(st.sampled_from(["deg", "rad"])),
        "time_unit": draw(st.sampled_from(["s", "ms", "dotnet_ticks"])),
        "delimiter": draw(st.sampled_from([",", ";", "\t", " "])),
        "sniff": draw(st.booleans()),
        "header": draw(st.booleans()),
        "skip_rows": draw(st.integers(0, 3)),
        "tracked": draw(st.booleans()),
        "yaw_offset_deg": draw(st.sampled_from([0.0, 90.0, -37.5])),
        "newline": draw(st.sampled_from(["\n", "\r\n"])),
        "final_newline": draw(st.booleans()),
        "pad_spaces": draw(st.booleans()),
    }


def write_log(v: dict) -> tuple[bytes, FormatProfile, np.ndarray]:
    """The log's bytes, its profile, and the times in seconds the stage should report."""
    n = len(v["yaws"])
    t = [v["t0"]]
    for dt in v["steps"][1:]:
        t.append(t[-1] + dt)
    if v["time_unit"] == "s":
        time_text = [repr(x) for x in t]
        expected_t = np.array(t) - t[0]
    elif v["time_unit"] == "ms":
        ms = [x * 1000.0 for x in t]
        time_text = [repr(x) for x in ms]
        expected_t = (np.array(ms) - ms[0]) / 1000.0
    else:
        ticks = [TICKS_BASE + round((x - t[0]) * 1e7) for x in t]
        time_text = [str(k) for k in ticks]
        expected_t = np.array([k - ticks[0] for k in ticks]) / 1e7

    if v["quaternion"]:
        q = quaternion_from_yaw_pitch_roll(np.array(v["yaws"]))
        names = ["time", "qx", "qy", "qz", "qw"]
        cols = [time_text, *([repr(float(c)) for c in comp] for comp in q)]
    else:
        unity = [y % 360.0 for y in v["yaws"]]  # Unity writes eulerAngles in [0, 360)
        if v["angle_unit"] == "rad":
            unity = [math.radians(a) for a in unity]
        names = ["time", "yaw", "pitch", "roll"]
        cols = [time_text, [repr(a) for a in unity], ["0"] * n, ["0.0"] * n]
    if v["tracked"]:
        names.append("tracked")
        cols.append(["1" if i % 2 else "true" for i in range(n)])
    # an unused column in between, which the profile does not map
    names.insert(2, "extra")
    cols.insert(2, ["x"] * n)

    d = v["delimiter"]
    sep = "   " if d == " " and v["pad_spaces"] else d
    lines = [f"# preamble line {i}" for i in range(v["skip_rows"])]
    if v["header"]:
        lines.append(sep.join(names))
    lines += [sep.join(row) for row in zip(*cols)]
    if d == " " and v["pad_spaces"]:
        lines = lines[: v["skip_rows"]] + ["  " + line + " " for line in lines[v["skip_rows"] :]]
    text = v["newline"].join(lines) + (v["newline"] if v["final_newline"] else "")

    ref = {name: (name if v["header"] else i) for i, name in enumerate(names)}
    mapping = {k: ref[k] for k in names if k != "extra"}
    profile = FormatProfile(
        delimiter="auto" if v["sniff"] else d,
        header=v["header"],
        skip_rows=v["skip_rows"],
        columns=FormatColumns(**mapping),
        time_unit=v["time_unit"],
        angle_unit=v["angle_unit"],
        time_origin="first_sample",
        yaw_offset_deg=v["yaw_offset_deg"],
    )
    return text.encode(), profile, expected_t


@settings(max_examples=60, deadline=None)
@given(variants())
def test_any_layout_round_trips(v: dict) -> None:
    data, profile, expected_t = write_log(v)
    table, report = ingest_bytes(data, "P01.csv", profile)
    assert report.status == "ok", report.reason
    assert table is not None  # an "ok" file has its table
    n = len(v["yaws"])
    assert (report.rows_read, report.rows_kept) == (n, n), report.dropped
    s = table.to_pydict()
    first_line = v["skip_rows"] + int(v["header"]) + 1
    assert s["source_row"] == list(range(first_line, first_line + n))
    expected_yaw = wrap180(np.array(v["yaws"]) + v["yaw_offset_deg"])
    assert np.max(np.abs(circular_difference(s["yaw_deg"], expected_yaw))) < 1e-6
    np.testing.assert_allclose(s["time_s"], expected_t, rtol=0, atol=1e-9)
    assert s["time_s"][0] == 0.0
    assert np.all(np.abs(s["pitch_deg"]) < 1e-6) and np.all(np.abs(wrap180(s["roll_deg"])) < 1e-6)
