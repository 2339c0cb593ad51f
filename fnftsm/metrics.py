"""Performance metrics: pure functions of a :class:`~fnftsm.result.Result`.

Every metric reads the result's arrays (``t``, ``e``, ``tau``, ``tau_cmd``, ``tau_dist``,
``tau_hat``) and returns one value per joint, shape (nv,), as float64. Errors use the paper's
sign ``e = q_ref ⊖ q`` (eq. 9); units below are for revolute joints ([m], [N] for prismatic).

Conventions:

* Time windows: a metric with ``t0`` uses the samples with ``t >= t0`` (a relative slack of
  1e-9 absorbs round-off in sample times, so ``t0 = 2.0`` includes a sample at 1.9999999999 s).
  ``t0`` must lie within the run, ``t[0] <= t0 <= t[-1]``. Metrics whose window defaults to
  the whole run take ``t0=None`` (from the first sample, i.e. t0 = 0 for a run starting at 0;
  this also works on results cut with :meth:`Result.slice_time`).
  A window after an explicit ``t0`` that holds fewer than :data:`MIN_WINDOW_SAMPLES` samples gives a
  :class:`~fnftsm.errors.MetricWindowWarning` with the numbers: the RMSE "after 2 s" of a 2 s run is
  one sample, the error at the end, not a steady-state average. :func:`default_metric_t0` is the
  window the CLI and the paper case take for a run of a given length.
* Means are over samples (the simulator logs at a fixed period, so this equals the time average).
* Band times (:func:`first_reach_time`, :func:`settling_time`) are sample times by default; with
  ``interpolate=True`` the crossing of ``|e| = tol`` is linearly interpolated between the two
  samples that bracket it (using ``|e|`` at those samples).
* The paper's "adjustment time" ("from the initial state to the tracking error less than or
  equal to 0.01 rad") is :func:`first_reach_time`; the usual settling time (after which the error
  stays in the band) is :func:`settling_time`. Report both, named.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._io import jsonable
from fnftsm.errors import MetricWindowWarning, ParameterError
from fnftsm.result import Result

__all__ = [
    "MIN_WINDOW_SAMPLES",
    "chattering",
    "default_metric_t0",
    "first_reach_time",
    "iae",
    "max_abs_error",
    "observer_rmse",
    "rmse",
    "saturation_fraction",
    "settling_time",
    "summary",
    "torque_peak",
    "torque_rms",
]

FloatArray = NDArray[np.float64]

_TIME_SLACK = 1e-9  # relative slack on t0 for round-off in logged sample times

#: Fewest samples a window after an explicit ``t0`` may hold without a MetricWindowWarning.
MIN_WINDOW_SAMPLES = 20


def default_metric_t0(duration: float) -> float:
    """The start of the metrics window for a run of ``duration`` [s]: 2 s (the paper's), or half of a shorter run.

    Runs of 2.5 s or more keep the paper's 2 s (at least 0.5 s of samples after it); a shorter run is
    measured over its second half, so the
    window never shrinks to the last sample (the trap of ``min(2, duration)``).
    """
    d = float(duration)
    return 2.0 if d >= 2.5 else 0.5 * d


def _warn_short(result: Result, t0: float, mask: NDArray[np.bool_], stacklevel: int = 3) -> None:
    n = int(mask.sum())
    if n < MIN_WINDOW_SAMPLES:
        t = result.t
        warnings.warn(
            f"the metrics window after t0 = {t0:g} s holds {n} of the run's {t.size} samples "
            f"(t = {float(t[mask][0]) if n else float(t[-1]):g} to {float(t[-1]):g} s), fewer than "
            f"{MIN_WINDOW_SAMPLES}: its RMSE is about one error value, not a steady-state average; pass an earlier "
            f"t0 (e.g. {default_metric_t0(float(t[-1] - t[0])):g} s, half the run) or simulate longer",
            MetricWindowWarning,
            stacklevel=stacklevel,
        )


def _check_tol(tol: float) -> float:
    try:
        x = float(tol)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"tol = {tol!r} must be a number [rad]") from exc
    if not math.isfinite(x) or x <= 0:
        raise ParameterError(f"tol = {tol!r} rad must be a positive finite number; pass e.g. tol=0.01")
    return x


def _window(result: Result, t0: float | None, warn: bool = True) -> NDArray[np.bool_]:
    """Boolean mask of the samples with t >= t0, after checking t[0] <= t0 <= t[-1] (and warning on a short one)."""
    if t0 is None:
        return np.ones(result.n_samples, dtype=bool)
    try:
        x = float(t0)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"t0 = {t0!r} must be a number [s]") from exc
    t = result.t
    slack = _TIME_SLACK * max(1.0, abs(float(t[0])), abs(float(t[-1])))
    if not (t[0] - slack <= x <= t[-1] + slack):
        raise ParameterError(
            f"t0 = {t0!r} s must lie within the run [{float(t[0]):g}, {float(t[-1]):g}] s; "
            "pass a start time inside the run (or simulate longer)"
        )
    mask: NDArray[np.bool_] = t >= x - slack
    if warn:
        _warn_short(result, x, mask, stacklevel=4)
    return mask


def _crossing_times(t_lo: FloatArray, t_hi: FloatArray, ab_lo: FloatArray, ab_hi: FloatArray, tol: float) -> FloatArray:
    """Time where |e| = tol by linear interpolation of |e| between two bracketing samples."""
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (ab_lo - tol) / (ab_lo - ab_hi)
    # ab_lo > tol >= ab_hi holds by construction; the guard covers a NaN/inf sample (diverged).
    frac = np.where(np.isfinite(frac), np.clip(frac, 0.0, 1.0), 1.0)
    out: FloatArray = t_lo + frac * (t_hi - t_lo)
    return out


def first_reach_time(result: Result, tol: float = 0.01, *, interpolate: bool = False) -> FloatArray:
    """First time each joint's error enters the band ``|e_j| <= tol``.

    This is the paper's "adjustment time" (Table 1).

    Args:
        result: simulation result.
        tol: band half-width [rad], > 0.
        interpolate: if True, linearly interpolate the crossing between the last sample outside
            and the first sample inside; if False, return the first sample time inside.

    Returns:
        Times [s], shape (nv,); ``t[0]`` for a joint that starts inside, NaN for one that never
        reaches the band.

    Raises:
        ParameterError: ``tol`` is not positive.
    """
    tol = _check_tol(tol)
    abs_e = np.abs(result.e)
    inside = abs_e <= tol  # NaN compares False: a NaN sample counts as outside
    reached = inside.any(axis=0)
    k = np.argmax(inside, axis=0)
    out = np.full(result.nv, np.nan)
    out[reached] = result.t[k[reached]]
    if interpolate:
        cols = np.flatnonzero(reached & (k > 0))
        kk = k[cols]
        t = result.t
        out[cols] = _crossing_times(t[kk - 1], t[kk], abs_e[kk - 1, cols], abs_e[kk, cols], tol)
    return out


def settling_time(result: Result, tol: float = 0.01, *, interpolate: bool = False) -> FloatArray:
    """Time from which each joint's error stays in the band ``|e_j| <= tol`` to the end.

    The sample-time value is the first sample of the final stay inside the band (the sample just
    after the last exit); for a monotone error it equals :func:`first_reach_time`.

    Args:
        result: simulation result.
        tol: band half-width [rad], > 0.
        interpolate: if True, linearly interpolate the final entry between the last sample
            outside and the next sample.

    Returns:
        Times [s], shape (nv,); ``t[0]`` for a joint always inside, NaN for one that ends
        outside the band.

    Raises:
        ParameterError: ``tol`` is not positive.
    """
    tol = _check_tol(tol)
    abs_e = np.abs(result.e)
    outside = ~(abs_e <= tol)  # NaN counts as outside
    t = result.t
    out = np.full(result.nv, np.nan)
    for j in range(result.nv):
        if outside[-1, j]:
            continue
        idx = np.flatnonzero(outside[:, j])
        if idx.size == 0:
            out[j] = t[0]
            continue
        k = int(idx[-1]) + 1  # first sample of the final stay; k <= N - 1 since the last is inside
        if interpolate:
            out[j] = _crossing_times(t[k - 1 : k], t[k : k + 1], abs_e[k - 1 : k, j], abs_e[k : k + 1, j], tol)[0]
        else:
            out[j] = t[k]
    return out


def _rms(x: FloatArray) -> FloatArray:
    """Root mean square over time (axis 0), ``sqrt(mean(x * x))``, shape (nv,).

    A diverged run's finite values past 1e154 overflow ``x * x``: those columns are computed again
    scaled by their largest magnitude, so they get a finite RMS instead of inf and numpy's
    RuntimeWarning on the user's screen; a column holding inf still gives inf, one holding NaN NaN.
    """
    with np.errstate(over="ignore"):
        out: FloatArray = np.sqrt(np.mean(x * x, axis=0))
    redo = np.isinf(out) & np.all(np.isfinite(x), axis=0)
    if np.any(redo):
        col = x[:, redo]
        scale = np.max(np.abs(col), axis=0)
        out[redo] = scale * np.sqrt(np.mean((col / scale) ** 2, axis=0))
    return out


def rmse(result: Result, t0: float = 2.0) -> FloatArray:
    """Root-mean-square tracking error over the samples with ``t >= t0``.

    Args:
        result: simulation result.
        t0: start of the window [s] (the paper's steady-state window starts at 2 s).

    Returns:
        RMSE [rad], shape (nv,).
    """
    return _rms(result.e[_window(result, t0)])


def max_abs_error(result: Result, t0: float | None = None) -> FloatArray:
    """Largest ``|e_j|`` over the samples with ``t >= t0``.

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample.

    Returns:
        Maximum absolute error [rad], shape (nv,).
    """
    out: FloatArray = np.max(np.abs(result.e[_window(result, t0)]), axis=0)
    return out


def iae(result: Result, t0: float | None = None) -> FloatArray:
    """Integral of ``|e_j|`` dt over the samples with ``t >= t0`` (trapezoidal rule).

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample. Integration starts at
            the first sample with t >= t0.

    Returns:
        Integral of absolute error [rad·s], shape (nv,); zeros if the window holds one sample.
    """
    mask = _window(result, t0)
    t = result.t[mask]
    y = np.abs(result.e[mask])
    dt = np.diff(t)[:, None]
    out: FloatArray = np.sum(0.5 * (y[1:] + y[:-1]) * dt, axis=0)
    return out


def torque_rms(result: Result, t0: float | None = None) -> FloatArray:
    """Root-mean-square applied torque ``tau`` (after saturation) over ``t >= t0``.

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample.

    Returns:
        RMS torque [N·m], shape (nv,).
    """
    return _rms(result.tau[_window(result, t0)])


def torque_peak(result: Result, t0: float | None = None) -> FloatArray:
    """Largest ``|tau_j|`` of the applied torque over ``t >= t0``.

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample.

    Returns:
        Peak absolute torque [N·m], shape (nv,).
    """
    out: FloatArray = np.max(np.abs(result.tau[_window(result, t0)]), axis=0)
    return out


def chattering(result: Result, t0: float | None = None) -> FloatArray:
    """Total variation of the applied torque per second: ``sum_k |tau[k+1] - tau[k]| / duration``.

    Over the samples with ``t >= t0``; duration is the time span of those samples. Note that the
    value depends on the logging period for a signal with high-frequency content.

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample.

    Returns:
        Torque variation rate [N·m/s], shape (nv,).

    Raises:
        ParameterError: the window holds fewer than two samples.
    """
    mask = _window(result, t0, warn=False)
    t = result.t[mask]
    if t.size < 2:
        raise ParameterError(
            f"chattering needs at least two samples with t >= t0 = {t0!r} s, got {t.size}; "
            "pass an earlier t0 or a longer run"
        )
    if t0 is not None:
        _warn_short(result, float(t0), mask)
    tau = result.tau[mask]
    out: FloatArray = np.sum(np.abs(np.diff(tau, axis=0)), axis=0) / float(t[-1] - t[0])
    return out


def observer_rmse(result: Result, t0: float | None = None) -> FloatArray:
    """Root-mean-square disturbance-estimation error ``tau_hat - tau_dist`` over ``t >= t0``.

    Without an observer ``tau_hat`` is zero and this is the RMS of the disturbance itself.

    Args:
        result: simulation result.
        t0: start of the window [s]; None (default) means the first sample.

    Returns:
        RMS estimation error [N·m], shape (nv,).
    """
    mask = _window(result, t0)
    return _rms(result.tau_hat[mask] - result.tau_dist[mask])


def saturation_fraction(result: Result, atol: float = 0.0) -> FloatArray:
    """Fraction of samples where the applied torque differs from the requested one.

    A sample of joint j counts as saturated when ``|tau_j - tau_cmd_j| > atol``. The default
    ``atol = 0`` relies on the simulator copying unsaturated torques exactly.

    Args:
        result: simulation result.
        atol: tolerance [N·m], >= 0.

    Returns:
        Fraction in [0, 1], shape (nv,).

    Raises:
        ParameterError: ``atol`` is negative or not finite.
    """
    a = float(atol)
    if not math.isfinite(a) or a < 0:
        raise ParameterError(f"atol = {atol!r} N·m must be a finite number >= 0")
    sat = np.abs(result.tau - result.tau_cmd) > a
    out: FloatArray = np.mean(sat, axis=0)
    return out


def summary(result: Result, tol: float = 0.01, t0: float = 2.0) -> dict[str, Any]:
    """All metrics as a JSON-friendly dict of per-joint lists.

    Keys (``<t0>`` is formatted with ``{:g}``, e.g. ``2``); NaN (never reached, ends outside
    the band) is stored as None so that the dict is strict JSON:

    * ``tol_rad``, ``t0_s``: the parameters (floats);
    * ``first_reach_s``: :func:`first_reach_time` (the paper's adjustment time) [s];
    * ``settling_s``: :func:`settling_time` [s];
    * ``rmse_after_<t0>s_rad``: :func:`rmse` over ``t >= t0`` [rad];
    * ``max_abs_error_rad``: :func:`max_abs_error` over the whole run [rad];
    * ``max_abs_error_after_<t0>s_rad``: :func:`max_abs_error` over ``t >= t0`` [rad];
    * ``iae_rad_s``: :func:`iae` over the whole run [rad·s];
    * ``torque_rms_Nm``, ``torque_peak_Nm``: :func:`torque_rms`, :func:`torque_peak` [N·m];
    * ``chattering_Nm_per_s``: :func:`chattering` [N·m/s] (None for a single-sample run);
    * ``observer_rmse_Nm``: :func:`observer_rmse` over the whole run [N·m];
    * ``saturation_fraction``: :func:`saturation_fraction` [-].

    Args:
        result: simulation result.
        tol: band half-width for the band times [rad], > 0.
        t0: start of the steady-state window [s], within the run.

    Returns:
        The metrics.

    Warns:
        MetricWindowWarning: the window after ``t0`` holds fewer than :data:`MIN_WINDOW_SAMPLES` samples.

    Raises:
        ParameterError: ``tol`` is not positive or ``t0`` is outside the run.
    """
    tol = _check_tol(tol)
    _window(result, t0)  # one warning for the whole summary, if the window is short
    t0f = float(t0)
    tag = f"{t0f:g}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWindowWarning)
        return _summary(result, tol, t0f, tag)


def _summary(result: Result, tol: float, t0f: float, tag: str) -> dict[str, Any]:
    chat = chattering(result) if result.n_samples >= 2 else [None] * result.nv
    summary: dict[str, Any] = {
        "tol_rad": tol,
        "t0_s": t0f,
        "first_reach_s": first_reach_time(result, tol),
        "settling_s": settling_time(result, tol),
        f"rmse_after_{tag}s_rad": rmse(result, t0f),
        "max_abs_error_rad": max_abs_error(result),
        f"max_abs_error_after_{tag}s_rad": max_abs_error(result, t0f),
        "iae_rad_s": iae(result),
        "torque_rms_Nm": torque_rms(result),
        "torque_peak_Nm": torque_peak(result),
        "chattering_Nm_per_s": chat,
        "observer_rmse_Nm": observer_rmse(result),
        "saturation_fraction": saturation_fraction(result),
    }
    return jsonable(summary, strict=True)
