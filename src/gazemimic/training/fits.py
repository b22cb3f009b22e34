"""A stage's fits side by side: each fit in one of `machine.processes` worker processes.

The train stage's fits (every fold and seed of every protocol, and the final fit) and the robustness
stage's are independent of each other, and each is small: one torch thread uses a core well, a second
thread on the same fit buys little (measured: the LSTM gains nothing, the Transformer 1.3-1.8x on a
quiet machine) and spins badly when anything else runs. Two fits on two cores, one thread each, use the
whole machine.

Nothing a fit computes depends on where it runs: it is seeded on its own (`fit.fit_one`), its data are
its fold's, and every process runs the same torch thread count, so a fit in a worker gives the same
bits as the same fit in the stage's process (tests/training/test_fits.py compares the two). So the
workers may take the fits in any order: the train stage starts its longest, the final fit, first (alone
at the end it left the other workers idle), and the stage takes the results in the order a one-process
run records them, so train.json, predictions.parquet and the MLflow runs come out the same.

Lightning logs each fit's epoch curves into a recorder, not into MLflow: the stage's process replays
them (same keys, values, steps and timestamps) into the fit's MLflow run when it takes the result, so
only one process writes the tracking store and a fit's run still holds its curves. With one process
(`machine.processes: 1`, under DDP, on an accelerator or several devices) the fits run in the stage's
process, one after another, when their results are taken, through the same recorder.

Workers are started with `spawn` (a fork of a process whose torch has started its OpenMP threads can
deadlock) and live as long as the stage's pool.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from gazemimic.errors import GazemimicError

if TYPE_CHECKING:
    from gazemimic.config import Params
    from gazemimic.models.checkpoint import Scaler
    from gazemimic.training.datamodule import FoldArrays


@dataclass(frozen=True)
class FitJob:
    """One fit (`fit.fit_one`'s arguments) and the raw windows to predict with its best weights."""

    arrays: FoldArrays
    model_name: str
    n_classes: int
    params: Params
    seed: int
    layout: dict | None = None
    scaler: Scaler | None = None
    predict: tuple[np.ndarray, ...] = ()
    keep_module: bool = False  # the final fit: its weights go into the checkpoint
    augmented: int = 0  # augmented copies drawn into its training part (for train.json's record)
    label: str = "fit"  # which fit, for the one line that says it failed: "scenario2 lstm time_block seed 0 fold 3"


@dataclass
class FitResult:
    info: dict
    scaler: Scaler
    proba: list[np.ndarray]  # one per FitJob.predict
    metrics: list[tuple[str, float, int, int]]  # (key, value, timestamp ms, step), as Lightning logged them
    hyperparams: dict[str, str]
    augmented: int = 0  # FitJob.augmented
    module: Any = None  # the fitted GazeClassifier (on the CPU) when FitJob.keep_module


def cores() -> int:
    """The CPU cores this process may run on (its affinity mask, not the host's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity on this OS
        return os.cpu_count() or 1


def processes_for(params: Params, jobs: int) -> int:
    """How many worker processes the fits of a stage get: none (in-process) where the fit itself is
    distributed or on an accelerator, else `machine.processes` (0 = one per core), at most one per job."""
    tp = params.train
    if tp.accelerator not in ("cpu",) or tp.strategy != "auto" or tp.devices not in (1, "1") or tp.num_nodes != 1:
        return 1
    wanted = params.machine.processes or cores()
    return max(1, min(wanted, jobs))


def threads_per_process(params: Params, processes: int) -> int:
    """`machine.threads`, or with 0 (torch's default, one per core) the cores shared out among the
    processes, so that processes x threads never exceeds the machine."""
    return params.machine.threads or max(1, cores() // processes)


def recorder():
    from lightning.fabric.utilities.logger import _convert_params, _flatten_dict
    from lightning.pytorch.loggers.logger import Logger, rank_zero_experiment
    from lightning.pytorch.utilities import rank_zero_only

    class Recorder(Logger):
        """Lightning's logger interface, keeping what a fit logs for the stage's process to replay."""

        def __init__(self) -> None:
            super().__init__()
            self.metrics: list[tuple[str, float, int, int]] = []
            self.hyperparams: dict[str, str] = {}

        @property
        def name(self) -> str:
            return "gazemimic"

        @property
        def version(self) -> str:
            return "0"

        @property
        @rank_zero_experiment
        def experiment(self) -> None:
            return None

        @rank_zero_only
        def log_hyperparams(self, params: Any, *args: Any, **kwargs: Any) -> None:
            # flattened and cut to 250 characters, as MLFlowLogger writes them
            for key, value in _flatten_dict(_convert_params(params)).items():
                self.hyperparams[key] = str(value)[:250]

        @rank_zero_only
        def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
            now = int(time.time() * 1000)
            for key, value in metrics.items():
                self.metrics.append((key, float(value), now, int(step or 0)))

    return Recorder()


def run_fit(job: FitJob) -> FitResult:
    """One fit and its predictions, in whichever process calls it."""
    from gazemimic.training import fit
    from gazemimic.training.module import predict_proba

    log = recorder()
    module, scaler, info = fit.fit_one(
        job.arrays,
        job.model_name,
        job.n_classes,
        job.params,
        seed=job.seed,
        logger=log,
        layout=job.layout,
        scaler=job.scaler,
    )
    proba = [predict_proba(module, scaler.transform(X)) for X in job.predict]
    check_finite(job, module, proba, info)
    return FitResult(
        info,
        scaler,
        proba,
        log.metrics,
        log.hyperparams,
        augmented=job.augmented,
        module=module if job.keep_module else None,
    )


def check_finite(job: FitJob, module, proba: list[np.ndarray], info: dict) -> None:
    """A fit whose weights or predictions are not finite (a learning rate that diverged) fails here, in
    one line naming the fit, before anything is written or scored (#27 case 9)."""
    import torch

    bad = [name for name, p in module.named_parameters() if not bool(torch.isfinite(p).all())]
    if bad or not all(np.isfinite(p).all() for p in proba):
        fit = job.params.train.pointer if job.layout is not None else job.params.train
        where = f"{len(bad)} weight tensor(s), first {bad[0]}" if bad else "its predictions"
        key = "train.pointer.lr" if job.layout is not None else "train.lr"
        raise GazemimicError(
            f"{job.label}: the fit diverged ({where} not finite after {info['epochs']} epoch(s), "
            f"{key} {fit.lr:g}): lower {key}"
        )


def _start_worker(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)


@dataclass
class _Deferred:
    """A fit of the in-process pool: its job made and run when its result is first taken."""

    make: Callable[[], FitJob]
    _result: FitResult | None = field(default=None, init=False)

    def result(self) -> FitResult:
        if self._result is None:
            self._result = run_fit(self.make())
        return self._result


class FitPool:
    """Fits run by `processes` workers (1: in this process, when each result is taken).

    A context manager: leaving it stops the workers, cancelling fits not yet started."""

    def __init__(self, params: Params, processes: int) -> None:
        self.processes = processes
        self.threads = threads_per_process(params, processes)
        self._executor: ProcessPoolExecutor | None = None

    def __enter__(self) -> FitPool:
        if self.processes > 1:
            import multiprocessing

            self._executor = ProcessPoolExecutor(
                max_workers=self.processes,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_worker,
                initargs=(self.threads,),
            )
        return self

    def __exit__(self, *exc: object) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def submit(self, job: FitJob) -> _Deferred | Future:
        if self._executor is None:
            return _Deferred(lambda: job)
        # a worker shows no progress bars: two processes' bars would overwrite each other's lines
        machine = job.params.machine.model_copy(update={"progress_bar": False, "threads": self.threads})
        quiet = job.params.model_copy(update={"machine": machine})
        return self._executor.submit(run_fit, FitJob(**{**job.__dict__, "params": quiet}))

    def start(self, make: Callable[[], FitJob]) -> _Deferred | Future:
        """A fit started ahead of the others (the longest, so that no worker idles at the end): submitted
        to a worker now; in this process, made and run only when its result is taken, as before."""
        return _Deferred(make) if self._executor is None else self.submit(make())

    def stream(self, jobs: Iterable[Callable[[], FitJob]]) -> Iterator[_Deferred | Future]:
        """Each job's handle, in order. A job is built (its arrays cut) and submitted only when it comes
        within 2 x processes of the one being taken: the workers never wait for work, and a stage never
        holds every fold's arrays at once."""
        makers = iter(jobs)
        ahead = 2 * self.processes if self._executor is not None else 1
        pending: deque[_Deferred | Future] = deque()

        def fill() -> None:
            for make in makers:
                pending.append(self.submit(make()))
                if len(pending) >= ahead:
                    return

        fill()
        while pending:
            handle = pending.popleft()
            fill()
            yield handle


def take(handle: _Deferred | Future) -> FitResult:
    """A submitted fit's result; a worker that died (killed, out of memory) is one clear error."""
    try:
        return handle.result()
    except BrokenProcessPool as e:
        raise GazemimicError(
            "a training worker process died (out of memory or killed?); rerun with machine.processes: 1 "
            "to fit in the stage's own process"
        ) from e


def replay(client, run_id: str | None, result: FitResult) -> None:
    """Into the fit's MLflow run: what Lightning's MLFlowLogger would have written during the fit."""
    if client is None or run_id is None:
        return
    from mlflow.entities import Metric

    from gazemimic import tracking

    if result.hyperparams:
        tracking.log_params(client, run_id, result.hyperparams)
    metrics = [Metric(key, value, stamp, step) for key, value, stamp, step in result.metrics]
    for start in range(0, len(metrics), 1000):  # MLflow's log_batch takes at most 1,000 metrics a call
        client.log_batch(run_id, metrics=metrics[start : start + 1000])
