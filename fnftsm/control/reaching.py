"""Reaching laws: the desired ``-ds/dt`` as a function of the sliding variable.

A reaching law returns ``R`` with ``ds/dt = -R``. The super-twisting laws carry the integral
``∫ k2 phi(s) dt`` as their state: sampled-data laws accumulate it with the control period,
continuous-time use exposes it as a state for the simulator's integrator. The continuous-time
methods accept leading batch axes (s of shape (k, nv)).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._compiled import CompiledPart, compiled_part, kernel, rows
from fnftsm._validation import flag, per_joint, positive_scalar
from fnftsm.errors import ParameterError

FloatArray = NDArray[np.float64]


class ReachingLaw(ABC):
    """Abstract reaching law for ``nv`` joints."""

    n_states: int = 0
    #: the methods a law's compiled functions replace (:func:`~fnftsm._compiled.compiled_part`)
    compiled_methods: tuple[str, ...] = ("value", "advance", "reset")

    def __init__(self, nv: int) -> None:
        self.nv = int(nv)

    def reset(self) -> None:  # noqa: B027 - stateless laws need nothing
        """Clear the state."""

    @abstractmethod
    def value(self, s: FloatArray) -> FloatArray:
        """R(s) at this control step (sampled data)."""

    def advance(self, s: FloatArray, dt: float) -> None:  # noqa: B027 - stateless laws need nothing
        """Advance the internal state over one control period after ``value``."""

    def cont_value(self, x: FloatArray, s: FloatArray) -> FloatArray:
        """R from the continuous-time state."""
        return self.value(s)

    def cont_derivative(self, x: FloatArray, s: FloatArray) -> FloatArray:
        """Time derivative of the continuous-time state (same shape as x)."""
        return np.zeros_like(x)

    @property
    def integral(self) -> FloatArray:
        """The integral term (zero for laws without one)."""
        return np.zeros(self.nv)

    def slope(self) -> FloatArray:
        """dR/ds at s = 0 [1/s] (for the sampled-data stability check)."""
        return np.zeros(self.nv)

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters."""

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """The compiled form of this law for a control period dt [s], or None (composed path only)."""
        return None


