"""MLflow plumbing: which store, which experiment, and what every run records about its provenance.

MLflow >= 3.13 refuses the old file store, and Lightning's MLFlowLogger defaults to one, so the
tracking URI is always passed explicitly: `MLFLOW_TRACKING_URI` when set (a server), else the
embedded sqlite store `mlflow.db` at the project root, with its artifacts in `mlartifacts/` beside it.

The project root is the repository the pipeline belongs to, never a temporary copy of it: DVC sets
`DVC_ROOT` for every stage it runs, and for an experiment (`dvc exp run`, `--queue`, `--temp`) it is
the repository the experiment was started from, while the stage itself runs in a throwaway workspace
under `<root>/.dvc/tmp/exps/` that has no git-ignored files and is deleted afterwards. So a queued
experiment logs to the project's one store, like `dvc repro` does. A relative sqlite path in
`MLFLOW_TRACKING_URI` is taken relative to the project root for the same reason.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import subprocess
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit, urlunsplit

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"  # relative: resolved against project_root()
LOCAL_ARTIFACTS = Path("mlartifacts")  # the sqlite store's artifacts, under project_root()
EXPERIMENT_WORKSPACES = (".dvc", "tmp", "exps")  # where DVC makes the workspaces of queued/temp experiments
# set by DVC for the stages of an experiment (dvc/env.py), never for `dvc repro`
EXPERIMENT_ENV = ("DVC_EXP_NAME", "DVC_EXP_BASELINE_REV")


def project_root() -> Path:
    """The repository whose store this is: `DVC_ROOT` (set by DVC for each stage; for an experiment
    the repository it was queued from), else the repository above a DVC experiment workspace
    (<root>/.dvc/tmp/exps/...) the working directory lies in, else the working directory."""
    env = os.environ.get("DVC_ROOT")
    if env and Path(env).is_dir():
        return Path(env).resolve()
    cwd = Path.cwd().resolve()
    parts = cwd.parts
    n = len(EXPERIMENT_WORKSPACES)
    for i in range(len(parts) - n, 0, -1):
        if parts[i : i + n] == EXPERIMENT_WORKSPACES:
            return Path(*parts[:i])
    return cwd


def anchored(uri: str, root: Path | None = None) -> str:
    """`uri` with a relative sqlite path made absolute under the project root (sqlite:///mlflow.db ->
    sqlite:////<root>/mlflow.db); any other URI as it is."""
    prefix = "sqlite:///"
    if not uri.startswith(prefix) or uri.startswith(prefix + "/"):
        return uri
    path, sep, query = uri[len(prefix) :].partition("?")
    if not path or path == ":memory:":
        return uri
    return f"{prefix}{((root or project_root()) / path).as_posix()}{sep}{query}"


def tracking_uri() -> str:
    """`MLFLOW_TRACKING_URI`, else the project's sqlite store; a relative sqlite path is anchored at
    project_root()."""
    return anchored(os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI)


def checked_store(uri: str, *, must_exist: bool = False) -> str:
    """`uri`, after a look at a local sqlite store before anything is registered or moved there: one
    line when it cannot be read (locked by another process, damaged, not a database), or when it does
    not exist and `must_exist` (opening one creates it empty: a command that only moves what was
    registered, register --promote, must not leave an empty store behind; #27 case 18)."""
    import sqlite3

    from gazemimic.errors import GazemimicError

    prefix = "sqlite:///"
    if not uri.startswith(prefix):
        return uri  # a server answers for itself
    path = Path(uri[len(prefix) :].partition("?")[0])
    if path.as_posix() == ":memory:" or not path.exists():
        if must_exist and path.as_posix() != ":memory:":
            raise GazemimicError(
                f"no MLflow store at {safe_uri(uri)}: nothing was registered there (gazemimic register, "
                "or dvc repro, first; or set MLFLOW_TRACKING_URI to the store that has the models)"
            )
        return uri
    try:
        # a URI, for mode=ro; as_uri percent-encodes a path with ?, # or % in it
        with contextlib.closing(sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=5.0)) as db:
            db.execute("SELECT name FROM sqlite_master LIMIT 1").fetchall()
    except sqlite3.Error as exc:
        raise GazemimicError(_store_message(uri, str(exc))) from None
    return uri


def _store_message(uri: str, what: str) -> str:
    hint = ""
    if "locked" in what:
        hint = ": another process holds it (wait for it; or use an MLflow server, MLFLOW_TRACKING_URI=http://...)"
    elif "not a database" in what or "malformed" in what:
        hint = ": the file is damaged or not an MLflow store (restore it, or point MLFLOW_TRACKING_URI elsewhere)"
    return f"the MLflow store {safe_uri(uri)} cannot be used: {what}{hint}"


def store_failure(exc: BaseException) -> str | None:
    """One line for an error of the MLflow store's database (locked, not a database, an old schema), or
    None for any other error. SQLAlchemy is looked up, not imported: an error of its kind exists only
    once it was loaded."""
    import sys

    sa = sys.modules.get("sqlalchemy.exc")
    if sa is None or not isinstance(exc, sa.SQLAlchemyError):
        return None
    cause = getattr(exc, "orig", None) or exc
    what = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
    return _store_message(tracking_uri(), what)


def artifacts_root() -> Path:
    return project_root() / LOCAL_ARTIFACTS


