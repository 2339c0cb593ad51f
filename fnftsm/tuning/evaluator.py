"""What runs a study's cases: one executor kept open across trials, cases submitted one by one, collected later.

:class:`Evaluator` starts its backend once (a process pool, a local Dask cluster or a client of a cluster
at an address) and runs cases on it asynchronously: :meth:`Evaluator.submit` sends a trial's K cases as K
separate tasks and returns at once, :meth:`Evaluator.gather` waits for their records. That lets the study
driver (:meth:`fnftsm.tuning.Tuner.optimize`) keep several trials in flight, so the workers always have a
queued case when one finishes and the driver asks and tells Optuna while they compute.

Every record carries ``ran_unix_s``, the wall-clock interval [s since the epoch] the worker ran it in. A
worker that dies (killed, out of memory) breaks a process pool: a new pool is started and every case in
flight runs once more; a case lost twice gets an error record whose type says so (``BrokenProcessPool``,
or Dask's ``KilledWorker``), which the driver does not count as a trial.
"""

from __future__ import annotations

import concurrent.futures
import os
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from fnftsm._interrupts import STOP, die_with_parent
from fnftsm.errors import ParameterError, require
from fnftsm.studies.case import Case
from fnftsm.studies.executor import (
    EXECUTORS,
    check_workers,
    close_pool,
    error_record,
    process_pool,
    run_indexed,
    warm_compiled_code,
)

__all__ = ["Batch", "Evaluator"]

#: Exceptions that mean a worker was lost rather than that the case failed: a dead process or Dask
#: worker, a cancelled future (a lost scheduler connection), a worker told to stop by a signal.
LOST_WORKER = frozenset(
    {"BrokenProcessPool", "KilledWorker", "CancelledError", "FutureCancelledError", "SimulationInterrupted"}
)


def run_timed(index: int, case: Case, keep_result: bool) -> dict[str, Any]:
    """The task a worker runs: the case's record (errors recorded) with the interval it ran in (``ran_unix_s``)."""
    start = time.time()
    record = run_indexed(index, case, keep_result)
    record["ran_unix_s"] = [start, time.time()]
    return record


@dataclass(eq=False)
class _Task:
    index: int
    case: Case
    keep: bool
    future: Any = None  # None: not started (serial runs it when gathered)
    generation: int = 0  # which process pool the future belongs to
    tries: int = 1


@dataclass(eq=False)
class Batch:
    """Cases submitted together (a trial's K cases); :meth:`Evaluator.gather` returns their records in order."""

    tasks: list[_Task]


