"""Oustaloup's filter: FOMCON's definition, its modal realization and its discretization."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fnftsm.errors import ParameterError
from fnftsm.fractional import OustaloupFilter, derivative, oustaloup_state_space, oustaloup_zpk

ORDERS = [0.1, 0.5, 0.9]


@pytest.mark.parametrize("order", ORDERS)
def test_frequency_response_in_band(order: float) -> None:
    """|G(jw)| and arg G(jw) follow (jw)^r inside the default band [1e-3, 1e3] rad/s, N = 5.

    Tolerances are the ripple of FOMCON's formula (measured for r = 0.9, the worst case): in
    the central two decades 0.03 % and 0.51 deg, over the central four decades 0.45 % and 5.1 deg.
    """
    f = OustaloupFilter(order)
    for lo, hi, mag_tol, phase_tol in [(1e-1, 1e1, 1e-3, 0.6), (1e-2, 1e2, 5e-3, 5.5)]:
        w = np.geomspace(lo, hi, 801)
        ratio = f.frequency_response(w) / (1j * w) ** order
        np.testing.assert_allclose(np.abs(ratio), 1.0, atol=mag_tol)
        np.testing.assert_allclose(np.degrees(np.angle(ratio)), 0.0, atol=phase_tol)


@pytest.mark.parametrize("order", ORDERS)
def test_dc_and_high_frequency_gains(order: float) -> None:
    """The standard filter has DC gain w_b^r and high-frequency gain w_h^r (FOMCON's oustapp)."""
    wb, wh = 1e-2, 30.0
    f = OustaloupFilter(order, band=(wb, wh), N=4)
    np.testing.assert_allclose(f.dc_gain, wb**order, rtol=1e-12)
    np.testing.assert_allclose(f.hf_gain, wh**order, rtol=1e-12)
    np.testing.assert_allclose(abs(f.frequency_response(np.array([1e9]))[0]), wh**order, rtol=1e-6)
    _, _, c, d = f.state_space()
    np.testing.assert_allclose(d[0, 0] + c.sum(), wb**order, rtol=1e-9)  # G(0) = D + sum C (B = p)


@pytest.mark.parametrize("order", ORDERS)
def test_refined_in_band_gain(order: float) -> None:
    """FOMCON's refined filter (b = 10, d = 9) has in-band gain 0.9^r and DC gain 0, as coded.

    Tolerance: 0.1 % in magnitude and 0.1 deg in phase over the central two decades (measured
    ripple 0.05 % / 0.05 deg).
    """
    f = OustaloupFilter(order, refined=True)
    assert f.n_states == 2 * 5 + 3
    w = np.geomspace(1e-1, 1e1, 401)
    ratio = f.frequency_response(w) / (1j * w) ** order
    np.testing.assert_allclose(np.abs(ratio), 0.9**order, rtol=1e-3)
    np.testing.assert_allclose(np.degrees(np.angle(ratio)), 0.0, atol=0.1)
    assert f.dc_gain == 0.0
    np.testing.assert_allclose(f.hf_gain, (0.9 * 1e3) ** order / (1 - order), rtol=1e-12)


def test_zpk_matches_fomcon_formula() -> None:
    """Zeros, poles and gain follow FOMCON's oustapp formula (k = -N..N)."""
    r, wb, wh, n = 0.9, 1e-3, 1e3, 5
    z, p, k = oustaloup_zpk(r, (wb, wh), n)
    mu = wh / wb
    kk = np.arange(-n, n + 1)
    np.testing.assert_allclose(-z, wb * mu ** ((kk + n + 0.5 * (1 - r)) / (2 * n + 1)), rtol=1e-14)
    np.testing.assert_allclose(-p, wb * mu ** ((kk + n + 0.5 * (1 + r)) / (2 * n + 1)), rtol=1e-14)
    assert k == pytest.approx(wh**r, rel=1e-15)


@pytest.mark.parametrize("refined", [False, True])
def test_modal_state_space_matches_zpk(refined: bool) -> None:
    """C (jw I - A)^-1 B + D of the diagonal realization equals the zero-pole-gain form.

    To 1e-10 relative, or 1e-14 of the feedthrough D absolute: the refined filter's zero at
    s = 0 makes G = D + sum(...) a cancellation below w_b, exact only to rounding of D.
    """
    a, b, c, d = oustaloup_state_space(0.9, refined=refined)
    assert np.count_nonzero(a - np.diag(np.diag(a))) == 0
    assert np.all(np.diag(a) < 0)
    w = np.geomspace(1e-5, 1e6, 200)
    modal = (c @ (b / (1j * w[None, :] - np.diag(a)[:, None]))).ravel() + d[0, 0]
    zpk = OustaloupFilter(0.9, refined=refined).frequency_response(w)
    np.testing.assert_allclose(modal, zpk, rtol=1e-10, atol=1e-14 * d[0, 0])


def test_vectorized_channels_match_state_space(rng: np.random.Generator) -> None:
    """derivative(x, u) and output(x, u) on (channels, n) states equal A x + B u and C x + D u."""
    f = OustaloupFilter(0.9)
    a, b, c, d = f.state_space()
    x = rng.standard_normal((4, f.n_states))
    u = rng.standard_normal(4)
    np.testing.assert_allclose(f.derivative(x, u), x @ a.T + u[:, None] * b.ravel()[None, :], rtol=1e-14)
    np.testing.assert_allclose(f.output(x, u), (x @ c.T).ravel() + d[0, 0] * u, rtol=1e-13)
    assert f.initial_state(4).shape == (4, f.n_states)


def _continuous_response(f: OustaloupFilter, w: float, t: np.ndarray) -> np.ndarray:
    """Exact output of the continuous filter, from rest, for u = sin(w t) (mode by mode)."""
    p = f.rates[None, :]
    tt = t[:, None]
    x = p / (p**2 + w**2) * (p * np.sin(w * tt) - w * np.cos(w * tt) + w * np.exp(-p * tt))
    return np.asarray(f.output(x, np.sin(w * t)))


@pytest.mark.parametrize("order", [0.5, 0.9])
def test_discrete_matches_continuous(order: float) -> None:
    """The discrete operator reproduces the continuous filter on sin(pi t): FOH O(h^2), ZOH O(h).

    The FOH error is about D h^2 max|u''| / 12 (the interpolation error of u, averaged over a
    sample, seen by the fast modes at the feedthrough gain D); the ZOH error about
    D h max|u'| / 2. Halving h divides the first by 4 and the second by 2 (+-20 %).
    """
    f = OustaloupFilter(order)
    errors: dict[str, list[float]] = {"foh": [], "zoh": []}
    for h in (2e-3, 1e-3):
        t = np.arange(0, 2001) * h
        ref = _continuous_response(f, np.pi, t)
        for hold in errors:
            op = derivative(order, h, scheme="oustaloup", semantics="rl", hold=hold)
            y = np.array([op.step(np.array([v]))[0] for v in np.sin(np.pi * t)])
            errors[hold].append(np.max(np.abs(y - ref)))
    h = 1e-3
    assert errors["foh"][1] < 1.5 * f.hf_gain * h**2 * np.pi**2 / 12
    assert errors["zoh"][1] < 1.5 * f.hf_gain * h * np.pi / 2
    assert 3.2 < errors["foh"][0] / errors["foh"][1] < 4.8
    assert 1.6 < errors["zoh"][0] / errors["zoh"][1] < 2.4


def test_filter_integrates_with_solve_ivp() -> None:
    """Two channels integrated by an ODE solver agree with the discrete operator (FOH, h = 1e-3)."""
    f = OustaloupFilter(0.9, band=(1e-1, 1e2), N=3)
    h, n = 1e-3, 1000
    t = np.arange(n + 1) * h

    def u(tt: float) -> np.ndarray:
        return np.array([np.sin(3 * tt), np.cos(2 * tt) - 1.0])

    sol = solve_ivp(
        lambda tt, x: f.derivative(x.reshape(2, -1), u(tt)).ravel(),
        (0, t[-1]),
        np.zeros(2 * f.n_states),
        method="Radau",
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
    )
    y_ct = np.array([f.output(sol.y[:, i].reshape(2, -1), u(ti)) for i, ti in enumerate(t)])
    op = derivative(0.9, h, scheme="oustaloup", semantics="rl", channels=2, band=(1e-1, 1e2), N=3)
    y_dt = np.array([op.step(u(ti)) for ti in t])
    # FOH error ~ D h^2 max|u''| / 12 (see above) = 4.7e-5 here; the bound adds 50 %.
    np.testing.assert_allclose(y_dt, y_ct, rtol=0, atol=1.5 * f.hf_gain * h**2 * 9 / 12)


def test_operator_gain_is_the_newest_sample_weight() -> None:
    """The gain equals y_n(x_n = 1) - y_n(x_n = 0) after any history; ZOH gain is w_h^r."""
    for hold in ("foh", "zoh"):
        op = derivative(0.9, 1e-3, scheme="oustaloup", semantics="rl", hold=hold)
        for v in np.linspace(0, 1, 50):
            op.step(np.array([v]))
        s = op.snapshot()
        y1 = op.step(np.array([1.0]))[0]
        op.restore(s)
        y0 = op.step(np.array([0.0]))[0]
        np.testing.assert_allclose(y1 - y0, op.gain, rtol=1e-12)
    zoh = derivative(0.9, 1e-3, scheme="oustaloup", hold="zoh")
    np.testing.assert_allclose(zoh.gain, 1e3**0.9, rtol=1e-12)


def test_bad_filter_parameters() -> None:
    """Bad band, N, order or hold raise ParameterError naming the value."""
    with pytest.raises(ParameterError, match="band"):
        OustaloupFilter(0.5, band=(10.0, 1.0))
    with pytest.raises(ParameterError, match="band"):
        OustaloupFilter(0.5, band=5.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="N = 0"):
        OustaloupFilter(0.5, N=0)
    with pytest.raises(ParameterError, match=r"order = 1\.2"):
        OustaloupFilter(1.2)
    with pytest.raises(ParameterError, match="hold = 'cubic'"):
        derivative(0.5, 1e-3, scheme="oustaloup", hold="cubic")
    with pytest.raises(ParameterError, match="complex poles"):
        OustaloupFilter(0.5, band=(1e-4, 0.5), refined=True)
