"""Oustaloup's band-limited approximation of s^order, as FOMCON defines it.

Standard filter (FOMCON ``oustapp(..., 'oust')``, Oustaloup et al., IEEE Trans. Circuits Syst. I
47(1), 2000), for the band [w_b, w_h], mu = w_h / w_b and k = -N..N:

    G(s) = w_h^r prod_k (s + w'_k) / (s + w_k),
    w'_k = w_b mu^((k + N + (1 - r)/2) / (2N + 1)),  w_k = w_b mu^((k + N + (1 + r)/2) / (2N + 1)),

with DC gain w_b^r and high-frequency gain w_h^r. Refined filter (FOMCON ``new_fod`` /
``oustapp(..., 'ref')``, Xue, Zhao & Chen, 2006), with b = 10, d = 9 and the same w'_k, w_k:

    G(s) = (d w_h / b)^r (d s^2 + b w_h s) / (d (1 - r) s^2 + b w_h s + d r) prod_k (s + w'_k) / (s + w_k).

As FOMCON codes it, its in-band gain is (d / b)^r = 0.9^r, not 1 (9 % low for r = 0.9); its DC
gain is 0 and its high-frequency gain (d w_h / b)^r / (1 - r).

Realization: all poles are real and distinct, so G = D + sum_k c_k p_k / (s + p_k) in modal
form x_k' = p_k (u - x_k), y = sum_k c_k x_k + D u. Every state is a low-passed copy of the
input (DC gain 1), which keeps the states of a 1e-3..1e3 rad/s filter on the same scale. The
discrete operator integrates every mode exactly for an input held between samples, either
linearly (first-order hold, default) or constant (zero-order hold): per-mode exp(-p_k dt) updates.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._compiled import CompiledPart, compiled_part, kernel
from fnftsm._validation import flag
from fnftsm.errors import ParameterError
from fnftsm.fractional.base import FLUSH_EVERY, SUBNORMAL, FloatArray, FractionalOperator, check_order

DEFAULT_BAND = (1e-3, 1e3)
"""FOMCON's default band (w_b, w_h) [rad/s]."""

DEFAULT_N = 5
"""FOMCON's default approximation order (2N + 1 zeros and poles)."""

_REFINED_B = 10.0
_REFINED_D = 9.0


def _check_band(band: Any) -> tuple[float, float]:
    try:
        wb, wh = (float(v) for v in band)
    except (TypeError, ValueError) as exc:
        raise ParameterError(
            f"band = {band!r} must be a pair (w_b, w_h) of frequencies [rad/s], e.g. (1e-3, 1e3)"
        ) from exc
    if not (math.isfinite(wb) and math.isfinite(wh) and 0.0 < wb < wh):
        raise ParameterError(f"band = {band!r} must satisfy 0 < w_b < w_h < inf [rad/s]; e.g. (1e-3, 1e3)")
    return wb, wh


HOLDS = ("foh", "zoh")


def _check_hold(hold: Any) -> str:
    if hold not in HOLDS:
        raise ParameterError(
            f"hold = {hold!r} is unknown; valid values: 'foh' (input linear between samples, error "
            "O(dt^2)) or 'zoh' (input constant between samples, error O(hf_gain * dt))"
        )
    return str(hold)


def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (1 <= n <= 50):
        raise ParameterError(f"N = {n!r} must be an integer in [1, 50] (2N + 1 zeros and poles); FOMCON uses 5")
    return int(n)


def oustaloup_zpk(
    order: float, band: tuple[float, float] = DEFAULT_BAND, N: int = DEFAULT_N, refined: bool = False
) -> tuple[FloatArray, FloatArray, float]:
    """Return the zeros, poles and gain of FOMCON's Oustaloup filter.

    Args:
        order: fractional order r, 0 < r < 1 [-].
        band: (w_b, w_h), the band of the approximation [rad/s].
        N: approximation order (2N + 1 zero/pole pairs; 2N + 3 for ``refined``).
        refined: FOMCON's refined filter (b = 10, d = 9) instead of the standard one.

    Returns:
        (zeros, poles, k) with G(s) = k prod(s - zeros) / prod(s - poles); zeros and poles are
        real and <= 0 [rad/s], poles ascending in magnitude.
    """
    r = check_order(order, "oustaloup")
    wb, wh = _check_band(band)
    n = _check_n(N)
    mu = wh / wb
    k = np.arange(-n, n + 1, dtype=np.float64)
    wz = wb * mu ** ((k + n + 0.5 * (1.0 - r)) / (2 * n + 1))
    wp = wb * mu ** ((k + n + 0.5 * (1.0 + r)) / (2 * n + 1))
    if not refined:
        return -wz, -wp, wh**r
    b, d = _REFINED_B, _REFINED_D
    disc = (b * wh) ** 2 - 4.0 * d * d * r * (1.0 - r)
    if disc <= 0.0:
        raise ParameterError(
            f"refined Oustaloup filter with w_h = {wh:g} rad/s has complex poles (needs "
            f"b w_h > 2 d sqrt(r (1 - r)), i.e. w_h > {2 * d * math.sqrt(r * (1 - r)) / b:g}); raise w_h"
        )
    root = math.sqrt(disc)
    p_slow = 2.0 * d * r / (b * wh + root)  # stable forms of the two roots of the quadratic
    p_fast = (b * wh + root) / (2.0 * d * (1.0 - r))
    zeros = np.concatenate([-wz, [0.0, -b * wh / d]])
    poles = np.concatenate([-wp, [-p_slow, -p_fast]])
    gain = (d * wh / b) ** r * d / (d * (1.0 - r))
    idx = np.argsort(-poles)
    return np.sort(zeros)[::-1], poles[idx], gain


