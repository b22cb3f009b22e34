"""Training wall time in `make repro`: the pointer against the LSTM, from the train stages' own records.

Every fit's wall time is in models/<scenario>/<model>/train.json (`seconds`, measured around
`Trainer.fit`), written by the same `dvc repro` on the same machine, so the two sides are measured in
one run. Prints, per scenario and model, the fits and their seconds per protocol, and the
pointer/LSTM ratio, once over what both models run (the honest protocols and the final fit) and once
with the LSTM's paper-leaky variant counted too (which the pointer does not run). Target (issue #10):
the pointer costs no more wall time than the LSTM, ratio <= 1.00 on what both run.

    .venv/bin/python bench/train_wall.py [--models models] [--scenarios scenario1 scenario2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEAKY = "time_block_paper_leaky"


def fit_seconds(train_json: Path) -> dict[str, tuple[int, float]]:
    """{protocol or "final": (fits, seconds)} of one train stage."""
    runs = json.loads(train_json.read_text())["runs"]
    out = {}
    for name, run in runs.items():
        fits = [run] if name == "final" else run["folds"]
        out[name] = (len(fits), sum(float(f["seconds"]) for f in fits))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=Path, default=ROOT / "models")
    ap.add_argument("--scenarios", nargs="+", default=["scenario1", "scenario2"])
    args = ap.parse_args(argv)
    totals = {"lstm": [0.0, 0.0], "pointer": [0.0, 0.0]}  # [shared protocols + final, all]
    for scenario in args.scenarios:
        for model in totals:
            path = args.models / scenario / model / "train.json"
            if not path.exists():
                print(f"{path}: not found (run dvc repro train@{scenario}-{model})", file=sys.stderr)
                return 1
            per = fit_seconds(path)
            shared = sum(s for name, (_, s) in per.items() if name != LEAKY)
            totals[model][0] += shared
            totals[model][1] += sum(s for _, s in per.values())
            parts = ", ".join(f"{name} {n} fits {s:.0f} s" for name, (n, s) in per.items())
            print(f"{scenario:10s} {model:8s} {shared:7.1f} s without the paper-leaky variant ({parts})")
    (lstm_shared, lstm_all), (ptr_shared, _) = totals["lstm"], totals["pointer"]
    print(
        f"pointer / LSTM wall time, what both run: {ptr_shared:.0f} / {lstm_shared:.0f} s = "
        f"{ptr_shared / lstm_shared:.2f}"
    )
    print(
        f"pointer / LSTM wall time, the LSTM's paper-leaky fits counted: {ptr_shared:.0f} / {lstm_all:.0f} s "
        f"= {ptr_shared / lstm_all:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
