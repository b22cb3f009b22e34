"""Fault injection for the stages' writes (#27, "make the next round find nothing"): a stage whose disk
fills at each of its writes, or that is killed part-way, leaves every previous output whole.

Each stage runs in a subprocess as a user runs it (`gazemimic ingest`, `gazemimic frames`), over an output
folder that holds the outputs of an earlier run on other input. The disk "fills" through RLIMIT_FSIZE:
the kernel refuses to let any file grow past the limit (EFBIG, SIGXFSZ ignored), whichever library writes
it (pyarrow, matplotlib, json). One limit just under each output's size fails exactly the writes of the
files that large or larger. Afterwards every output file is byte for byte either the old one or the new
complete one, a failure is one line (exit 2) and no temporary file is left; a kill may leave temporary
dot-files (the process had no chance to remove them), never a half output.
"""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.data.test_ingest import good_log

REPO = Path(__file__).resolve().parents[1]
GAZEMIMIC = [sys.executable, "-c", "import sys; from gazemimic.cli import main; sys.exit(main())"]
LOCK = ".gazemimic.lock"


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.md5(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != LOCK
    }


def _limited(limit: int | None):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, no signal
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def _stage(args: list[str], limit: int | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "MPLCONFIGDIR": os.environ.get("MPLCONFIGDIR", "/tmp")}
    return subprocess.run(
        [*GAZEMIMIC, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=300, preexec_fn=_limited(limit)
    )


def _ingest_inputs(tmp_path: Path) -> tuple[Path, Path]:
    """Two studies: the old outputs come from `a`, the new ones from `b` (other rows, one bad file)."""
    a, b = tmp_path / "a", tmp_path / "b"
    for folder, files in (
        (a, {"P01.csv": good_log(3000), "P02.csv": good_log(2500, t0=3.0)}),
        (b, {**{f"P0{i}.csv": good_log(1000 * i, t0=i) for i in (1, 2, 4, 5)}, "P03.csv": ""}),
    ):
        folder.mkdir()
        for name, text in files.items():
            (folder / name).write_text(text)
    return a, b


def _frames_inputs(small_study: Path) -> tuple[Path, Path]:
    return (small_study / "interim/scenario1/samples.parquet", small_study / "interim/scenario2/samples.parquet")


def _args(stage: str, source: Path, out: Path) -> list[str]:
    if stage == "ingest":
        return ["ingest", "--input", str(source), "--output", str(out)]
    scenario = REPO / "data/scenarios/scenario2.yaml"
    return ["frames", "--scenario", str(scenario), "--samples", str(source), "--output", str(out)]


def _old_and_new(stage: str, tmp_path: Path, small_study: Path) -> tuple[list[str], Path, dict, dict]:
    a, b = _ingest_inputs(tmp_path) if stage == "ingest" else _frames_inputs(small_study)
    old, new = tmp_path / "old", tmp_path / "new"
    for source, out in ((a, old), (b, new)):
        done = _stage(_args(stage, source, out))
        assert done.returncode == 0, done.stderr
    old_files, new_files = _digests(old), _digests(new)
    assert set(old_files) <= set(new_files) and any(old_files[k] != new_files[k] for k in old_files)
    return _args(stage, b, tmp_path / "work"), old, old_files, new_files


def _assert_whole(work: Path, old_files: dict, new_files: dict, *, temporary_left: bool = False) -> None:
    now = _digests(work)
    outputs = {k: v for k, v in now.items() if not Path(k).name.startswith(".")}
    for name, digest in outputs.items():
        assert digest in (old_files.get(name), new_files.get(name)), f"{name}: neither the old nor the new file"
    assert set(old_files) <= set(outputs), f"old outputs lost: {sorted(set(old_files) - set(outputs))}"
    if not temporary_left:
        assert outputs == now, f"temporary files left: {sorted(set(now) - set(outputs))}"


@pytest.mark.parametrize("stage", ["ingest", "frames"])
def test_a_disk_that_fills_at_each_write_leaves_the_old_outputs_whole(stage, tmp_path, small_study):
    args, old, old_files, new_files = _old_and_new(stage, tmp_path, small_study)
    work = tmp_path / "work"
    sizes = {p.stat().st_size for p in (tmp_path / "new").rglob("*") if p.is_file() and p.name != LOCK}
    failed = 0
    for limit in sorted({0, *(s - 1 for s in sizes if s > 0)}):
        shutil.rmtree(work, ignore_errors=True)
        shutil.copytree(old, work)
        done = _stage(args, limit)
        assert done.returncode in (0, 2), f"limit {limit}: rc {done.returncode}: {done.stderr[-2000:]}"
        if done.returncode == 2:
            failed += 1
            lines = done.stderr.strip().splitlines()
            assert "Traceback" not in done.stderr and lines[-1].startswith(f"gazemimic {stage}: error: "), done.stderr
            assert "cannot write" in lines[-1] and "File too large" in lines[-1], lines[-1]
        _assert_whole(work, old_files, new_files)
    assert failed >= 2  # the limits did cut writes: at least the smallest file's and the largest's


@pytest.mark.parametrize("stage", ["ingest", "frames"])
def test_a_stage_killed_part_way_leaves_the_old_outputs_whole(stage, tmp_path, small_study):
    args, old, old_files, new_files = _old_and_new(stage, tmp_path, small_study)
    work = tmp_path / "work"
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    for delay_s in (0.8, 1.6, 2.4):  # before, while and after the writes of a 2-4 s run
        shutil.rmtree(work, ignore_errors=True)
        shutil.copytree(old, work)
        proc = subprocess.Popen(
            [*GAZEMIMIC, *args], cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(delay_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        _assert_whole(work, old_files, new_files, temporary_left=True)
