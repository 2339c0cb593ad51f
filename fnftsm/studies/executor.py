"""The one executor of studies and tuning: cases run serially, on a process pool or on a Dask cluster.

:class:`Evaluator` starts its backend once (a process pool, a local Dask cluster, a client of the cluster
at an address) or uses one the caller owns (a ``concurrent.futures.Executor`` or a Dask client, never
closed here), and runs cases on it asynchronously: :meth:`Evaluator.submit` sends a batch of cases as one
task each and returns at once; :meth:`Evaluator.completed` yields their records as they finish,
:meth:`Evaluator.gather` returns them in order. A study (:func:`execute`) runs one batch; the tuning driver
(:meth:`fnftsm.tuning.Tuner.optimize`) keeps several trials' batches in flight on one executor, so a worker
that finishes a case finds the next one queued.

A worker receives a :class:`~fnftsm.studies.case.Case` (a few hundred bytes), calls
:func:`~fnftsm.studies.worker.run_case` and sends back the record with ``index`` and ``ran_unix_s`` (the
wall-clock interval it ran in, s since the epoch); robots never cross a process boundary. Dask is imported
only for a Dask executor.

One stop mechanism (:data:`fnftsm._interrupts.STOP`) for every backend: serially, the case running in this
process stops at its current step and the interrupt propagates (it is never recorded as a failed case); on
a pool or a cluster, SIGINT/SIGTERM end the wait for the next record at once. The pools and clusters this
module starts are closed when the ``with`` block ends, their workers killed (not awaited) when it ends by
an exception; each worker dies with its parent (``PR_SET_PDEATHSIG``), so no child outlives it.

One lost-worker policy: a worker that dies (killed, out of memory) breaks a process pool; a new pool is
started and every case in flight runs once more; a case lost twice gets an error record whose type says
so (``BrokenProcessPool``, or Dask's ``KilledWorker``; see :data:`LOST_WORKER`).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import os
import signal
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from fnftsm._interrupts import STOP, die_with_parent
from fnftsm._progress import Progress
from fnftsm.errors import CaseFailedError, DaskConnectionError, ParameterError, require
from fnftsm.studies.case import Case
from fnftsm.studies.worker import run_case

__all__ = [
    "EXECUTORS",
    "LOST_WORKER",
    "MAX_WORKERS_PER_CPU",
    "Batch",
    "CaseFailedError",
    "Evaluator",
    "check_workers",
    "cpu_count",
    "execute",
]

#: Executor names accepted as strings (a scheduler address, a ``concurrent.futures.Executor`` or a
#: ``dask.distributed.Client`` are accepted too).
EXECUTORS = ("serial", "process", "dask")
#: Address schemes accepted as a Dask scheduler address (``"tcp://host:8786"``).
_SCHEDULER_SCHEMES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")
#: Longest wait for a Dask scheduler given by address [s].
DASK_CONNECT_TIMEOUT = 10.0
#: Most worker processes per CPU of this machine (process pools and local Dask clusters): more only
#: compete for memory (100,000 asked for once forked ~4,500 processes and took 24 GiB before the OOM killer).
MAX_WORKERS_PER_CPU = 4
#: Exceptions that mean a worker was lost rather than that the case failed: a dead process or Dask
#: worker, a cancelled future (a lost scheduler connection), a worker told to stop by a signal.
LOST_WORKER = frozenset(
    {"BrokenProcessPool", "KilledWorker", "CancelledError", "FutureCancelledError", "SimulationInterrupted"}
)


def cpu_count() -> int:
    """The CPUs this process may run on (its affinity mask, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: Any, name: str = "workers") -> int | None:
    """``workers`` checked: None, or a positive integer of at most ``MAX_WORKERS_PER_CPU`` x the CPUs.

    Raises:
        ParameterError: naming ``name`` (e.g. ``"--workers"``), the value, the bound and the fix.
    """
    if workers is None:
        return None
    said = f"{name} {workers!r}" if name.startswith("-") else f"{name} = {workers!r}"
    try:
        ok = not isinstance(workers, bool) and int(workers) == workers and workers >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ParameterError(f"{said} must be a positive integer number of worker processes")
    bound = MAX_WORKERS_PER_CPU * cpu_count()
    if workers > bound:
        raise ParameterError(
            f"{said} is more than {MAX_WORKERS_PER_CPU} x {cpu_count()} CPUs = {bound} worker processes, the bound "
            f"on this machine; give {bound} or fewer (a Dask scheduler address spreads the work over more machines)"
        )
    return int(workers)


