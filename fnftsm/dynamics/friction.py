"""Joint friction, the one implementation: ``F(v) = damping v + coulomb tanh(v / coulomb_velocity)``.

The plant (:class:`~fnftsm.dynamics.RobotModel`, the sampled plant step of
:mod:`fnftsm.dynamics.integrator`) and the controllers' known friction (:mod:`fnftsm.control.law`)
all evaluate it through :func:`joint_friction` (compiled, cached on disk).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._compiled import compile_kernels, kernel

FloatArray = NDArray[np.float64]


@kernel
def joint_friction(damping: float, coulomb: float, vc: float, x: float) -> tuple[float, float]:  # pragma: no cover
    """One joint's friction torque ``damping x + coulomb tanh(x / vc)`` [N m] and its slope dF/dx."""
    if coulomb == 0.0:
        return damping * x, damping
    th = np.tanh(x / vc)
    return damping * x + coulomb * th, damping + coulomb / vc * (1.0 - th * th)


@kernel
def _friction_rows(damping: Any, coulomb: Any, vc: float, v: Any, out: Any) -> None:  # pragma: no cover
    for k in range(v.shape[0]):
        for i in range(v.shape[1]):
            out[k, i] = joint_friction(damping[i], coulomb[i], vc, v[k, i])[0]


def friction_torque(damping: FloatArray, coulomb: FloatArray, vc: float, v: FloatArray) -> FloatArray:
    """``F(v)`` [N m] for velocities v of shape (..., nv) (leading batch axes allowed)."""
    compile_kernels()
    v2 = np.ascontiguousarray(v, dtype=np.float64).reshape(-1, damping.shape[0])
    out = np.empty_like(v2)
    _friction_rows(damping, coulomb, vc, v2, out)
    return out.reshape(np.shape(v))
