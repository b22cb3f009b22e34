"""Benchmark: the ingest stage against a bare pandas.read_csv of the same simulated study.

    .venv/bin/python bench/ingest.py [--rows 2000000] [--files 40] [--repeat 3]

Writes a study in the default simulated format (header time_s,yaw_deg,pitch_deg,roll_deg,tracked;
Quest 2 at ~72 Hz; Unity euler angles in [0, 360) with 4 decimals) to a temporary folder, then times
(best of --repeat) our ingest of the folder, validation and the Parquet write included, and
pandas.read_csv of every file (parsing only). Prints rows/s for both and the ratio ingest / pandas;
the target is >= 1.0.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from gazemimic.config import load_params
from gazemimic.data.ingest import run_ingest

REPO = Path(__file__).resolve().parents[1]


def _random_walk(rng: np.random.Generator, n: int, step_deg: float) -> np.ndarray:
    """A head turns smoothly: Unity angles that drift by a fraction of a degree per frame."""
    return np.cumsum(rng.normal(0.0, step_deg, n))


def write_study(folder: Path, rows: int, files: int, seed: int = 0) -> list[Path]:
    rng = np.random.default_rng(seed)
    per_file = rows // files
    paths = []
    for i in range(files):
        n = per_file + (1 if i < rows % files else 0)
        t = 15.0 + np.cumsum(rng.normal(1 / 72, 0.002, n).clip(0.005))
        table = pa.table(
            {
                "time_s": np.round(t, 5),
                "yaw_deg": np.round(np.mod(_random_walk(rng, n, 0.8), 360.0), 4),
                "pitch_deg": np.round(np.mod(_random_walk(rng, n, 0.2), 360.0), 4),
                "roll_deg": np.round(np.mod(_random_walk(rng, n, 0.1), 360.0), 4),
                "tracked": (rng.random(n) > 0.001).astype(np.int8),
            }
        )
        path = folder / f"P{i + 1:02d}.csv"
        pacsv.write_csv(table, path, pacsv.WriteOptions(quoting_style="none", quoting_header="none"))
        paths.append(path)
    return paths


def best_of(repeat: int, fn: Callable[[], object]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) of the fastest of `repeat` runs.

    The CPU time tells a parallel run on a busy machine (wall close to CPU) from one with idle cores.
    """
    runs = []
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - wall, time.process_time() - cpu))
    return min(runs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_000_000, help="rows in the whole study (default: %(default)s)")
    ap.add_argument("--files", type=int, default=40, help="participants / files (default: %(default)s)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs (default: %(default)s)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    profile = load_params(REPO / "params.yaml").ingest.profile()

    with tempfile.TemporaryDirectory(prefix="gazemimic-bench-") as tmp:
        src, out = Path(tmp) / "raw", Path(tmp) / "interim"
        src.mkdir()
        paths = write_study(src, args.rows, args.files)
        size_mb = sum(p.stat().st_size for p in paths) / 1e6
        print(f"study: {args.rows:,} rows in {len(paths)} files, {size_mb:.1f} MB of CSV")

        def ours() -> None:
            run_ingest(src, out, profile, max_bad_fraction=0.25)

        def bare_pandas() -> None:
            for p in paths:
                pd.read_csv(p)

        t_ours, cpu_ours = best_of(args.repeat, ours)
        t_pandas, cpu_pandas = best_of(args.repeat, bare_pandas)
    print(f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    print(f"ingest (validate + Parquet): {t_ours:.3f} s ({cpu_ours:.3f} s CPU)  {args.rows / t_ours:,.0f} rows/s")
    print(f"pandas.read_csv (parse only): {t_pandas:.3f} s ({cpu_pandas:.3f} s CPU)  {args.rows / t_pandas:,.0f} rows/s")
    print(f"ratio ingest / pandas (rows/s): {t_pandas / t_ours:.2f}  (target >= 1.0)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
