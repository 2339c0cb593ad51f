"""Baselines on the same nominal model: computed-torque PD and PID, boundary-layer sliding mode."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from fnftsm.control.controller import FRICTION_FEEDBACK, SlidingModeController
from fnftsm.control.observers import DisturbanceObserver, make_observer
from fnftsm.control.reaching import BoundaryLayer, NullReaching
from fnftsm.control.surfaces import LinearSurface, PDSurface
from fnftsm.dynamics import RobotModel


class ComputedTorque(SlidingModeController):
    """Computed-torque PD / PID: ``tau = M0 (a_ref + Kp e + Kd de + Ki ∫e) + C0 v + G0 - tau_hat``.

    The sliding-mode controller of a :class:`~fnftsm.control.surfaces.PDSurface` with no reaching
    law. With ``ki = 0`` (default) it is the PD law. The defaults place both closed-loop poles of
    each joint's error dynamics at ``-omega`` (``kp = omega^2``, ``kd = 2 omega``, omega = 20 rad/s).

    Args:
        robot: nominal model.
        dt: control period [s] or None (continuous time only).
        kp: proportional gain [1/s^2], > 0.
        kd: derivative gain [1/s], > 0.
        ki: integral gain [1/s^3], >= 0 (PID when > 0).
        observer: a disturbance observer, or its name (:func:`~fnftsm.control.observers.make_observer`);
            None: none.
        c: observer gain [1/s] for an observer given by name.
        torque_limit: effort limit [N m] or None.
        allow_unstable: run even if dt * kd >= 2 (expert override, with a warning).
        name: display name (default ``"ctc_pid"`` when ``ki > 0``, else ``"ctc_pd"``).
        fast: run the compiled step (same numbers); False forces the composed parts.
        friction_compensation: compensate the nominal joint friction (None: when the model declares it).
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float | None = None,
        *,
        kp: ArrayLike = 400.0,
        kd: ArrayLike = 40.0,
        ki: ArrayLike = 0.0,
        observer: str | DisturbanceObserver | None = None,
        c: ArrayLike = 50.0,
        torque_limit: ArrayLike | None = None,
        allow_unstable: bool = False,
        name: str | None = None,
        fast: bool = True,
        friction_compensation: bool | None = None,
        friction_feedback: float = FRICTION_FEEDBACK,
    ) -> None:
        surface = PDSurface(robot.nv, kp, kd, ki)
        super().__init__(
            robot,
            surface,
            NullReaching(robot.nv),
            make_observer(observer, robot.nv, c),
            dt=dt,
            torque_limit=torque_limit,
            allow_unstable=allow_unstable,
            name=name or ("ctc_pid" if np.any(surface.ki > 0) else "ctc_pd"),
            fast=fast,
            friction_compensation=friction_compensation,
            friction_feedback=friction_feedback,
        )


def boundary_layer_smc(
    robot: RobotModel,
    dt: float | None = None,
    *,
    lam: ArrayLike = 20.0,
    k: ArrayLike = 5.0,
    phi: ArrayLike = 0.05,
    eta: ArrayLike = 20.0,
    observer: str | DisturbanceObserver | None = None,
    c: ArrayLike = 50.0,
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    fast: bool = True,
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> SlidingModeController:
    """Classic sliding mode control with a boundary layer (Slotine's sat(s / phi)).

    ``s = de + lam e``, ``u = lam de + k sat(s / phi) + eta s``: inside the layer the error
    dynamics are linear with poles at ``-lam`` and ``-(eta + k / phi)``. ``observer`` and ``c`` as
    for :class:`ComputedTorque`; the other options as for :class:`~fnftsm.control.SlidingModeController`.
    """
    nv = robot.nv
    return SlidingModeController(
        robot,
        LinearSurface(nv, lam),
        BoundaryLayer(nv, k=k, phi=phi, eta=eta),
        make_observer(observer, nv, c),
        dt=dt,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        name="bl_smc",
        fast=fast,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )
