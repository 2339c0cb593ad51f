"""Executors: one interface that runs a batch of cases serially, on a process pool, or on a Dask cluster.

Every backend sends a :class:`~fnftsm.studies.case.Case` (a few hundred bytes) to a worker, which
calls :func:`~fnftsm.studies.case.run_case` and sends back the record; robots never cross a
process boundary. Dask is imported only when a Dask executor is asked for.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import os
import signal
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from fnftsm._interrupts import STOP, die_with_parent
from fnftsm._progress import Progress
from fnftsm.errors import CaseFailedError, DaskConnectionError, ParameterError, require
from fnftsm.studies.case import Case
from fnftsm.studies.worker import run_case

__all__ = ["EXECUTORS", "MAX_WORKERS_PER_CPU", "CaseFailedError", "check_workers", "cpu_count", "execute"]

#: Executor names accepted as strings (a ``concurrent.futures.Executor`` or a
#: ``dask.distributed.Client`` is accepted as an object).
EXECUTORS = ("serial", "process", "dask")
#: Address schemes accepted as a Dask scheduler address (``executor="tcp://host:8786"``).
_SCHEDULER_SCHEMES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")
#: Longest wait for a Dask scheduler given by address [s].
DASK_CONNECT_TIMEOUT = 10.0
#: Most worker processes per CPU of this machine (process pools and local Dask clusters): more only
#: compete for memory (100,000 asked for once forked ~4,500 processes and took 24 GiB before the OOM killer).
MAX_WORKERS_PER_CPU = 4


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
    """Initializer of every fnftsm worker process: it dies with its parent and leaves Ctrl-C to it.

    SIGINT is ignored in the worker: Ctrl-C reaches the whole process group, and the parent, which
    owns the study, decides what stops (it kills its workers when it stops early). SIGTERM keeps its
    meaning: the pool itself terminates its workers with it when one of them died.
    """
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def process_pool(workers: int | None) -> concurrent.futures.ProcessPoolExecutor:
    """A process pool of ``workers`` fnftsm workers (None: one per CPU; see :func:`close_pool`)."""
    # workers die with this process on any signal, SIGKILL included (no orphan keeps computing)
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, initializer=_pool_worker, initargs=(os.getpid(),)
    )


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
    """The task a worker runs, here and in :mod:`fnftsm.tuning.evaluator`: errors become records.

    Every exception becomes an :func:`error_record`, which pickles whatever raised; an interrupt
    (SIGINT/SIGTERM stopped the run) propagates, so that a serial study stops rather than counting it.
    """
    try:
        record = run_case(case, keep_result=keep_result)
    except KeyboardInterrupt:  # SimulationInterrupted too (also an FnftsmError): a signal stops the caller
        raise
    except Exception as exc:
        return error_record(index, case, exc, traceback.format_exc())
    record["index"] = index
    return record


def _import_distributed() -> Any:
    return require("distributed", "dask", "the Dask executor", package="distributed")


def _is_dask_client(obj: Any) -> bool:
    return type(obj).__module__.split(".")[0] == "distributed" and hasattr(obj, "map") and hasattr(obj, "gather")


def _check_client(client: Any) -> None:
    status = str(getattr(client, "status", "running"))
    if status not in {"running", "connecting", "newly-created"}:
        raise DaskConnectionError(
            f"the Dask client {client!r} is {status} (its cluster or connection was closed); create a new "
            "Client, e.g. Client(LocalCluster()) or Client('tcp://scheduler:8786')"
        )


def _connect(address: str) -> Any:
    """A client of the scheduler at ``address``, or DaskConnectionError within DASK_CONNECT_TIMEOUT."""
    distributed = _import_distributed()
    try:
        return distributed.Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise DaskConnectionError(
            f"no Dask scheduler answers at {address!r} within {DASK_CONNECT_TIMEOUT:g} s ({type(exc).__name__}); "
            "check the address and that the scheduler runs (dask scheduler), or use executor='dask' for a local "
            "cluster"
        ) from exc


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
    try:
        run_case(replace(case, duration=float(case.dt), metric_t0=0.0, noise=None))  # type: ignore[arg-type]
    except Exception:
        pass


def _serial(tasks: Sequence[tuple[int, Case]], keep: bool) -> Iterator[dict[str, Any]]:
    for i, case in tasks:
        yield run_indexed(i, case, keep)


def _pool(pool: concurrent.futures.Executor, tasks: Sequence[tuple[int, Case]], keep: bool) -> Iterator[dict[str, Any]]:
    owner = {pool.submit(run_indexed, i, case, keep): (i, case) for i, case in tasks}
    try:
        for fut in _waited(concurrent.futures.as_completed(owner)):
            try:
                yield fut.result()
            except Exception as exc:  # the worker died (BrokenProcessPool) or the task did not pickle
                i, case = owner[fut]
                yield error_record(i, case, exc, traceback.format_exc())
    finally:
        for fut in owner:
            fut.cancel()


def _waited(futures: Iterator[Any]) -> Iterator[Any]:
    """The futures of an ``as_completed`` iterator; SIGINT/SIGTERM end each wait at once (see StopRequest)."""
    while True:
        with STOP.waiting():
            fut = next(futures, None)
        if fut is None:
            return
        yield fut


def _dask(client: Any, tasks: Sequence[tuple[int, Case]], keep: bool) -> Iterator[dict[str, Any]]:
    distributed = _import_distributed()
    index = [i for i, _ in tasks]
    cases = [case for _, case in tasks]
    # pure=False: two equal cases are two runs (their records differ in wall time and worker).
    futures = client.map(run_indexed, index, cases, keep_result=keep, pure=False)
    owner = {fut.key: task for fut, task in zip(futures, tasks, strict=True)}
    try:
        for fut in _waited(distributed.as_completed(futures)):
            try:
                yield fut.result()
            except Exception as exc:  # the worker died (KilledWorker) or the scheduler lost the task
                i, case = owner[fut.key]
                yield error_record(i, case, exc, traceback.format_exc())
    finally:
        client.cancel([f for f in futures if not f.done()])


def _dask_address(client: Any) -> str:
    try:
        return str(client.scheduler.address)
    except AttributeError:  # pragma: no cover - depends on the distributed version
        return "client"


def _backend(executor: Any, max_workers: int | None, n_tasks: int) -> tuple[str, Any]:
    """Validate the executor argument; return its description and a factory of its generator."""
    check_workers(max_workers, "max_workers")
    if isinstance(executor, str) and executor.startswith(_SCHEDULER_SCHEMES):
        if max_workers is not None:
            raise ParameterError("max_workers applies to executor='process' or 'dask'; a scheduler has its own workers")
        _import_distributed()
        return f"dask({executor})", None
    if isinstance(executor, str):
        if executor not in EXECUTORS:
            raise ParameterError(
                f"executor = {executor!r} is unknown; use {', '.join(map(repr, EXECUTORS))}, a "
                "concurrent.futures.Executor or a dask.distributed.Client"
            )
        workers = max(1, min(max_workers or cpu_count(), n_tasks))
        if executor == "serial":
            if max_workers not in (None, 1):
                raise ParameterError(f"max_workers = {max_workers!r} needs executor='process' or 'dask'")
            return "serial", None
        if executor == "dask":
            _import_distributed()
        return f"{executor}({workers} workers)", workers
    if max_workers is not None:
        raise ParameterError(
            "max_workers applies to executor='process' or 'dask'; a given executor or client has its own workers"
        )
    if _is_dask_client(executor):
        _check_client(executor)
        return f"dask({_dask_address(executor)})", None
    if isinstance(executor, concurrent.futures.Executor):
        return type(executor).__name__, None
    raise ParameterError(
        f"executor = {executor!r} must be one of {', '.join(map(repr, EXECUTORS))}, a concurrent.futures.Executor "
        "or a dask.distributed.Client"
    )


def _outcomes(executor: Any, workers: int | None, tasks: Sequence[tuple[int, Case]], keep: bool) -> Any:
    """Generator of records in completion order; owned pools and clusters are closed when it closes."""
    if executor == "serial":
        yield from _serial(tasks, keep)
    elif executor == "process":
        warm_compiled_code(tasks)
        pool = process_pool(workers)
        stopped = True
        try:
            yield from _pool(pool, tasks, keep)
            stopped = False
        finally:
            close_pool(pool, kill=stopped)
    elif executor == "dask":
        distributed = _import_distributed()
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,  # one case per process: pinocchio's data and the GIL are per process
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        try:
            client = distributed.Client(cluster)
            try:
                # the worker processes are this process's children (spawned by its nannies): tie them to it
                client.run(die_with_parent, os.getpid())
                yield from _dask(client, tasks, keep)
            finally:
                client.close()
        finally:
            cluster.close()
    elif isinstance(executor, str):  # a scheduler address
        client = _connect(executor)
        try:
            yield from _dask(client, tasks, keep)
        finally:
            client.close()
    elif _is_dask_client(executor):
        yield from _dask(executor, tasks, keep)
    else:
        yield from _pool(executor, tasks, keep)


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
    """Run cases and return their records in batch order, plus a description of the executor.

    Args:
        cases: the cases.
        executor: ``"serial"`` (in this process), ``"process"`` (a ``ProcessPoolExecutor`` of
            ``max_workers`` processes), ``"dask"`` (a ``LocalCluster`` of ``max_workers``
            single-threaded worker processes, closed afterwards), a Dask scheduler address
            (``"tcp://host:8786"``; the client is closed afterwards), a ``dask.distributed.Client``
            (e.g. ``Client("tcp://scheduler:8786")``) or any ``concurrent.futures.Executor``
            (neither is closed).
        max_workers: number of worker processes for ``"process"`` and ``"dask"`` (default: the
            number of CPUs, at most the number of cases).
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
    tasks = list(enumerate(cases))
    description, workers = _backend(executor, max_workers, len(tasks))
    done: dict[int, dict[str, Any]] = {}
    bar = Progress(len(tasks), progress, "study", "case")
    outcomes = _outcomes(executor, workers, tasks, keep_results)
    STOP.install()  # one stop request for every executor: serially the running case stops at its current step
    try:
        for record in outcomes:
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
        STOP.check()  # a signal after the last record: not dropped
    finally:
        outcomes.close()  # cancels pending work and closes owned pools and clusters
        bar.close()
        STOP.restore()
    return [done[i] for i in range(len(tasks))], description