def _pool_worker(parent_pid: int) -> None:
    """Initializer of every fnftsm pool worker: it dies with its parent and leaves Ctrl-C to it.

    SIGINT is ignored in the worker: Ctrl-C reaches the whole process group, and the parent, which
    owns the study, decides what stops (it kills its workers when it stops early). SIGTERM keeps its
    default meaning, whatever handler the fork copied: the pool terminates its workers with it when one
    of them died, and waits for them (a worker whose case stopped gracefully instead hung the pool).
    """
    die_with_parent(parent_pid)
    STOP.detach()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def close_pool(pool: concurrent.futures.ProcessPoolExecutor, *, kill: bool = False) -> None:
    """Shut ``pool`` down; ``kill``: first SIGKILL its workers (stopping early: a running case is not waited for).

    A broken pool (a worker died) has its workers killed too: a survivor still sending a result that the
    pool no longer reads blocks on the full pipe, and waiting for it hangs the shutdown.
    """
    if kill or getattr(pool, "_broken", False):
        for proc in list((getattr(pool, "_processes", None) or {}).values()):  # no public API before 3.14
            with contextlib.suppress(Exception):
                proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)


def error_record(index: int, case: Case, exc: BaseException, tb: str) -> dict[str, Any]:
    """The record of a case that raised ``exc``: its index, label and case, ``status="error"`` and the error."""
    return {
        "index": index,
        "label": case.label,
        "case": case.to_dict(),
        "status": "error",
        "error": {"type": type(exc).__name__, "message": str(exc), "traceback": tb},
    }


def run_indexed(index: int, case: Case, keep_result: bool) -> dict[str, Any]:
    """The task a worker runs: the case's record with its ``index`` and the interval it ran in (``ran_unix_s``).

    Every exception becomes an :func:`error_record`, which pickles whatever raised; an interrupt
    (SIGINT/SIGTERM stopped the run) propagates, so that a serial study stops rather than counting it.
    """
    start = time.time()
    try:
        record = run_case(case, keep_result=keep_result)
    except KeyboardInterrupt:  # SimulationInterrupted too (also an FnftsmError): a signal stops the caller
        raise
    except Exception as exc:
        record = error_record(index, case, exc, traceback.format_exc())
    record["index"] = index
    record["ran_unix_s"] = [start, time.time()]
    return record


def warm_compiled_code(tasks: Sequence[tuple[int, Case]]) -> None:
    """Load the compiled sampled-data code in this process before a pool forks its workers.

    A forked worker inherits what its parent has loaded: numba's initialised compiler and the
    cached kernels, which every new process otherwise loads again (0.2 s on a fast machine, ~1 s on
    a slow one; ``python benchmarks/bench_startup.py``). One control period of the first
    sampled-data case is simulated here; nothing is done when no case is sampled or when workers
    start another way than by fork (they import everything afresh anyway). A case that fails here
    fails in its worker too, where it is recorded: the error is not raised here.
    """
    import multiprocessing
    from dataclasses import replace

    if multiprocessing.get_start_method(allow_none=False) != "fork":
        return
    case = next((c for _, c in tasks if c.mode == "sampled" and c.dt is not None), None)
    if case is None:
        return
    with contextlib.suppress(Exception):
        run_case(replace(case, duration=float(case.dt), metric_t0=0.0, noise=None))  # type: ignore[arg-type]


def _import_distributed() -> Any:
    return require("distributed", "dask", "the Dask executor", package="distributed")


def _is_dask_client(obj: Any) -> bool:
    return type(obj).__module__.split(".")[0] == "distributed" and hasattr(obj, "submit") and hasattr(obj, "gather")


def _connect(address: str) -> Any:
    """A client of the scheduler at ``address``, or DaskConnectionError within DASK_CONNECT_TIMEOUT."""
    try:
        return _import_distributed().Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise DaskConnectionError(
            f"no Dask scheduler answers at {address!r} within {DASK_CONNECT_TIMEOUT:g} s ({type(exc).__name__}); "
            "check the address and that the scheduler runs (dask scheduler), or use executor='dask' for a local "
            "cluster"
        ) from exc