class OustaloupFilter:
    """Continuous-time Oustaloup filter G(s) ~ s^order on a band, in well-conditioned modal form.

    Use it in a simulator that integrates controller states with the plant: the state of
    ``channels`` independent copies has shape (channels, n_states), and
    ``derivative(x, u)`` / ``output(x, u)`` are vectorized over channels. Started at rest
    (x = 0) it approximates the Riemann–Liouville derivative of u; for Caputo feed
    u - u(0). See the module docstring for the formulas (FOMCON's ``oustapp``).

    Args:
        order: fractional order r, 0 < r < 1 [-].
        band: (w_b, w_h) [rad/s]; FOMCON's default (1e-3, 1e3).
        N: approximation order; FOMCON's default 5.
        refined: FOMCON's refined variant (in-band gain 0.9^r, DC gain 0).

    Example:
        >>> f = OustaloupFilter(0.9, band=(1e-2, 30.0))
        >>> x = f.initial_state(channels=2)
        >>> xdot = f.derivative(x, np.array([1.0, -1.0]))  # shape (2, f.n_states)
    """

    batch_capable = True

    def __init__(
        self, order: float, band: tuple[float, float] = DEFAULT_BAND, N: int = DEFAULT_N, refined: bool = False
    ) -> None:
        self.order = check_order(order, "oustaloup")
        self.band = _check_band(band)
        self.N = _check_n(N)
        self.refined = flag("refined", refined)
        self.zeros, self.poles, self.zpk_gain = oustaloup_zpk(self.order, self.band, self.N, self.refined)
        p = -self.poles  # corner frequencies, > 0
        z = -self.zeros
        rel_gap = np.min(np.abs(np.diff(np.sort(p))) / np.sort(p)[1:]) if p.size > 1 else 1.0
        if rel_gap < 1e-9:
            raise ParameterError(
                f"Oustaloup filter with band = {self.band} and N = {self.N} has (nearly) repeated poles; "
                "use a wider band or another N"
            )
        # Residues of G at s = -p_k: k prod_j (z_j - p_k) / prod_{j != k} (p_j - p_k).
        res = np.empty_like(p)
        for i, pk in enumerate(p):
            others = np.delete(p, i)
            res[i] = self.zpk_gain * np.prod(z - pk) / np.prod(others - pk)
        self._rates = p
        self._c = res / p
        self._d = float(self.zpk_gain)

    # --- properties --------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states per channel (2N + 1; 2N + 3 refined)."""
        return int(self._rates.size)

    @property
    def rates(self) -> FloatArray:
        """Modal rates p_k [rad/s] (poles at -p_k)."""
        return self._rates.copy()

    @property
    def dc_gain(self) -> float:
        """|G(0)|: w_b^r for the standard filter, 0 for the refined one."""
        return float(abs(self.frequency_response(np.array([0.0]))[0]))

    @property
    def hf_gain(self) -> float:
        """G(inf) = D, the direct feedthrough: w_h^r (standard), (0.9 w_h)^r / (1 - r) (refined)."""
        return self._d

    # --- LTI forms ---------------------------------------------------------------------------
    def state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return (A, B, C, D) of one channel: A diagonal (n, n), B (n, 1), C (1, n), D (1, 1)."""
        a = np.diag(-self._rates)
        b = self._rates[:, None].copy()
        c = self._c[None, :].copy()
        return a, b, c, np.array([[self._d]])

    def frequency_response(self, w: Any) -> NDArray[np.complex128]:
        """G(j w) evaluated from the zero-pole-gain form (w in [rad/s], any shape)."""
        s = 1j * np.asarray(w, dtype=np.float64)
        num = np.prod(np.subtract.outer(s, self.zeros), axis=-1)
        den = np.prod(np.subtract.outer(s, self.poles), axis=-1)
        return np.asarray(self.zpk_gain * num / den, dtype=np.complex128)

    def initial_state(self, channels: int = 1) -> FloatArray:
        """The state at rest, shape (channels, n_states)."""
        return np.zeros((int(channels), self.n_states))

    def derivative(self, x: FloatArray, u: Any) -> FloatArray:
        """State derivative x' = p (u - x), x shape (channels, n_states), u shape (channels,)."""
        return self._rates * (np.asarray(u, dtype=np.float64)[..., None] - x)

    def output(self, x: FloatArray, u: Any) -> FloatArray:
        """Output y = C x + D u, shape (channels,)."""
        return x @ self._c + self._d * np.asarray(u, dtype=np.float64)

    def discretize(self, dt: float, hold: str = "foh") -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact per-mode discretization for a held input, x_k(t_n) = e x_k(t_{n-1}) + ...

        With u linear between samples ("foh", first-order/triangle hold) or constant ("zoh"):
        x_n = e x_{n-1} + (1 - e - q) u_{n-1} + q u_n, e = exp(-p dt), q = 1 - (1 - e) / (p dt)
        for "foh" and q = 0 for "zoh".

        Args:
            dt: sampling period [s].
            hold: "foh" or "zoh".

        Returns:
            (e, 1 - e, q), each of shape (n_states,).
        """
        _check_hold(hold)
        z = self._rates * dt
        one_minus_e = -np.expm1(-z)
        if hold == "zoh":
            q = np.zeros_like(z)
        else:
            small = z < 1e-2
            zs = z[small]
            q = np.empty_like(z)
            # 1 - (1 - e^-z) / z cancels for small z: its series to z^5 is exact to 1e-16 there.
            q[small] = zs / 2 - zs**2 / 6 + zs**3 / 24 - zs**4 / 120 + zs**5 / 720
            q[~small] = 1.0 - one_minus_e[~small] / z[~small]
        return np.exp(-z), one_minus_e, q

    def __repr__(self) -> str:
        return f"OustaloupFilter(order={self.order!r}, band={self.band!r}, N={self.N}, refined={self.refined})"


def oustaloup_state_space(
    order: float, band: tuple[float, float] = DEFAULT_BAND, N: int = DEFAULT_N, refined: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return (A, B, C, D) of one channel of FOMCON's Oustaloup filter in modal form.

    See :class:`OustaloupFilter` for arguments and the realization.
    """
    return OustaloupFilter(order, band, N, refined).state_space()


