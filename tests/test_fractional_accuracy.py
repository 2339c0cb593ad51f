"""Accuracy of the online fractional operators against closed forms (numerics notes, section 7)."""

from __future__ import annotations

import numpy as np
import pytest
from pymittagleffler import mittag_leffler
from scipy.special import erfcx, gamma

from fnftsm.fractional import apply, derivative

H = 1e-3  # [s] the sampling period of numerics notes section 7
T_END = 10.0  # [s]
W = np.pi  # [rad/s] of the test sinusoid sin(pi t)

# The notes' table (max error on t >= 0.1 at h = 1e-3) is given to 1-2 significant digits, so
# each bound is the table value plus 5 %.
TABLE_MARGIN = 1.05
TABLE = [
    # scheme, options, order, table value
    ("gl", {}, 0.9, 4e-3),
    ("gl", {}, 0.1, 2.5e-4),
    ("l1", {}, 0.9, 2.2e-3),
    ("l1", {}, 0.1, 1.2e-6),
    ("soe", {}, 0.9, 2.2e-3),
    ("soe", {}, 0.1, 1.2e-6),
    ("soe", {"variant": "quadratic"}, 0.9, 4.3e-6),
    ("soe", {"variant": "quadratic"}, 0.1, 1e-9),
    ("l1", {"variant": "quadratic"}, 0.9, 4.3e-6),
    ("l1", {"variant": "quadratic"}, 0.1, 1e-9),
    ("oustaloup", {}, 0.9, 9e-3),
    ("oustaloup", {}, 0.1, 5e-4),
]


@pytest.fixture(scope="module")
def grid() -> np.ndarray:
    return np.arange(0.0, T_END + H / 2, H)


def caputo_sin(order: float, t: np.ndarray) -> np.ndarray:
    """D_C^a sin(w t) = w t^(1-a) E_{2,2-a}(-w^2 t^2)."""
    return np.asarray((W * t ** (1 - order) * mittag_leffler(-((W * t) ** 2), 2.0, 2.0 - order)).real)


@pytest.mark.parametrize(("scheme", "options", "order", "table"), TABLE)
def test_sin_error_within_table(grid: np.ndarray, scheme: str, options: dict, order: float, table: float) -> None:
    """D^a sin(pi t) at h = 1e-3 on [0, 10]: max error on t >= 0.1 is within the notes' table."""
    y = apply(order, H, np.sin(W * grid), scheme=scheme, **options)
    err = np.max(np.abs(y - caputo_sin(order, grid))[grid >= 0.1])
    assert err <= table * TABLE_MARGIN, f"{scheme} {options} order {order}: error {err:.3e} > table {table:.1e}"


@pytest.mark.parametrize("order", [0.1, 0.5, 0.9])
def test_power_laws(order: float) -> None:
    """D_C^a t^k = Gamma(k+1)/Gamma(k+1-a) t^(k-a): L1 is exact for t, the quadratic variant for t^2."""
    h = 1e-2
    t = np.arange(0, 201) * h
    exact1 = gamma(2) / gamma(2 - order) * t ** (1 - order)
    exact2 = gamma(3) / gamma(3 - order) * t ** (2 - order)
    rounding = 1e-12  # relative: sums of ~200 rounded terms
    kernel = 1e-9  # relative: the SOE kernel tolerance 1e-10 times a safety factor
    np.testing.assert_allclose(apply(order, h, t, scheme="l1"), exact1, rtol=rounding, atol=1e-14)
    np.testing.assert_allclose(apply(order, h, t, scheme="soe"), exact1, rtol=kernel, atol=1e-14)
    # Quadratic: exact from sample 2 on (sample 1 uses the linear interpolant).
    q = apply(order, h, t**2, scheme="l1", variant="quadratic")
    np.testing.assert_allclose(q[2:], exact2[2:], rtol=rounding)
    q = apply(order, h, t**2, scheme="soe", variant="quadratic")
    np.testing.assert_allclose(q[2:], exact2[2:], rtol=kernel)
    # GL is first order: at t = 2 its error is O(h) relative.
    g = apply(order, h, t, scheme="gl")
    np.testing.assert_allclose(g[-1], exact1[-1], rtol=order * h / t[-1] * 10)


def test_relaxation_closed_form(grid: np.ndarray) -> None:
    """The solution y = E_{1/2}(-t^(1/2)) = erfcx(sqrt t) of D_C^(1/2) y = -y: every scheme reproduces it.

    The t^(1/2) singularity of y at 0 limits all schemes; the bounds are the measured errors
    (h = 1e-3, t >= 1) plus 50 %.
    """
    y = erfcx(np.sqrt(grid))
    np.testing.assert_allclose(mittag_leffler(-np.sqrt(grid[:50]), 0.5, 1.0).real, y[:50], rtol=1e-13)
    bounds = {
        ("gl", "linear"): 3.6e-5 * 1.5,
        ("l1", "linear"): 3.2e-6 * 1.5,
        ("soe", "linear"): 3.2e-6 * 1.5,
        ("soe", "quadratic"): 1.0e-6 * 1.5,
        ("oustaloup", "linear"): 1.2e-3 * 1.5,
    }
    late = grid >= 1.0
    for (scheme, variant), bound in bounds.items():
        opts = {"variant": variant} if scheme == "soe" else {}
        d = apply(0.5, H, y, scheme=scheme, **opts)
        err = np.max(np.abs(d + y)[late])
        assert err <= bound, f"{scheme} {variant}: {err:.2e} > {bound:.2e}"