@dataclass(eq=False)
class _Task:
    index: int
    case: Case
    keep: bool
    future: Any = None  # None: not started (serially it runs when its record is asked for)
    generation: int = 0  # which process pool the future belongs to
    tries: int = 1


@dataclass(eq=False)
class Batch:
    """Cases submitted together (a study, a trial's K cases); :meth:`Evaluator.gather` returns their records."""

    tasks: list[_Task]


class Evaluator:
    """Runs cases on one backend kept open until its ``with`` block ends (a pool or cluster is started once).

    Args:
        executor: ``"serial"`` (in this process), ``"process"`` (a ``ProcessPoolExecutor`` of ``workers``
            processes), ``"dask"`` (a ``LocalCluster`` of ``workers`` single-threaded worker processes), a
            Dask scheduler address (``"tcp://host:8786"``), a ``dask.distributed.Client`` or any
            ``concurrent.futures.Executor``. What it starts it closes; a client or executor it is given, not.
        workers: worker processes of ``"process"`` and a local ``"dask"`` (default: one per CPU), at most
            :data:`MAX_WORKERS_PER_CPU` per CPU.
        scheduler: address of a running Dask scheduler; the same as passing it as ``executor``.
        name: what errors call ``workers`` (``"max_workers"`` in :func:`execute`).

    Raises:
        ParameterError: an unknown executor, or ``workers`` out of bounds or where it does not apply.
        MissingDependencyError: a Dask executor without dask installed (names the extra).
        DaskConnectionError: a closed client; no scheduler at the address within ``DASK_CONNECT_TIMEOUT``.
    """

    def __init__(
        self,
        executor: Any = "serial",
        workers: int | None = None,
        scheduler: str | None = None,
        *,
        name: str = "workers",
    ) -> None:
        executor = scheduler if scheduler is not None else executor
        self.workers = check_workers(workers, name)
        self.scheduler: str | None = None
        self._given: Any = None  # a client or executor the caller owns
        if isinstance(executor, str) and executor.startswith(_SCHEDULER_SCHEMES):
            self.kind, self.scheduler = "dask", executor
        elif isinstance(executor, str) and executor in EXECUTORS:
            self.kind = executor
        elif _is_dask_client(executor):
            status = str(getattr(executor, "status", "running"))
            if status not in {"running", "connecting", "newly-created"}:
                raise DaskConnectionError(
                    f"the Dask client {executor!r} is {status} (its cluster or connection was closed); create a new "
                    "Client, e.g. Client(LocalCluster()) or Client('tcp://scheduler:8786')"
                )
            self.kind, self._given = "dask", executor
        elif isinstance(executor, concurrent.futures.Executor):
            self.kind, self._given = "given", executor
        else:
            raise ParameterError(
                f"executor = {executor!r} is unknown; use {', '.join(map(repr, EXECUTORS))}, a Dask scheduler "
                "address (tcp://host:8786), a concurrent.futures.Executor or a dask.distributed.Client"
            )
        if self.kind == "dask":
            _import_distributed()
        starts_workers = self.kind == "process" or (
            self.kind == "dask" and self.scheduler is None and self._given is None
        )
        if self.workers is not None and not (starts_workers or (self.kind == "serial" and self.workers == 1)):
            raise ParameterError(
                f"{name} = {self.workers!r} applies to executor='process' or 'dask'"
                + ("" if self.kind == "serial" else "; a scheduler, a given executor or client has its own workers")
            )
        self.workers = self.workers or (1 if self.kind == "serial" else cpu_count())
        self._backend: Any = None
        self._owned: list[Any] = []  # what the executor closes: a pool, or a Dask client then its cluster
        self._generation = 0
        self._live: set[_Task] = set()
        self._warm = False  # the compiled step loaded in this process before the pool forks its workers

    def __enter__(self) -> Evaluator:
        self._start()
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self._close(kill=exc_type is not None)  # stopping early (a signal, an error): running cases are not awaited
        self._live.clear()

    def _start(self) -> None:
        if self.kind == "process":  # workers die with this process on any signal, SIGKILL included
            pool = concurrent.futures.ProcessPoolExecutor(
                self.workers, initializer=_pool_worker, initargs=(os.getpid(),)
            )
            self._backend = pool
            self._owned.append(pool)
        elif self.kind == "given":
            self._backend = self._given
        elif self.kind == "dask":
            distributed = _import_distributed()
            if self._given is not None or self.scheduler is not None:
                client = self._given
                if client is None:
                    client = _connect(str(self.scheduler))
                    self._owned.append(client)
                self.workers = max(1, len(client.scheduler_info().get("workers", {})))
            else:
                cluster = distributed.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,  # one case per process: pinocchio's data and the GIL are per process
                    processes=True,
                    dashboard_address=":0",  # any free port (None still serves one on 8787)
                    silence_logs=logging.ERROR,
                )
                client = distributed.Client(cluster)
                self._owned += [client, cluster]
                client.run(die_with_parent, os.getpid())  # the workers are this process's grandchildren: tie them
            self._backend = client

    def _close(self, kill: bool = False) -> None:
        for obj in self._owned:
            try:
                if isinstance(obj, concurrent.futures.ProcessPoolExecutor):
                    close_pool(obj, kill=kill)
                else:  # a Dask client (close, never shutdown: that would stop a user's cluster) or cluster
                    obj.close()
            except Exception:  # closing is best effort: the finished work is already kept
                pass
        self._owned.clear()
        self._backend = None

    @property
    def description(self) -> str:
        """What runs the cases, e.g. ``"process(2 workers)"`` or ``"dask(tcp://host:8786)"``."""
        if self.kind == "given":
            return type(self._given).__name__
        if self._given is not None:
            return f"dask({getattr(getattr(self._given, 'scheduler', None), 'address', 'client')})"
        if self.scheduler is not None:
            return f"dask({self.scheduler})"
        return self.kind if self.kind == "serial" else f"{self.kind}({self.workers} workers)"

    @property
    def window(self) -> int:
        """Trials a tuning study keeps in flight: 1 serially, else one more than the workers (a queued case each)."""
        return 1 if self.kind == "serial" else int(self.workers or 1) + 1

    # -- cases --------------------------------------------------------------------------------------------

    def submit(self, cases: Sequence[Case], keep_results: bool = False) -> Batch:
        """Start the cases (one task each) and return at once; serially they run when their records are asked for."""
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
            raise ParameterError(f"the {self.kind} executor is not started: use it as `with Evaluator(...) as ev:`")
        args = (run_indexed, task.index, task.case, task.keep)
        if self.kind == "dask":  # pure=False: two equal cases are two runs (their records differ in wall time)
            task.future = self._backend.submit(*args, pure=False)
        else:
            try:
                task.future = self._backend.submit(*args)
            except concurrent.futures.process.BrokenProcessPool:  # a worker died since the last submit
                self._new_pool()
                task.future = self._backend.submit(*args)
        task.generation = self._generation
        self._live.add(task)

    def completed(self, batch: Batch) -> Iterator[dict[str, Any]]:
        """The batch's records as they finish (a case that raises gives a record with status ``"error"``).

        SIGINT/SIGTERM end the wait at once (serially: the running case stops at its current step) and
        raise the interrupt here; closing the iterator early cancels the cases not yet started.
        """
        pending = list(batch.tasks)
        try:
            while pending:
                if self.kind == "serial":
                    yield run_indexed(pending[0].index, pending[0].case, pending[0].keep)
                    pending.pop(0)
                    continue
                owner = {task.future: task for task in pending}
                wait = _import_distributed().as_completed if self.kind == "dask" else concurrent.futures.as_completed
                futures = iter(wait(list(owner)))
                while True:
                    with STOP.waiting():  # SIGINT/SIGTERM end the wait at once (see StopRequest)
                        future = next(futures, None)
                    if future is None:
                        break
                    task = owner[future]
                    record = self._outcome(task)
                    if record is None:  # a new pool runs the cases in flight again: wait for their new futures
                        break
                    pending.remove(task)
                    self._live.discard(task)
                    yield record
        finally:
            self.cancel(Batch(pending))
            self._live.difference_update(batch.tasks)

    def _outcome(self, task: _Task) -> dict[str, Any] | None:
        """A finished task's record, or None when its worker was lost and it runs once more on a new pool."""
        try:
            return dict(task.future.result())
        except Exception as exc:  # the worker died (BrokenProcessPool, KilledWorker) or the task did not pickle
            if type(exc).__name__ not in LOST_WORKER or self.kind != "process" or task.tries >= 2:
                return error_record(task.index, task.case, exc, traceback.format_exc())
        if task.generation == self._generation:
            self._new_pool()  # runs the task again with the others in flight
        else:  # its pool was replaced by then, and it was not in flight: run it once more
            task.tries += 1
            self._launch(task)
        return None

    def gather(self, batch: Batch) -> list[dict[str, Any]]:
        """The batch's records, in batch order (see :meth:`completed`)."""
        records = {r["index"]: r for r in self.completed(batch)}
        return [records[t.index] for t in batch.tasks]

    def cancel(self, batch: Batch) -> None:
        """Cancel the batch's cases that have not started (running ones finish; their records are dropped)."""
        for task in batch.tasks:
            if task.future is not None:
                task.future.cancel()
        self._live.difference_update(batch.tasks)

    def run(self, cases: Sequence[Case], keep_results: bool = False) -> list[dict[str, Any]]:
        """The cases' records, in order: :meth:`submit` then :meth:`gather`."""
        return self.gather(self.submit(cases, keep_results))

    def _new_pool(self) -> None:
        """A worker died and broke the pool: start a new one and run every unfinished case in flight on it again.

        The broken pool's surviving workers are killed, not awaited: one still sending a result that the
        pool no longer reads blocks on the full pipe, and waiting for it hung the shutdown.
        """
        self._close(kill=True)
        self._generation += 1
        self._start()
        for other in list(self._live):
            fut = other.future
            if other.generation < self._generation and not (fut.done() and not fut.cancelled() and not fut.exception()):
                other.tries += 1
                self._launch(other)


