"""What a worker runs: build a case's plant, controller, reference and disturbance, simulate, make the record.

The nominal robot is loaded from the case's name once per process and thread (a
:class:`~fnftsm.dynamics.RobotModel` owns one ``pin.Data``, which threads must not share); nothing
but the :class:`~fnftsm.studies.case.Case` needs to reach the worker.
"""

from __future__ import annotations

import functools
import os
import socket
import threading
import time
import warnings
from collections.abc import Mapping
from typing import Any

from fnftsm import metrics
from fnftsm._io import jsonable
from fnftsm.control.controller import Controller
from fnftsm.control.registry import get_controller
from fnftsm.disturbance import Disturbance
from fnftsm.dynamics import RobotModel, load_robot, perturb
from fnftsm.errors import SimulationDiverged
from fnftsm.reference import Reference
from fnftsm.studies.case import Case

__all__ = ["build_case", "nominal_robot", "run_case"]


def _lock_key(lock: list[str] | dict[str, float] | None) -> tuple[str, tuple[Any, ...]] | None:
    if lock is None:
        return None
    if isinstance(lock, Mapping):
        return ("mapping", tuple(sorted((str(k), float(v)) for k, v in lock.items())))
    return ("names", tuple(lock))


@functools.lru_cache(maxsize=16)
def _nominal(robot: str, lock: tuple[str, tuple[Any, ...]] | None, gravity: Any, thread: int) -> RobotModel:
    # Keyed by thread as well: a RobotModel owns one pin.Data, which threads must not share.
    lk: Any = None
    if lock is not None:
        lk = dict(lock[1]) if lock[0] == "mapping" else list(lock[1])
    return load_robot(robot, lock=lk, gravity=gravity, geometry=False)


def nominal_robot(case: Case) -> RobotModel:
    """The nominal robot of a case, loaded once per process and thread (do not mutate it)."""
    gravity = tuple(case.gravity) if isinstance(case.gravity, list) else case.gravity
    return _nominal(case.robot, _lock_key(case.lock), gravity, threading.get_ident())


def build_case(case: Case) -> tuple[RobotModel, Controller, Reference, Disturbance | None]:
    """Build the plant, the controller (on the nominal model), the reference and the disturbance.

    Raises:
        ParameterError: an unknown controller parameter (the valid ones are listed), or a value the
            factory it is passed to rejects.
    """
    nominal = nominal_robot(case)
    plant = perturb(nominal, **case.perturbation) if case.perturbation else nominal.copy()
    controller = get_controller(case.controller).build(nominal, case.dt, **case.params)  # checks the names
    reference = case.make_task_reference(nominal) if case.path is not None else case.make_reference(nominal.nv)
    disturbance = case.make_disturbance(nominal.nv)
    return plant, controller, reference, disturbance


def run_case(case: Case, *, keep_result: bool = False) -> dict[str, Any]:
    """Build and simulate one case and return its record (JSON-friendly unless ``keep_result``).

    Warnings raised during the run are recorded (deduplicated, in order) rather than shown, so
    that every executor returns the same record.

    Args:
        case: the case.
        keep_result: also return the full :class:`~fnftsm.result.Result` under ``"result"``
            (the partial one for a diverged run); off by default to keep records small.

    Returns:
        ``{"label", "case", "status", "divergence", "metrics", "plant_perturbation", "n_samples",
        "warnings", "wall_time_s", "cpu_time_s", "worker"}``: ``status`` is ``"complete"`` or ``"diverged"``;
        ``divergence`` is None or ``{"time_s", "check"}``; ``metrics`` is
        :func:`fnftsm.metrics.summary` of a complete run, None for a diverged one;
        ``plant_perturbation`` the plant's perturbation history (with the drawn random factors);
        ``cpu_time_s`` the CPU time of the worker thread [s] (below ``wall_time_s`` when the core is shared).

    Raises:
        ParameterError: the case cannot be built.
    """
    start, cpu_start = time.perf_counter(), time.thread_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plant, controller, reference, disturbance = build_case(case)
        divergence: dict[str, Any] | None = None
        try:
            result = case.simulate(
                plant, controller, reference, disturbance, metadata={"label": case.label} if case.label else None
            )
        except SimulationDiverged as exc:
            divergence = {"time_s": exc.time, "check": exc.check}
            result = exc.result
        summary = metrics.summary(result, case.metric_tol, case.metric_t0) if divergence is None else None
        if summary is not None and case.path is not None:
            from fnftsm.task.metrics import task_summary

            summary.update(task_summary(result, plant, case.metric_t0))
    messages = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    record: dict[str, Any] = {
        "label": case.label,
        "case": case.to_dict(),
        "status": "complete" if divergence is None else "diverged",
        "divergence": divergence,
        "metrics": summary,
        "plant_perturbation": jsonable(plant.perturbation),
        "n_samples": None if result is None else int(result.n_samples),
        "warnings": messages,
        "wall_time_s": time.perf_counter() - start,
        "cpu_time_s": time.thread_time() - cpu_start,
        "worker": {"host": socket.gethostname(), "pid": os.getpid()},
    }
    if keep_result:
        record["result"] = result
    return record
