"""`gazemimic pull-model` when the registry is not there (#12 case 13): a bounded wait, one line, and
nothing created. (A pull that succeeds is in test_registry.py, against sqlite and a real server.)"""

from __future__ import annotations

import os
import socket
import sqlite3
import threading
from pathlib import Path

import pytest

from gazemimic.cli import build_parser, main

pytestmark = pytest.mark.filterwarnings("ignore")


# only a hang fails here (MLflow's own retries go on for minutes), and an --out refused before the registry is
# asked must not wait out its --timeout 60; no test times the call
HANG_S = 45


def pull(capsys, out: Path, *extra: str) -> str:
    """Run pull-model through the CLI; it must fail in one line (exit 2), and not hang. Returns that line."""
    capsys.readouterr()
    codes: list[int] = []
    call = threading.Thread(
        target=lambda: codes.append(main(["pull-model", "--scenario", "scenario2", "--out", str(out), *extra])),
        daemon=True,
    )
    call.start()
    call.join(HANG_S)
    assert codes, f"pull-model {' '.join(extra)} still waiting after {HANG_S} s"
    rc = codes[0]
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("gazemimic pull-model: error: "), err
    return err


@pytest.fixture
def empty_cwd(tmp_path, monkeypatch) -> Path:
    """An empty working directory, with no MLFLOW_* settings from outside."""
    for key in list(os.environ):
        if key.startswith("MLFLOW_"):
            monkeypatch.delenv(key)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return work


def test_an_unreachable_server_is_one_line_within_the_timeout(empty_cwd, monkeypatch, capsys):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:1")  # nothing listens on port 1: refused
    err = pull(capsys, empty_cwd / "out", "--timeout", "3")
    assert "http://127.0.0.1:1" in err and "cannot reach" in err, err
    assert list(empty_cwd.iterdir()) == []
    # MLflow's HTTP settings were only borrowed for the call
    assert not [k for k in os.environ if k.startswith("MLFLOW_HTTP_REQUEST")]


def test_a_server_that_never_answers_is_given_up_after_the_timeout(empty_cwd, monkeypatch, capsys):
    # accepts connections (the kernel's backlog) but never says a word
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{silent.getsockname()[1]}")
        monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "5")  # a user's own setting: restored afterwards
        err = pull(capsys, empty_cwd / "out", "--timeout", "2")
    assert "no answer within 2 s" in err, err
    assert os.environ["MLFLOW_HTTP_REQUEST_MAX_RETRIES"] == "5" and "MLFLOW_HTTP_REQUEST_TIMEOUT" not in os.environ
    assert list(empty_cwd.iterdir()) == []


@pytest.mark.parametrize("where", ["default", "nested"])
def test_no_registry_is_one_line_and_creates_nothing(empty_cwd, monkeypatch, capsys, where):
    if where == "nested":
        db = empty_cwd / "no" / "such" / "mlflow.db"
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{db}")
    else:
        db = Path.cwd() / "mlflow.db"  # the default store, sqlite:///mlflow.db
    err = pull(capsys, empty_cwd / "out")
    assert f"no registry at {db}" in err and "gazemimic register" in err and "MLFLOW_TRACKING_URI" in err, err
    assert list(empty_cwd.iterdir()) == []  # no mlflow.db, no parent folders, no --out, no mlruns


def test_a_corrupt_or_foreign_sqlite_file_is_one_line_and_left_as_it_was(empty_cwd, capsys):
    db = Path.cwd() / "mlflow.db"
    junk = os.urandom(4096)
    db.write_bytes(junk)
    err = pull(capsys, empty_cwd / "out")
    assert f"{db}: not a readable sqlite store" in err, err
    assert db.read_bytes() == junk

    db.write_bytes(b"")  # sqlite takes an empty file for an empty database: MLflow would build its tables in it
    err = pull(capsys, empty_cwd / "out")
    assert f"{db}: not an MLflow model registry" in err, err
    assert db.read_bytes() == b""

    db.unlink()
    with sqlite3.connect(db) as con:
        con.execute("CREATE TABLE frames (t REAL)")
    before = db.read_bytes()
    err = pull(capsys, empty_cwd / "out")
    assert f"{db}: not an MLflow model registry" in err, err
    assert db.read_bytes() == before
    assert sorted(p.name for p in empty_cwd.iterdir()) == ["mlflow.db"]