def test_relaxation_solved_online() -> None:
    """Solving D_C^(1/2) y = -y step by step with the SOE operator, its gain and snapshot/restore.

    y_n = gain x_n + r_n, so x_n = -r_n / (1 + gain) where r_n is the output for x_n = 0. The
    implicit L1 solution converges like h^(1/2) near the singular start; at h = 1e-3 it is
    within 1e-3 of erfcx(sqrt t) on [1, 5] (measured 2.2e-4).
    """
    h = 1e-3
    n = 5000
    op = derivative(0.5, h, scheme="soe", horizon=n * h)
    ys = np.empty(n + 1)
    ys[0] = 1.0
    op.step(np.array([1.0]))
    zero = np.zeros(1)
    for k in range(1, n + 1):
        state = op.snapshot()
        r = op.step_unchecked(zero)[0]
        op.restore(state)
        ys[k] = -r / (1.0 + op.gain)
        op.step_unchecked(np.array([ys[k]]))
    t = np.arange(n + 1) * h
    late = t >= 1.0
    np.testing.assert_allclose(ys[late], erfcx(np.sqrt(t[late])), atol=1e-3)


def test_composition_gives_first_derivative(grid: np.ndarray) -> None:
    """D^0.1 D^0.9 f = f' for f = sin(pi t) (Caputo, f(0) = 0 and D^0.9 f(0) = 0).

    Bounds: measured max error on t >= 0.1 plus 50 % (the inner derivative is only C^0.1 at 0).
    """
    f = np.sin(W * grid)
    fp = W * np.cos(W * grid)
    bounds = {
        ("gl", None): 4.9e-3 * 1.5,
        ("l1", None): 2.5e-3 * 1.5,
        ("soe", None): 2.5e-3 * 1.5,
        ("soe", "quadratic"): 5.8e-4 * 1.5,
        ("oustaloup", None): 1.17e-2 * 1.5,
    }
    mask = grid >= 0.1
    for (scheme, variant), bound in bounds.items():
        opts = {"variant": variant} if variant else {}
        d = apply(0.1, H, apply(0.9, H, f, scheme=scheme, **opts), scheme=scheme, **opts)
        err = np.max(np.abs(d - fp)[mask])
        assert err <= bound, f"{scheme} {variant}: {err:.2e} > {bound:.2e}"


@pytest.mark.parametrize("order", [0.1, 0.5, 0.9])
@pytest.mark.parametrize(
    ("scheme", "options", "expected"),
    [
        ("gl", {}, lambda a: 1.0),
        ("l1", {}, lambda a: 2.0 - a),
        ("l1", {"variant": "quadratic"}, lambda a: 3.0 - a),
        ("soe", {}, lambda a: 2.0 - a),
        ("soe", {"variant": "quadratic"}, lambda a: 3.0 - a),
    ],
)
def test_convergence_order(order: float, scheme: str, options: dict, expected) -> None:
    """Observed order at t = 1 for f = e^t - 1 (h = 1/160 -> 1/320): GL ~1, L1 ~2-a, quadratic ~3-a.

    Tolerance 0.1: for small a the h^2 term of the L1 error competes with h^(2-a) (measured
    1.81 for a = 0.1), the other observed orders are within 0.01 of theory.
    """
    exact = float((mittag_leffler(np.array([1.0]), 1.0, 2.0 - order)).real[0])
    errs = []
    for n in (160, 320):
        t = np.arange(n + 1) / n
        y = apply(order, 1.0 / n, np.expm1(t), scheme=scheme, **options)
        errs.append(abs(y[-1] - exact))
    observed = np.log2(errs[0] / errs[1])
    assert abs(observed - expected(order)) < 0.1, f"observed order {observed:.3f}, expected {expected(order):.2f}"


@pytest.mark.parametrize("order", [0.1, 0.9])
@pytest.mark.parametrize("variant", ["linear", "quadratic"])
@pytest.mark.parametrize("semantics", ["caputo", "rl"])
def test_soe_matches_full_memory(order: float, variant: str, semantics: str) -> None:
    """The constant-cost SOE scheme equals its full-memory counterpart to 1e-8 relative over 1e4 steps."""
    rng = np.random.default_rng(42)
    n, channels, h = 10_000, 3, 1e-3
    t = np.arange(n)[:, None] * h
    amp, freq, phase = rng.uniform(0.5, 2, (3, 4, channels))
    x = 0.3 + sum(amp[i] * np.sin(2 * np.pi * freq[i] * t + 7 * phase[i]) for i in range(4))
    x = x + 0.01 * rng.standard_normal(x.shape)
    full = apply(order, h, x, scheme="l1", variant=variant, semantics=semantics, capacity=n)
    fast = apply(order, h, x, scheme="soe", variant=variant, semantics=semantics, horizon=n * h)
    # Relative to the signal's scale (pointwise ratios are meaningless where y crosses 0).
    np.testing.assert_allclose(fast[1:], full[1:], rtol=0, atol=1e-8 * np.max(np.abs(full[1:])))
