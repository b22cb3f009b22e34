"""`gazemimic survey`: the questionnaire table (Likert answers -> mean, SD, median, Cronbach's alpha)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "questionnaire table: Likert answers -> mean, SD, median, Cronbach's alpha, chart"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("csv", help="responses CSV: one row per respondent, columns S1, S2, ... (answers 1-5)")
    p.add_argument(
        "--out", required=True, help="output Markdown, e.g. reports/survey.md (the chart goes beside it, .png)"
    )


def run(args: argparse.Namespace) -> None:
    from gazemimic.analysis.survey import run_survey

    run_survey(Path(args.csv), Path(args.out))
