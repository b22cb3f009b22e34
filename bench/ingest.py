"""Benchmark: the ingest stage against a bare pandas.read_csv of the same simulated study.

    .venv/bin/python bench/ingest.py [--rows 2000000] [--files 40] [--repeat 3] [--memory-rows 1300000]

Writes a study in the default simulated format (header time_s,yaw_deg,pitch_deg,roll_deg,tracked;
Quest 2 at ~72 Hz; Unity euler angles in [0, 360) with 4 decimals) to a temporary folder, then times
(best of --repeat) our ingest of the folder, validation and the Parquet write included, and
pandas.read_csv of every file (parsing only). Prints rows/s for both and the ratio ingest / pandas;
the target is >= 1.5 (issue #15). Beside each side's wall time it prints its CPU time (the whole
process, every thread: the ingest parses files on up to two threads while a third writes Parquet,
pandas parses on one) and how many cores other processes kept busy meanwhile (from /proc/stat),
and the load average before and after, so a reader can tell whether the machine's cores were free:
on a 2-core machine with one core taken by something else the ingest's CPU time is its wall time.

Then memory: one log of --memory-rows rows (~50 MB), clean, with one bad value (the per-column text
fallback) and gzipped, each ingested in a fresh process after a warm-up ingest of a small file, so the
figure is what the log itself costs, not the libraries' start-up. Prints the peak RSS increase and its
ratio to the file's (decompressed) size; the target is < 4x.
"""

from __future__ import annotations

import argparse
import gzip
import logging
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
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


# VmHWM, not ru_maxrss: a child's ru_maxrss starts at its parent's peak. Writing 5 to clear_refs resets
# VmHWM to the current RSS (Linux), so the peak after it is the ingest's own.
_MEASURE = """
import sys, tempfile
from pathlib import Path
from gazemimic.config import load_params
from gazemimic.data.ingest import run_ingest
profile = load_params(sys.argv[3]).ingest.profile()
warm = Path(tempfile.mkdtemp()) / "warm"
warm.mkdir()
rows = "".join(f"{i / 72:.5f},{i % 360}.5,1.0,2.0,1\\n" for i in range(5000))
(warm / "P01.csv").write_text("time_s,yaw_deg,pitch_deg,roll_deg,tracked\\n" + rows + "9.9,abc,1,1,1\\n")
run_ingest(warm, warm.parent / "out", profile, max_bad_fraction=0.25)  # every code path warm
def status(key):
    line = next(x for x in open("/proc/self/status") if x.startswith(key + ":"))
    return int(line.split()[1]) * 1024
Path("/proc/self/clear_refs").write_text("5")
before = status("VmRSS")
run_ingest(Path(sys.argv[1]), Path(sys.argv[2]), profile, max_bad_fraction=0.25)
print(status("VmHWM") - before)
"""


def peak_increase(src: Path, out: Path) -> int:
    """Bytes the ingest of `src` adds to a warmed-up process's peak RSS (a fresh process per call)."""
    run = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(src), str(out), str(REPO / "params.yaml")],
        capture_output=True,
        text=True,
        check=True,
    )
    return int(run.stdout.strip().splitlines()[-1])


def memory(tmp: Path, rows: int) -> None:
    one = tmp / "one"
    one.mkdir()
    (log,) = write_study(one, rows, 1)
    size = log.stat().st_size
    cases = {"clean": one}
    lines = log.read_bytes().split(b"\n")
    lines[len(lines) // 2] = b"1.0,abc,1,1,1"  # one bad value: the yaw column is read again as text
    bad = tmp / "bad"
    bad.mkdir()
    (bad / log.name).write_bytes(b"\n".join(lines))
    cases["one bad value"] = bad
    gz = tmp / "gz"
    gz.mkdir()
    (gz / (log.name + ".gz")).write_bytes(gzip.compress(log.read_bytes(), compresslevel=1))
    cases["gzipped"] = gz
    del lines
    print(f"memory: one log of {rows:,} rows, {size / 1e6:.1f} MB of CSV")
    for name, src in cases.items():
        extra = peak_increase(src, tmp / f"out-{name.replace(' ', '-')}")
        print(f"  {name:14s} peak RSS +{extra / 1e6:6.1f} MB = {extra / size:.2f}x the file  (target < 4x)")


@dataclass(frozen=True)
class Timing:
    wall_s: float
    cpu_s: float  # this process's CPU time, every thread
    others_cores: float | None  # cores kept busy by other processes meanwhile (None: no /proc/stat)

    def describe(self) -> str:
        others = "" if self.others_cores is None else f", other processes {self.others_cores:.2f} cores"
        return f"{self.wall_s:.3f} s ({self.cpu_s:.3f} s CPU = {self.cpu_s / self.wall_s:.2f} cores{others})"


def _busy_cpu_s() -> float | None:
    """CPU seconds the whole machine has spent busy (not idle or waiting for I/O), from /proc/stat."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")  # user..steal; guest is already in user


def _process_cpu_s() -> float:
    """This process's user + system CPU time, every thread (what time.process_time counts)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def best_of(repeat: int, fn: Callable[[], object]) -> Timing:
    """The fastest of `repeat` runs: its wall time, this process's CPU time, and how many cores the rest
    of the machine kept busy meanwhile (whole-machine busy time less ours; /proc/stat ticks are 10 ms)."""
    runs = []
    for _ in range(repeat):
        busy, cpu, wall = _busy_cpu_s(), _process_cpu_s(), time.perf_counter()
        fn()
        wall, cpu, busy_end = time.perf_counter() - wall, _process_cpu_s() - cpu, _busy_cpu_s()
        others = None if busy is None or busy_end is None else max(0.0, (busy_end - busy - cpu) / wall)
        runs.append(Timing(wall, cpu, others))
    return min(runs, key=lambda t: t.wall_s)


def _load() -> str:
    return "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_000_000, help="rows in the whole study (default: %(default)s)")
    ap.add_argument("--files", type=int, default=40, help="participants / files (default: %(default)s)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs (default: %(default)s)")
    ap.add_argument(
        "--memory-rows", type=int, default=1_300_000, help="rows of the memory case's log (default: %(default)s)"
    )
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

        load_before = _load()
        ours_t = best_of(args.repeat, ours)
        pandas_t = best_of(args.repeat, bare_pandas)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"cores: {cores}, load average (1, 5, 15 min) {load_before} before, {_load()} after")
    print(f"ingest (validate + Parquet):  {ours_t.describe()}  {args.rows / ours_t.wall_s:,.0f} rows/s")
    print(f"pandas.read_csv (parse only): {pandas_t.describe()}  {args.rows / pandas_t.wall_s:,.0f} rows/s")
    print(
        f"ratio ingest / pandas (rows/s): {pandas_t.wall_s / ours_t.wall_s:.2f}  (target >= 1.5); "
        f"CPU time ingest {ours_t.cpu_s:.3f} s, pandas {pandas_t.cpu_s:.3f} s "
        f"(CPU ratio {pandas_t.cpu_s / ours_t.cpu_s:.2f}); load average {_load()}"
    )
    with tempfile.TemporaryDirectory(prefix="gazemimic-bench-mem-") as tmp:
        memory(Path(tmp), args.memory_rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
