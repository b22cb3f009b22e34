"""`gazemimic survey`: Likert CSV -> per-statement figures, Cronbach's alpha, bad cells reported not guessed."""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gazemimic.analysis.survey import PAPER_STATEMENTS, cronbach_alpha, describe, parse_likert, read_survey, run_survey
from gazemimic.cli import main
from gazemimic.errors import GazemimicError

FIXTURE = Path(__file__).parent / "fixtures" / "survey_example.csv"


@pytest.mark.parametrize(
    ("cell", "value", "reason"),
    [
        ("4", 4, None),
        (" 5 ", 5, None),
        ("1", 1, None),
        ("3.0", 3, None),
        ("+2", 2, None),
        ("", None, "blank"),
        ("   ", None, "blank"),
        ("3.5", None, "non-integer"),
        ("2e0", None, "non-integer"),
        ("n/a", None, "not a number"),
        ("agree", None, "not a number"),
        ("0", None, "out of 1-5"),
        ("6", None, "out of 1-5"),
        ("-1", None, "out of 1-5"),
    ],
)
def test_parse_likert(cell, value, reason):
    assert parse_likert(cell) == (value, reason)


def test_describe():
    d = describe(np.array([1, 2, 2, 4, 5, np.nan]))
    assert d["n"] == 5
    assert d["mean"] == pytest.approx(2.8)
    assert d["sd"] == pytest.approx(statistics.stdev([1, 2, 2, 4, 5]))
    assert d["median"] == 2
    assert d["counts"] == [1, 2, 0, 1, 1]
    assert d["agree_pct"] == pytest.approx(40.0)
    one = describe(np.array([3.0]))
    assert one["n"] == 1 and np.isnan(one["sd"])


def _alpha_by_hand(rows: list[list[float]]) -> float:
    k = len(rows[0])
    item_vars = [statistics.variance([r[j] for r in rows]) for j in range(k)]
    total_var = statistics.variance([sum(r) for r in rows])
    return k / (k - 1) * (1 - sum(item_vars) / total_var)


def test_cronbach_alpha_matches_the_textbook_formula():
    rows = [[4, 5, 4], [3, 3, 2], [5, 5, 5], [2, 3, 3], [4, 4, 5], [3, 2, 3]]
    assert cronbach_alpha(np.array(rows)) == pytest.approx(_alpha_by_hand(rows))
    assert cronbach_alpha(np.array([[1, 1], [3, 3], [5, 5]])) == pytest.approx(1.0)  # identical items
    assert np.isnan(cronbach_alpha(np.array([[2, 3], [3, 2]])))  # total score constant
    with pytest.raises(ValueError):
        cronbach_alpha(np.array([[1.0, np.nan], [2.0, 3.0]]))
    with pytest.raises(ValueError):
        cronbach_alpha(np.array([[1.0, 2.0]]))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(st.integers(1, 5), min_size=3, max_size=3), min_size=3, max_size=15))
def test_cronbach_alpha_never_exceeds_one(rows):
    a = cronbach_alpha(np.array(rows, dtype=float))
    assert np.isnan(a) or a <= 1.0 + 1e-9
    if not np.isnan(a):
        assert a == pytest.approx(_alpha_by_hand(rows))


def test_example_report(tmp_path):
    out = tmp_path / "reports" / "survey.md"
    summary = run_survey(FIXTURE, out)
    by_id = {s["id"]: s for s in summary["statements"]}
    assert list(by_id) == [f"S{i}" for i in range(1, 11)]
    # one bad cell each in S3 (blank), S5 (text), S7 (6) and S9 (3.5): left out, never guessed
    assert {sid: s["n"] for sid, s in by_id.items()} == {
        f"S{i}": (11 if i in (3, 5, 7, 9) else 12) for i in range(1, 11)
    }
    bad = summary["bad_cells"]
    assert bad["S3"] == {"count": 1, "reasons": {"blank": 1}, "first_lines": [5]}
    assert bad["S5"]["reasons"] == {"not a number": 1} and bad["S5"]["first_lines"] == [9]
    assert bad["S7"]["reasons"] == {"out of 1-5": 1} and bad["S7"]["first_lines"] == [6]
    assert bad["S9"]["reasons"] == {"non-integer": 1} and bad["S9"]["first_lines"] == [10]
    s1 = [5, 4, 5, 3, 4, 2, 5, 4, 4, 3, 5, 4]
    assert by_id["S1"]["mean"] == pytest.approx(statistics.mean(s1))
    assert by_id["S1"]["sd"] == pytest.approx(statistics.stdev(s1))
    assert by_id["S1"]["median"] == statistics.median(s1)
    # alpha over the 8 respondents with every answer valid (R04, R05, R08, R09 have a bad cell)
    survey = read_survey(FIXTURE)
    complete = ~np.isnan(survey.values).any(axis=1)
    assert summary["alpha"]["n_complete"] == 8 == complete.sum()
    assert summary["alpha"]["alpha"] == pytest.approx(_alpha_by_hand(survey.values[complete].tolist()))
    assert 0.8 < summary["alpha"]["alpha"] <= 1.0
    assert summary["ignored_columns"] == ["respondent", "age"]

    md = out.read_text()
    assert PAPER_STATEMENTS["S1"] in md
    assert "8 of 12 respondents" in md
    assert "| S3 | 1 | blank: 1 | 5 |" in md
    assert "![" in md and "(survey.png)" in md
    from PIL import Image

    with Image.open(out.with_suffix(".png")) as im:
        assert im.format == "PNG" and im.width > 600


def test_header_text_semicolons_and_malformed_rows(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("id;S2: The robot looked where people looked.;S1\na;4;5\nb;3;4\n\nc;5;5;9\nd;2\n", encoding="utf-8")
    survey = read_survey(path)
    assert [s.id for s in survey.statements] == ["S1", "S2"]  # sorted by number
    assert survey.statements[1].text == "The robot looked where people looked."
    assert survey.statements[0].text == PAPER_STATEMENTS["S1"]
    assert survey.malformed_rows == [(5, 4)]  # 4 fields under a 3-column header: left out whole
    assert survey.bad["S1"] == [(6, "blank", "")]  # a short row's missing cell is blank
    summary = run_survey(path, tmp_path / "s.md")
    assert summary["alpha"]["n_complete"] == 2


def test_all_bad_column_and_alpha_not_computable(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("S1,S2\n4,x\n5,\n", encoding="utf-8")
    summary = run_survey(path, tmp_path / "s.md")
    assert summary["statements"][1]["n"] == 0
    assert summary["alpha"]["alpha"] is None
    assert "not computed" in (tmp_path / "s.md").read_text()


@pytest.mark.parametrize(
    "content",
    [
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00",  # binary: not a CSV
        b"name,age,score\nann,31,4\n",  # no statement columns
        b"",  # empty
        b",,,\n,,\n",  # only separators
        b"S1,S2\n",  # header only
        b'S1,S2\n"4,5\n',  # broken quoting
    ],
)
def test_bad_files_are_one_line(tmp_path, capsys, content):
    path = tmp_path / "responses.csv"
    path.write_bytes(content)
    with pytest.raises(GazemimicError):
        read_survey(path)
    rc = main(["survey", str(path), "--out", str(tmp_path / "s.md")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "responses.csv" in err and "Traceback" not in err, err


def test_cli_writes_report(tmp_path):
    assert main(["survey", str(FIXTURE), "--out", str(tmp_path / "survey.md")]) == 0
    assert (tmp_path / "survey.md").exists() and (tmp_path / "survey.png").exists()
