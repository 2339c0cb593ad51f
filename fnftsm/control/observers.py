"""Disturbance observers, paper eq. (18), for any number of joints.

Every observer estimates the lumped disturbance ``tau_d`` of eq. (8),
``M0 q'' + C0 q' + G0 = tau + tau_d``, from the *applied* torque (after saturation).

Momentum form (the default, exact for L = c I): with the generalized momentum ``p = M0 q'``
and ``dM0/dt = C0 + C0^T``,

    tau_hat = z + c M0 q',    z' = -c z + c (G0 - C0^T q' - tau - c M0 q')

gives ``tau_hat' = c (tau_d - tau_hat)`` exactly, needs no acceleration and no M0^-1.
The paper's eq. (19) asks for ``dp/dt = L M0 q''``, which no p(q, q') satisfies with L = c I and
configuration-dependent M0 unless the Mdot term is carried, as here.

The continuous-time methods accept leading batch axes (v of shape (k, nv), M0 of shape (k, nv, nv)).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._compiled import CompiledPart, compiled_part, kernel, rows
from fnftsm._validation import per_joint
from fnftsm.control._continuous import matvec, solve, tmatvec
from fnftsm.errors import ParameterError

FloatArray = NDArray[np.float64]


class DisturbanceObserver(ABC):
    """Abstract observer.

    Sampled data, once per control period: ``tau_hat = estimate(M0, C0, G0, v, dt)`` (which
    first advances the estimate over the last period, now that the state at its end is
    known), then ``applied(tau)`` with the torque actually applied over the coming period.
    """

    n_states: int = 0
    #: the methods an observer's compiled functions replace (:func:`~fnftsm._compiled.compiled_part`)
    compiled_methods: tuple[str, ...] = ("estimate", "applied", "reset")

    def __init__(self, nv: int) -> None:
        self.nv = int(nv)

    @abstractmethod
    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Start with tau_hat = 0 at velocity v0."""

    @abstractmethod
    def estimate(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, dt: float) -> FloatArray:
        """Advance over the last period and return the current estimate tau_hat [N m]."""

    def applied(self, tau: FloatArray) -> None:  # noqa: B027 - stateless observers need nothing
        """Record the torque applied (after saturation) over the coming period."""

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Initial continuous-time state."""
        return np.zeros(self.n_states * self.nv)

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat from the continuous-time state (shape of v)."""
        return np.zeros_like(v)

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Time derivative of the continuous-time state (same shape as x)."""
        return np.zeros_like(x)

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """The compiled form of this observer for a control period dt [s], or None (composed path only)."""
        return None


class NullObserver(DisturbanceObserver):
    """No observer: tau_hat = 0."""

    batch_capable = True

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Nothing to reset."""

    def estimate(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, dt: float) -> FloatArray:
        """Zero."""
        return np.zeros(self.nv)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "none"}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """No rows, no state (tau_hat = 0)."""
        return compiled_part(self, NullObserver, rows(self.nv))


