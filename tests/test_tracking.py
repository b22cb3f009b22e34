"""git_commit: the source a run came from, with "-dirty" only when that source differs from HEAD."""

from __future__ import annotations

import subprocess

from gazemimic.tracking import git_commit


def _git(root, *args: str) -> str:
    cmd = ["git", "-C", str(root), "-c", "user.email=t@example.org", "-c", "user.name=t", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=60).stdout.strip()


def test_dvc_lock_rewritten_by_the_run_is_not_a_dirty_source(tmp_path):
    root = tmp_path / "repo"
    (root / "src").mkdir(parents=True)
    (root / "dvc.lock").write_text("schema: '2.0'\n")
    (root / "src" / "stage.py").write_text("x = 1\n")
    _git(root, "init", "-q")
    _git(root, "add", ".")
    _git(root, "commit", "-qm", "one")
    head = _git(root, "rev-parse", "HEAD")
    assert git_commit(root) == head

    (root / "dvc.lock").write_text("schema: '2.0'\nstages: {}\n")  # what `dvc repro` does as stages end
    assert git_commit(root) == head
    assert git_commit(root / "src") == head, "from a sub-folder too"

    (root / "src" / "stage.py").write_text("x = 2\n")  # an edit to the code the run executes
    assert git_commit(root) == f"{head}-dirty"
    assert git_commit(root / "src") == f"{head}-dirty"
    assert git_commit(tmp_path) == "", "outside git"