class SuperTwisting(ReachingLaw):
    """Super-twisting reaching law, paper eq. (16) (tanh) or eq. (14) (sign).

    ``ds/dt = -k1 |s|^(1/2) phi(s) - ∫ k2 phi(s) dt - k3 s``, with ``phi(s) = tanh(s / eps)``
    (eq. 16 for eps = 1, the paper's form) or ``phi = sign`` (eq. 14, ``smooth=False``).
    ``k3 = 0`` gives method 3's law.

    Args:
        nv: number of joints.
        k1: gain [s^-1 (unit of s)^(1/2)], > 0 (paper: 15).
        k2: integral gain, > 0 (paper: 30).
        k3: linear gain, >= 0 (paper: 3; 0 for method 3).
        eps: boundary-layer width of tanh(s / eps), > 0 (paper: 1).
        smooth: True for tanh (eq. 16), False for sign (eq. 14).
    """

    batch_capable = True

    def __init__(
        self,
        nv: int,
        k1: ArrayLike = 15.0,
        k2: ArrayLike = 30.0,
        k3: ArrayLike = 3.0,
        *,
        eps: float = 1.0,
        smooth: bool = True,
    ) -> None:
        super().__init__(nv)
        self.k1 = per_joint("k1", k1, nv, positive=True, rule="super-twisting gains are positive (eq. 16)")
        self.k2 = per_joint("k2", k2, nv, positive=True, rule="super-twisting gains are positive (eq. 16)")
        self.k3 = per_joint("k3", k3, nv, nonnegative=True, rule="k3 = 0 is method 3's law")
        self.eps = positive_scalar("eps", eps)
        self.smooth = flag("smooth", smooth)
        self.n_states = 1
        self._integral = np.zeros(nv)
        self._phi_s: FloatArray | None = None
        self._phi_v: FloatArray = np.zeros(nv)

    def _term(self, s: FloatArray, integral: FloatArray) -> FloatArray:
        # R and phi(s) from the compiled term (s, integral: (..., nv)); phi kept for advance() at the same s
        s2 = np.ascontiguousarray(s, dtype=np.float64).reshape(-1, self.nv)
        i2 = np.ascontiguousarray(np.broadcast_to(integral, np.shape(s)), dtype=np.float64).reshape(-1, self.nv)
        R, phi = np.empty_like(s2), np.empty_like(s2)
        _super_twisting_rows(self.k1, self.k3, self.eps, self.smooth, s2, i2, R, phi)
        self._phi_s, self._phi_v = s, phi.reshape(np.shape(s))
        return R.reshape(np.shape(s))

    def _phi(self, s: FloatArray) -> FloatArray:
        if s is not self._phi_s:
            self._term(s, np.zeros_like(s))
        return self._phi_v

    def reset(self) -> None:
        """Zero the integral (``∫_0^0 = 0``)."""
        self._integral = np.zeros(self.nv)

    def value(self, s: FloatArray) -> FloatArray:
        """R = k1 |s|^(1/2) phi(s) + ∫ k2 phi(s) dt + k3 s."""
        return self._term(s, self._integral)

    def advance(self, s: FloatArray, dt: float) -> None:
        """Accumulate the integral over one period (rectangle rule, s held by the zero-order hold)."""
        self._integral = self._integral + (dt * self.k2) * self._phi(s)

    @property
    def integral(self) -> FloatArray:
        """The integral term ``∫ k2 phi(s) dt``."""
        return self._integral

    def slope(self) -> FloatArray:
        """dR/ds at s = 0: k3 (the k1 term is flat there for tanh, infinite for sign)."""
        return self.k3.copy() if self.smooth else np.full(self.nv, np.inf)

    def cont_value(self, x: FloatArray, s: FloatArray) -> FloatArray:
        """R with the integral taken from the state x."""
        self._integral = x
        return self._term(s, x)

    def cont_derivative(self, x: FloatArray, s: FloatArray) -> FloatArray:
        """d/dt ∫ k2 phi(s) dt = k2 phi(s)."""
        return self.k2 * self._phi(s)

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows k1, k2, k3, eps, smooth; two state rows (the integral, phi(s)) for the ``super_twisting_*`` kernels."""
        params = rows(self.nv, self.k1, self.k2, self.k3, self.eps, float(self.smooth))
        return compiled_part(self, SuperTwisting, params, state_rows=2, extra=("_phi", "_term"))

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {
            "reaching": "super_twisting_tanh" if self.smooth else "super_twisting_sign",
            "k1": self.k1.tolist(),
            "k2": self.k2.tolist(),
            "k3": self.k3.tolist(),
            "eps": self.eps,
        }


@kernel
def super_twisting_term(
    k1: float, k3: float, eps: float, smooth: bool, s: float, integral: float
) -> Any:  # pragma: no cover
    """One joint's super-twisting term ``R = k1 |s|^(1/2) phi(s) + (∫ + k3 s)`` and ``phi(s)`` (eqs. 14, 16)."""
    if smooth:
        phi = np.tanh(s) if eps == 1.0 else np.tanh(s / eps)
    else:
        phi = np.sign(s)
    return (k1 * np.sqrt(abs(s))) * phi + (integral + k3 * s), phi


@kernel
def _super_twisting_rows(
    k1: Any, k3: Any, eps: float, smooth: bool, s: Any, i: Any, R: Any, phi: Any
) -> None:  # pragma: no cover
    for m in range(s.shape[0]):
        for j in range(s.shape[1]):
            R[m, j], phi[m, j] = super_twisting_term(k1[j], k3[j], eps, smooth, s[m, j], i[m, j])


@kernel
def super_twisting_value(P: Any, S: Any, s: Any, R: Any) -> None:  # pragma: no cover
    """:meth:`SuperTwisting.value` compiled (P: its rows; S rows: the integral, phi(s) kept for the advance)."""
    for j in range(s.shape[0]):
        R[j], S[1, j] = super_twisting_term(P[0, j], P[2, j], P[3, j], P[4, j] != 0.0, s[j], S[0, j])


@kernel
def super_twisting_advance(P: Any, S: Any, dt: float) -> None:  # pragma: no cover
    """:meth:`SuperTwisting.advance` compiled."""
    for j in range(S.shape[1]):
        S[0, j] = S[0, j] + (dt * P[1, j]) * S[1, j]


