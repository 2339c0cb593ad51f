"""The control law, written once: ``tau = M0 (a_ref + u) + C0 v + G0 - tau_hat`` (paper eq. 28, general form).

Every controller of fnftsm ends in this equation, on every path: the sampled composed step, the
continuous-time law (one state or a batch) and the compiled step (:mod:`fnftsm.control._kernels`)
all call :func:`control_torque`. The known terms of the nominal joint friction
(:func:`known_friction_terms`) are here too. Compiled with numba and cached on disk.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._compiled import kernel
from fnftsm.dynamics.friction import joint_friction

FloatArray = NDArray[np.float64]


@kernel
def control_torque(
    M0: Any, C0: Any, G0: Any, v: Any, a_ref: Any, u: Any, tau_hat: Any, out: Any
) -> None:  # pragma: no cover
    """``out = M0 (a_ref + u) + ((C0 v + G0) - tau_hat)`` [N m] for one state (vectors of shape (nv,))."""
    n = v.shape[0]
    for i in range(n):
        m = 0.0
        c = 0.0
        for j in range(n):
            m += M0[i, j] * (a_ref[j] + u[j])
            c += C0[i, j] * v[j]
        out[i] = m + ((c + G0[i]) - tau_hat[i])


@kernel
def _control_torques(
    M0: Any, C0: Any, G0: Any, v: Any, a_ref: Any, u: Any, tau_hat: Any, out: Any
) -> None:  # pragma: no cover
    for k in range(v.shape[0]):
        control_torque(M0[k], C0[k], G0[k], v[k], a_ref[k], u[k], tau_hat[k], out[k])


def torque_law(
    M0: FloatArray, C0: FloatArray, G0: FloatArray, v: FloatArray, a_ref: FloatArray, u: FloatArray, tau_hat: FloatArray
) -> FloatArray:
    """:func:`control_torque` for one state or a batch (leading axes: M0 (..., nv, nv), the vectors (..., nv))."""
    nv = v.shape[-1]
    if v.ndim == 1 and M0.ndim == 2:
        out = np.empty(nv)
        control_torque(M0, C0, G0, v, a_ref, u, tau_hat, out)
        return out
    lead = np.broadcast_shapes(M0.shape[:-2], C0.shape[:-2], G0.shape[:-1], v.shape[:-1], a_ref.shape[:-1])
    lead = np.broadcast_shapes(lead, u.shape[:-1], tau_hat.shape[:-1])

    def rows(x: FloatArray, tail: tuple[int, ...]) -> FloatArray:
        return np.ascontiguousarray(np.broadcast_to(x, lead + tail), dtype=np.float64).reshape((-1, *tail))

    mat, vec = (nv, nv), (nv,)
    out = np.empty((int(np.prod(lead)), nv))
    _control_torques(
        rows(M0, mat),
        rows(C0, mat),
        rows(G0, vec),
        rows(v, vec),
        rows(a_ref, vec),
        rows(u, vec),
        rows(tau_hat, vec),
        out,
    )
    return out.reshape(lead + vec)


@kernel
def known_friction_terms(
    M0: Any,
    G0: Any,
    v: Any,
    v_ref: Any,
    a_ref: Any,
    dt: float,
    beta: float,
    damping: Any,
    coulomb: Any,
    vc: float,
    M_out: Any,
    known_out: Any,
) -> None:  # pragma: no cover - compiled
    """The nominal friction in the sampled law: ``M_out = M0 + beta dt diag(S)``, ``known_out = G0 + F_k``.

    ``F_k = F0(v_ref) + beta (F0(v) - F0(v_ref))`` with F0 the nominal joint friction; S is the secant
    slope of F0 from v to ``v_ref + dt a_ref`` (its tangent where the two coincide to 1e-6 vc). Why:
    docs/simulation.md, "Known friction".
    """
    n = v.shape[0]
    for i in range(n):
        for j in range(n):
            M_out[i, j] = M0[i, j]
    for i in range(n):
        f_v, tangent = joint_friction(damping[i], coulomb[i], vc, v[i])
        f_ref = joint_friction(damping[i], coulomb[i], vc, v_ref[i])[0]
        known_out[i] = G0[i] + f_ref + beta * (f_v - f_ref)
        w = v_ref[i] + dt * a_ref[i] - v[i]
        if abs(w) <= 1e-6 * vc:
            slope = tangent
        else:
            slope = (joint_friction(damping[i], coulomb[i], vc, v[i] + w)[0] - f_v) / w
        M_out[i, i] += beta * dt * slope