def execute(
    cases: Sequence[Case],
    *,
    executor: Any = "serial",
    max_workers: int | None = None,
    keep_results: bool = False,
    progress: bool = False,
    on_error: str = "raise",
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[list[dict[str, Any]], str]:
    """Run cases on an :class:`Evaluator` and return their records in batch order, plus what ran them.

    Args:
        cases: the cases.
        executor: as for :class:`Evaluator`; a client or executor given here is not closed.
        max_workers: worker processes of ``"process"`` and ``"dask"`` (default: one per CPU, at most the
            number of cases; at most :data:`MAX_WORKERS_PER_CPU` per CPU).
        keep_results: keep each full :class:`~fnftsm.result.Result` in its record (``"result"``).
        progress: report progress (tqdm when installed, else a line per 10 %).
        on_error: ``"raise"`` (default: stop at the first case that raises anything but
            :class:`~fnftsm.errors.SimulationDiverged`, and cancel the pending ones) or
            ``"record"`` (keep a record with ``status: "error"`` and go on).
        on_record: called with each record as soon as it is in (completion order), e.g. to append it
            to a study journal so that an interrupted study keeps it.

    Returns:
        ``(records, description)``; each record has an ``"index"`` (its position in ``cases``).

    Raises:
        CaseFailedError: a case raised (with ``on_error="raise"``); it names the case.
        KeyboardInterrupt: SIGINT or SIGTERM (:class:`~fnftsm.errors.Terminated`); what ``on_record``
            received before is kept.
        ParameterError: bad executor, max_workers or on_error.
        MissingDependencyError: a Dask executor without dask installed (names the extra).
        DaskConnectionError: a closed client, or no scheduler at the address within
            ``DASK_CONNECT_TIMEOUT``.
    """
    if on_error not in {"raise", "record"}:
        raise ParameterError(f"on_error = {on_error!r} must be 'raise' or 'record'")
    for i, case in enumerate(cases):
        if not isinstance(case, Case):
            raise ParameterError(f"cases[{i}] = {case!r} must be a fnftsm.studies.Case")
    workers = check_workers(max_workers, "max_workers")
    if isinstance(executor, str) and executor in ("process", "dask"):
        workers = max(1, min(workers or cpu_count(), len(cases)))
    done: dict[int, dict[str, Any]] = {}
    bar = Progress(len(cases), progress, "study", "case")
    try:  # one stop request for every executor: serially the running case stops at its current step
        with STOP, Evaluator(executor, workers, name="max_workers") as ev:
            for record in ev.completed(ev.submit(list(cases), keep_results)):
                STOP.check()
                i = record["index"]
                if record["status"] == "error" and on_error == "raise":
                    err = record["error"]
                    completed = [done[k] for k in sorted(done)]
                    raise CaseFailedError(i, cases[i], err["type"], err["message"], err["traceback"], completed)
                done[i] = record
                if on_record is not None:
                    on_record(record)
                bar.update()
    finally:
        bar.close()
    return [done[i] for i in range(len(cases))], ev.description
