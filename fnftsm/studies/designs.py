"""Study designs: a batch of cases, a seeded Monte Carlo over plant perturbations, a gain sweep.

Each design makes its cases on the calling machine, checks them by building every plant and
controller once (so bad input fails before any work is dispatched), runs them on the chosen
executor and returns a :class:`~fnftsm.studies.study_result.StudyResult`.
"""

from __future__ import annotations

import itertools
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm import _limits
from fnftsm._io import jsonable
from fnftsm._validation import bounded_count
from fnftsm.dynamics import RandomPerturbation
from fnftsm.errors import CaseFailedError, ParameterError
from fnftsm.studies.case import Case, controller_parameters
from fnftsm.studies.executor import execute
from fnftsm.studies.study_result import StudyJournal, StudyResult
from fnftsm.studies.worker import build_case, nominal_robot

__all__ = ["monte_carlo", "run_batch", "sample_seeds", "sweep"]


def _check(cases: Sequence[Case]) -> None:
    """Build every plant and controller once on the driver (a few ms each; nothing is simulated)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. stability overrides: the worker records them
        for case in cases:
            build_case(case)


def _check_memory(cases: list[Case], executor: Any, max_workers: int | None, keep_results: bool) -> None:
    """Refuse a study whose runs would not fit in memory (the largest case, workers at a time)."""
    if not cases:
        return
    nv = nominal_robot(cases[0]).nv
    nq = nominal_robot(cases[0]).nq

    def samples(case: Case) -> int:
        period = case.dt if case.mode == "sampled" and case.dt else float(case.options.get("log_dt") or 1e-3)
        return int(case.duration / period) + 1

    biggest = max(cases, key=samples)
    run_bytes = _limits.estimate_run_bytes(samples(biggest), nq, nv)
    workers = 1 if executor == "serial" else int(max_workers or os.cpu_count() or 1)
    _limits.check_study(len(cases), run_bytes, min(workers, len(cases)), keep_results)


def _run(
    kind: str,
    cases: list[Case],
    varied: list[dict[str, Any]] | None,
    design: dict[str, Any],
    executor: Any,
    max_workers: int | None,
    keep_results: bool,
    progress: bool,
    on_error: str,
    journal: str | os.PathLike[str] | None = None,
) -> StudyResult:
    start = time.perf_counter()
    _check_memory(cases, executor, max_workers, keep_results)
    log = StudyJournal(Path(journal), kind, design, cases) if journal is not None else None
    todo = [i for i in range(len(cases)) if log is None or i not in log.done]

    def finished(record: dict[str, Any]) -> None:
        # the executor numbers the cases it was given; give the record its place in the study
        record["index"] = todo[record["index"]]
        if varied is not None:
            record["varied"] = varied[record["index"]]
        if log is not None:
            log.append(record)

    try:
        records, description = execute(
            [cases[i] for i in todo],
            executor=executor,
            max_workers=max_workers,
            keep_results=keep_results,
            progress=progress,
            on_error=on_error,
            on_record=finished,
        )
    except CaseFailedError as exc:
        raise CaseFailedError(
            todo[exc.index], exc.case, exc.error_type, exc.error_message, exc.worker_traceback, exc.records
        ) from None
    if log is not None:
        merged = {**{i: dict(r) for i, r in log.records.items()}, **{r["index"]: r for r in records}}
        records = [merged[i] for i in sorted(merged)]
        if len(todo) < len(cases):
            description += f", {len(cases) - len(todo)} case(s) resumed from {os.fspath(log.path)}"
    return StudyResult(kind, records, design, description, time.perf_counter() - start)


def run_batch(
    cases: Sequence[Case],
    *,
    executor: Any = "serial",
    max_workers: int | None = None,
    keep_results: bool = False,
    progress: bool = False,
    on_error: str = "raise",
    journal: str | os.PathLike[str] | None = None,
) -> StudyResult:
    """Run any list of cases; see :func:`~fnftsm.studies.executor.execute` for the arguments.

    ``journal``: a file (``.jsonl``) that receives each finished record as it finishes; run the same
    study with the same journal again and the finished cases are read back instead of run (see
    :class:`~fnftsm.studies.StudyJournal`).
    """
    cases = list(cases)
    _check(cases)
    design = {"n": len(cases)}
    return _run("batch", cases, None, design, executor, max_workers, keep_results, progress, on_error, journal)


def sample_seeds(seed: int, n: int) -> list[tuple[int, int]]:
    """The (perturbation, noise) seeds of samples 0 .. n-1 of a Monte Carlo study.

    Sample ``i`` uses ``numpy.random.SeedSequence(seed, spawn_key=(i,))`` (the i-th child of
    ``SeedSequence(seed).spawn``): its seeds depend on ``seed`` and ``i`` only, so a larger ``n``
    extends a study without changing its first samples.
    """
    if int(seed) != seed or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be a non-negative integer")
    out = []
    for i in range(bounded_count("n", n, _limits.MAX_CASES, "samples")):
        state = np.random.SeedSequence(int(seed), spawn_key=(i,)).generate_state(2, dtype=np.uint64)
        out.append((int(state[0]), int(state[1])))
    return out


def monte_carlo(
    base_case: Case,
    n: int,
    *,
    perturbation: RandomPerturbation | None = None,
    seed: int = 0,
    vary_noise: bool = False,
    executor: Any = "serial",
    max_workers: int | None = None,
    keep_results: bool = False,
    progress: bool = False,
    on_error: str = "raise",
    journal: str | os.PathLike[str] | None = None,
) -> StudyResult:
    """Monte Carlo over seeded random plant perturbations (and optionally noise realizations).

    Sample ``i`` is ``base_case`` with ``perturbation["random"]`` replaced by ``perturbation``'s
    bounds and the seed of :func:`sample_seeds`; the base case's other perturbations (payload,
    scales, friction) apply to every sample. The same ``seed`` gives the same study on any executor.

    Args:
        base_case: the case to perturb.
        n: number of samples, >= 1.
        perturbation: bounds (its ``seed`` is ignored), e.g. ``RandomPerturbation(mass=0.1,
            inertia=0.1, com=0.01)`` for ±10 % mass and inertia and ±1 cm c.o.m. [m] per axis;
            default: the bounds of the base case's ``perturbation["random"]``.
        seed: master seed.
        vary_noise: also draw a new measurement-noise seed per sample (the base case must have noise).
        executor: see :func:`~fnftsm.studies.executor.execute`.
        max_workers: see :func:`~fnftsm.studies.executor.execute`.
        keep_results: see :func:`~fnftsm.studies.executor.execute`.
        progress: see :func:`~fnftsm.studies.executor.execute`.
        on_error: see :func:`~fnftsm.studies.executor.execute`.
        journal: a file (``.jsonl``) receiving each finished record as it finishes; running the same
            study (same base case, ``n`` and ``seed``) with it again resumes: finished cases are read
            back, not run (see :class:`~fnftsm.studies.StudyJournal`).

    Returns:
        A ``"monte_carlo"`` :class:`StudyResult`; each record's ``varied`` holds ``sample``,
        ``perturbation_seed`` and ``noise_seed``.

    Raises:
        ParameterError: no perturbation bounds, bad ``n`` or ``seed``, ``vary_noise`` without
            noise, or a case that cannot be built.
    """
    if not isinstance(base_case, Case):
        raise ParameterError(f"base_case = {base_case!r} must be a fnftsm.studies.Case")
    n = bounded_count("n", n, _limits.MAX_CASES, "samples")
    bounds = perturbation if perturbation is not None else base_case.perturbation.get("random")
    if not isinstance(bounds, RandomPerturbation):
        raise ParameterError(
            "monte_carlo needs perturbation bounds: pass perturbation=RandomPerturbation(mass=0.1, inertia=0.1, "
            "com=0.01) or put one in base_case.perturbation['random']"
        )
    if vary_noise and base_case.noise is None:
        raise ParameterError("vary_noise=True needs a base case with noise (e.g. MeasurementNoise(1e-4, 1e-2))")
    cases, varied = [], []
    for i, (p_seed, n_seed) in enumerate(sample_seeds(seed, n)):
        pert = {**base_case.perturbation, "random": replace(bounds, seed=p_seed)}
        noise = replace(base_case.noise, seed=n_seed) if vary_noise and base_case.noise is not None else base_case.noise
        cases.append(replace(base_case, perturbation=pert, noise=noise))
        varied.append({"sample": i, "perturbation_seed": p_seed, "noise_seed": noise.seed if noise else None})
    _check(cases[:1])  # the samples differ only by seeds: one build checks them all
    design = {
        "base_case": base_case.to_dict(),
        "n": int(n),
        "seed": int(seed),
        "perturbation": {k: v for k, v in asdict(bounds).items() if k != "seed"},
        "vary_noise": vary_noise,
        "seeds": "numpy.random.SeedSequence(seed, spawn_key=(i,)).generate_state(2, uint64)",
    }
    return _run("monte_carlo", cases, varied, design, executor, max_workers, keep_results, progress, on_error, journal)


def sweep(
    base_case: Case,
    grid: Mapping[str, Sequence[Any]],
    *,
    executor: Any = "serial",
    max_workers: int | None = None,
    keep_results: bool = False,
    progress: bool = False,
    on_error: str = "raise",
    journal: str | os.PathLike[str] | None = None,
) -> StudyResult:
    """Sweep controller parameters over the Cartesian product of ``grid``.

    Points are ordered as :func:`itertools.product` of the grid's values, the first name
    varying slowest. Every point's controller is built once before anything runs, so a bad name or
    value fails at once.

    Args:
        base_case: the case whose controller parameters are varied.
        grid: parameter name -> list of values, e.g. ``{"a": [30, 60, 90], "c": [20, 50, 200]}``.
        executor: see :func:`~fnftsm.studies.executor.execute`.
        max_workers: see :func:`~fnftsm.studies.executor.execute`.
        keep_results: see :func:`~fnftsm.studies.executor.execute`.
        progress: see :func:`~fnftsm.studies.executor.execute`.
        on_error: see :func:`~fnftsm.studies.executor.execute`.
        journal: as for :func:`monte_carlo`.

    Returns:
        A ``"sweep"`` :class:`StudyResult`; each record's ``varied`` is its grid point.

    Raises:
        ParameterError: an empty grid or value list, a name the controller does not accept
            (the valid ones are listed), or a value its factory rejects.
    """
    if not isinstance(base_case, Case):
        raise ParameterError(f"base_case = {base_case!r} must be a fnftsm.studies.Case")
    if not isinstance(grid, Mapping) or not grid:
        raise ParameterError(f"grid = {grid!r} must be a non-empty mapping name -> list of values")
    values: dict[str, list[Any]] = {}
    for name, vals in grid.items():
        if isinstance(vals, str | bytes) or not isinstance(vals, Sequence) or len(vals) == 0:
            raise ParameterError(f"grid[{name!r}] = {vals!r} must be a non-empty list of values")
        values[str(name)] = list(vals)
    schemes = values.get("scheme", [base_case.params.get("scheme", "oustaloup")])
    valid = sorted(set().union(*(controller_parameters(base_case.controller, s) for s in schemes)))
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ParameterError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for controller {base_case.controller!r}; "
            f"valid parameters: {', '.join(valid)}"
        )
    names = list(values)
    points = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values.values())]
    cases = [base_case.with_params(**point) for point in points]
    _check(cases)
    design = {"base_case": base_case.to_dict(), "grid": {k: [jsonable(v) for v in vs] for k, vs in values.items()}}
    varied = [{k: jsonable(v) for k, v in point.items()} for point in points]
    return _run("sweep", cases, varied, design, executor, max_workers, keep_results, progress, on_error, journal)