class Evaluator:
    """Runs cases on one executor kept open across trials (a pool or cluster is started once).

    Args:
        executor: ``"serial"``, ``"process"`` or ``"dask"`` (a ``LocalCluster``, or the cluster at
            ``scheduler``).
        workers: worker processes for ``"process"`` and a local ``"dask"`` (default 2).
        scheduler: address of a running Dask scheduler (``tcp://host:8786``); implies ``"dask"``.
    """

    def __init__(self, executor: str = "serial", workers: int | None = None, scheduler: str | None = None) -> None:
        if scheduler is not None:
            executor = "dask"
        if executor not in EXECUTORS:
            raise ParameterError(f"executor = {executor!r} is unknown; valid executors: {', '.join(EXECUTORS)}")
        check_workers(workers)
        if executor == "serial" and workers not in (None, 1):
            raise ParameterError(f"workers = {workers!r} needs --executor process or dask")
        self.kind = executor
        self.workers = 1 if executor == "serial" else int(workers or 2)
        self.scheduler = scheduler
        self._backend: Any = None
        self._owned: list[Any] = []
        self._generation = 0
        self._live: set[_Task] = set()
        self._warm = False  # the compiled step loaded in this process before the pool forks its workers

    def __enter__(self) -> Evaluator:
        self._start()
        return self

    def _start(self) -> None:
        if self.kind == "process":
            self._backend = process_pool(self.workers)
            self._owned.append(self._backend)
        elif self.kind == "dask":
            distributed = require("distributed", "dask", "the Dask executor")
            if self.scheduler is not None:
                client = distributed.Client(self.scheduler, timeout=30)
                self.workers = max(1, len(client.scheduler_info().get("workers", {})))
            else:
                import logging

                cluster = distributed.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # any free port (None still serves one on 8787)
                    silence_logs=logging.ERROR,
                )
                self._owned.append(cluster)
                client = distributed.Client(cluster)
                client.run(die_with_parent, os.getpid())  # the workers are this process's grandchildren: tie them
            self._owned.insert(0, client)
            self._backend = client

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self._close(kill=exc_type is not None)  # stopping early (Ctrl-C, an error): running cases are not awaited
        self._live.clear()

    def _close(self, kill: bool = False) -> None:
        for obj in self._owned:
            try:
                if isinstance(obj, concurrent.futures.ProcessPoolExecutor):
                    close_pool(obj, kill=kill)
                else:  # a Dask client (close, never shutdown: that would stop a user's cluster) or cluster
                    obj.close()
            except Exception:  # closing is best effort: the work is already stored
                pass
        self._owned.clear()
        self._backend = None

    @property
    def description(self) -> str:
        """What runs the cases."""
        if self.kind == "dask" and self.scheduler:
            return f"dask({self.scheduler})"
        return self.kind if self.kind == "serial" else f"{self.kind}({self.workers} workers)"

    @property
    def window(self) -> int:
        """Trials a study keeps in flight: 1 serially, else one more than the workers (a queued case each)."""
        return 1 if self.kind == "serial" else self.workers + 1

    # -- asynchronous cases --------------------------------------------------------------------------------

    def submit(self, cases: Sequence[Case], keep_results: bool = False) -> Batch:
        """Start the cases (one task each) and return at once; serially they run when gathered."""
        batch = Batch([_Task(i, case, keep_results) for i, case in enumerate(cases)])
        if self.kind == "process" and not self._warm:  # workers fork at the first submit: they inherit it
            warm_compiled_code([(t.index, t.case) for t in batch.tasks])
            self._warm = True
        for task in batch.tasks:
            self._launch(task)
        return batch

    def _launch(self, task: _Task) -> None:
        if self.kind == "serial":
            return
        if self._backend is None:
            raise ParameterError(f"the {self.kind} evaluator is not started: use it as `with Evaluator(...) as ev:`")
        if self.kind == "process":
            try:
                task.future = self._backend.submit(run_timed, task.index, task.case, task.keep)
            except concurrent.futures.process.BrokenProcessPool:  # a worker died since the last submit
                self._new_pool()
                task.future = self._backend.submit(run_timed, task.index, task.case, task.keep)
        else:  # pure=False: two equal cases are two runs (their records differ in wall time and worker)
            task.future = self._backend.submit(run_timed, task.index, task.case, task.keep, pure=False)
        task.generation = self._generation
        self._live.add(task)

    def gather(self, batch: Batch) -> list[dict[str, Any]]:
        """The batch's records, in order (a case that raises gives a record with status ``"error"``)."""
        try:
            return [self._record(task) for task in batch.tasks]
        finally:
            self._live.difference_update(batch.tasks)

    def cancel(self, batch: Batch) -> None:
        """Cancel the batch's cases that have not started (running ones finish; their records are dropped)."""
        for task in batch.tasks:
            if task.future is not None:
                task.future.cancel()
        self._live.difference_update(batch.tasks)

    def run(self, cases: Sequence[Case], keep_results: bool = False) -> list[dict[str, Any]]:
        """The cases' records, in order: :meth:`submit` then :meth:`gather`."""
        return self.gather(self.submit(cases, keep_results))

    def _record(self, task: _Task) -> dict[str, Any]:
        while True:
            if task.future is None:
                return run_timed(task.index, task.case, task.keep)
            try:
                with STOP.waiting():  # SIGINT/SIGTERM end the wait at once (see StopRequest)
                    return dict(task.future.result())
            except Exception as exc:  # the worker died (BrokenProcessPool, KilledWorker) or the task did not pickle
                if type(exc).__name__ in LOST_WORKER and self.kind == "process" and task.tries < 2:
                    self._restart(task)
                    continue
                return error_record(task.index, task.case, exc, traceback.format_exc())

    def _restart(self, task: _Task) -> None:
        """The task's worker was lost: a new pool if its pool is the current one, and the task once more on it."""
        if task.generation == self._generation:
            self._new_pool()  # runs the task again with the others in flight
        if task.generation < self._generation:  # gathered after the pool that ran it was replaced
            task.tries += 1
            self._launch(task)

    def _new_pool(self) -> None:
        """A worker died and broke the pool: start a new one and run every unfinished case in flight on it again.

        The broken pool's surviving workers are killed, not awaited: one still sending a result that the
        pool no longer reads blocks on the full pipe, and waiting for it hung the shutdown (one run in a few
        of ``test_lost_worker_is_replaced``). Every case they held runs again on the new pool.
        """
        self._close(kill=True)
        self._generation += 1
        self._start()
        for other in list(self._live):
            if other.generation < self._generation and not _succeeded(other.future):
                other.tries += 1
                self._launch(other)


def _succeeded(future: Any) -> bool:
    return bool(future.done() and not future.cancelled() and future.exception() is None)
