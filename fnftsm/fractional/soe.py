"""Constant-cost Caputo operators: L1 / L1-2 with a sum-of-exponentials (SOE) history.

The history part of the Caputo integral, whose kernel t^-alpha is approximated on [dt, T] by
sum_j w_j exp(-s_j t), becomes one exponentially decaying state per term (Jiang, Zhang, Zhang &
Zhang, "Fast evaluation of the Caputo fractional derivative and its applications to fractional
diffusion equations", Commun. Comput. Phys. 21, 2017). Cost and memory per step are fixed by
the number of terms, not by the length of the run.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from fnftsm._validation import positive_scalar
from fnftsm.errors import HorizonWarning, ParameterError
from fnftsm.fractional.base import FLUSH_EVERY, SUBNORMAL, FloatArray, FractionalOperator, check_dt, check_order
from fnftsm.fractional.l1 import check_variant

DEFAULT_HORIZON_STEPS = 10**6
"""Default design horizon in samples (1000 s at 1 kHz)."""

DEFAULT_TOL = 1e-10
"""Default relative accuracy of the SOE kernel on [dt, horizon]."""

# Compress the trapezoid nodes below s = _TAIL_CUT / R (R = horizon / dt, in units of 1/dt) into
# a few Gauss nodes. 0.1 keeps the kernel within 0.3-5 % of exact at 100 R (measured, orders
# 0.1..0.9, tol 1e-10) for 5 more terms than a cut at 1 / R, whose kernel is 13-70 % low there.
_TAIL_CUT = 0.1


@dataclass(frozen=True)
class SOEKernel:
    """A sum of exponentials approximating t^-order on [dt, horizon].

    t^-order ~ sum_j w_j exp(-s_j t) (w = weights, s = exponents), all s_j and w_j > 0.

    Attributes:
        order: exponent of the kernel [-].
        dt: lower end of the interval [s].
        horizon: upper end of the interval [s].
        tol: requested relative accuracy [-].
        exponents: s_j [1/s], ascending.
        weights: w_j [s^-order].
        max_rel_error: largest relative error measured on a log grid of the interval [-].
    """

    order: float
    dt: float
    horizon: float
    tol: float
    exponents: FloatArray
    weights: FloatArray
    max_rel_error: float

    @property
    def n_terms(self) -> int:
        """Number of exponentials."""
        return int(self.exponents.size)

    def __call__(self, t: Any) -> FloatArray:
        """Evaluate the sum at times t [s] (any shape)."""
        t = np.asarray(t, dtype=np.float64)
        return np.exp(-np.multiply.outer(t, self.exponents)) @ self.weights

    def relative_value(self, t: float) -> float:
        """Return sum / t^-order at one time t [s]: 1 inside the horizon, below 1 far beyond it."""
        return float(self(t) * t**self.order)


def _gauss_from_discrete(nodes: FloatArray, weights: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
    """K-point Gauss rule of the discrete positive measure sum_i weights_i delta(nodes_i).

    Lanczos on diag(nodes) from sqrt(weights) with full reorthogonalization (Golub & Welsch):
    the nodes and weights it returns are real and positive and match 2k moments.
    """
    q = np.sqrt(weights)
    norm2 = float(q @ q)
    q = q / math.sqrt(norm2)
    basis = np.zeros((k, nodes.size))
    alpha = np.zeros(k)
    beta = np.zeros(k)
    size = k
    for i in range(k):
        basis[i] = q
        v = nodes * q
        alpha[i] = q @ v
        for _ in range(2):
            v -= basis[: i + 1].T @ (basis[: i + 1] @ v)
        beta[i] = math.sqrt(float(v @ v))
        if beta[i] <= 1e-300:
            size = i + 1
            break
        q = v / beta[i]
    jac = np.diag(alpha[:size]) + np.diag(beta[: size - 1], 1) + np.diag(beta[: size - 1], -1)
    theta, vecs = np.linalg.eigh(jac)
    return theta, norm2 * vecs[0] ** 2


def _build(order: float, ratio: float, tol: float, shrink: float) -> tuple[FloatArray, FloatArray, float]:
    """SOE of tau^-order on [1, ratio] (time in units of dt); returns (sigma, omega, max_rel_err)."""
    from scipy.special import gammainccinv  # imported here: scipy.special costs ~0.3-0.5 s per process start

    a = order
    # tau^-a = 1/Gamma(a) int exp(-tau e^x + a x) dx; the trapezoid rule in x converges like
    # exp(-pi^2 / step) (strip of analyticity |Im x| < pi/2).
    step = shrink * math.pi**2 / (math.log(1.0 / tol) + math.log(10.0) + 1.0)
    x_max = math.log(float(gammainccinv(a, tol / 10.0)))  # neglected terms < tol/10 at tau = 1
    x_min = math.log(tol / 10.0 * ratio**-a * a * math.gamma(a)) / a  # tail < tol/10 at tau = R
    x = np.arange(x_max, x_min, -step)[::-1]
    sigma = np.exp(x)
    omega = step * np.exp(a * x) / math.gamma(a)
    keep = sigma >= _TAIL_CUT / ratio
    tau = np.geomspace(1.0, ratio, 64 + int(200 * math.log10(ratio)))
    exact = tau**-a
    tail_s, tail_w = sigma[~keep] * ratio, omega[~keep]
    best: tuple[FloatArray, FloatArray, float] | None = None
    for k in range(1, min(30, tail_s.size) + 1):
        th, wt = _gauss_from_discrete(tail_s, tail_w, k)
        s_all = np.concatenate([th / ratio, sigma[keep]])
        w_all = np.concatenate([wt, omega[keep]])
        err = float(np.max(np.abs(np.exp(-np.multiply.outer(tau, s_all)) @ w_all / exact - 1.0)))
        if best is None or err < best[2]:
            best = (s_all, w_all, err)
        if err <= tol:
            break
    if best is None:  # no tail at all (only for absurd inputs): keep the trapezoid nodes
        err = float(np.max(np.abs(np.exp(-np.multiply.outer(tau, sigma)) @ omega / exact - 1.0)))
        best = (sigma, omega, err)
    return best


@functools.lru_cache(maxsize=128)
def _normalized_kernel(order: float, ratio: float, tol: float) -> tuple[FloatArray, FloatArray, float]:
    for shrink in (1.0, 0.85, 0.7):
        sigma, omega, err = _build(order, ratio, tol, shrink)
        if err <= tol:
            break
    if err > 2.0 * tol:
        raise ParameterError(
            f"tol = {tol:g} is not reachable for order = {order:g} and horizon / dt = {ratio:g} "
            f"(best relative error {err:.2e}); use tol >= 1e-13"
        )
    order_idx = np.argsort(sigma)
    return sigma[order_idx], omega[order_idx], err


@functools.lru_cache(maxsize=128)
def soe_kernel(order: float, dt: float, horizon: float | None = None, tol: float = DEFAULT_TOL) -> SOEKernel:
    """Build (once per argument tuple: cached) the SOE approximation of t^-order on [dt, horizon].

    Trapezoid rule of t^-order = 1/Gamma(order) int_R exp(-t e^x + order x) dx, with the nodes
    below s = 0.1 / horizon compressed into a few Gauss nodes of their own discrete measure
    (Lanczos), so the size is about 2.3 log10(horizon/dt) + 1.2 ln(1/tol) terms: 43 / 55 / 61
    terms for horizon = 1e4 / 1e6 / 1e7 samples at tol = 1e-10 (a Gauss-Jacobi + Gauss-Legendre
    construction without compression needs about 150).

    Args:
        order: kernel exponent, 0 < order < 1 [-].
        dt: sampling period, the lower end of the interval [s].
        horizon: upper end [s]; None means 1e6 samples (1e6 dt).
        tol: relative accuracy on [dt, horizon], 1e-13 <= tol <= 1e-2 [-].

    Returns:
        The kernel (its arrays are read-only: the object is shared through the cache).

    Raises:
        ParameterError: invalid order, dt, horizon or tol.
    """
    a = check_order(order, "soe")
    h = check_dt(dt)
    t_end = DEFAULT_HORIZON_STEPS * h if horizon is None else positive_scalar("horizon", horizon, "[s]")
    tol = positive_scalar("tol", tol)
    if not (1e-13 <= tol <= 1e-2):
        raise ParameterError(f"tol = {tol!r} must be in [1e-13, 1e-2] (relative accuracy of the SOE kernel)")
    if t_end < 2.0 * h:
        raise ParameterError(f"horizon = {t_end!r} s must be at least 2 dt = {2 * h!r} s; pass the intended run length")
    sigma, omega, err = _normalized_kernel(a, t_end / h, tol)
    s = sigma / h
    w = omega * h**-a
    s.setflags(write=False)
    w.setflags(write=False)
    return SOEKernel(a, h, t_end, tol, s, w, err)


def _psi(z: FloatArray) -> FloatArray:
    """psi(z) = int_0^1 exp(-z t) (1/2 - t) dt, accurate for all z >= 0."""
    out = np.empty_like(z)
    small = z < 0.5
    zs = z[small]
    term = np.ones_like(zs)
    acc = np.zeros_like(zs)
    for k in range(1, 25):  # sum_k (-z)^k / k! * (-k) / (2 (k+1) (k+2))
        term = term * (-zs) / k
        acc += term * (-k) / (2.0 * (k + 1) * (k + 2))
    out[small] = acc
    zb = z[~small]
    em = -np.expm1(-zb)
    out[~small] = 0.5 * em / zb - (em - zb * np.exp(-zb)) / zb**2
    return out


class SOECaputo(FractionalOperator):
    """L1 / L1-2 Caputo derivative with a sum-of-exponentials history: O(1) cost and memory.

    Variant "linear" is the L1 formula, error O(dt^(2-order)); "quadratic" is the L1-2 type
    formula of :class:`~fnftsm.fractional.L1Caputo`, error O(dt^(3-order)). The newest interval
    is integrated exactly as there; every older interval uses the SOE kernel of
    :func:`soe_kernel`, i.e. one state per exponential, L_j <- exp(-s_j dt) L_j + (x_{n-1} -
    x_{n-2}) (and the same for the history second differences of the quadratic variant). It
    reproduces the full-memory formula to about the kernel tolerance (Jiang et al. 2017 for
    L1; the quadratic variant compresses its second differences the same way).

    Beyond the design horizon the kernel decays faster than t^-order, so the oldest history
    is progressively forgotten (graceful: 0.3-5 % low at 100 horizons for tol = 1e-10, more for
    looser tol); one
    :class:`~fnftsm.errors.HorizonWarning` is issued per run when t_n first exceeds it.

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        channels: number of signals.
        semantics: "caputo" or "rl" (adds x_0 t^-order / Gamma(1-order); gain * x_0 at n = 0).
        variant: "linear" or "quadratic".
        horizon: design horizon [s]; None means 1e6 dt.
        tol: relative accuracy of the SOE kernel [-].
    """

    scheme = "soe"

    def __init__(
        self,
        order: float,
        dt: float,
        *,
        channels: int = 1,
        semantics: str = "caputo",
        variant: str = "linear",
        horizon: float | None = None,
        tol: float = DEFAULT_TOL,
    ) -> None:
        super().__init__(order, dt, channels=channels, semantics=semantics)
        self._variant = check_variant(variant)
        self._kernel = soe_kernel(self._order, self._dt, horizon, tol)
        a, h, ch = self._order, self._dt, self._channels
        z = self._kernel.exponents * h
        decay = np.exp(-z)
        g_lin = -np.expm1(-z) / z
        inv_g = 1.0 / math.gamma(1.0 - a)
        scale = h**-a * inv_g
        beta0 = a / (2.0 * (1.0 - a) * (2.0 - a))
        w = self._kernel.weights
        m = z.size
        self._quad = self._variant == "quadratic"
        blocks = 2 if self._quad else 1
        self._m_states = blocks * m
        if self._quad:
            hist_w = np.concatenate([w * g_lin * decay * inv_g, 0.5 * w * _psi(z) * decay * inv_g])
            cur_w = np.array([scale / (1.0 - a), scale * beta0])
        else:
            hist_w = w * g_lin * decay * inv_g
            cur_w = np.array([scale / (1.0 - a)])
        # x_n enters the newest interval and, for "quadratic", the history second difference of
        # interval n-1 (added to the Q states with weight 1 in the same step).
        self._gain = float(cur_w.sum() + (hist_w[m:].sum() if self._quad else 0.0))
        # Buffer rows: [states (blocks*m); delta_n; (delta2_n); x_0]; y_n = weights @ buffer.
        self._weights = np.concatenate([hist_w, cur_w, [0.0]])
        rows = self._weights.size
        self._buf = np.zeros((rows, ch))
        self._states = self._buf[: self._m_states]
        self._states_flat = self._states.reshape(-1)
        self._decay_flat = np.repeat(np.tile(decay, blocks), ch)
        self._drow = self._buf[self._m_states]
        self._d2row = self._buf[self._m_states + 1] if self._quad else self._drow
        self._x0row = self._buf[rows - 1]
        # States receive the previous differences: one broadcast add over (blocks, m, ch).
        self._states3 = self._states.reshape(blocks, m, ch)
        self._inc3 = self._buf[self._m_states : self._m_states + blocks].reshape(blocks, 1, ch)
        self._xprev = np.zeros(ch)
        self._tmp = np.zeros(ch)
        self._tmp2 = np.zeros(ch)
        self._warn_at = math.floor(self._kernel.horizon / h + 1e-9) + 1
        self._warned = False
        self._neg_order = -a
        self._rl_coef = inv_g  # x_0 weight of the RL term: t_n^-a / Gamma(1 - a)

    @property
    def variant(self) -> str:
        """'linear' or 'quadratic'."""
        return self._variant

    @property
    def kernel(self) -> SOEKernel:
        """The SOE kernel in use."""
        return self._kernel

    @property
    def horizon(self) -> float:
        """Design horizon [s]."""
        return self._kernel.horizon

    @property
    def n_terms(self) -> int:
        """Number of exponentials (states per channel: n_terms, or 2 n_terms for 'quadratic')."""
        return self._kernel.n_terms

    @property
    def gain(self) -> float:
        """Weight of x_n in y_n [s^-order] (for the quadratic variant from n = 3 on)."""
        return self._gain

    def step_unchecked(self, x: FloatArray) -> FloatArray:
        """Feed x_n without checks; see :meth:`FractionalOperator.step`."""
        # Hot path: positional ``out`` arguments and no temporaries (about 3 us for 7 channels).
        n = self._n
        sub = np.subtract
        if n == 0:
            np.copyto(self._xprev, x)
            if self._rl:
                np.copyto(self._x0row, x)
                self._weights[-1] = self._gain
        if self._quad:
            sub(x, self._xprev, self._tmp)  # delta_n
            if n >= 2:
                sub(self._tmp, self._drow, self._tmp2)  # delta2_n
                # Interval n-1 enters the history with the mean of its backward and forward
                # quadratics (forward only for interval 1); the 1/2 is in the weights.
                if n == 2:
                    np.copyto(self._d2row, self._tmp2)
                np.add(self._d2row, self._tmp2, self._d2row)
        if n > 0:
            np.multiply(self._states_flat, self._decay_flat, self._states_flat)
            np.add(self._states3, self._inc3, self._states3)
            if self._rl:
                self._weights[-1] = (n * self._dt) ** self._neg_order * self._rl_coef
            if n == self._warn_at:
                self._warn_horizon()
            if n % FLUSH_EVERY == 0:
                self._flush_subnormals()
        if self._quad:
            np.copyto(self._drow, self._tmp)
            np.copyto(self._d2row, self._tmp2)
        else:
            sub(x, self._xprev, self._drow)
        np.copyto(self._xprev, x)
        self._n = n + 1
        return self._weights.dot(self._buf)

    def _warn_horizon(self) -> None:
        if self._warned:
            return
        self._warned = True
        k = self._kernel
        warnings.warn(
            f"{type(self).__name__}(order={self._order:g}, dt={self._dt:g}) ran past its design horizon "
            f"T = {k.horizon:g} s at t = {self._n * self._dt:g} s: the history kernel is now approximate "
            f"(at 10 T it is {k.relative_value(10 * k.horizon):.4f} and at 100 T "
            f"{k.relative_value(100 * k.horizon):.4f} of t^-order). Build the operator with "
            "horizon >= the run length for full accuracy.",
            HorizonWarning,
            stacklevel=4,
        )

    def _flush_subnormals(self) -> None:
        # States of a constant input decay geometrically into the subnormal range, where every
        # arithmetic operation costs ~100 cycles; such values contribute < 1e-280 and are zeroed.
        s = self._states_flat
        np.copyto(s, 0.0, where=np.abs(s) < SUBNORMAL)

    def reset(self) -> None:
        """Forget all samples and re-arm the horizon warning."""
        self._buf[:] = 0.0
        self._xprev[:] = 0.0
        self._tmp2[:] = 0.0
        self._weights[-1] = 0.0
        self._n = 0
        self._warned = False

    def _get_state(self) -> dict[str, Any]:
        return {
            "buffer": self._buf.copy(),
            "xprev": self._xprev.copy(),
            "d2": self._tmp2.copy(),
            "x0_weight": float(self._weights[-1]),
            "warned": self._warned,
        }

    def _set_state(self, state: dict[str, Any]) -> None:
        self._buf[:] = state["buffer"]
        self._xprev[:] = state["xprev"]
        self._tmp2[:] = state["d2"]
        self._weights[-1] = state["x0_weight"]
        self._warned = bool(state["warned"])
