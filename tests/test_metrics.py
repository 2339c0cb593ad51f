"""Tests of fnftsm.metrics on synthetic signals with hand-computed values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fnftsm import metrics
from fnftsm.errors import ParameterError
from fnftsm.result import Result

DT = 1e-3  # sample period of the synthetic runs [s]
# Identities that hold up to floating-point round-off of sums over ~1e4 samples.
ROUNDOFF = 1e-12


def _run(t: np.ndarray, e: np.ndarray, **arrays: np.ndarray) -> Result:
    """A Result whose tracking error is exactly ``e`` (q = 0, q_ref = e)."""
    e2 = e if e.ndim == 2 else e[:, None]
    return Result.from_arrays(t, np.zeros_like(e2), np.zeros_like(e2), q_ref=e2, e=e2, **arrays)


def _time(t_end: float = 10.0) -> np.ndarray:
    return np.arange(round(t_end / DT) + 1) * DT


def test_first_reach_of_exponential_decay() -> None:
    """An error exp(-t) first reaches |e| <= 0.01 at ln(100) s, to one sample (interpolated: finer)."""
    t = _time()
    res = _run(t, np.exp(-t))
    t_exact = math.log(100.0)
    reach = metrics.first_reach_time(res, tol=0.01)
    assert reach.shape == (1,)
    # The first sample inside lies in [ln 100, ln 100 + DT).
    assert t_exact <= reach[0] < t_exact + DT
    # Linear interpolation of a smooth function over one sample: error ~ DT² |e''| / 8 / |e'|
    # = DT² / 8 ≈ 1.3e-7 s; 1e-6 s is a safe bound.
    np.testing.assert_allclose(metrics.first_reach_time(res, 0.01, interpolate=True), t_exact, atol=1e-6)
    # A monotone error enters the band once: settling equals first reach.
    np.testing.assert_array_equal(metrics.settling_time(res, 0.01), reach)
    np.testing.assert_allclose(metrics.settling_time(res, 0.01, interpolate=True), t_exact, atol=1e-6)


def test_reentering_signal_first_reach_vs_settling() -> None:
    """A signal that enters, leaves and re-enters the band: first reach < settling (last entry)."""
    t = _time(5.0)
    e = np.full_like(t, 0.05)
    e[(t >= 1.0) & (t < 2.0)] = 0.0  # inside on [1, 2)
    e[t >= 3.0] = -0.005  # inside from 3 s on, with a negative sign
    e2 = np.column_stack([e, np.exp(-t)])  # second joint never reaches 0.001 within 5 s
    res = _run(t, e2)
    np.testing.assert_allclose(metrics.first_reach_time(res, 0.01)[0], 1.0, atol=ROUNDOFF)
    np.testing.assert_allclose(metrics.settling_time(res, 0.01)[0], 3.0, atol=ROUNDOFF)
    reach = metrics.first_reach_time(res, 0.001)
    settle = metrics.settling_time(res, 0.001)
    assert math.isnan(reach[1]) and math.isnan(settle[1])  # exp(-5) = 6.7e-3 > 0.001


def test_band_edge_cases() -> None:
    """Always inside gives t[0]; ending outside gives NaN settling; |e| == tol counts as inside."""
    t = _time(1.0) + 0.5  # a run that does not start at 0
    inside = np.full_like(t, 0.01)
    leaves = np.where(t < 1.2, 0.0, 1.0)
    res = _run(t, np.column_stack([inside, leaves]))
    reach = metrics.first_reach_time(res, 0.01)
    settle = metrics.settling_time(res, 0.01)
    np.testing.assert_array_equal(reach, [0.5, 0.5])
    assert settle[0] == 0.5
    assert math.isnan(settle[1])


def test_rmse_and_max_of_constant_and_window() -> None:
    """RMSE of a constant c is |c|; the window t >= t0 excludes the transient before it."""
    t = _time()
    e = np.where(t < 2.0, 5.0, -0.3)
    res = _run(t, np.column_stack([e, np.full_like(t, 0.2)]))
    np.testing.assert_allclose(metrics.rmse(res, t0=2.0), [0.3, 0.2], rtol=ROUNDOFF)
    np.testing.assert_allclose(metrics.max_abs_error(res), [5.0, 0.2], rtol=ROUNDOFF)
    np.testing.assert_allclose(metrics.max_abs_error(res, t0=2.0), [0.3, 0.2], rtol=ROUNDOFF)


def test_rmse_window_includes_sample_at_t0_despite_roundoff() -> None:
    """A sample logged at 1.9999999999999 s (accumulated dt) still counts as t >= 2."""
    t = np.cumsum(np.full(3001, 1e-3)) - 1e-3  # accumulated times: t[2000] is not exactly 2.0
    e = np.zeros_like(t)
    e[2000] = 1.0
    res = _run(t, e)
    np.testing.assert_allclose(metrics.rmse(res, t0=2.0), [math.sqrt(1.0 / 1001)], rtol=ROUNDOFF)


def test_iae_of_linear_and_sine() -> None:
    """IAE is exact for a piecewise-linear |e| (trapezoid) and ≈ 4 for |sin(π t)| on [0, 2π/π·2]."""
    t = _time(2.0)
    res = _run(t, np.column_stack([1.0 - t, np.sin(np.pi * t)]))
    out = metrics.iae(res)
    # |1 - t| on [0, 2] has area 1, and the trapezoid rule is exact since the kink is at a sample.
    np.testing.assert_allclose(out[0], 1.0, rtol=1e-12)
    # ∫_0^2 |sin π t| dt = 4/π; trapezoid error ~ DT² ∫|f''| / 12 ≈ 1e-6 · 2π / 12 ≈ 5e-7.
    np.testing.assert_allclose(out[1], 4.0 / np.pi, atol=1e-6)
    np.testing.assert_allclose(metrics.iae(res, t0=1.0)[0], 0.5, rtol=1e-12)


def test_torque_rms_peak_and_chattering_of_square_wave() -> None:
    """A ±A square wave of period P over T s: RMS A, peak A, total variation 2A per half period."""
    t = _time(4.0)
    amp, period = 2.0, 0.5
    # Phase-shifted by a quarter sample so that no sample sits on a jump.
    square = amp * np.sign(np.sin(2 * np.pi * (t + DT / 4) / period))
    tau = np.column_stack([square, np.full_like(t, -3.0)])
    res = _run(t, np.zeros((t.size, 2)), tau=tau)
    np.testing.assert_allclose(metrics.torque_rms(res), [amp, 3.0], rtol=ROUNDOFF)
    np.testing.assert_allclose(metrics.torque_peak(res), [amp, 3.0], rtol=ROUNDOFF)
    # Jumps at t = k P/2 - DT/4 for k = 1..16: all between samples of [0, 4], the last just before 4.
    n_jumps = 2 * 4.0 / period
    np.testing.assert_allclose(metrics.chattering(res), [n_jumps * 2 * amp / 4.0, 0.0], rtol=ROUNDOFF)


def test_observer_rmse_and_saturation_fraction() -> None:
    """observer_rmse is the RMS of tau_hat - tau_dist; saturation_fraction counts tau != tau_cmd."""
    t = _time(1.0)  # 1001 samples
    tau_dist = np.column_stack([3 * np.sin(2 * np.pi * t), np.zeros_like(t)])
    tau_hat = tau_dist + np.column_stack([np.full_like(t, 0.1), np.full_like(t, -0.2)])
    tau_cmd = np.column_stack([np.linspace(-2, 2, t.size), np.zeros_like(t)])
    tau = np.clip(tau_cmd, -1.0, 1.0)
    res = _run(t, np.zeros((t.size, 2)), tau=tau, tau_cmd=tau_cmd, tau_dist=tau_dist, tau_hat=tau_hat)
    np.testing.assert_allclose(metrics.observer_rmse(res), [0.1, 0.2], rtol=1e-10)
    # linspace(-2, 2, 1001) has step 0.004: |x| > 1 for 250 samples at each end.
    np.testing.assert_allclose(metrics.saturation_fraction(res), [500 / 1001, 0.0], rtol=ROUNDOFF)
    np.testing.assert_allclose(metrics.saturation_fraction(res, atol=0.5), [250 / 1001, 0.0], rtol=ROUNDOFF)


def test_metrics_on_sliced_result_use_its_start() -> None:
    """Metrics with t0=None work on a result cut by slice_time (starting after 0)."""
    t = _time(4.0)
    res = _run(t, np.exp(-t)).slice_time(2.5, 4.0)
    np.testing.assert_allclose(metrics.max_abs_error(res), [math.exp(-2.5)], rtol=ROUNDOFF)
    np.testing.assert_array_equal(metrics.first_reach_time(res, tol=0.1), [2.5])  # exp(-2.5) = 0.082


def test_summary_is_strict_json_with_documented_keys() -> None:
    """The summary holds per-joint lists under unit-named keys, NaN as None, all json.dumps-able."""
    t = _time(5.0)
    res = _run(t, np.column_stack([np.exp(-t), np.full_like(t, 1.0)]), tau=np.ones((t.size, 2)))
    out = metrics.summary(res, tol=0.01, t0=2.0)
    text = json.dumps(out, allow_nan=False)
    assert json.loads(text) == out
    expected_keys = {
        "tol_rad",
        "t0_s",
        "first_reach_s",
        "settling_s",
        "rmse_after_2s_rad",
        "max_abs_error_rad",
        "max_abs_error_after_2s_rad",
        "iae_rad_s",
        "torque_rms_Nm",
        "torque_peak_Nm",
        "chattering_Nm_per_s",
        "observer_rmse_Nm",
        "saturation_fraction",
    }
    assert set(out) == expected_keys
    assert out["first_reach_s"][1] is None and out["settling_s"][1] is None
    np.testing.assert_allclose(out["first_reach_s"][0], math.log(100.0), atol=DT)
    np.testing.assert_allclose(out["rmse_after_2s_rad"][1], 1.0, rtol=ROUNDOFF)


def test_parameter_errors() -> None:
    """Non-positive tol, t0 outside the run and a one-sample chattering window raise ParameterError."""
    t = _time(1.0)
    res = _run(t, np.exp(-t))
    for bad_tol in (0.0, -0.01, math.nan):
        with pytest.raises(ParameterError, match="tol"):
            metrics.first_reach_time(res, tol=bad_tol)
        with pytest.raises(ParameterError, match="tol"):
            metrics.settling_time(res, tol=bad_tol)
    with pytest.raises(ParameterError, match=r"t0 = 2.0 s must lie within the run"):
        metrics.rmse(res)  # default t0 = 2 s, run of 1 s
    with pytest.raises(ParameterError, match="t0"):
        metrics.iae(res, t0=-1.0)
    with pytest.raises(ParameterError, match="t0"):
        metrics.summary(res, t0=5.0)
    with pytest.raises(ParameterError, match="two samples"):
        metrics.chattering(res, t0=1.0)
    with pytest.raises(ParameterError, match="atol"):
        metrics.saturation_fraction(res, atol=-1.0)
