"""The questionnaire table (the paper's Table VI): 5-point Likert answers -> per-statement figures.

Input: a CSV with one row per respondent and one column per statement. Statement columns are those
whose header is `S<number>`, optionally followed by the statement's text (`S3: The robot looked at
...`); every other column (respondent id, age, ...) is ignored and listed in the report. A cell must
hold a whole number from 1 to 5 (`4` or `4.0`); a blank, non-numeric, fractional or out-of-range cell
is *bad*: it is reported (per column, with the first few CSV line numbers) and left out of that
statement's figures, never guessed. Cronbach's alpha needs every statement of a respondent, so it is
computed over the respondents whose answers are all valid, and the report says how many those are.

Output: a Markdown table (n, mean, SD, median, share agreeing per statement), alpha, the bad cells, and
a diverging stacked bar chart PNG beside the Markdown (neutral centred on 0, disagreement to the left,
agreement to the right).
"""

from __future__ import annotations

import csv
import io
import logging
import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gazemimic.artifacts import atomic_path, write_text
from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.survey")

LIKERT_MIN, LIKERT_MAX = 1, 5
LEVELS = ("strongly disagree", "disagree", "neutral", "agree", "strongly agree")
FIRST_LINES = 5  # how many line numbers of bad cells the report lists per column

# Texts of the paper's statements (its Table II) for columns named only `S<n>`. A header `S2: text`
# supplies (and overrides) a statement's text.
PAPER_STATEMENTS: dict[str, str] = {
    "S1": "I feel satisfied with the interaction of the robot in the video.",
    "S2": "I'm satisfied with the robot's coordination with people's movements in the video.",
    "S3": "In my opinion, the robot demonstrates a good understanding of the people in the video.",
    "S4": "I believe the robot in the video is a great social companion.",
    "S5": "The robot's interaction with the people in the video felt remarkably human-like to me.",
    "S6": "The robot in the video appears so lifelike that I can easily imagine it as a living being.",
    "S7": "The robot in the video pays good attention to the people around it.",
    "S8": "The robot behaved intelligently in the video.",
    "S9": "The robot in the video responded adeptly to non-human stimuli.",
    "S10": "The robot in the video exhibited a solid understanding of its surroundings.",
}

_HEADER = re.compile(r"^\s*S(\d{1,3})(?:\s*$|\s*[:.)\-\u2013\u2014]\s*|\s+)(.*)$", re.IGNORECASE)
_INTEGER = re.compile(r"^[+-]?\d+(?:\.0*)?$")


@dataclass(frozen=True)
class Statement:
    id: str  # "S1"
    number: int
    column: int  # index in the CSV row
    text: str


@dataclass
class Survey:
    path: Path
    statements: list[Statement]
    values: np.ndarray  # (respondents, statements) float, NaN where the cell is bad
    lines: list[int]  # CSV line of each respondent row (the header is line 1)
    bad: dict[str, list[tuple[int, str, str]]] = field(default_factory=dict)  # id -> (line, reason, cell)
    ignored_columns: list[str] = field(default_factory=list)
    malformed_rows: list[tuple[int, int]] = field(default_factory=list)  # (line, number of fields)


# --- pure statistics ------------------------------------------------------------------------------------------


def parse_likert(cell: str, lo: int = LIKERT_MIN, hi: int = LIKERT_MAX) -> tuple[int | None, str | None]:
    """(value, None) for a valid answer, else (None, reason): blank, not a number, non-integer, out of range."""
    s = (cell or "").strip()
    if not s:
        return None, "blank"
    if not _INTEGER.match(s):
        try:
            float(s)
        except ValueError:
            return None, "not a number"
        return None, "non-integer"
    value = int(float(s))
    if not lo <= value <= hi:
        return None, f"out of {lo}-{hi}"
    return value, None