class OustaloupOperator(FractionalOperator):
    """Oustaloup's filter discretized exactly at the sampling period for a held input.

    y_n = sum_k c_k x_k(t_n) + D u_n with every mode integrated exactly over [t_{n-1}, t_n]:
    x_k(t_n) = e_k x_k(t_{n-1}) + (1 - e_k - q_k) u_{n-1} + q_k u_n, e_k = exp(-p_k dt).

    - hold="foh" (default): u linear between samples, q_k = 1 - (1 - e_k) / (p_k dt). The
      error against the continuous filter is O(dt^2) (the L1 schemes make the same assumption).
    - hold="zoh": u constant between samples (the classic zero-order-hold discretization),
      q_k = 0. Its output lags by dt / 2 behind the direct term D u_n, an error of about
      D dt |u'| / 2: 0.8 on D^0.9 sin(pi t) at dt = 1e-3 with the default band, 100x the "foh" error.

    ``gain`` is the weight of u_n: D = w_h^order for "zoh" and D + sum_k c_k q_k (smaller) for
    "foh". A sampled loop with proportional gain a is stable only if dt * a * gain < 2
    (docs/theory.md, "Why method 1 needs a band-limited operator"). "rl" runs the filter from rest
    on the raw signal; "caputo" feeds x - x_0. Cost O(n_states) per step, memory O(1).

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        channels: number of signals.
        semantics: "caputo" or "rl".
        band: (w_b, w_h) [rad/s].
        N: approximation order.
        refined: FOMCON's refined variant.
        hold: "foh" or "zoh", the input between samples.
    """

    scheme = "oustaloup"

    def __init__(
        self,
        order: float,
        dt: float,
        *,
        channels: int = 1,
        semantics: str = "caputo",
        band: tuple[float, float] = DEFAULT_BAND,
        N: int = DEFAULT_N,
        refined: bool = False,
        hold: str = "foh",
    ) -> None:
        super().__init__(order, dt, channels=channels, semantics=semantics)
        self.filter = OustaloupFilter(self._order, band, N, refined)
        self.hold = _check_hold(hold)
        e, one_minus_e, q = self.filter.discretize(self._dt, self.hold)
        n, ch = self.filter.n_states, self._channels
        # v_n = x_n - q u_n obeys v_n = e v_{n-1} + (1 - e)(1 - q) u_{n-1}; the scaled state
        # z = v / ((1 - e)(1 - q)) obeys z <- e z + u_{n-1}: one flat multiply and one broadcast
        # add per step. Buffer rows: [z (n); u_n]; y_n = weights @ buffer.
        c = self.filter._c
        self._gain = float(self.filter.hf_gain + c @ q)
        self._weights = np.concatenate([c * one_minus_e * (1.0 - q), [self._gain]])
        self._buf = np.zeros((n + 1, ch))
        self._z_flat = self._buf[:n].reshape(-1)
        self._z = self._buf[:n]
        self._urow = self._buf[n]
        self._decay_flat = np.repeat(e, ch)
        self._x0 = np.zeros(ch)
        # what the compiled step reads (compiled_form): rows decay e (padded), weights, [rl flag]
        self._coef = np.zeros((3, n + 1))
        self._coef[0, :n] = e
        self._coef[1] = self._weights
        self._coef[2, 0] = float(self._rl)

    @property
    def gain(self) -> float:
        """Weight of x_n in y_n [s^-order]: D = hf_gain for "zoh", D + sum_k c_k q_k for "foh"."""
        return self._gain

    @property
    def n_states(self) -> int:
        """States per channel."""
        return self.filter.n_states

    def step_unchecked(self, x: FloatArray) -> FloatArray:
        """Feed x_n without checks; see :meth:`FractionalOperator.step`."""
        n = self._n
        if n > 0:
            np.multiply(self._z_flat, self._decay_flat, self._z_flat)
            np.add(self._z, self._urow, self._z)
            if n % FLUSH_EVERY == 0:
                # A zero input lets the states decay into the subnormal range, where numpy
                # arithmetic is 10-50x slower; such values contribute nothing and are zeroed.
                np.copyto(self._z_flat, 0.0, where=np.abs(self._z_flat) < SUBNORMAL)
        if self._rl:
            np.copyto(self._urow, x)
        else:
            if n == 0:
                np.copyto(self._x0, x)
            np.subtract(x, self._x0, self._urow)
        self._n = n + 1
        return self._weights.dot(self._buf)

    def compiled_form(self) -> CompiledPart | None:
        """What :func:`oustaloup_step` needs to run this operator exactly as :meth:`step_unchecked` does.

        ``arrays`` = (coefficients (3, n_states + 1): decay rates e (padded), output weights,
        Riemann–Liouville flag; the operator's own buffer (n_states + 1, channels), updated in place;
        its Caputo offset x0 (channels,); its sample count (1,), advanced in place). None for a
        subclass that changes :meth:`step_unchecked` or :meth:`reset`.
        """
        arrays = (self._coef, self._buf, self._x0, self._count)
        return compiled_part(self, OustaloupOperator, np.zeros((0, self._channels)), arrays=arrays)

    # The sample count lives in a one-element array that a compiled step advances in place.
    @property
    def _n(self) -> int:
        return int(self._count[0])

    @_n.setter
    def _n(self, value: int) -> None:
        count = self.__dict__.get("_count")
        if count is None:  # first set by FractionalOperator.__init__
            count = self._count = np.zeros(1, dtype=np.int64)
        count[0] = value

    def reset(self) -> None:
        """Return to rest."""
        self._buf[:] = 0.0
        self._x0[:] = 0.0
        self._n = 0

    def _get_state(self) -> dict[str, Any]:
        return {"buffer": self._buf.copy(), "x0": self._x0.copy()}

    def _set_state(self, state: dict[str, Any]) -> None:
        self._buf[:] = state["buffer"]
        self._x0[:] = state["x0"]


