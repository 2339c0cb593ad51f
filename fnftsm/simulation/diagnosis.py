"""Divergence: the bounds a run must stay in, the first sample past them, and the likely cause.

A run is stopped when its state or torque becomes non-finite, |v| exceeds ``max_speed`` or (on a
Euclidean configuration space) a joint coordinate exceeds :data:`MAX_COORDINATE`.
:func:`divergence_advice` reads the partial result and says whether the input, the model, the
control period or the gains are the likely cause.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.dynamics import RobotModel
from fnftsm.errors import SimulationDiverged

__all__ = [
    "MAX_COORDINATE",
    "MAX_SPEED",
    "MAX_STEPS_PER_S",
    "diverged",
    "diverged_error",
    "divergence_advice",
    "first_divergence",
]

FloatArray = NDArray[np.float64]

#: Default divergence bounds: joint speed [rad/s] and joint coordinate [rad] beyond which a run is stopped.
MAX_SPEED = 1e3
MAX_COORDINATE = 1e3
#: Default bound on the ODE solver's steps per simulated second (continuous mode). The paper's case and the
#: UR5, Panda, Kinova and Z1 take fewer than 350 (docs/simulation.md); a closed loop too fast for the solver
#: (gains far too high) creeps at tiny steps past it.
MAX_STEPS_PER_S = 20_000


def diverged(q: FloatArray, v: FloatArray, tau: FloatArray, max_speed: float, robot: RobotModel) -> str | None:
    """Why the sample (q, v, tau) is past the bounds, or None.

    One reduction per array (hot path): a sum is non-finite when an entry is NaN or inf.
    """
    if not (math.isfinite(float(q.sum())) and math.isfinite(float(v.sum()))):
        return "the state became non-finite (NaN or inf)"
    if not math.isfinite(float(tau.sum())):
        return "the controller returned a non-finite torque"
    speed = float(np.abs(v).max())
    if speed > max_speed:
        return f"|v| = {speed:.4g} exceeds max_speed = {max_speed:g}"
    if robot.is_euclidean:
        qmax = float(np.abs(q).max())
        if qmax > MAX_COORDINATE:
            return f"|q| = {qmax:.4g} exceeds {MAX_COORDINATE:g}"
    return None


def first_divergence(
    Q: FloatArray, V: FloatArray, TAU: FloatArray, max_speed: float, robot: RobotModel
) -> tuple[int, str] | None:
    """The first logged sample that fails :func:`diverged` and its reason, or None."""
    with np.errstate(invalid="ignore", over="ignore"):
        suspect = ~(np.isfinite(Q.sum(axis=1)) & np.isfinite(V.sum(axis=1)) & np.isfinite(TAU.sum(axis=1)))
        if V.size:
            suspect |= np.abs(V).max(axis=1) > max_speed
        if robot.is_euclidean and Q.size:
            suspect |= np.abs(Q).max(axis=1) > MAX_COORDINATE
    for k in np.flatnonzero(suspect):
        why = diverged(Q[k], V[k], TAU[k], max_speed, robot)
        if why is not None:
            return int(k), why
    return None


def divergence_advice(result: Any, check: str) -> tuple[str, str]:
    """Likely cause of a divergence and what to change, read from the partial result.

    Returns:
        ``(cause, advice)`` with cause ``"input"``, ``"model"``, ``"step"``, ``"gains"`` or ``"unknown"``.
    """
    if result is None or not hasattr(result, "e"):
        return "unknown", SimulationDiverged.UNKNOWN_ADVICE
    n = int(result.n_samples)
    meta = getattr(result, "metadata", {}) or {}
    if n <= 2 and meta.get("mode") == "continuous":
        return (
            "input",
            "it failed before the second logged sample; in continuous time feedback acts at once, so check the "
            "initial state (q0, v0), the disturbance, the torque limit and the model (masses and inertias finite "
            "and positive), and gains far too high for the robot",
        )
    if n <= 2:
        return (
            "input",
            "it failed at the first step, before feedback could act: check the initial state (q0, v0), the "
            "disturbance, the measurement noise, the torque limit and the model (masses and inertias finite and "
            "positive, no joint without inertia); the gains are not the cause",
        )
    e = np.asarray(result.e, dtype=float)
    tau = np.asarray(result.tau, dtype=float)
    finite = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(tau), axis=1)
    e, tau = e[finite], tau[finite]
    if "non-finite torque" in check and e.shape[0] >= 2 and np.all(np.abs(e[-1]) < 10.0):
        return (
            "model",
            "the controller returned NaN or inf while the state was still bounded: check the nominal model "
            "(singular mass matrix, non-finite masses) and the controller parameters (e.g. exponents or alpha "
            "at the edge of their range)",
        )
    dt = meta.get("dt_s")
    if isinstance(dt, (int, float)) and n <= 50:
        return (
            "step",
            f"it diverged within {n - 1} control periods of dt = {dt:g} s: the control period is too long for the "
            "loop (or the gains too high for it). Use a shorter dt (see the TimeGridWarning, if any) or lower the "
            "gains that act per step (velocity gain, reaching-law gains, observer gain c)",
        )
    tail = e[-min(12, e.shape[0]) :]
    if tail.shape[0] >= 6:
        j = int(np.argmax(np.abs(tail[-1])))
        x = tail[:, j]
        flips = np.sum(x[1:] * x[:-1] < 0)
        growing = abs(x[-1]) > 4.0 * abs(x[0]) + 1e-12
        if flips >= 0.7 * (x.size - 1) and growing:
            dt = meta.get("dt_s")
            where = f" dt = {dt:g} s" if isinstance(dt, (int, float)) else " the control period"
            return (
                "step",
                f"the error flips sign every control period while it grows (joint {j + 1}): a sampled-data "
                f"instability at{where}. Use a shorter control period or lower the gains that act per step "
                "(velocity gain, observer gain c, reaching-law gains), or a band-limited fractional operator",
            )
    if meta.get("plant_perturbation"):
        return (
            "model",
            "the error grew smoothly on a perturbed plant (payload or parameter changes): the controller's "
            "nominal model is too far from the plant for these gains; raise the robust gains or the observer "
            "gain c, or reduce the perturbation",
        )
    return (
        "gains",
        "the error grew smoothly over many control periods: lower the gains (or raise the damping terms), "
        "use a band-limited fractional operator, or check the reference and the disturbance amplitude",
    )


def diverged_error(time: float, check: str, q: Any, v: Any, result: Any = None) -> SimulationDiverged:
    """The :class:`~fnftsm.errors.SimulationDiverged` of a run, with the cause and advice read from ``result``."""
    cause, advice = divergence_advice(result, check)
    return SimulationDiverged(time, check, q, v, result, cause, advice)
