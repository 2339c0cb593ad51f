"""Batches of continuous-time controller evaluations, built from the parts' own continuous-time forms.

In continuous time the simulator evaluates the controller at many states at once: the columns of a
finite-difference Jacobian (one per state, 52 for method 1 on the two-joint arm) and, after the
integration, every logged sample. The parts' continuous-time methods (``cont_value``, ``cont_control``,
``cont_derivative``, ``cont_estimate``) are written for arrays with leading batch axes: a state of
shape (nv,) or (k, nv), a matrix of shape (nv, nv) or (k, nv, nv). A batch of k states then costs
one numpy call per operation instead of k, and the same code computes one state (the reference,
``cont_step``) and k states (``cont_step_many``), so the two cannot disagree.

This module holds the small pieces both need: matrix-vector products that keep the 1-D expression
of the reference (``M @ v``) and broadcast over batches otherwise, the de-duplication of states that
share (q, v) (in a Jacobian only the 2 nv columns that perturb q or v need new Pinocchio calls), and
the check that a controller and its parts are of classes declaring ``batch_capable = True`` and
override none of their methods (a subclass that changes behaviour takes the state-by-state path).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp]


def matvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M v`` for M (..., n, n) and v (..., n); ``M @ v`` exactly when both are unbatched."""
    if M.ndim == 2 and v.ndim == 1:
        return M @ v
    return np.matmul(M, v[..., None])[..., 0]


def tmatvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """``M^T v`` for M (..., n, n) and v (..., n); ``M.T @ v`` exactly when both are unbatched."""
    if M.ndim == 2 and v.ndim == 1:
        return M.T @ v
    return np.matmul(v[..., None, :], M)[..., 0, :]


def solve(M: FloatArray, b: FloatArray) -> FloatArray:
    """``M^-1 b`` for M (..., n, n) and b (..., n)."""
    if M.ndim == 2 and b.ndim == 1:
        return np.asarray(np.linalg.solve(M, b), dtype=np.float64)
    return np.asarray(np.linalg.solve(M, b[..., None])[..., 0], dtype=np.float64)


def unique_rows(*arrays: FloatArray) -> tuple[IndexArray, IndexArray]:
    """Rows that are bitwise equal across ``arrays`` (each (k, m_i)): representatives and the map to them.

    Returns:
        ``(first, inverse)``: ``first[i]`` is a row of the i-th distinct group and ``inverse[j]`` the
        group of row j, so that ``values[inverse]`` spreads per-group values to every row.
    """
    rows = np.ascontiguousarray(np.concatenate(arrays, axis=1) if len(arrays) > 1 else arrays[0], dtype=np.float64)
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def nominal_dynamics(robot: Any, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """M0 (k, nv, nv), C0 (k, nv, nv), G0 (k, nv) at the rows of q (k, nq), v (k, nv).

    Pinocchio runs once per distinct q (M0, G0) and once per distinct (q, v) (C0).
    """
    nv = v.shape[-1]
    fq, iq = unique_rows(q)
    fqv, iqv = unique_rows(q, v)
    M = np.empty((len(fq), nv, nv))
    G = np.empty((len(fq), nv))
    C = np.empty((len(fqv), nv, nv))
    for i, j in enumerate(fq):
        M[i] = robot.mass_matrix_unchecked(q[j])
        G[i] = robot.gravity_unchecked(q[j])
    for i, j in enumerate(fqv):
        C[i] = robot.coriolis_matrix_unchecked(q[j], v[j])
    return M[iq], C[iqv], G[iq]


def _overrides_nothing(obj: Any, base: type) -> bool:
    """True when ``type(obj)`` resolves every method and property of ``base`` to ``base``'s own."""
    cls = type(obj)
    for name in dir(base):
        if name.startswith("__"):
            continue
        mine = getattr(base, name)
        if (callable(mine) or isinstance(mine, property)) and getattr(cls, name) is not mine:
            return False
    return True


def batch_class(obj: Any) -> type | None:
    """The most derived class of ``obj`` that declares ``batch_capable = True`` in its own body, or None."""
    for base in type(obj).__mro__:
        if "batch_capable" in base.__dict__:
            return base if base.__dict__["batch_capable"] else None
    return None


def batch_ready(ctrl: Any, parts: list[tuple[str, Any]]) -> str | None:
    """Why ``ctrl`` cannot evaluate batches of states, or None when it can.

    The controller and each of its ``parts`` (``(what, part)`` pairs) must be an instance of a class
    that declares ``batch_capable = True`` (its continuous-time methods take leading batch axes), or
    of a subclass overriding none of that class's methods (a subclass that changes behaviour takes
    the state-by-state path, which calls it).
    """
    for what, part in (("controller", ctrl), *parts):
        cls = batch_class(part)
        name = type(part).__name__
        if cls is None:
            return f"the {what} ({name}) has no batch-capable continuous-time form"
        if not _overrides_nothing(part, cls):
            return f"the {what} ({name}) overrides methods of {cls.__name__}"
    return None