@pytest.mark.parametrize("uri", ["ftp://x/y", "foo:bar", "mlflow.db", "postgresql://h/db"])
def test_an_unsupported_tracking_uri_is_one_line_naming_the_schemes(empty_cwd, monkeypatch, capsys, uri):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    err = pull(capsys, empty_cwd / "out")
    assert f"MLFLOW_TRACKING_URI {uri}" in err and "sqlite:///" in err and "http://" in err and "https://" in err, err
    assert list(empty_cwd.iterdir()) == []


def test_an_out_that_is_not_a_writable_folder_is_refused_before_the_registry(empty_cwd, monkeypatch, capsys):
    # a server that would hold the call for the whole --timeout: refused before it is asked anything
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{silent.getsockname()[1]}")
        file = empty_cwd / "taken"
        file.write_text("x")
        err = pull(capsys, file, "--timeout", "60")
        assert f"{file}: not a folder" in err, err
        err = pull(capsys, file / "sub")
        assert f"{file / 'sub'}: {file} is not a folder" in err, err
    assert file.read_text() == "x"


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_out_in_a_read_only_folder_is_refused(empty_cwd, capsys):
    locked = empty_cwd / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        err = pull(capsys, locked / "out")
    finally:
        locked.chmod(0o755)
    assert f"{locked / 'out'}: cannot write in {locked}" in err, err
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1", "abc"])
def test_the_timeout_refuses_non_finite_and_non_positive_values(value, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["pull-model", "--scenario", "s", "--out", "o", f"--timeout={value}"])
    assert exc.value.code == 2
    assert "argument --timeout:" in capsys.readouterr().err


def test_the_timeout_defaults_to_30_s():
    assert build_parser().parse_args(["pull-model", "--scenario", "s", "--out", "o"]).timeout == 30.0


def test_an_out_that_holds_another_model_is_refused_before_the_registry(empty_cwd, monkeypatch, capsys):
    """#27 case 17: --out a folder of another model once had its ONNX and card silently replaced. Only an
    empty folder, or one this registered model was pulled into, is written; the check comes first (the
    store here would hold a call for its whole --timeout)."""
    import json

    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{silent.getsockname()[1]}")
        other = empty_cwd / "lstm"
        other.mkdir()
        (other / "model.onnx").write_bytes(b"another model")
        (other / "model.json").write_text("{}")
        err = pull(capsys, other, "--timeout", "60")
        assert f"{other}: holds a model not pulled as gazemimic-scenario2" in err, err
        (other / "pulled.json").write_text(json.dumps({"registered_model": "gazemimic-scenario1"}))
        err = pull(capsys, other, "--timeout", "60")
        assert "holds a model not pulled as gazemimic-scenario2" in err, err
        mixed = empty_cwd / "mixed"
        mixed.mkdir()
        (mixed / "notes.txt").write_text("mine")
        err = pull(capsys, mixed, "--timeout", "60")
        assert f"{mixed}: holds notes.txt" in err, err
    assert (other / "model.onnx").read_bytes() == b"another model" and (mixed / "notes.txt").read_text() == "mine"


def test_a_server_that_trickles_is_given_up_after_the_timeout_in_all(empty_cwd, monkeypatch, capsys):
    """#27 case 11: a server that sends one byte every 0.5 s kept every socket read alive, and a pull with
    --timeout 5 still ran after 120 s. The timeout is the pull's in all."""
    stop = threading.Event()
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)

    def trickle() -> None:
        conns = []
        while not stop.is_set():
            try:
                conn, _ = server.accept()
                conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n")
                conns.append(conn)
            except TimeoutError:
                pass
            for c in conns:
                try:
                    c.sendall(b"X")
                except OSError:
                    pass
            stop.wait(0.5)
        for c in conns:
            c.close()

    feeder = threading.Thread(target=trickle, daemon=True)
    feeder.start()
    try:
        monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{server.getsockname()[1]}")
        err = pull(capsys, empty_cwd / "out", "--timeout", "3")
    finally:
        stop.set()
        feeder.join(timeout=10)
        server.close()
    assert "gave no answer within 3 s" in err, err
    assert list(empty_cwd.iterdir()) == []
