"""`gazemimic pull-model`: the version an alias points at (ONNX + card), refused unless the file's sha256
matches both its card and the registry's tag.

It only reads: an sqlite store must already be an MLflow registry (it is opened read-only first, so that
MLflow never creates one), and a server gets `timeout` seconds in all, each request no more than what is
left of it and none retried.
"""

from __future__ import annotations

import logging
import math
import os
import re
import shutil
import sqlite3
import tempfile
import time
from collections.abc import Callable
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from gazemimic.artifacts import CARD, ONNX, write_json
from gazemimic.errors import GazemimicError
from gazemimic.export.registry import (
    CARD_IN_MODEL,
    registered_model_name,
)
from gazemimic.tracking import no_progress_bars, registry_client, safe_uri

log = logging.getLogger("gazemimic.registry")


PULL_SCHEMES = ("sqlite", "http", "https")  # the embedded store or a server: what tracking.tracking_uri() documents


REGISTRY_TABLES = {"registered_models", "model_versions", "registered_model_aliases"}


def pull_model(scenario: str, alias: str, out_dir: Path, *, timeout: float = 30.0) -> Path:
    """Fetch `gazemimic-<scenario>@<alias>` (model.onnx + model.json) into out_dir; returns the ONNX path.

    The download is checked before anything is written to out_dir: the file's sha256 must match its
    card and the registry's `onnx_sha256` tag, else GazemimicError (one line) and out_dir is untouched.
    Before the registry is asked anything, out_dir must be (or be creatable as) a writable folder and
    the tracking URI a store this can read (see the module doc); a server gets `timeout` seconds in all.
    """
    from gazemimic import tracking

    out_dir = Path(out_dir)
    uri = tracking.tracking_uri()
    _check_out(out_dir)
    _check_not_another_model(out_dir, registered_model_name(scenario))
    _check_store(uri)
    with no_progress_bars(), _http_budget(uri, timeout) as step:
        return _pull_model(scenario, alias, out_dir, uri, timeout, step)


def _check_out(out_dir: Path) -> None:
    try:
        if out_dir.exists() and not out_dir.is_dir():
            raise GazemimicError(f"{out_dir}: not a folder (--out is the folder for model.onnx and model.json)")
        base = out_dir.absolute()
        while not base.exists():  # the folder that mkdir will write in
            base = base.parent
        if not base.is_dir():
            raise GazemimicError(f"{out_dir}: {base} is not a folder")
        if not os.access(base, os.W_OK | os.X_OK):
            raise GazemimicError(f"{out_dir}: cannot write in {base}")
    except OSError as exc:
        raise GazemimicError(f"{out_dir}: {exc.strerror or exc}") from None


PULLED = "pulled.json"  # what pull-model writes beside the model: which registered version it is


def _check_not_another_model(out_dir: Path, name: str) -> None:
    """--out is empty, or holds what an earlier pull of the same registered model left (#27 case 17: the
    ONNX and card of another model were silently replaced)."""
    import json

    if not out_dir.is_dir():
        return
    entries = sorted(p.name for p in out_dir.iterdir())
    if not entries:
        return
    others = [e for e in entries if e not in (ONNX, CARD, PULLED)]
    try:
        pulled = json.loads((out_dir / PULLED).read_text(encoding="utf-8")).get("registered_model")
    except (OSError, ValueError, AttributeError):
        pulled = None
    if others or pulled != name:
        listed = ", ".join(others[:3]) + (" ..." if len(others) > 3 else "")
        what = listed if others else f"a model not pulled as {name}"
        raise GazemimicError(
            f"{out_dir}: holds {what}: pull-model writes into an empty folder, or one it pulled {name} into"
        )


def _check_store(uri: str) -> None:
    scheme = urlsplit(uri).scheme.lower()
    if scheme not in PULL_SCHEMES:
        # a database server or a plugin store could hold the call for as long as its driver likes
        raise GazemimicError(
            f"MLFLOW_TRACKING_URI {safe_uri(uri)}: not a store pull-model reads "
            "(sqlite:///PATH, http://HOST:PORT or https://HOST:PORT)"
        )
    if scheme == "sqlite":
        _check_sqlite(uri)