def describe(values: np.ndarray, lo: int = LIKERT_MIN, hi: int = LIKERT_MAX) -> dict:
    """n, mean, sample SD (ddof 1), median and per-level counts of one statement's valid answers (NaN ignored)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[~np.isnan(v)]
    n = int(v.size)
    counts = [int(np.sum(v == level)) for level in range(lo, hi + 1)]
    return {
        "n": n,
        "mean": float(v.mean()) if n else float("nan"),
        "sd": float(v.std(ddof=1)) if n >= 2 else float("nan"),
        "median": float(np.median(v)) if n else float("nan"),
        "counts": counts,
        "agree_pct": 100.0 * sum(counts[-2:]) / n if n else float("nan"),
        "disagree_pct": 100.0 * sum(counts[:2]) / n if n else float("nan"),
    }


def cronbach_alpha(items: np.ndarray) -> float:
    """Cronbach's alpha of a complete (respondents, items) matrix: k/(k-1) * (1 - sum item var / total var).

    Sample variances (ddof 1). NaN when the total score does not vary. Raises ValueError for fewer than
    two items or two respondents, or for a matrix with missing values (select complete rows first).
    """
    x = np.asarray(items, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] < 2:
        raise ValueError(f"alpha needs at least 2 respondents and 2 items, got shape {x.shape}")
    if np.isnan(x).any():
        raise ValueError("alpha needs complete rows (no NaN)")
    k = x.shape[1]
    total_var = x.sum(axis=1).var(ddof=1)
    if total_var == 0:
        return float("nan")
    return float(k / (k - 1) * (1.0 - x.var(axis=0, ddof=1).sum() / total_var))


def alpha_summary(values: np.ndarray) -> dict:
    """Alpha over the respondents with every statement valid, with the counts the report states."""
    complete = ~np.isnan(values).any(axis=1)
    out: dict[str, Any] = {
        "alpha": None,
        "n_complete": int(complete.sum()),
        "n_respondents": int(len(values)),
        "k": int(values.shape[1]),
        "reason": "",
    }
    if values.shape[1] < 2:
        out["reason"] = "alpha needs at least 2 statements"
    elif complete.sum() < 2:
        out["reason"] = "fewer than 2 respondents answered every statement validly"
    else:
        a = cronbach_alpha(values[complete])
        if np.isnan(a):
            out["reason"] = "the complete respondents' total scores do not vary"
        else:
            out["alpha"] = a
    return out


# --- reading ------------------------------------------------------------------------------------------------


def _decode(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise GazemimicError(f"{path}: not found") from None
    except OSError as exc:
        raise GazemimicError(f"{path}: unreadable: {exc}") from None
    if b"\x00" in raw[:8192]:
        raise GazemimicError(
            f"{path}: not a CSV file (binary content); expected one row per respondent, "
            "one column per statement (S1, S2, ...)"
        )
    for encoding in ("utf-8-sig", "cp1252"):  # Excel on Windows may save CSV as cp1252
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            continue
    raise GazemimicError(f"{path}: not a text CSV file (neither UTF-8 nor Windows-1252)")


def _delimiter(first_line: str) -> str:
    counts = {d: first_line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else ","


def statement_columns(header: list[str], path: object = "survey") -> tuple[list[Statement], list[str]]:
    """Statement columns (sorted by number) and the names of the ignored columns of a header row."""
    found: list[Statement] = []
    ignored: list[str] = []
    seen: dict[int, str] = {}
    for col, name in enumerate(header):
        m = _HEADER.match(name)
        if not m:
            ignored.append(name.strip())
            continue
        number = int(m.group(1))
        if number in seen:
            raise GazemimicError(f"{path}: columns '{seen[number]}' and '{name.strip()}' are both statement S{number}")
        seen[number] = name.strip()
        sid = f"S{number}"
        text = m.group(2).strip() or PAPER_STATEMENTS.get(sid, "")
        found.append(Statement(sid, number, col, text))
    return sorted(found, key=lambda s: s.number), ignored


def read_survey(path: Path) -> Survey:
    path = Path(path)
    text = _decode(path)
    stripped = text.lstrip("\r\n")
    if not stripped.strip():
        raise GazemimicError(f"{path}: empty file; expected a header row (S1, S2, ...) and one row per respondent")
    reader = csv.reader(io.StringIO(text), delimiter=_delimiter(stripped.splitlines()[0]), strict=True)
    try:
        rows = [(reader.line_num, row) for row in reader]
    except csv.Error as exc:
        raise GazemimicError(f"{path}: line {reader.line_num}: not a readable CSV: {exc}") from None
    rows = [(line, row) for line, row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise GazemimicError(f"{path}: no header row: expected S1, S2, ... and one row per respondent")
    header_line, header = rows[0]
    statements, ignored = statement_columns(header, path)
    if not statements:
        shown = ", ".join(repr(h.strip()) for h in header[:8]) + (", ..." if len(header) > 8 else "")
        raise GazemimicError(
            f"{path}: no statement columns: expected headers S1, S2, ... (optionally 'S1: text'), found {shown}"
        )
    values, lines, malformed = [], [], []
    bad: dict[str, list[tuple[int, str, str]]] = {s.id: [] for s in statements}
    for line, row in rows[1:]:
        if len(row) > len(header):
            malformed.append((line, len(row)))
            continue
        row = row + [""] * (len(header) - len(row))
        answers = []
        for st in statements:
            value, reason = parse_likert(row[st.column])
            if reason is not None:
                bad[st.id].append((line, reason, row[st.column].strip()))
            answers.append(np.nan if value is None else float(value))
        values.append(answers)
        lines.append(line)
    if not values:
        raise GazemimicError(f"{path}: no respondent rows below the header (line {header_line})")
    return Survey(path, statements, np.array(values, dtype=np.float64), lines, bad, ignored, malformed)


# --- report -------------------------------------------------------------------------------------------------


def _fmt(x: float, spec: str = ".2f") -> str:
    return "–" if x is None or np.isnan(x) else format(x, spec)


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def summarise(survey: Survey) -> dict:
    stats = []
    for j, st in enumerate(survey.statements):
        d = describe(survey.values[:, j])
        stats.append({"id": st.id, "text": st.text, "column": st.column, **d, "bad_cells": len(survey.bad[st.id])})
    bad = {}
    for sid, cells in survey.bad.items():
        if cells:
            reasons: dict[str, int] = {}
            for _, reason, _ in cells:
                reasons[reason] = reasons.get(reason, 0) + 1
            bad[sid] = {"count": len(cells), "reasons": reasons, "first_lines": [c[0] for c in cells[:FIRST_LINES]]}
    return {
        "source": str(survey.path),
        "n_respondents": int(len(survey.values)),
        "statements": stats,
        "alpha": alpha_summary(survey.values),
        "bad_cells": bad,
        "ignored_columns": survey.ignored_columns,
        "malformed_rows": [{"line": line, "fields": n} for line, n in survey.malformed_rows],
    }


def render_markdown(summary: dict, chart_name: str | None) -> str:
    n_resp, stats, alpha = summary["n_respondents"], summary["statements"], summary["alpha"]
    out = [
        "# Questionnaire results",
        "",
        f"Source: `{Path(summary['source']).name}`: {n_resp} respondents, {len(stats)} statements, "
        f"5-point Likert scale (1 = {LEVELS[0]} … 5 = {LEVELS[-1]}). Each statement's figures use its valid "
        "answers only (n); bad cells are listed below and are not counted.",
        "",
    ]
    has_text = any(s["text"] for s in stats)
    head = (
        "| | Statement | n | Mean | SD | Median | Agree (4–5) |"
        if has_text
        else "| | n | Mean | SD | Median | Agree (4–5) |"
    )
    out += [head, "|---|---|---:|---:|---:|---:|---:|" if has_text else "|---|---:|---:|---:|---:|---:|"]
    for s in stats:
        cells = (
            [s["id"]]
            + ([_md_cell(s["text"])] if has_text else [])
            + [
                str(s["n"]),
                _fmt(s["mean"]),
                _fmt(s["sd"]),
                _fmt(s["median"], "g"),
                _fmt(s["agree_pct"], ".0f") + ("%" if s["n"] else ""),
            ]
        )
        out.append("| " + " | ".join(cells) + " |")
    out.append("")
    if alpha["alpha"] is not None:
        out.append(
            f"Cronbach's α = {alpha['alpha']:.3f} over the {alpha['k']} statements, computed on the "
            f"{alpha['n_complete']} of {alpha['n_respondents']} respondents who answered every statement "
            "validly (respondents with any blank or bad cell are left out of α only)."
        )
    else:
        out.append(
            f"Cronbach's α: not computed ({alpha['reason']}; {alpha['n_complete']} of "
            f"{alpha['n_respondents']} respondents answered every statement validly)."
        )
    out.append("")
    if chart_name:
        out += [f"![Answers per statement: disagreement left, neutral centred, agreement right]({chart_name})", ""]
    out += ["## Cells left out", ""]
    if summary["bad_cells"]:
        out += [
            "Line numbers are CSV lines (the header is line 1).",
            "",
            "| Column | Bad cells | Reasons | First lines |",
            "|---|---:|---|---|",
        ]
        for sid, b in summary["bad_cells"].items():
            reasons = ", ".join(f"{r}: {n}" for r, n in b["reasons"].items())
            more = ", …" if b["count"] > len(b["first_lines"]) else ""
            out.append(f"| {sid} | {b['count']} | {reasons} | {', '.join(map(str, b['first_lines']))}{more} |")
    else:
        out.append("None: every statement cell is a whole number from 1 to 5.")
    if summary["malformed_rows"]:
        rows = ", ".join(f"line {r['line']} ({r['fields']} fields)" for r in summary["malformed_rows"][:FIRST_LINES])
        out += [
            "",
            f"Rows with more fields than the header, left out entirely: {rows}"
            + (", …" if len(summary["malformed_rows"]) > FIRST_LINES else "")
            + ".",
        ]
    if summary["ignored_columns"]:
        out += [
            "",
            "Columns that are not statements (ignored): "
            + ", ".join(f"`{c}`" for c in summary["ignored_columns"])
            + ".",
        ]
    return "\n".join(out) + "\n"


COLOURS = ("#b2182b", "#ef8a62", "#cfcfcf", "#67a9cf", "#2166ac")


def plot_diverging(summary: dict, out: Path) -> Path:
    """Diverging stacked bars: per statement the share of each level, neutral centred on 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    stats = summary["statements"]
    k = len(stats)
    fig, ax = plt.subplots(figsize=(9.0, 0.42 * k + 1.9))
    extent = 50.0
    for i, s in enumerate(stats):
        n = s["n"]
        pct = [100.0 * c / n if n else 0.0 for c in s["counts"]]
        start = -(pct[0] + pct[1] + pct[2] / 2.0)
        extent = max(extent, -start, start + sum(pct))
        for level, p in enumerate(pct):
            ax.barh(
                i,
                p,
                left=start,
                height=0.7,
                color=COLOURS[level],
                edgecolor="white",
                linewidth=0.5,
                label=LEVELS[level].capitalize() if i == 0 else None,
            )
            if p >= 8:
                ax.text(
                    start + p / 2,
                    i,
                    f"{p:.0f}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if level in (0, 4) else "black",
                )
            start += p
    extent = min(100.0, np.ceil(extent / 10.0) * 10.0 + 5.0)
    ax.set_xlim(-extent, extent)
    ax.axvline(0, color="#555555", linewidth=0.8)
    labels = [f"{s['id']}  {textwrap.shorten(s['text'], 40, placeholder='…')}" if s["text"] else s["id"] for s in stats]
    ax.set_yticks(range(k), labels, fontsize=8)
    ax.set_ylim(k - 0.5, -0.5)  # S1 on top
    for i, s in enumerate(stats):
        ax.text(extent, i, f" n={s['n']}", va="center", ha="left", fontsize=7, color="#555555")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{abs(x):.0f}%"))
    ax.set_xlabel("% of respondents  (disagree ← neutral centred → agree)", fontsize=9)
    handles, names = ax.get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=5, fontsize=8, frameon=False)
    ax.spines[["top", "right", "left"]].set_visible(False)
    ax.tick_params(axis="y", length=0)
    ax.set_title(f"Questionnaire answers ({summary['n_respondents']} respondents)", fontsize=10)
    fig.tight_layout(rect=(0, 0.55 / (0.42 * k + 1.9), 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return out


def run_survey(csv_path: Path, out: Path) -> dict:
    """Write the Markdown report to `out` and the chart beside it (same name, .png); return the summary."""
    csv_path, out = Path(csv_path), Path(out)
    survey = read_survey(csv_path)
    summary = summarise(survey)
    chart = out.with_suffix(".png")
    plot_diverging(summary, chart)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, render_markdown(summary, chart.name))
    summary["markdown"], summary["chart"] = str(out), str(chart)
    a = summary["alpha"]
    log.info(
        "%s: %d respondents, %d statements; alpha %s (%d complete); %d bad cells -> %s, %s",
        csv_path,
        summary["n_respondents"],
        len(summary["statements"]),
        f"{a['alpha']:.3f}" if a["alpha"] is not None else "n/a",
        a["n_complete"],
        sum(b["count"] for b in summary["bad_cells"].values()),
        out,
        chart,
    )
    return summary