class MomentumObserver(DisturbanceObserver):
    """Nonlinear disturbance observer of eq. (18) with L = c I, in its exact momentum form.

    The estimate is a first-order lag of the true disturbance, ``tau_hat = c / (s + c) tau_d``,
    per joint, whatever M0(q).

    Sampled data: the momentum form integrated over one period reads
    ``tau_hat' = c (tau_d - tau_hat)`` with ``tau_d = p' - C0^T v + G0 - tau``; over
    ``[t_n, t_n+1]`` the momentum change ``p_n+1 - p_n`` is known exactly from the two samples,
    so ``tau_hat_n+1 = e^{-c h} tau_hat_n + (1 - e^{-c h}) [(p_n+1 - p_n) / h - mean(C0^T v - G0) - tau_n]``
    (trapezoidal rule on the smooth ``C0^T v - G0``, both ends known; tau is held, so exact). Integrating the z-form of
    eq. (18) with z' held constant instead is badly wrong in closed loop: z' contains
    ``c^2 M0 v``, which changes by a lot within a period.

    Args:
        nv: number of joints.
        c: observer gain c [1/s], scalar or per joint, > 0. The paper gives no value.
    """

    batch_capable = True

    def __init__(self, nv: int, c: ArrayLike = 50.0) -> None:
        super().__init__(nv)
        self.c = per_joint("c", c, nv, positive=True, rule="the observer error obeys f' = -c f (eq. 25)")
        self.n_states = 1
        self._tau_hat = np.zeros(nv)
        self._prev: tuple[FloatArray, FloatArray] | None = None  # (p_n, C0^T v_n - G0_n)
        self._tau_prev = np.zeros(nv)
        self._decay: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        self._pending: tuple[FloatArray, FloatArray] | None = None

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """Start with tau_hat = 0."""
        self._tau_hat = np.zeros(self.nv)
        self._prev = None
        self._pending = None

    def estimate(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, dt: float) -> FloatArray:
        """Advance over the last period with the momentum change, return tau_hat."""
        p = M0 @ v
        ctv_g = v @ C0 - G0  # C0^T v - G0
        if self._prev is not None:
            if self._decay is None or self._decay[0] != dt:
                ed = np.exp(-self.c * dt)
                self._decay = (dt, ed, (1.0 - ed) / dt, 0.5 * (1.0 - ed))
            _, ed, g_p, g_half = self._decay
            p_prev, ctv_g_prev = self._prev
            # e^{-ch} tau_hat + (1 - e^{-ch}) [(p - p_prev) / h - mean(C0^T v - G0) - tau_prev]
            self._tau_hat = (
                ed * self._tau_hat + g_p * (p - p_prev) - g_half * (ctv_g + ctv_g_prev) - ((1.0 - ed) * self._tau_prev)
            )
        self._pending = (p, ctv_g)
        return self._tau_hat

    def applied(self, tau: FloatArray) -> None:
        """Keep the applied torque and this sample's momentum for the next update."""
        self._prev = self._pending
        self._tau_prev = tau

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Z(0) = -c M0 v0 so that tau_hat(0) = 0."""
        return -self.c * (M0 @ v0)

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c M0 v."""
        return x + self.c * matvec(M0, v)

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Z' = -c z + c (G0 - C0^T v - tau - c M0 v)."""
        return -self.c * x + self.c * (G0 - tmatvec(C0, v) - tau - self.c * matvec(M0, v))

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "momentum", "c": self.c.tolist()}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows e^(-c dt), (1 - e^(-c dt)) / dt, (1 - e^(-c dt)) / 2 and the state of the ``momentum_*`` kernels.

        State rows: tau_hat, p and C0^T v - G0 of the last applied sample, its torque, a flag (a sample
        was applied), p and C0^T v - G0 of this sample (pending until applied).
        """
        ed = np.exp(-self.c * dt)
        return compiled_part(self, MomentumObserver, rows(self.nv, ed, (1.0 - ed) / dt, 0.5 * (1.0 - ed)), state_rows=7)


@kernel
def momentum_estimate(P: Any, S: Any, M0: Any, C0: Any, G0: Any, v: Any, tau_hat: Any) -> None:  # pragma: no cover
    """:meth:`MomentumObserver.estimate` compiled (P: its rows; S: its state rows)."""
    n = v.shape[0]
    p, ctvg = S[5], S[6]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M0[i, j] * v[j]
        p[i] = acc
    for j in range(n):
        acc = 0.0
        for i in range(n):
            acc += v[i] * C0[i, j]
        ctvg[j] = acc - G0[j]
    if S[4, 0] != 0.0:
        for j in range(n):
            S[0, j] = (
                P[0, j] * S[0, j]
                + P[1, j] * (p[j] - S[1, j])
                - P[2, j] * (ctvg[j] + S[2, j])
                - ((1.0 - P[0, j]) * S[3, j])
            )
    for j in range(n):
        tau_hat[j] = S[0, j]


@kernel
def momentum_applied(S: Any, tau: Any) -> None:  # pragma: no cover
    """:meth:`MomentumObserver.applied` compiled: this sample's terms and torque become the last ones."""
    for j in range(tau.shape[0]):
        S[1, j] = S[5, j]
        S[2, j] = S[6, j]
        S[3, j] = tau[j]
        S[4, j] = 1.0