def _check_sqlite(uri: str) -> None:
    """MLflow opens an sqlite store read-write: it creates a missing file and its folders, and builds
    its tables in a file that lacks them. So the file is looked at read-only first."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        database = make_url(uri).database  # the path MLflow would open
    except ArgumentError:
        database = None
    if not database or database == ":memory:":
        raise GazemimicError(f"MLFLOW_TRACKING_URI {uri}: names no sqlite file (sqlite:///PATH)")
    path = Path(database).absolute()
    if not path.is_file():
        raise GazemimicError(
            f"no registry at {path}: run gazemimic register first, or set MLFLOW_TRACKING_URI to the tracking server"
        )
    try:
        with closing(sqlite3.connect(f"{path.as_uri()}?mode=ro", uri=True)) as con:
            tables = {row[0] for row in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error as exc:
        raise GazemimicError(f"{path}: not a readable sqlite store ({exc})") from None
    if not REGISTRY_TABLES <= tables:
        raise GazemimicError(
            f"{path}: not an MLflow model registry (no registered models in it): run gazemimic "
            "register first, or set MLFLOW_TRACKING_URI to the tracking server"
        )


@contextmanager
def _http_budget(uri: str, timeout: float):
    """Yields step(what), to call before each request to a tracking server.

    MLflow retries a refused connection for minutes (7 retries, exponential backoff) and lets each
    request wait 120 s. Here no request is retried and each may wait only what is left of `timeout`,
    so a pull ends within about `timeout`. MLflow reads both variables at every request; the caller's
    values are put back afterwards. An sqlite store has nothing to wait for."""
    if urlsplit(uri).scheme.lower() not in ("http", "https"):
        yield lambda what: None
        return
    keys = ("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "MLFLOW_HTTP_REQUEST_TIMEOUT")
    saved = {k: os.environ.get(k) for k in keys}
    deadline = time.monotonic() + timeout

    def step(what: str) -> None:
        left = deadline - time.monotonic()
        if left <= 0:
            raise GazemimicError(
                f"{safe_uri(uri)}: the MLflow server gave no answer within {timeout:g} s (before {what}; --timeout)"
            )
        os.environ["MLFLOW_HTTP_REQUEST_TIMEOUT"] = str(math.ceil(left))  # MLflow takes whole seconds

    os.environ["MLFLOW_HTTP_REQUEST_MAX_RETRIES"] = "0"
    try:
        yield step
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _unreachable(exc: BaseException | None, uri: str, timeout: float) -> str | None:
    """The one line for a request that got no answer, found in the chain under MLflow's exception; else None."""
    import requests
    from urllib3.exceptions import NewConnectionError
    from urllib3.exceptions import TimeoutError as NoAnswer

    chain: list[BaseException] = []
    while exc is not None and exc not in chain:
        chain.append(exc)
        exc = exc.__cause__ or exc.__context__
    # (urllib3 makes it a TimeoutError too)
    refused: list[BaseException] = [e for e in chain if isinstance(e, NewConnectionError)]
    if not refused and any(isinstance(e, (NoAnswer, requests.exceptions.Timeout)) for e in chain):
        return f"{safe_uri(uri)}: the MLflow server gave no answer within {timeout:g} s (--timeout)"
    failed = refused or [e for e in chain if isinstance(e, requests.exceptions.ConnectionError)]
    if not failed:
        return None
    errno = re.search(r"\[Errno -?\d+\] ([^'\")]+)", str(failed[0]))
    reason = errno.group(1).strip() if errno else type(chain[-1]).__name__
    return f"cannot reach the MLflow server at {safe_uri(uri)} ({reason}): is it running? (MLFLOW_TRACKING_URI)"


