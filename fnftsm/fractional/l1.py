"""Full-memory L1 and L1-2 Caputo formulas (reference schemes, O(n) per step)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fnftsm.errors import ParameterError
from fnftsm.fractional.base import FloatArray, FractionalOperator, check_capacity, grown_capacity, rl_correction

VARIANTS = ("linear", "quadratic")

# beta_m below switches from Gauss-Legendre quadrature to its asymptotic series at this m: the
# series' terms fall like (2 m)^-2, so 7 odd terms reach 1e-19 relative there.
_SERIES_FROM = 20


def check_variant(variant: Any) -> str:
    """Return ``variant`` if it is 'linear' or 'quadratic', else raise :class:`ParameterError`."""
    if variant not in VARIANTS:
        raise ParameterError(
            f"variant = {variant!r} is unknown; valid values: 'linear' (L1, order 2 - alpha) or "
            "'quadratic' (L1-2, order 3 - alpha)"
        )
    return str(variant)


def l1_weights(order: float, n: int) -> FloatArray:
    """Return a_m = ((m+1)^(1-order) - m^(1-order)) / (1 - order), m = 0..n-1.

    a_m dt^-order / Gamma(1 - order) is the exact weight of the difference
    (f_k - f_{k-1}) / dt over the interval of lag m (t_n - t_k = m dt) for a piecewise-linear f.
    The difference is formed as m^p expm1(p log1p(1/m)) to keep relative accuracy at large m.
    """
    p = 1.0 - order
    a = np.empty(n)
    if n == 0:
        return a
    a[0] = 1.0 / p
    m = np.arange(1, n, dtype=np.float64)
    a[1:] = m**p * np.expm1(p * np.log1p(1.0 / m)) / p
    return a


def l12_weights(order: float, n: int) -> FloatArray:
    """Return beta_m = integral_0^1 (m + v)^-order (1/2 - v) dv, m = 0..n-1.

    beta_m dt^-order / Gamma(1 - order) weights the second difference f_k - 2 f_{k-1} + f_{k-2}
    over the interval of lag m in the L1-2 formula. The closed form cancels catastrophically at
    large m, so: exact value at m = 0, Gauss-Legendre for small m, and the odd-power expansion
    about m + 1/2 (sum_j -binom(-order, j) 2^-(j+1) / (j+2) (m+1/2)^(-order-j), j odd) beyond.
    """
    a = order
    beta = np.empty(n)
    if n == 0:
        return beta
    beta[0] = a / (2.0 * (1.0 - a) * (2.0 - a))
    m_small = np.arange(1, min(n, _SERIES_FROM), dtype=np.float64)
    if m_small.size:
        v, wq = np.polynomial.legendre.leggauss(24)
        v = 0.5 * (v + 1.0)
        wq = 0.5 * wq
        beta[1 : 1 + m_small.size] = ((m_small[:, None] + v) ** -a * (0.5 - v)) @ wq
    if n > _SERIES_FROM:
        big_m = np.arange(_SERIES_FROM, n, dtype=np.float64) + 0.5
        total = np.zeros_like(big_m)
        binom = 1.0  # binom(-a, j), updated as j increases
        for j in range(1, 15):
            binom *= (-a - (j - 1)) / j
            if j % 2 == 1:
                total += -binom * 0.5 ** (j + 1) / (j + 2) * big_m ** (-a - j)
        beta[_SERIES_FROM:] = total
    return beta


class L1Caputo(FractionalOperator):
    """Full-memory L1 (linear) or L1-2 (quadratic) Caputo derivative.

    Linear (Oldham & Spanier 1974; Lin & Xu 2007), error O(dt^(2-order)):
        y_n = dt^-order / Gamma(2-order) sum_{m=0}^{n-1} b_m (x_{n-m} - x_{n-m-1}),
        b_m = (m+1)^(1-order) - m^(1-order).
    Quadratic, error O(dt^(3-order)): the L1-2 idea of Gao, Sun & Zhang (J. Comput. Phys. 259,
    2014) with a more accurate history. The newest interval [t_{n-1}, t_n] uses the quadratic
    through x_{n-2}, x_{n-1}, x_n (linear at n = 1); every older interval [t_{k-1}, t_k] uses the
    mean of the quadratics through x_{k-2..k} and x_{k-1..k+1} (only the latter for k = 1),
    i.e. second difference (x_{k+1} - x_k - x_{k-1} + x_{k-2}) / 2. The two quadratics' errors
    cancel to leading order, which halves the error of the plain L1-2 formula (9.6e-10 vs
    2.0e-9 on D^0.1 sin(pi t) at dt = 1e-3) at the same order and cost.

    Caputo by construction (only differences enter); "rl" adds x_0 t_n^-order / Gamma(1-order)
    for n >= 1 and returns ``gain * x_0`` at sample 0. Cost and memory grow like n; the history
    is preallocated and doubled when full.

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        channels: number of signals.
        semantics: "caputo" or "rl".
        variant: "linear" or "quadratic".
        capacity: initial history length [samples]; it doubles as needed.
    """

    scheme = "l1"

    def __init__(
        self,
        order: float,
        dt: float,
        *,
        channels: int = 1,
        semantics: str = "caputo",
        variant: str = "linear",
        capacity: int = 1024,
    ) -> None:
        super().__init__(order, dt, channels=channels, semantics=semantics)
        self._variant = check_variant(variant)
        cap = check_capacity(capacity)
        a = self._order
        self._scale = self._dt**-a / math.gamma(1.0 - a)
        self._quad = self._variant == "quadratic"
        self._rows = 2 if self._quad else 1  # history rows per sample: (delta,) or (delta, delta2)
        # x_n enters the newest interval (a_0, beta_0) and, for "quadratic", the mean second
        # difference of interval n-1 (beta_1 / 2).
        beta = l12_weights(a, 2)
        self._gain = self._scale * (1.0 / (1.0 - a) + (beta[0] + 0.5 * beta[1] if self._quad else 0.0))
        self._xprev = np.zeros(self._channels)
        self._x0 = np.zeros(self._channels)
        self._dprev = np.zeros(self._channels)
        self._cap = 0
        self._hist = np.zeros((0, self._channels))
        self._wrev = np.zeros(0)
        self._resize(cap)

    @property
    def variant(self) -> str:
        """'linear' or 'quadratic'."""
        return self._variant

    @property
    def gain(self) -> float:
        """Weight of x_n in y_n [s^-order] (for the quadratic variant from n = 3 on)."""
        return self._gain

    def _resize(self, cap: int) -> None:
        r = self._rows
        hist = np.zeros((cap * r, self._channels))
        used = max(self._n - 1, 0) * r
        hist[:used] = self._hist[:used]
        self._hist = hist
        if self._quad:
            w = np.empty((cap, 2))
            w[:, 0] = l1_weights(self._order, cap)
            w[:, 1] = l12_weights(self._order, cap)
            wrev = w[::-1].reshape(-1)
        else:
            wrev = l1_weights(self._order, cap)[::-1]
        self._wrev = np.ascontiguousarray(wrev * self._scale)
        self._cap = cap

    def step_unchecked(self, x: FloatArray) -> FloatArray:
        """Feed x_n without checks; see :meth:`FractionalOperator.step`."""
        n = self._n
        if n == 0:
            np.copyto(self._xprev, x)
            np.copyto(self._x0, x)
            self._n = 1
            y = np.zeros(self._channels)
            if self._rl:
                y += self._gain * self._x0
            return y
        # Interval k = n is history row n - 1: y_n = sum_{k=1}^{n} (a_{n-k}, beta_{n-k}) . rows(k).
        if n - 1 == self._cap:
            self._resize(2 * self._cap)
        r = self._rows
        drow = self._hist[(n - 1) * r]
        np.subtract(x, self._xprev, out=drow)
        np.copyto(self._xprev, x)
        if self._quad:
            if n >= 2:
                d2 = self._hist[(n - 1) * r + 1]
                np.subtract(drow, self._dprev, out=d2)
                # Interval n-1 leaves the front: its second difference becomes the mean of the
                # backward and forward quadratics (only the forward one for interval 1).
                older = self._hist[(n - 2) * r + 1]
                if n == 2:
                    np.copyto(older, d2)
                else:
                    np.add(older, d2, out=older)
                    older *= 0.5
            np.copyto(self._dprev, drow)
        self._n = n + 1
        y = np.dot(self._wrev[(self._cap - n) * r :], self._hist[: n * r])
        if self._rl:
            y += rl_correction(self._order, self._dt, n) * self._x0
        return y

    def reset(self) -> None:
        """Forget all samples (the buffer keeps its capacity)."""
        self._hist[: max(self._n - 1, 0) * self._rows] = 0.0
        for v in (self._xprev, self._x0, self._dprev):
            v[:] = 0.0
        self._n = 0

    def _get_state(self) -> dict[str, Any]:
        rows = max(self._n - 1, 0) * self._rows
        return {
            "x0": self._x0.copy(),
            "xprev": self._xprev.copy(),
            "dprev": self._dprev.copy(),
            "history": self._hist[:rows].copy(),
        }

    def _set_state(self, state: dict[str, Any]) -> None:
        hist = np.asarray(state["history"], dtype=np.float64)
        need = hist.shape[0] // self._rows
        self._hist[:] = 0.0
        self._n = 0
        cap = grown_capacity(self._cap, need)
        if cap != self._cap:
            self._resize(cap)
        self._hist[: hist.shape[0]] = hist
        self._x0[:] = state["x0"]
        self._xprev[:] = state["xprev"]
        self._dprev[:] = state["dprev"]
