"""git_commit: the source a run came from, with "-dirty" only when that source differs from HEAD."""

from __future__ import annotations

import subprocess

import pytest

from gazemimic import tracking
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


def test_a_store_error_mid_run_is_one_line_naming_the_store(monkeypatch, capsys, tmp_path):
    """#27 case 18: an error of the store's database after the first look (another process locks it
    half-way) reaches the user as one line from the CLI, not SQLAlchemy's traceback."""
    import argparse
    import sqlite3

    import sqlalchemy.exc

    from gazemimic import cli

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    locked = sqlalchemy.exc.OperationalError("SELECT 1", {}, sqlite3.OperationalError("database is locked"))
    assert tracking.store_failure(ValueError("x")) is None
    parser = argparse.ArgumentParser()
    parser.set_defaults(handler=lambda args: (_ for _ in ()).throw(locked), command="register", verbose=False)
    monkeypatch.setattr(cli, "build_parser", lambda commands=None: parser)
    assert cli.main([]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"gazemimic register: error: the MLflow store sqlite:///{tmp_path / 'mlflow.db'} cannot be used: database is "
        "locked: another process holds it (wait for it; or use an MLflow server, MLFLOW_TRACKING_URI=http://...)\n"
    )


def test_a_store_in_a_folder_named_with_uri_characters_is_looked_at_as_it_is(tmp_path):
    """checked_store opens the store read-only by a file: URI: a lab folder named `lab #2 %20` must not read
    as a URI's fragment or an escape, nor a store there as unopenable."""
    import sqlite3

    from gazemimic.errors import GazemimicError

    folder = tmp_path / "lab #2 %20"  # ("?" cannot be in a sqlite:/// URI's path: it starts the query)
    folder.mkdir()
    store = folder / "mlflow.db"
    with sqlite3.connect(store) as db:
        db.execute("CREATE TABLE t (x)")
    assert tracking.checked_store(f"sqlite:///{store}", must_exist=True) == f"sqlite:///{store}"
    store.write_bytes(b"\xff" * 4096)
    with pytest.raises(GazemimicError, match="file is not a database"):
        tracking.checked_store(f"sqlite:///{store}")
