"""What both simulation modes share: the validated run, its torque limit, disturbance and metadata."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._interrupts import STOP
from fnftsm._validation import per_joint
from fnftsm.control.controller import Controller
from fnftsm.disturbance import Disturbance, FunctionDisturbance, NoDisturbance, check_signature
from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError, SimulationInterrupted
from fnftsm.reference import Reference
from fnftsm.result import Result, package_versions
from fnftsm.simulation.diagnosis import diverged_error

__all__ = [
    "FIELD_SIGNALS",
    "Run",
    "as_disturbance",
    "end_run",
    "run_metadata",
    "run_result",
    "split_signals",
    "torque_limit_of",
]

FloatArray = NDArray[np.float64]

#: Result fields filled from controller signals of the same name (every other signal goes to Result.signals).
FIELD_SIGNALS = ("tau_cmd", "tau_hat", "s")


@dataclass(frozen=True)
class Run:
    """What both simulation modes share (validated by :func:`fnftsm.simulate`)."""

    plant: RobotModel
    ctrl: Controller
    reference: Reference
    duration: float
    t0: float
    q0: FloatArray
    v0: FloatArray
    dist: Disturbance
    lim: FloatArray | None
    max_speed: float
    progress: bool
    meta: dict[str, Any]


def torque_limit_of(torque_limit: Any, plant: RobotModel) -> FloatArray | None:
    """The actuators' limit [N m] per joint of ``torque_limit`` (None, ``"urdf"`` or values), or None."""
    if torque_limit is None:
        return None
    if isinstance(torque_limit, str):
        if torque_limit != "urdf":
            raise ParameterError(f"torque_limit = {torque_limit!r}: use None, 'urdf' or a value [N m] per joint")
        lim = plant.effort_limit
        if np.any(lim <= 0):
            raise ParameterError(
                f"torque_limit='urdf' but the URDF's effort limits are {lim.tolist()}; give explicit limits [N m]"
            )
        return lim
    return per_joint("torque_limit", torque_limit, plant.nv, positive=True, inf_ok=True)  # inf: that joint has none


def as_disturbance(
    disturbance: Disturbance | Callable[[float, FloatArray, FloatArray], ArrayLike] | None, nv: int
) -> Disturbance:
    """``disturbance`` as a :class:`~fnftsm.disturbance.Disturbance` (None: none; a function: wrapped)."""
    if disturbance is None:
        return NoDisturbance(nv)
    if isinstance(disturbance, Disturbance):
        check_signature(disturbance)
        return disturbance
    return FunctionDisturbance(disturbance, nv=nv)


_VERSIONS: dict[str, str | None] = {}


def _versions() -> dict[str, str | None]:
    # installed-package metadata costs ~4 ms to read: once per process
    if not _VERSIONS:
        _VERSIONS.update(package_versions())
    return dict(_VERSIONS)


def run_metadata(
    plant: RobotModel,
    controller: Controller,
    reference: Reference,
    dist: Disturbance,
    mode: str,
    duration: float,
    t0: float,
    q_init: FloatArray,
    v_init: FloatArray,
    lim: FloatArray | None,
) -> dict[str, Any]:
    """The metadata every run records (the mode's own entries are added by the mode)."""
    return {
        "robot": plant.name,
        "robot_spec": controller.robot.spec,
        "plant_spec": plant.spec,
        "plant_perturbation": plant.perturbation,
        "controller": controller.name,
        "controller_params": controller.params(),
        "reference": reference.to_dict(),
        "disturbance": dist.to_dict(),
        "mode": mode,
        "duration_s": duration,
        "t0_s": t0,
        "q0": q_init.tolist(),
        "v0": v_init.tolist(),
        "torque_limit_Nm": None if lim is None else [x if np.isfinite(x) else None for x in lim.tolist()],
        "joint_names": plant.joint_names,
        "versions": _versions(),
        "status": "complete",
    }


def split_signals(
    logged: dict[str, FloatArray], tau: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, dict[str, FloatArray]]:
    """A run's logged controller signals (name -> (N, nv), the names it declares) as the Result stores them.

    Both modes route them here: the :data:`FIELD_SIGNALS` go to the fields of the same name, every other
    declared signal to ``Result.signals``. A field the controller does not declare is ``tau`` for
    ``tau_cmd`` (nothing saturated the request) and zeros for ``tau_hat`` and ``s``.

    Returns:
        ``(tau_cmd, tau_hat, s, signals)``.
    """
    rest = dict(logged)
    tau_cmd = rest.pop("tau_cmd", tau)
    tau_hat = rest.pop("tau_hat", None)
    s = rest.pop("s", None)
    return (
        tau_cmd,
        np.zeros_like(tau) if tau_hat is None else tau_hat,
        np.zeros_like(tau) if s is None else s,
        rest,
    )


def run_result(run: Run, logged: dict[str, FloatArray], **fields: FloatArray) -> Result:
    """The Result of a run: its logged ``fields`` (t, q, v, tau, q_ref, v_ref, a_ref, e, tau_dist) and signals.

    The controller's ``logged`` signals are routed by :func:`split_signals`, the same in both modes.
    """
    tau_cmd, tau_hat, s, signals = split_signals(logged, fields["tau"])
    return Result(**fields, tau_cmd=tau_cmd, tau_hat=tau_hat, s=s, signals=signals, metadata=run.meta)


def end_run(result: Result, failure: tuple[float, str, Any, Any] | None, stopped_at: float | None) -> Result:
    """``result`` of a complete run, or raise with it, its status recorded in its metadata.

    Args:
        result: what was computed.
        failure: (time [s], the check that failed, q, v) of a divergence, or None.
        stopped_at: time [s] at which SIGINT/SIGTERM stopped the run, or None.
    """
    if failure is not None:
        t_fail, check, q, v = failure
        result.metadata.update(status="diverged", diverged_at_s=t_fail, divergence=check)
        raise diverged_error(t_fail, check, q, v, result)
    if stopped_at is not None:
        result.metadata.update(status="interrupted", interrupted_at_s=stopped_at)
        raise SimulationInterrupted(stopped_at, STOP.signal or "SIGINT", result)
    return result
