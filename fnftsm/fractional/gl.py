"""Full-memory Grünwald–Letnikov operator (reference scheme, O(n) per step)."""

from __future__ import annotations

from typing import Any

import numpy as np

from fnftsm.fractional.base import FloatArray, FractionalOperator, check_capacity, grown_capacity


def gl_weights(order: float, n: int) -> FloatArray:
    """Return the Grünwald–Letnikov weights w_k = (-1)^k binom(order, k), k = 0..n-1.

    Computed by the recursion w_k = w_{k-1} (1 - (order + 1) / k), which keeps full relative
    accuracy for millions of terms (a gamma-function ratio would not).

    Args:
        order: derivative order [-].
        n: number of weights.

    Returns:
        Array of shape (n,).
    """
    w = np.empty(n)
    if n == 0:
        return w
    w[0] = 1.0
    if n > 1:
        k = np.arange(1, n, dtype=np.float64)
        w[1:] = np.cumprod(1.0 - (order + 1.0) / k)
    return w


class GrunwaldLetnikov(FractionalOperator):
    """Full-memory Grünwald–Letnikov derivative, first order in dt.

    y_n = dt^-order sum_{k=0}^{n} w_k x_{n-k},  w_k = (-1)^k binom(order, k)
    (Podlubny, *Fractional Differential Equations*, 1999, sec. 2.2 and 7.2).

    Started at rest this is the Riemann–Liouville derivative of the raw signal (semantics "rl");
    "caputo" feeds x - x_0. Cost and memory grow like n: the history buffer is preallocated and
    doubled when full. Use it for tests, short runs and as a reference; it is not stable in a
    high-gain sampled loop (its gain dt^-order is the largest of all schemes).

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        channels: number of signals.
        semantics: "caputo" or "rl".
        capacity: initial history length [samples]; it doubles as needed.
    """

    scheme = "gl"

    def __init__(
        self, order: float, dt: float, *, channels: int = 1, semantics: str = "caputo", capacity: int = 1024
    ) -> None:
        super().__init__(order, dt, channels=channels, semantics=semantics)
        cap = check_capacity(capacity)
        self._scale = self._dt**-self._order
        self._x0 = np.zeros(self._channels)
        self._cap = 0
        self._hist = np.zeros((0, self._channels))
        self._wrev = np.zeros(0)
        self._resize(cap)

    @property
    def gain(self) -> float:
        """Weight of x_n in y_n: dt^-order [s^-order]."""
        return self._scale

    def _resize(self, cap: int) -> None:
        hist = np.zeros((cap, self._channels))
        hist[: self._n] = self._hist[: self._n]
        self._hist = hist
        # Reversed, scaled weights: y_n = wrev[cap-1-n:] @ hist[:n+1] is one contiguous dot.
        self._wrev = np.ascontiguousarray(gl_weights(self._order, cap)[::-1] * self._scale)
        self._cap = cap

    def step_unchecked(self, x: FloatArray) -> FloatArray:
        """Feed x_n without checks; see :meth:`FractionalOperator.step`."""
        n = self._n
        if n == self._cap:
            self._resize(2 * self._cap)
        row = self._hist[n]
        if self._rl:
            np.copyto(row, x)
        else:
            if n == 0:
                np.copyto(self._x0, x)
            np.subtract(x, self._x0, out=row)
        self._n = n + 1
        return np.dot(self._wrev[self._cap - 1 - n :], self._hist[: n + 1])

    def reset(self) -> None:
        """Forget all samples (the buffer keeps its capacity)."""
        self._hist[: self._n] = 0.0
        self._x0[:] = 0.0
        self._n = 0

    def _get_state(self) -> dict[str, Any]:
        return {"x0": self._x0.copy(), "history": self._hist[: self._n].copy()}

    def _set_state(self, state: dict[str, Any]) -> None:
        hist = np.asarray(state["history"], dtype=np.float64)
        n = hist.shape[0]
        self._hist[: self._n] = 0.0
        self._n = 0
        cap = grown_capacity(self._cap, n)
        if cap != self._cap:
            self._resize(cap)
        self._hist[:n] = hist
        self._x0[:] = state["x0"]
        self._n = n
