"""Interface of the fractional operators: factory, semantics, state, warnings and errors."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.special import binom, gamma

from fnftsm.errors import HorizonWarning, NonFiniteError, ParameterError, ShapeError
from fnftsm.fractional import (
    SCHEMES,
    GrunwaldLetnikov,
    L1Caputo,
    OustaloupOperator,
    SOECaputo,
    apply,
    derivative,
    gl_weights,
    l12_weights,
    soe_kernel,
)

H = 1e-3  # [s]
CONFIGS = [
    ("gl", {}),
    ("l1", {}),
    ("l1", {"variant": "quadratic"}),
    ("soe", {}),
    ("soe", {"variant": "quadratic"}),
    ("oustaloup", {}),
    ("oustaloup", {"refined": True, "hold": "zoh"}),
]


def _signal(rng: np.random.Generator, n: int, channels: int) -> np.ndarray:
    t = np.arange(n)[:, None] * H
    return 1.0 + np.sin(5 * t + rng.uniform(0, 6, channels)) + 0.05 * rng.standard_normal((n, channels))


def test_factory_builds_each_scheme() -> None:
    """derivative() returns the scheme's class with the requested order, dt, channels, semantics."""
    classes = {"gl": GrunwaldLetnikov, "l1": L1Caputo, "soe": SOECaputo, "oustaloup": OustaloupOperator}
    assert set(SCHEMES) == set(classes)
    for name, cls in classes.items():
        op = derivative(0.9, H, scheme=name, semantics="rl", channels=7)
        assert isinstance(op, cls)
        assert (op.order, op.dt, op.channels, op.semantics, op.scheme) == (0.9, H, 7, "rl", name)
        assert op.step(np.zeros(7)).shape == (7,)


def test_gains() -> None:
    """The gain is the newest sample's weight: dt^-a (GL), dt^-a / Gamma(2-a) (L1), w_h^a (ZOH filter)."""
    a = 0.9
    assert derivative(a, H, "gl").gain == pytest.approx(H**-a, rel=1e-15)
    assert derivative(a, H, "l1").gain == pytest.approx(H**-a / gamma(2 - a), rel=1e-14)
    assert derivative(a, H, "soe").gain == pytest.approx(H**-a / gamma(2 - a), rel=1e-14)
    beta = l12_weights(a, 2)
    quad = H**-a / gamma(1 - a) * (1 / (1 - a) + beta[0] + beta[1] / 2)
    assert derivative(a, H, "l1", variant="quadratic").gain == pytest.approx(quad, rel=1e-14)
    assert derivative(a, H, "soe", variant="quadratic").gain == pytest.approx(quad, rel=1e-9)
    assert derivative(a, H, "oustaloup", band=(1e-3, 30.0), hold="zoh").gain == pytest.approx(30.0**a, rel=1e-14)


@pytest.mark.parametrize(("scheme", "options"), CONFIGS)
def test_gain_is_newest_sample_weight(scheme: str, options: dict, rng: np.random.Generator) -> None:
    """After any history, y_n(x_n) - y_n(0) = gain * x_n (the operators are linear in x_n)."""
    op = derivative(0.5, H, scheme=scheme, semantics="rl", channels=2, **options)
    for x in _signal(rng, 300, 2):
        op.step(x)
    state = op.snapshot()
    x = np.array([0.7, -1.3])
    y1 = op.step(x)
    op.restore(state)
    y0 = op.step(np.zeros(2))
    np.testing.assert_allclose(y1 - y0, op.gain * x, rtol=1e-10)


@pytest.mark.parametrize(("scheme", "options"), CONFIGS)
def test_rl_caputo_identity(scheme: str, options: dict, rng: np.random.Generator) -> None:
    """D_RL f = D_C f + f(0) t^-a / Gamma(1 - a); at sample 0, RL gives gain * f(0) and Caputo 0.

    Exact (to rounding, 1e-12) for L1 / SOE, which add the term; for GL the difference is
    dt^-a f(0) sum_k w_k, which is the term up to O(dt / t) (1e-2 relative at t >= 0.05); for
    the filters it is their step response, within 3 % of the term for t in [0.05, 10] s, well
    inside the band [1e-3, 1e3] rad/s.
    """
    a = 0.5
    n = 10_001
    x = _signal(rng, n, 2)
    rl = apply(a, H, x, scheme=scheme, semantics="rl", **options)
    cap = apply(a, H, x, scheme=scheme, semantics="caputo", **options)
    op = derivative(a, H, scheme=scheme, **options)
    np.testing.assert_allclose(rl[0], op.gain * x[0], rtol=1e-14)
    np.testing.assert_allclose(cap[0], 0.0, atol=1e-12)
    t = np.arange(1, n)[:, None] * H
    term = x[0] * t**-a / gamma(1 - a)
    diff = rl[1:] - cap[1:]
    if scheme in ("l1", "soe"):
        np.testing.assert_allclose(diff, term, rtol=1e-12)
    else:
        late = t[:, 0] >= 0.05
        gain = 0.9**a if options.get("refined") else 1.0  # the refined filter's in-band gain
        rtol = 1e-2 if scheme == "gl" else 3e-2
        np.testing.assert_allclose(diff[late], gain * term[late], rtol=rtol)


