"""The one way stages write files: atomically, so that a failed or killed write leaves the old file whole."""

from __future__ import annotations

import errno
import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from gazemimic import artifacts
from gazemimic.errors import GazemimicError


def test_json_is_written_in_the_stages_layout(tmp_path):
    path = artifacts.write_json(tmp_path / "summary.json", {"b": [1, 2], "a": 0.5})
    assert path.read_text() == json.dumps({"b": [1, 2], "a": 0.5}, indent=2) + "\n"
    artifacts.write_json(path, {"x": 1}, indent=1)
    assert path.read_text() == '{\n "x": 1\n}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary file left


def test_a_full_disk_is_one_line_and_leaves_the_old_file_whole(tmp_path, monkeypatch):
    path = artifacts.write_json(tmp_path / "report.json", {"old": True})
    before = path.read_bytes()

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(artifacts.os, "write", full)
    with pytest.raises(GazemimicError) as exc:
        artifacts.write_json(path, {"new": "x" * 10_000})
    assert str(exc.value) == f"{path}: cannot write: No space left on device"
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]


def test_an_interrupted_write_leaves_the_old_file_whole(tmp_path, monkeypatch):
    path = artifacts.write_text(tmp_path / "results.md", "old\n")

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(artifacts.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        artifacts.write_text(path, "new\n")
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["results.md"]


def test_a_killed_writer_leaves_the_old_file_whole(tmp_path):
    """SIGKILL in the middle of a large write: the target is the old file, never a part of the new one."""
    path = artifacts.write_text(tmp_path / "big.json", "old\n")
    code = (
        "import os, sys; from gazemimic import artifacts; real = os.write\n"
        "def slow(fd, data):\n"
        "    n = real(fd, bytes(data[:4096]))\n"
        "    print('writing', flush=True); sys.stdin.readline()  # wait here to be killed\n"
        "    return n\n"
        "artifacts.os.write = slow\n"
        f"artifacts.write_text({str(path)!r}, 'new' * 100000)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    proc.kill()
    proc.wait(timeout=30)
    assert path.read_text() == "old\n"


def test_permissions_follow_the_umask_as_an_ordinary_open_does(tmp_path):
    old = os.umask(0o022)
    try:
        path = artifacts.write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_missing_folder_is_one_line(tmp_path):
    with pytest.raises(GazemimicError, match=r"nope/a.json: cannot write: No such file or directory"):
        artifacts.write_json(tmp_path / "nope" / "a.json", {})


# Writes that are not outputs: the files of the image's build context and build secrets, in a temporary
# folder of the package stage
NOT_OUTPUTS = {"packaging/stage.py": 3}
DIRECT_WRITE = re.compile(r"\.write_(text|bytes)\(|savefig\(|\.to_parquet\(|pq\.write_table\(|torch\.save\(|np\.savez")


def test_every_output_of_src_is_written_through_the_atomic_helpers():
    """#27 case 8: every file a stage writes goes through artifacts (write_bytes/text/json, atomic_path):
    a direct write, which a full disk or a kill leaves half-written, is refused here."""
    src = Path(__file__).resolve().parents[1] / "src" / "gazemimic"
    found: dict[str, list[str]] = {}
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src).as_posix()
        if rel == "artifacts.py":
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if DIRECT_WRITE.search(code) and not re.search(r"\b(tmp|fh)\b", code):  # into atomic_path's tmp
                found.setdefault(rel, []).append(f"{n}: {line.strip()}")
    unexpected = {f: lines for f, lines in found.items() if len(lines) != NOT_OUTPUTS.get(f, 0)}
    assert not unexpected, unexpected