def _fetch(name: str, alias: str, uri: str, timeout: float, step: Callable[[str], None], tmp: Path):
    """The registry's part of a pull: (model version, ONNX path, card path), downloaded under `tmp`."""
    import mlflow
    from mlflow.exceptions import MlflowException

    client = registry_client(uri)
    step("the alias lookup")
    try:
        mv = client.get_model_version_by_alias(name, alias)
    except MlflowException as exc:
        first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
        raise GazemimicError(
            _unreachable(exc, uri, timeout)
            or f"{name}@{alias}: no such registered model version at {safe_uri(uri)} ({first})"
        ) from None
    where = f"{name}@{alias} (version {mv.version})"
    try:
        step("the download")
        source = client.get_model_version_download_uri(name, mv.version)
        step("the download")
        local = Path(mlflow.artifacts.download_artifacts(artifact_uri=source, dst_path=str(tmp), tracking_uri=uri))
    except (MlflowException, OSError) as exc:
        raise GazemimicError(
            _unreachable(exc, uri, timeout) or f"{where}: download failed: {str(exc).strip().splitlines()[0][:300]}"
        ) from None
    onnx_path, card_path = local / ONNX, local / CARD_IN_MODEL
    if not card_path.exists():  # a version logged without the card inside: the run's model.json
        try:
            step("the model card's download")
            card_path = Path(
                mlflow.artifacts.download_artifacts(
                    run_id=mv.run_id, artifact_path=CARD, dst_path=str(tmp / "run"), tracking_uri=uri
                )
            )
        except (MlflowException, OSError) as exc:
            raise GazemimicError(
                _unreachable(exc, uri, timeout)
                or f"{where}: no model card (model.json) in the registered model or its run"
            ) from None
    return mv, onnx_path, card_path


def _within_total(timeout: float | None, fetch: Callable[[], Any], uri: str) -> Any:
    """fetch() within `timeout` seconds in all (#27 case 11): the HTTP timeout bounds each socket read,
    and a server that trickles a byte every half second never trips it. The fetch runs in a thread the
    caller stops waiting for at the deadline; it writes only under its own temporary folder, never in
    --out, and the process does not wait for it."""
    import threading

    if timeout is None:
        return fetch()
    result: list[Any] = []
    failure: list[BaseException] = []

    def run() -> None:
        try:
            result.append(fetch())
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread as it is
            failure.append(exc)

    worker = threading.Thread(target=run, name="gazemimic-pull", daemon=True)
    worker.start()
    worker.join(timeout + 1.0)  # the per-request budget ends first when the server answers at all
    if worker.is_alive():
        raise GazemimicError(
            f"{safe_uri(uri)}: the MLflow server gave no answer within {timeout:g} s in all (--timeout)"
        )
    if failure:
        raise failure[0]
    return result[0]


def _pull_model(
    scenario: str, alias: str, out_dir: Path, uri: str, timeout: float, step: Callable[[str], None]
) -> Path:
    from gazemimic.runtime.card import verified_card

    name = registered_model_name(scenario)
    tmp = Path(tempfile.mkdtemp(prefix="gazemimic-pull-"))
    try:
        mv, onnx_path, card_path = _within_total(
            timeout if urlsplit(uri).scheme.lower() in ("http", "https") else None,
            lambda: _fetch(name, alias, uri, timeout, step, tmp),
            uri,
        )
        where = f"{name}@{alias} (version {mv.version})"
        if not onnx_path.exists():
            raise GazemimicError(f"{where}: the registered model has no model.onnx")
        try:
            card = verified_card(onnx_path, card_path)
        except GazemimicError as exc:
            text = str(exc).replace(str(onnx_path), ONNX).replace(str(card_path), CARD)
            raise GazemimicError(f"{where}: {text}") from None
        tagged = mv.tags.get("onnx_sha256")
        if tagged and tagged != card.onnx_sha256:
            raise GazemimicError(
                f"{where}: the card's sha256 {card.onnx_sha256} is not the registered {tagged}: "
                "the model and its card were replaced; refusing it"
            )
        provenance = {
            "registered_model": name,
            "alias": alias,
            "version": str(mv.version),
            "run_id": mv.run_id,
            "tracking_uri": safe_uri(uri),
            "model": card.model,
            "onnx_sha256": card.onnx_sha256,
        }
        try:  # out_dir was checked up front; this is for what changed since (a full disk, a folder in the way)
            out_dir.mkdir(parents=True, exist_ok=True)
            for src, dst in ((onnx_path, out_dir / ONNX), (card_path, out_dir / CARD)):
                part = dst.with_name(f".{dst.name}.part")
                shutil.copyfile(src, part)
                os.replace(part, dst)
            write_json(out_dir / PULLED, provenance)
        except OSError as exc:
            raise GazemimicError(f"{out_dir}: cannot write the pulled model: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    final = out_dir / ONNX
    verified_card(final)  # what lies in out_dir now is what was checked
    return final