def test_gl_weights_are_binomials() -> None:
    """gl_weights gives (-1)^k binom(a, k) and the partial sums (-1)^n binom(a - 1, n)."""
    a = 0.3
    w = gl_weights(a, 2000)
    k = np.arange(30)
    np.testing.assert_allclose(w[:30], (-1.0) ** k * binom(a, k), rtol=1e-12)
    n = np.array([10, 100, 1999])
    np.testing.assert_allclose(np.cumsum(w)[n], (-1.0) ** n * binom(a - 1, n), rtol=1e-10)


def test_l12_weights_match_quadrature() -> None:
    """beta_m = int_0^1 (m + v)^-a (1/2 - v) dv is accurate on both sides of the series switch."""
    from scipy.integrate import quad

    a = 0.9
    beta = l12_weights(a, 200_001)
    assert beta[0] == pytest.approx(a / (2 * (1 - a) * (2 - a)), rel=1e-15)
    for m in (1, 5, 19, 20, 21, 1000, 200_000):
        big_m = m + 0.5

        # (m+v)^-a - (m+1/2)^-a, without cancellation; subtracting a constant leaves the
        # integral unchanged because int_0^1 (1/2 - v) dv = 0.
        def integrand(v: float, big_m: float = big_m) -> float:
            return big_m**-a * np.expm1(-a * np.log1p((v - 0.5) / big_m)) * (0.5 - v)

        ref = quad(integrand, 0, 1, epsabs=0, epsrel=1e-12, limit=200)[0]
        assert beta[m] == pytest.approx(ref, rel=1e-9), m


def test_soe_kernel_accuracy_and_cache() -> None:
    """The SOE kernel meets its tolerance on [dt, T], has positive terms, is cached and degrades gracefully."""
    k = soe_kernel(0.9, H, 10.0, 1e-10)
    assert soe_kernel(0.9, H, 10.0, 1e-10) is k
    t = np.geomspace(H, 10.0, 3000)
    np.testing.assert_allclose(k(t), t**-0.9, rtol=1e-10)
    assert np.all(k.exponents > 0) and np.all(k.weights > 0)
    assert 30 <= k.n_terms <= 60
    assert 0.9 < k.relative_value(1000.0) < 1.0  # 100 horizons beyond: within 10 % (measured 0.97)
    with pytest.raises(ValueError):
        k.weights[0] = 1.0  # shared through the cache: read-only


def test_horizon_warning_fires_once() -> None:
    """Past its horizon the SOE operator warns exactly once per run (reset re-arms it)."""
    op = derivative(0.5, H, scheme="soe", horizon=100 * H)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(101):
            op.step(np.ones(1))
        assert not caught  # t_100 = horizon: still inside
        for _ in range(400):
            op.step(np.ones(1))
        assert [w.category for w in caught] == [HorizonWarning]
        assert "horizon" in str(caught[0].message)
        op.reset()
        for _ in range(300):
            op.step(np.ones(1))
        assert len(caught) == 2