class BoundaryLayer(ReachingLaw):
    """Classic boundary-layer switching law ``R = k sat(s / phi) + eta s``.

    Args:
        nv: number of joints.
        k: switching gain, > 0.
        phi: boundary-layer width [unit of s], > 0.
        eta: proportional gain [1/s], >= 0.
    """

    batch_capable = True

    def __init__(self, nv: int, k: ArrayLike = 5.0, phi: ArrayLike = 0.05, eta: ArrayLike = 10.0) -> None:
        super().__init__(nv)
        self.k = per_joint("k", k, nv, positive=True)
        self.phi = per_joint("phi", phi, nv, positive=True, rule="a boundary layer has positive width")
        self.eta = per_joint("eta", eta, nv, nonnegative=True)

    def slope(self) -> FloatArray:
        """dR/ds at s = 0: k / phi + eta."""
        return self.k / self.phi + self.eta

    def value(self, s: FloatArray) -> FloatArray:
        """R = k sat(s / phi) + eta s."""
        return self.k * np.clip(s / self.phi, -1.0, 1.0) + self.eta * s

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"reaching": "boundary_layer", "k": self.k.tolist(), "phi": self.phi.tolist(), "eta": self.eta.tolist()}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows k, phi, eta for :func:`boundary_layer_value`; stateless."""
        return compiled_part(self, BoundaryLayer, rows(self.nv, self.k, self.phi, self.eta))


@kernel
def boundary_layer_value(P: Any, s: Any, R: Any) -> None:  # pragma: no cover
    """:meth:`BoundaryLayer.value` compiled."""
    for j in range(s.shape[0]):
        R[j] = P[0, j] * min(max(s[j] / P[1, j], -1.0), 1.0) + P[2, j] * s[j]


class PowerRate(ReachingLaw):
    """Power-rate reaching law (Gao and Hung, 1993) with a linear term: ``R = k |s|^rho sign(s) + eta s``.

    ``0 < rho < 1`` reaches ``s = 0`` in finite time without the discontinuity of ``sign``
    (``rho -> 0``) or the slow tail of a linear law (``rho = 1``). It is the worked example of
    ``docs/develop.md`` ("Add a part and keep it fast").

    Args:
        nv: number of joints.
        k: gain [(unit of s)^(1 - rho) / s], > 0.
        rho: exponent, 0 < rho < 1.
        eta: linear gain [1/s], >= 0.
    """

    batch_capable = True

    def __init__(self, nv: int, k: ArrayLike = 5.0, rho: float = 0.5, eta: ArrayLike = 10.0) -> None:
        super().__init__(nv)
        self.k = per_joint("k", k, nv, positive=True)
        r = float(rho)
        if not 0.0 < r < 1.0:
            raise ParameterError(f"rho = {rho!r} must satisfy 0 < rho < 1 (finite-time reaching without chattering)")
        self.rho = r
        self.eta = per_joint("eta", eta, nv, nonnegative=True)

    def value(self, s: FloatArray) -> FloatArray:
        """R = k |s|^rho sign(s) + eta s."""
        return self.k * np.abs(s) ** self.rho * np.sign(s) + self.eta * s

    def slope(self) -> FloatArray:
        """dR/ds at s = 0 is infinite for rho < 1 (no linear gain there)."""
        return np.full(self.nv, np.inf)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"reaching": "power_rate", "k": self.k.tolist(), "rho": self.rho, "eta": self.eta.tolist()}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows k, rho, eta for :func:`power_rate_value`; stateless."""
        return compiled_part(self, PowerRate, rows(self.nv, self.k, self.rho, self.eta))


@kernel
def power_rate_value(P: Any, s: Any, R: Any) -> None:  # pragma: no cover
    """:meth:`PowerRate.value` compiled."""
    for j in range(s.shape[0]):
        R[j] = P[0, j] * abs(s[j]) ** P[1, j] * np.sign(s[j]) + P[2, j] * s[j]


class NullReaching(ReachingLaw):
    """No reaching law: ``R = 0`` (computed torque, whose surface is the whole correction)."""

    batch_capable = True

    def value(self, s: FloatArray) -> FloatArray:
        """R = 0."""
        return np.zeros_like(s)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"reaching": "none"}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """No rows, no state."""
        return compiled_part(self, NullReaching, rows(self.nv))
