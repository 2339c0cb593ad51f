"""Guards run before any work: memory estimates with a limit, time grids that say what they do, advice on divergence.

:func:`check_run` is called once at the top of :func:`fnftsm.simulate`. It validates the numbers
of a run (duration, control period, logging period, substeps, delay, tolerances), estimates the
memory the run will allocate and refuses it, before anything is allocated, when the estimate is
past the limit:

- the limit is half of the memory the system reports available (``MemAvailable`` of
  ``/proc/meminfo``; 4 GB when that cannot be read), or ``FNFTSM_MEMORY_LIMIT`` (bytes, or a
  number with a ``k``/``M``/``G``/``T`` suffix, e.g. ``FNFTSM_MEMORY_LIMIT=2G``);
- the estimate counts every array the run allocates per sample (the logged signals, the
  reference, a time-only disturbance on the RK4 stage grid) and the delay line.

:func:`divergence_advice` reads a diverged run's partial result and says whether the input, the
model, the control period or the gains are the likely cause.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from typing import Any

import numpy as np

from fnftsm.errors import ParameterError, ResourceLimitError, StabilityError, TimeGridWarning

__all__ = [
    "MAX_SUBSTEPS",
    "check_run",
    "check_study",
    "divergence_advice",
    "estimate_run_bytes",
    "memory_limit",
    "plant_rate",
]

#: Largest number of RK4 plant steps per control period: below dt / 1000 an RK4 step (error ~ h^4)
#: gains nothing and the run only gets slower.
MAX_SUBSTEPS = 1000
#: A duration is a whole number of periods when it is within this fraction of a period of one.
_GRID_TOL = 1e-6
#: Bytes a Python tuple of two array references costs in the delay line (deque slot + tuple), and per
#: delayed sample the two measured arrays (headers + data).
_DELAY_SLOT_BYTES = 8 + 56
_ARRAY_HEADER_BYTES = 112
_DEFAULT_AVAILABLE = 8e9
_SUFFIX = {"": 1.0, "k": 1e3, "m": 1e6, "g": 1e9, "t": 1e12}


def _available_bytes() -> float:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:  # reading, not writing
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return _DEFAULT_AVAILABLE


def memory_limit() -> float:
    """The memory limit a run, a study or a load must stay under [bytes].

    ``FNFTSM_MEMORY_LIMIT`` when set (e.g. ``2G``, ``500M``, ``1e9``), else half the available memory.

    Raises:
        ParameterError: ``FNFTSM_MEMORY_LIMIT`` is not a positive size.
    """
    text = os.environ.get("FNFTSM_MEMORY_LIMIT", "").strip()
    if not text:
        return 0.5 * _available_bytes()
    m = re.fullmatch(r"([0-9.eE+]+)\s*([kKmMgGtT]?)[bB]?", text)
    value = None
    if m:
        try:
            value = float(m.group(1)) * _SUFFIX[m.group(2).lower()]
        except ValueError:
            value = None
    if value is None or not math.isfinite(value) or value <= 0:
        raise ParameterError(
            f"FNFTSM_MEMORY_LIMIT = {text!r} is not a positive size; use bytes or a suffix, e.g. 2G or 500M"
        )
    return value


def estimate_run_bytes(
    n_samples: int,
    nq: int,
    nv: int,
    *,
    substeps: int = 1,
    delay: int = 0,
    time_only_disturbance: bool = False,
    n_extra_signals: int = 3,
    n_states: int = 0,
) -> float:
    """Memory a run allocates [bytes]: its logged arrays, the reference, the disturbance grid, the delay line.

    Args:
        n_samples: number of logged samples N.
        nq: configuration size.
        nv: velocity size.
        substeps: RK4 plant steps per period (a time-only disturbance is tabulated on that grid).
        delay: measurement delay [control periods].
        time_only_disturbance: the disturbance depends on time only (tabulated before the loop).
        n_extra_signals: extra (N, nv) controller signals logged.
        n_states: controller states integrated with the plant (continuous mode: the solver's output).
    """
    # logged: q, q_ref (nq); v, tau, tau_cmd, v_ref, a_ref, e, tau_dist, tau_hat, s and the extra signals (nv);
    # t. The Result holds views of them; 25 % covers the temporaries of the vectorized post-processing.
    per_sample = 8.0 * (2 * nq + (9 + n_extra_signals) * nv + 1)
    total = 1.25 * per_sample * n_samples
    total += 8.0 * (2 * nv + n_states) * n_samples  # the solver's dense output (continuous) or reference temporaries
    if time_only_disturbance:
        total += 2 * 8.0 * nv * (max(n_samples - 1, 0) * substeps + 1)  # stage grid and midpoints
    if delay:
        total += (delay + 1) * (_DELAY_SLOT_BYTES + 2 * _ARRAY_HEADER_BYTES + 8.0 * (nq + nv))
    return total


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
    **_: Any,
) -> None:
    """Validate a run's numbers and refuse it when its memory estimate is past :func:`memory_limit`.

    Called once at the top of :func:`fnftsm.simulate` (before anything is allocated) with
    simulate's arguments by name; arguments it does not check are ignored. ``time_scale=False``
    skips the plant time-scale warning (for an early check that simulate repeats).

    Raises:
        ParameterError: a duration that is not a whole number of control (or logging) periods, a period
            longer than the run, substeps or delay out of range, a tolerance that is not a positive number.
        ResourceLimitError: the run would need more memory than the limit; the message gives the
            estimate and the fix.
    """
    if isinstance(t0, bool) or not isinstance(t0, (int, float, np.integer, np.floating)) or not math.isfinite(t0):
        raise ParameterError(f"t0 = {t0!r} must be a finite start time [s], e.g. t0=0.0")
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.integer, np.floating)):
        return  # simulate's own check names the rule
    duration_f = float(duration)
    if not (math.isfinite(duration_f) and duration_f > 0):
        return
    if not isinstance(max_speed, (int, float, np.integer, np.floating)) or not float(max_speed) > 0:
        raise ParameterError(f"max_speed = {max_speed!r} must be a positive number [rad/s]")
    nq, nv = int(plant.nq), int(plant.nv)
    time_only = bool(getattr(disturbance, "time_only", False))
    if mode == "sampled":
        h = controller.dt if dt is None else dt
        if h is None or not isinstance(h, (int, float, np.integer, np.floating)) or not float(h) > 0:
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
        for name, tol in (("rtol", rtol), ("atol", atol)):
            if (
                isinstance(tol, bool)
                or not isinstance(tol, (int, float, np.integer, np.floating))
                or not (math.isfinite(float(tol)) and float(tol) > 0)
            ):
                raise ParameterError(f"{name} = {tol!r} must be a finite number > 0 (e.g. {name}=1e-6)")
        ld = 1e-3 if log_dt is None else log_dt
        if not isinstance(ld, (int, float, np.integer, np.floating)) or not float(ld) > 0:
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


def check_study(n_cases: int, run_bytes: float, workers: int, keep_results: bool) -> None:
    """Refuse a study whose runs (``workers`` at a time, plus every kept result) exceed :func:`memory_limit`.

    Raises:
        ResourceLimitError: with the estimate and the fix.
    """
    need = run_bytes * max(1, workers) + (run_bytes * n_cases / 2 if keep_results else 0.0)
    limit = memory_limit()
    if need > limit:
        raise ResourceLimitError(
            f"a study of {n_cases} cases ({workers} at a time{', results kept' if keep_results else ''})",
            need,
            limit,
            "Pass keep_results=False (records keep the metrics), fewer workers, shorter cases, or raise "
            "FNFTSM_MEMORY_LIMIT.",
        )


#: A sampled loop is warned about when dt times the plant's fastest gravity rate exceeds this (fewer than
#: four control periods per plant time scale 1/omega), and refused past 1: the paper case at dt = 0.1 s
#: tracks 30 times worse than at 1 ms, diverges from dt = 0.2 s, and at dt = 0.3 s over 0.9 s ends
#: "complete" with 6-12 rad RMSE.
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


def divergence_advice(result: Any, check: str) -> tuple[str, str]:
    """Likely cause of a divergence and what to change, read from the partial result.

    Returns:
        ``(cause, advice)`` with cause ``"input"``, ``"model"``, ``"step"``, ``"gains"`` or ``"unknown"``.
    """
    if result is None or not hasattr(result, "e"):
        return "unknown", "lower the gains, use a band-limited fractional operator or a faster control rate"
    n = int(result.n_samples)
    meta = getattr(result, "metadata", {}) or {}
    if n <= 2:
        return (
            "input",
            "it failed at the first step, before feedback could act: check the initial state (q0, v0), the "
            "disturbance, the torque limit and the model (masses and inertias finite and positive, no joint "
            "without inertia); the gains are not the cause",
        )
    e = np.asarray(result.e, dtype=float)
    tau = np.asarray(result.tau, dtype=float)
    finite = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(tau), axis=1)
    e, tau = e[finite], tau[finite]
    if "non-finite torque" in check and e.shape[0] >= 2 and np.all(np.abs(e[-1]) < 10.0):
        return (
            "model",
            "the controller returned NaN or inf while the state was still bounded: check the nominal model "
            "(singular mass matrix, non-finite masses) and the controller parameters (e.g. exponents or alpha "
            "at the edge of their range)",
        )
    dt = meta.get("dt_s")
    if isinstance(dt, (int, float)) and n <= 50:
        return (
            "step",
            f"it diverged within {n - 1} control periods of dt = {dt:g} s: the control period is too long for the "
            "loop (or the gains too high for it). Use a shorter dt (see the TimeGridWarning, if any) or lower the "
            "gains that act per step (velocity gain, reaching-law gains, observer gain c)",
        )
    tail = e[-min(12, e.shape[0]) :]
    if tail.shape[0] >= 6:
        j = int(np.argmax(np.abs(tail[-1])))
        x = tail[:, j]
        flips = np.sum(x[1:] * x[:-1] < 0)
        growing = abs(x[-1]) > 4.0 * abs(x[0]) + 1e-12
        if flips >= 0.7 * (x.size - 1) and growing:
            dt = meta.get("dt_s")
            where = f" dt = {dt:g} s" if isinstance(dt, (int, float)) else " the control period"
            return (
                "step",
                f"the error flips sign every control period while it grows (joint {j + 1}): a sampled-data "
                f"instability at{where}. Use a shorter control period or lower the gains that act per step "
                "(velocity gain, observer gain c, reaching-law gains), or a band-limited fractional operator",
            )
    if meta.get("plant_perturbation"):
        return (
            "model",
            "the error grew smoothly on a perturbed plant (payload or parameter changes): the controller's "
            "nominal model is too far from the plant for these gains; raise the robust gains or the observer "
            "gain c, or reduce the perturbation",
        )
    return (
        "gains",
        "the error grew smoothly over many control periods: lower the gains (or raise the damping terms), "
        "use a band-limited fractional operator, or check the reference and the disturbance amplitude",
    )


class StopRequest:
    """SIGINT and SIGTERM turned into a request that the sampled loop reads once per control period.

    While installed (main thread only; elsewhere nothing changes), the first SIGINT or SIGTERM
    sets :attr:`signal` and the loop stops at the end of the current step, keeping every sample
    so far; a second one of the same signal raises ``KeyboardInterrupt`` at once. A signal that was
    ignored (``SIG_IGN``, e.g. under ``nohup``) stays ignored. :meth:`restore` puts the earlier
    handlers back.
    """

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict[int, Any] = {}

    def install(self) -> StopRequest:
        """Install the handlers (a no-op outside the main thread)."""
        import signal as _signal
        import threading

        self.signal = None
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in (_signal.SIGINT, _signal.SIGTERM):
            old = _signal.getsignal(sig)
            if old is _signal.SIG_IGN or old is None:
                continue
            self._old[sig] = old
            _signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        import signal as _signal

        name = _signal.Signals(signum).name
        if self.signal == name:
            raise KeyboardInterrupt(name)
        self.signal = name

    def restore(self) -> None:
        """Put the earlier handlers back (idempotent)."""
        import signal as _signal

        old, self._old = self._old, {}
        for sig, handler in old.items():
            _signal.signal(sig, handler)


#: The stop request of the run in progress (one per process: runs in one thread do not nest).
STOP = StopRequest()


def die_with_parent(parent_pid: int | None = None) -> None:
    """Make the calling (child) process receive SIGKILL when its parent dies, whatever kills the parent.

    Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes; elsewhere a no-op. Call it first thing
    in a child (a pool initializer, ``Popen(preexec_fn=...)``). When ``parent_pid`` is given and the
    parent is already gone (it died before this call), the child exits at once.
    """
    import ctypes
    import signal as _signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(_signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)