@kernel
def oustaloup_step(op: Any, x: Any, y: Any) -> None:  # pragma: no cover
    """:meth:`OustaloupOperator.step_unchecked` compiled: ``op`` is its ``compiled_form().arrays``; y = D^r x.

    z <- e z + u_(n-1), then the new input row u_n (x, or x - x_0 for Caputo), y = weights . buffer.
    """
    coef, buf, x0, count = op
    n = count[0]
    ns = buf.shape[0] - 1
    ch = buf.shape[1]
    if n > 0:
        for i in range(ns):
            d = coef[0, i]
            for j in range(ch):
                buf[i, j] = buf[i, j] * d + buf[ns, j]
        if n % FLUSH_EVERY == 0:
            for i in range(ns):
                for j in range(ch):
                    if abs(buf[i, j]) < SUBNORMAL:
                        buf[i, j] = 0.0
    rl = coef[2, 0] != 0.0
    for j in range(ch):
        if rl:
            buf[ns, j] = x[j]
        else:
            if n == 0:
                x0[j] = x[j]
            buf[ns, j] = x[j] - x0[j]
    for j in range(ch):
        acc = 0.0
        for i in range(ns + 1):
            acc += coef[1, i] * buf[i, j]
        y[j] = acc
    count[0] = n + 1