def dvc_experiment() -> dict[str, str] | None:
    """{name, baseline_rev} when this process runs a stage of a DVC experiment (`dvc exp run`,
    queued, temp or in the workspace); None for `dvc repro` or a command run by hand."""
    if not any(os.environ.get(k) for k in EXPERIMENT_ENV):
        return None
    return {"name": os.environ.get("DVC_EXP_NAME", ""), "baseline_rev": os.environ.get("DVC_EXP_BASELINE_REV", "")}


def client(uri: str | None = None):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri or tracking_uri())


def experiment_id(mlflow_client, name: str) -> str:
    """The experiment's id, creating it on first use. A local sqlite store keeps artifacts in
    <project root>/mlartifacts; a server decides for itself (its proxied artifact store)."""
    exp = mlflow_client.get_experiment_by_name(name)
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            mlflow_client.restore_experiment(exp.experiment_id)
        return exp.experiment_id
    location = None
    if mlflow_client.tracking_uri.startswith("sqlite:"):
        location = artifacts_root().as_uri()
    return mlflow_client.create_experiment(name, artifact_location=location)


# every tracked path of the repository but DVC's lock files (pathspecs relative to the top, from any sub-folder)
_SOURCE = (":/", ":(top,exclude,glob)**/dvc.lock")


def git_commit(root: Path | None = None) -> str:
    """HEAD of the repository at `root` (the working directory's by default), with "-dirty" when
    tracked files other than dvc.lock differ from it; "" outside git (or without git). dvc.lock is DVC's
    record of the run in progress (rewritten as each stage ends), not a source of it."""
    where = ["-C", str(root)] if root is not None else []
    try:
        out = subprocess.run(["git", *where, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if out.returncode != 0:
            return ""
        dirty = subprocess.run(
            ["git", *where, "status", "--porcelain", "--untracked-files=no", "--", *_SOURCE],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def commit_sha(commit: str) -> str:
    """The bare commit of a git_commit() value ("abc...-dirty" -> "abc..."); "" for "" (or anything else)
    (what MLflow's `mlflow.source.git.commit` tag takes: a commit, not a state)."""
    sha = (commit or "").removesuffix("-dirty")
    return sha if re.fullmatch(r"[0-9a-f]{7,64}", sha) else ""


def file_md5(path: Path) -> str:
    """The content hash DVC records for a file output (dvc.lock `md5`)."""
    h = hashlib.md5()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def flatten(prefix: str, value: Any) -> dict[str, str]:
    """Nested params -> {"train.lr": "0.001", ...} for mlflow params."""
    if isinstance(value, dict):
        out: dict[str, str] = {}
        for k, v in value.items():
            out.update(flatten(f"{prefix}.{k}" if prefix else str(k), v))
        return out
    return {prefix: str(value)}


def log_params(mlflow_client, run_id: str, params: dict[str, str]) -> None:
    from mlflow.entities import Param

    items = [Param(k, v[:6000]) for k, v in params.items()]
    for start in range(0, len(items), 100):
        mlflow_client.log_batch(run_id, params=items[start : start + 100])


def log_metrics(mlflow_client, run_id: str, metrics: dict[str, float], step: int = 0) -> None:
    import time

    from mlflow.entities import Metric

    now = int(time.time() * 1000)
    items = [Metric(k, float(v), now, step) for k, v in metrics.items() if v == v]  # NaN has no place in MLflow
    for start in range(0, len(items), 500):
        mlflow_client.log_batch(run_id, metrics=items[start : start + 500])


# --- MLflow plumbing: the registry stages' (register, promote, pull) and the score logging's ---


@contextmanager
def no_progress_bars():
    """MLflow draws a progress bar per artifact download (on stderr): not for one-line CLI output.
    A user's own MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR wins."""
    key = "MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"
    if key in os.environ:
        yield
        return
    os.environ[key] = "false"
    try:
        yield
    finally:
        os.environ.pop(key, None)


@contextmanager
def using_uri(uri: str):
    """Point MLflow's process-wide tracking and registry URIs (which `mlflow.onnx.log_model` reads) at
    `uri`, and put back what was there before, so that a later MLFLOW_TRACKING_URI still counts."""
    import mlflow
    from mlflow.tracking._model_registry import utils as registry_utils
    from mlflow.tracking._tracking_service import utils as tracking_utils

    old_tracking = getattr(tracking_utils, "_tracking_uri", None)
    old_registry = getattr(registry_utils, "_registry_uri", None)
    # the setters also write (and unset) these environment variables
    old_env = {k: os.environ.get(k) for k in ("MLFLOW_TRACKING_URI", "MLFLOW_REGISTRY_URI")}
    mlflow.set_tracking_uri(uri)
    mlflow.set_registry_uri(uri)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(old_tracking)  # type: ignore[arg-type]  # None (none was set) unsets it
        registry_utils._registry_uri = old_registry
        for key, value in old_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def registry_client(uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri, registry_uri=uri)  # the registry lives in the tracking store


def safe_uri(uri: str) -> str:
    """The tracking URI without credentials (user:password@host), for logs and registry.json."""
    parts = urlsplit(uri)
    if parts.username or parts.password:
        host = parts.hostname or ""
        netloc = f"{host}:{parts.port}" if parts.port else host
        return urlunsplit(parts._replace(netloc=netloc))
    return uri
