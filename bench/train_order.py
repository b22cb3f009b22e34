"""A train stage's wall time with its final fit started first (as `train` runs it) against started last,
after every fold (as it ran before), side by side: the same stage run both ways, one after the other,
in a temporary folder with its own MLflow store, with the workers of params.yaml's `machine:`.

    .venv/bin/python bench/train_order.py [--scenario scenario1] [--model transformer] [--rounds 1]

Each round runs "first" then "last", and the next round the other way round, so that a machine whose
speed drifts favours neither. It prints each run's seconds and the ratio first/last over all rounds;
every fit gives the same bits either way (tests/training/test_fits.py), so only the time differs.
Needs the frames and augment outputs of `make repro` for the scenario.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def run_once(scenario: str, model: str, final_first: bool, params) -> float:
    """Seconds of one `run_train` with the final fit started first or taken (and so submitted) last."""
    from gazemimic.training import fits
    from gazemimic.training.train import run_train

    processed = ROOT / params.data.processed_dir / scenario
    start = fits.FitPool.start
    if not final_first:  # as before: the final fit submitted only when its result is taken, after the folds

        class _Late:
            def __init__(self, pool, make):
                self.pool, self.make = pool, make

            def result(self):
                return self.pool.submit(self.make()).result()

        fits.FitPool.start = lambda pool, make: _Late(pool, make)  # type: ignore[method-assign,assignment,return-value]
    try:
        with tempfile.TemporaryDirectory(prefix="gazemimic-bench-") as tmp:
            os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{Path(tmp) / 'mlflow.db'}"
            t0 = time.perf_counter()
            run_train(
                ROOT / params.data.scenarios_dir / f"{scenario}.yaml",
                processed / "frames.parquet",
                processed / "augment" / "augmented.npz",
                Path(tmp) / "out",
                params,
                model,
            )
            return time.perf_counter() - t0
    finally:
        fits.FitPool.start = start  # type: ignore[method-assign]


def main() -> int:
    from gazemimic.config import load_params

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="scenario1")
    ap.add_argument("--model", default="transformer")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    args = ap.parse_args()
    if not 1 <= args.rounds <= 20:
        print("train_order: --rounds from 1 to 20", file=sys.stderr)
        return 2
    params = load_params(args.params)
    params = params.model_copy(update={"machine": params.machine.model_copy(update={"progress_bar": False})})
    seconds: dict[str, list[float]] = {"first": [], "last": []}
    for r in range(args.rounds):
        for order in ("first", "last") if r % 2 == 0 else ("last", "first"):
            s = run_once(args.scenario, args.model, order == "first", params)
            seconds[order].append(s)
            print(f"{args.scenario}/{args.model}, final fit {order}: {s:.1f} s", flush=True)
    first, last = sum(seconds["first"]), sum(seconds["last"])
    print(f"first/last: {first / last:.3f} ({first:.1f} s against {last:.1f} s over {args.rounds} round(s))")
    return 0


if __name__ == "__main__":
    from gazemimic.errors import GazemimicError

    try:
        sys.exit(main())
    except GazemimicError as exc:  # missing frames or augment outputs, a bad params.yaml: one line
        print(f"train_order: {exc}", file=sys.stderr)
        sys.exit(1)