class InverseInertiaObserver(DisturbanceObserver):
    """Eq. (18) with ``L = c M0^-1`` and ``p = c q'`` (also exact, since dp/dt = c q'' = L M0 q'').

    Its error dynamics are ``f' = -c M0^-1 f``: the bandwidth is ``c / eig(M0)``, so on heavy
    arms it is much slower than :class:`MomentumObserver` with the same c, and on light ones much
    faster. Sampled data: the velocity change over the period is used exactly and the decay is
    implicit (stable for any period, where explicit Euler diverges once ``h c / eig_min(M0) > 2``,
    e.g. the Panda's wrist at 1 kHz with c = 50):
    ``(M0 + h c I) tau_hat_n+1 = M0 tau_hat_n + c M0 (v_n+1 - v_n) + h c (C0 v + G0 - tau)_n``.

    Args:
        nv: number of joints.
        c: observer gain c [kg m^2 / s], a positive scalar: with per-joint gains L = M0^-1 diag(c)
            no longer satisfies eq. (19) (dp/dt = diag(c) q'' != L M0 q''), so they are refused.
    """

    batch_capable = True

    def __init__(self, nv: int, c: ArrayLike = 50.0) -> None:
        super().__init__(nv)
        arr = np.asarray(c, dtype=float)
        if arr.ndim != 0 and not np.all(arr == arr.flat[0]):
            raise ParameterError(
                f"c = {arr.tolist()} must be one scalar for L = c M0^-1: per-joint gains break eq. (19) "
                "(dp/dt = diag(c) q'' != L M0 q''); use MomentumObserver for per-joint gains"
            )
        self.c = per_joint("c", float(arr.flat[0]), nv, positive=True, rule="L = c M0^-1 must be positive definite")
        self._c = float(self.c[0])
        self.n_states = 1
        self._tau_hat = np.zeros(nv)
        self._prev: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._pending: tuple[FloatArray, FloatArray, FloatArray] | None = None

    def reset(self, M0: FloatArray, v0: FloatArray) -> None:
        """tau_hat = 0."""
        self._tau_hat = np.zeros(self.nv)
        self._prev = None
        self._pending = None

    def estimate(self, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, dt: float) -> FloatArray:
        """Advance over the last period (implicit in the decay), return tau_hat."""
        if self._prev is not None:
            v_prev, M_prev, rest = self._prev
            c = self._c
            lhs = M_prev + (dt * c) * np.eye(self.nv)
            rhs = M_prev @ (self._tau_hat + c * (v - v_prev)) + (dt * c) * rest
            self._tau_hat = np.asarray(np.linalg.solve(lhs, rhs), dtype=np.float64)
        self._pending = (v.copy(), M0.copy(), C0 @ v + G0)
        return self._tau_hat

    def applied(self, tau: FloatArray) -> None:
        """Keep the applied torque for the next update."""
        if self._pending is not None:
            v_n, M_n, cg = self._pending
            self._prev = (v_n, M_n, cg - tau)

    def _dz(self, z: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray) -> Any:
        # z' = -L z + L (C0 v + G0 - tau - p), L = c M0^-1, p = c v
        rhs = -z + matvec(C0, v) + G0 - tau - self._c * v
        return solve(M0, self._c * rhs)

    def cont_init(self, M0: FloatArray, v0: FloatArray) -> FloatArray:
        """Z(0) = -c v0."""
        return -self._c * v0

    def cont_estimate(self, x: FloatArray, M0: FloatArray, v: FloatArray) -> FloatArray:
        """tau_hat = z + c v."""
        return x + self._c * v

    def cont_derivative(
        self, x: FloatArray, M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Z' = -c M0^-1 (z - C0 v - G0 + tau + c v)."""
        return np.asarray(self._dz(x, M0, C0, G0, v, tau), dtype=float)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"observer": "inverse_inertia", "c": self._c}


def make_observer(kind: str | DisturbanceObserver | None, nv: int, c: ArrayLike = 50.0) -> DisturbanceObserver:
    """Observer by name: ``"momentum"`` (exact, default), ``"inverse_inertia"`` (L = c M0^-1), ``"none"``.

    An observer object is returned as it is; None means no observer.
    """
    if isinstance(kind, DisturbanceObserver):
        return kind
    if kind == "momentum":
        return MomentumObserver(nv, c)
    if kind == "inverse_inertia":
        return InverseInertiaObserver(nv, c)
    if kind == "none" or kind is None:
        return NullObserver(nv)
    raise ParameterError(f"observer = {kind!r} is unknown; use 'momentum', 'inverse_inertia' or 'none'")
