"""The checks of a run before any work: its numbers, its time grid against the plant, its memory.

:func:`check_run` is called once at the top of :func:`fnftsm.simulate`. It validates the numbers
of a run (duration, control period, logging period, substeps, delay, tolerances), warns about or
refuses a control period that is long against the plant's time scale, estimates the memory the
run will allocate and refuses it, before anything is allocated, when the estimate is past
:func:`fnftsm._limits.memory_limit`.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from fnftsm._limits import estimate_run_bytes, memory_limit
from fnftsm._validation import is_number, positive_int
from fnftsm.errors import ParameterError, ResourceLimitError, StabilityError, TimeGridWarning

__all__ = ["MAX_SUBSTEPS", "TIME_SCALE_FACTOR", "check_run", "plant_rate", "warn_time_scale"]

#: Largest number of RK4 plant steps per control period: below dt / 1000 an RK4 step (error ~ h^4)
#: gains nothing and the run only gets slower.
MAX_SUBSTEPS = 1000
#: A duration is a whole number of periods when it is within this fraction of a period of one.
_GRID_TOL = 1e-6


def _whole_periods(name: str, duration: float, period: float, fix_name: str) -> int:
    ratio = duration / period
    n = round(ratio)
    if n < 1:
        raise ParameterError(
            f"{name} = {period:g} s is longer than the run (duration = {duration:g} s): the run would hold a "
            f"single sample; use {name} <= {duration:g} s (e.g. {duration / 100:g} s) or a longer duration"
        )
    if abs(ratio - n) > _GRID_TOL:
        lo, hi = math.floor(ratio), math.ceil(ratio)
        options = [f"{k * period:.6g} s" for k in (lo, hi) if k >= 1]
        raise ParameterError(
            f"duration = {duration:g} s is not a whole number of {fix_name} ({name} = {period:g} s gives "
            f"{ratio:.6g} periods): the run would end at {n * period:.6g} s instead. Use duration = "
            f"{' or '.join(options)}, or a {name} that divides the duration"
        )
    return int(n)


def check_run(
    *,
    plant: Any,
    controller: Any,
    disturbance: Any,
    duration: float,
    mode: str,
    dt: float | None,
    substeps: Any,
    delay: Any,
    log_dt: float | None,
    rtol: Any,
    atol: Any,
    max_speed: Any,
    t0: Any = 0.0,
    reference: Any = None,
    q0: Any = None,
    time_scale: bool = True,
    max_steps: Any = None,
) -> None:
    """Validate a run's numbers and refuse it when its memory estimate is past :func:`memory_limit`.

    Called once at the top of :func:`fnftsm.simulate` (before anything is allocated) with
    simulate's arguments of the same names. ``time_scale=False`` skips the plant time-scale
    warning (for an early check that simulate repeats).

    Raises:
        ParameterError: a duration that is not a whole number of control (or logging) periods, a period
            longer than the run, substeps or delay out of range, a tolerance that is not a positive number.
        ResourceLimitError: the run would need more memory than the limit; the message gives the
            estimate and the fix.
    """
    if not (is_number(t0) and math.isfinite(t0)):
        raise ParameterError(f"t0 = {t0!r} must be a finite start time [s], e.g. t0=0.0")
    if not is_number(duration):
        return  # simulate's own check names the rule
    duration_f = float(duration)
    if not (math.isfinite(duration_f) and duration_f > 0):
        return
    if not is_number(max_speed) or not float(max_speed) > 0:
        raise ParameterError(f"max_speed = {max_speed!r} must be a positive number [rad/s]")
    nq, nv = int(plant.nq), int(plant.nv)
    time_only = bool(getattr(disturbance, "time_only", False))
    if mode == "sampled":
        h = controller.dt if dt is None else dt
        if h is None or not is_number(h) or not float(h) > 0:
            return  # simulate names the missing or bad period
        h = float(h)
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ParameterError(f"substeps = {substeps!r} must be a positive integer")
        if substeps > MAX_SUBSTEPS:
            raise ParameterError(
                f"substeps = {substeps!r} gives a plant step of {h / substeps:.3g} s; above {MAX_SUBSTEPS} RK4 steps "
                f"per control period (error ~ step^4) nothing is gained but time: use substeps <= {MAX_SUBSTEPS}"
            )
        if isinstance(delay, bool) or int(delay) != delay or delay < 0:
            raise ParameterError(f"delay = {delay!r} must be a non-negative integer number of control periods")
        n = _whole_periods("dt", duration_f, h, "control periods") + 1
        if time_scale:
            warn_time_scale(plant, reference, q0, float(t0), h, controller)
        if delay >= n:
            raise ParameterError(
                f"delay = {delay} control periods is longer than the run ({n - 1} periods): every measurement "
                "would be the initial one; use a delay below the number of periods"
            )
        need = estimate_run_bytes(n, nq, nv, substeps=int(substeps), delay=int(delay), time_only_disturbance=time_only)
        what = f"a sampled run of {n:,} samples (duration {duration_f:g} s at dt = {h:g} s, nv = {nv})"
        fix = (
            "Simulate a shorter duration (or split it into several runs), or raise FNFTSM_MEMORY_LIMIT if the "
            "machine has the memory."
        )
        if delay:
            what += f" with a delay line of {int(delay):,} samples"
            fix = (
                "Use a shorter delay (it is counted in control periods), a shorter duration, "
                + fix[0].lower()
                + fix[1:]
            )
    elif mode == "continuous":
        if max_steps is not None:
            positive_int("max_steps", max_steps, "solver steps; None: the default bound")
        for name, tol in (("rtol", rtol), ("atol", atol)):
            if not (is_number(tol) and math.isfinite(float(tol)) and float(tol) > 0):
                raise ParameterError(f"{name} = {tol!r} must be a finite number > 0 (e.g. {name}=1e-6)")
        ld = 1e-3 if log_dt is None else log_dt
        if not is_number(ld) or not float(ld) > 0:
            return  # simulate names the rule
        n = _whole_periods("log_dt", duration_f, float(ld), "logging periods") + 1
        # the solver's output holds the plant and the controller states (filters: a few per joint)
        need = estimate_run_bytes(n, nq, nv, n_states=16 * nv)
        what = f"a continuous run logged at {n:,} samples (duration {duration_f:g} s, log_dt = {float(ld):g} s)"
        fix = "Pass a larger log_dt (--log-dt), a shorter duration, or raise FNFTSM_MEMORY_LIMIT."
    else:
        return  # simulate names the valid modes
    limit = memory_limit()
    if need > limit:
        raise ResourceLimitError(what, need, limit, fix)


#: A sampled loop is warned about when dt times the plant's fastest gravity rate exceeds this (fewer than
#: four control periods per plant time scale 1/omega), and refused past 1 (docs/simulation.md).
TIME_SCALE_FACTOR = 0.25


def plant_rate(plant: Any, configurations: list[Any]) -> float:
    """Fastest gravity rate omega = sqrt(max |eig(M^-1 dG/dq)|) of the plant over ``configurations`` [rad/s].

    dG/dq by forward differences on the configuration manifold (one gravity call per joint).
    """
    rate = 0.0
    h = 1e-6  # [rad]: G is smooth, the difference error is ~h relative
    for q in configurations:
        g0 = plant.gravity(q)
        eye = np.eye(plant.nv)
        k = np.column_stack([(plant.gravity(plant.integrate(q, h * e)) - g0) / h for e in eye])
        eig = np.linalg.eigvals(np.linalg.solve(plant.mass_matrix(q), k))
        rate = max(rate, float(np.sqrt(np.max(np.abs(eig)))))
    return rate


def warn_time_scale(plant: Any, reference: Any, q0: Any, t0: float, dt: float, controller: Any = None) -> None:
    """Refuse or warn about a control period that is long against the plant's gravity time scale.

    ``dt * omega > 1`` (a period longer than the plant's time scale: no sampled loop can follow it) raises
    :class:`~fnftsm.errors.StabilityError` unless the controller has ``allow_unstable``; above
    :data:`TIME_SCALE_FACTOR` a :class:`~fnftsm.errors.TimeGridWarning` says the result degrades.
    """
    try:
        configs = [plant.neutral(), plant.configuration(reference.evaluate(t0)[0])]
        if q0 is not None and np.shape(q0) == (plant.nq,) and not np.iscomplexobj(q0):
            configs.append(np.asarray(q0, dtype=float))
        rate = plant_rate(plant, configs)
    except Exception:  # bad inputs are reported by simulate's own checks
        return
    if not (rate > 0 and dt * rate > TIME_SCALE_FACTOR):
        return
    msg = (
        f"dt = {dt:g} s is {dt * rate:.2g} times the plant's gravity time scale 1 / omega = {1 / rate:.3g} s "
        f"(omega = {rate:.3g} rad/s at the start): the sampled loop sees the plant move too far in one period "
        f"and its result degrades or diverges whatever the gains; use dt <= {0.1 / rate:.2g} s"
    )
    if dt * rate > 1.0 and not getattr(controller, "allow_unstable", False):
        raise StabilityError(msg + " (allow_unstable=True, --allow-unstable, runs it anyway with a warning)")
    warnings.warn(msg, TimeGridWarning, stacklevel=4)