@pytest.mark.parametrize(("scheme", "options"), CONFIGS)
def test_snapshot_restore_round_trip(scheme: str, options: dict, rng: np.random.Generator) -> None:
    """restore(snapshot()) continues bit-identically, also into a freshly built operator."""
    x = _signal(rng, 2000, 3)
    op = derivative(0.9, H, scheme=scheme, semantics="rl", channels=3, **options)
    for v in x[:1500]:
        op.step(v)
    state = op.snapshot()
    first = np.array([op.step(v) for v in x[1500:]])
    op.restore(state)
    again = np.array([op.step(v) for v in x[1500:]])
    np.testing.assert_array_equal(again, first)
    other = derivative(0.9, H, scheme=scheme, semantics="rl", channels=3, **options)
    other.restore(state)
    np.testing.assert_array_equal(np.array([other.step(v) for v in x[1500:]]), first)
    wrong = derivative(0.5, H, scheme=scheme, semantics="rl", channels=3, **options)
    with pytest.raises(ParameterError, match="configuration"):
        wrong.restore(state)
    with pytest.raises(ParameterError, match="not a snapshot"):
        other.restore([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="incomplete"):
        other.restore({**state, "data": {}})
    assert other.n_samples == 0  # a failed restore leaves a reset operator, not a half-set one


@pytest.mark.parametrize(("scheme", "options"), CONFIGS)
def test_reset_and_fresh_outputs(scheme: str, options: dict, rng: np.random.Generator) -> None:
    """reset() gives a fresh operator; step() returns new arrays; step_unchecked equals step."""
    x = _signal(rng, 1500, 2)  # > 1024: the full-memory buffers grow once
    op = derivative(0.3, H, scheme=scheme, channels=2, **options)
    first = np.array([op.step(v) for v in x])
    op.reset()
    assert op.n_samples == 0
    second = np.array([op.step_unchecked(v) for v in x])
    np.testing.assert_array_equal(first, second)
    y1 = op.step(x[0])
    y1_copy = y1.copy()
    op.step(x[1])
    np.testing.assert_array_equal(y1, y1_copy)


def test_apply_shapes_and_times() -> None:
    """apply() takes dt or uniform times, 1-D or (n, channels) samples, and returns the same shape."""
    t = np.arange(100) * H
    f = np.sin(t)
    y1 = apply(0.5, H, f, scheme="l1")
    y2 = apply(0.5, t, f, scheme="l1")
    np.testing.assert_array_equal(y1, y2)
    y3 = apply(0.5, H, np.column_stack([f, 2 * f]), scheme="l1")
    assert y3.shape == (100, 2)
    np.testing.assert_allclose(y3[:, 1], 2 * y1, rtol=1e-14)
    with pytest.raises(ParameterError, match="uniformly"):
        apply(0.5, t**2, f)
    with pytest.raises(ShapeError):
        apply(0.5, t[:50], f)
    with pytest.raises(NonFiniteError):
        apply(0.5, H, np.full(10, np.nan))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"order": 0.0}, r"order = 0\.0 is outside \(0, 1\)"),
        ({"order": 1.0}, r"order = 1\.0 is outside"),
        ({"order": 1.5}, r"D\^\(r-1\) f'"),
        ({"order": float("nan")}, "order = nan"),
        ({"order": "x"}, "order = 'x'"),
        ({"dt": 0.0}, "dt = 0.0"),
        ({"dt": -1e-3}, "dt = -0.001"),
        ({"dt": float("inf")}, "dt = inf"),
        ({"channels": 0}, "channels = 0"),
        ({"channels": 2.5}, "channels = 2.5"),
        ({"channels": True}, "channels = True"),
        ({"semantics": "grunwald"}, "semantics = 'grunwald'.*'caputo'.*'rl'"),
        ({"scheme": "fft"}, "scheme = 'fft' is unknown; valid schemes: 'gl', 'l1', 'soe', 'oustaloup'"),
        ({"scheme": "gl", "variant": "linear"}, "unknown option.*variant.*valid options: capacity"),
        ({"scheme": "soe", "band": (1, 2)}, "unknown option.*band.*valid options: variant, horizon, tol"),
        ({"scheme": "soe", "variant": "cubic"}, "variant = 'cubic'"),
        ({"scheme": "soe", "tol": 1e-20}, r"tol = 1e-20 must be in \[1e-13, 1e-2\]"),
        ({"scheme": "soe", "horizon": 1e-3}, "horizon = 0.001 s must be at least 2 dt"),
        ({"scheme": "l1", "capacity": 0}, "capacity = 0"),
        ({"scheme": "oustaloup", "N": 2.0}, "N = 2.0"),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs: dict, match: str) -> None:
    """Bad orders, periods, channels, semantics, schemes and options raise ParameterError with value and rule."""
    args = {"order": 0.5, "dt": H, "scheme": "soe", "semantics": "caputo", "channels": 1}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        derivative(**args)


@pytest.mark.parametrize(("scheme", "options"), CONFIGS)
def test_bad_samples(scheme: str, options: dict) -> None:
    """step() rejects wrong shapes and NaN/inf, and a rejected sample leaves the state untouched."""
    op = derivative(0.5, H, scheme=scheme, channels=3, **options)
    ref = derivative(0.5, H, scheme=scheme, channels=3, **options)
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(op.step(x), ref.step(x))
    with pytest.raises(ShapeError, match=r"x must have shape \(3,\), got shape \(2,\)"):
        op.step(np.ones(2))
    with pytest.raises(ShapeError):
        op.step(np.ones((3, 1)))
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(NonFiniteError, match="NaN or inf"):
            op.step(np.array([0.0, bad, 1.0]))
    np.testing.assert_array_equal(op.step(2 * x), ref.step(2 * x))
    assert math.isfinite(float(op.step(x).sum()))
