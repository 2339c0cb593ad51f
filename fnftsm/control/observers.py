"""Disturbance observers, paper eq. (18), for any number of joints.

Every observer estimates the lumped disturbance ``tau_d`` of eq. (8),
``M0 q'' + C0 q' + G0 = tau + tau_d``, from the *applied* torque (after saturation).

Momentum form (the default, exact for L = c I): with the generalized momentum ``p = M0 q'``
and ``dM0/dt = C0 + C0^T``,

    tau_hat = z + c M0 q',    z' = -c z + c (G0 - C0^T q' - tau - c M0 q')

gives ``tau_hat' = c (tau_d - tau_hat)`` exactly, needs no acceleration and no M0^-1.
The paper's eq. (19) asks for ``dp/dt = L M0 q''``, which no p(q, q') satisfies with L = c I and
configuration-dependent M0 unless the Mdot term is carried, as here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import per_joint

FloatArray = NDArray[np.float64]


class DisturbanceObserver(ABC):
    """Abstract observer: ``estimate`` gives tau_hat, ``update`` advances with the applied torque."""

    n_states: int = 0

    def __init__(self, nv: int) -> None:
        self.nv = int(nv)

    @abstractmethod
    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Start with tau_hat = 0 at velocity v0."""

    @abstractmethod
    def estimate(self, M0: FloatArray, v: FloatArray) -> FloatArray:
        """Current estimate tau_hat [N m]."""

    @abstractmethod
    def update(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray, dt: float) -> None:
        """Advance over one control period with the applied torque ``tau`` held constant."""

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Initial continuous-time state."""
        return np.zeros(self.n_states * self.nv)

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat from the continuous-time state."""
        return np.zeros(self.nv)

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Time derivative of the continuous-time state."""
        return np.zeros(0)

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""


class NullObserver(DisturbanceObserver):
    """No observer: tau_hat = 0."""

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Nothing to reset."""

    def estimate(self, M0: FloatArray, v: FloatArray) -> FloatArray:
        """Zero."""
        return np.zeros(self.nv)

    def update(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray, dt: float) -> None:
        """Nothing to update."""

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "none"}


class MomentumObserver(DisturbanceObserver):
    """Nonlinear disturbance observer of eq. (18) with L = c I, in its exact momentum form.

    The estimate is a first-order lag of the true disturbance, ``tau_hat = c / (s + c) tau_d``,
    per joint, whatever M0(q).

    Sampled data: over one period with (q, v, tau) held, ``z`` is advanced by the exact
    solution of its linear ODE, ``z <- e^{-c h} z + (1 - e^{-c h}) w`` with
    ``w = G0 - C0^T v - tau - c M0 v``.

    Args:
        nv: number of joints.
        c: observer gain c [1/s], scalar or per joint, > 0. The paper gives no value.
    """

    def __init__(self, nv: int, c: ArrayLike = 50.0) -> None:
        super().__init__(nv)
        self.c = per_joint("c", c, nv, positive=True, rule="the observer error obeys f' = -c f (eq. 25)")
        self.n_states = 1
        self._z = np.zeros(nv)
        self._decay: tuple[float, FloatArray] | None = None

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Start with tau_hat = 0, i.e. z = -c M0 v0."""
        self._z = -self.c * (M0 @ v0)

    def estimate(self, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c M0 v."""
        return self._z + self.c * (M0 @ v)

    def update(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray, dt: float) -> None:
        """Exact update of z over one period."""
        if self._decay is None or self._decay[0] != dt:
            self._decay = (dt, np.exp(-self.c * dt))
        ed = self._decay[1]
        w = G0 - C0.T @ v - tau - self.c * (M0 @ v)
        self._z = ed * self._z + (1.0 - ed) * w

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Z(0) = -c M0 v0 so that tau_hat(0) = 0."""
        return -self.c * (M0 @ v0)

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c M0 v."""
        return x + self.c * (M0 @ v)

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Z' = -c z + c (G0 - C0^T v - tau - c M0 v)."""
        return -self.c * x + self.c * (G0 - C0.T @ v - tau - self.c * (M0 @ v))

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "momentum", "c": self.c.tolist()}


class InverseInertiaObserver(DisturbanceObserver):
    """Eq. (18) with ``L = c M0^-1`` and ``p = c q'`` (also exact, since dp/dt = c q'' = L M0 q'').

    Its error dynamics are ``f' = -c M0^-1 f``: the bandwidth is ``c / eig(M0)``, so on heavy
    arms it is much slower than :class:`MomentumObserver` with the same c. Sampled data:
    explicit Euler on z.

    Args:
        nv: number of joints.
        c: observer gain c [kg m^2 / s], scalar or per joint, > 0.
    """

    def __init__(self, nv: int, c: ArrayLike = 50.0) -> None:
        super().__init__(nv)
        self.c = per_joint("c", c, nv, positive=True, rule="L = c M0^-1 must be positive definite")
        self.n_states = 1
        self._z = np.zeros(nv)

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Z = -c v0 so that tau_hat = 0."""
        self._z = -self.c * v0

    def estimate(self, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c v."""
        return self._z + self.c * v

    def _dz(self, z: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray) -> Any:
        # z' = -L z + L (C0 v + G0 - tau - p), L = c M0^-1 (c per joint: L = M0^-1 diag(c))
        rhs = -z + C0 @ v + G0 - tau - self.c * v
        return np.linalg.solve(M0, self.c * rhs)

    def update(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray, dt: float) -> None:
        """Explicit Euler step of z."""
        self._z = self._z + dt * self._dz(self._z, M0, C0, G0, v, tau)

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Z(0) = -c v0."""
        return -self.c * v0

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c v."""
        return x + self.c * v

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Z' = -c M0^-1 (z - C0 v - G0 + tau + c v)."""
        return np.asarray(self._dz(x, M0, C0, G0, v, tau), dtype=float)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "inverse_inertia", "c": self.c.tolist()}
