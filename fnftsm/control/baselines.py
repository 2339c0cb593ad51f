"""Baselines on the same nominal model: computed-torque PD and PID, boundary-layer sliding mode."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import per_joint
from fnftsm.control._continuous import batch_ready, matvec
from fnftsm.control.controller import FRICTION_FEEDBACK, Controller, Ref, SlidingModeController
from fnftsm.control.observers import DisturbanceObserver, NullObserver
from fnftsm.control.reaching import BoundaryLayer
from fnftsm.control.surfaces import LinearSurface
from fnftsm.dynamics import RobotModel

FloatArray = NDArray[np.float64]


class ComputedTorque(Controller):
    """Computed-torque PD / PID: ``tau = M0 (a_ref + Kp e + Kd de + Ki ∫e) + C0 v + G0 - tau_hat``.

    With ``ki = 0`` (default) it is the PD law. The defaults place both closed-loop poles of
    each joint's error dynamics at ``-omega`` (``kp = omega^2``, ``kd = 2 omega``, omega = 20 rad/s).

    Args:
        robot: nominal model.
        dt: control period [s] or None (continuous time only).
        kp: proportional gain [1/s^2], > 0.
        kd: derivative gain [1/s], > 0.
        ki: integral gain [1/s^3], >= 0 (PID when > 0).
        observer: optional disturbance observer.
        torque_limit: effort limit [N m] or None.
        allow_unstable: run even if dt * kd >= 2 (expert override, with a warning).
        name: display name.
        friction_compensation: compensate the nominal joint friction (None: when declared); see
            :meth:`~fnftsm.control.Controller.known_terms`.
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity
            (sampled step; default 0.8).
    """

    signal_names = ("tau_cmd", "tau_hat", "u")

    def __init__(
        self,
        robot: RobotModel,
        dt: float | None = None,
        *,
        kp: ArrayLike = 400.0,
        kd: ArrayLike = 40.0,
        ki: ArrayLike = 0.0,
        observer: DisturbanceObserver | None = None,
        torque_limit: ArrayLike | None = None,
        allow_unstable: bool = False,
        name: str | None = None,
        friction_compensation: bool | None = None,
        friction_feedback: float = FRICTION_FEEDBACK,
    ) -> None:
        super().__init__(
            robot,
            dt,
            torque_limit,
            friction_compensation=friction_compensation,
            friction_feedback=friction_feedback,
        )
        nv = robot.nv
        self.kp = per_joint("kp", kp, nv, positive=True)
        self.kd = per_joint("kd", kd, nv, positive=True)
        self.ki = per_joint("ki", ki, nv, nonnegative=True)
        self.observer = observer if observer is not None else NullObserver(nv)
        self.name = name or ("ctc_pid" if np.any(self.ki > 0) else "ctc_pd")
        self._integral = np.zeros(nv)
        self.allow_unstable = bool(allow_unstable)
        self.check_stability()

    def velocity_gain(self) -> float:
        """Kd: the sampled loop needs dt * Kd < 2."""
        return float(np.max(self.kd))

    def _terms(
        self, q: FloatArray, v: FloatArray, ref: Ref, integral: FloatArray, tau_hat_fn: Any, lim: Any = False
    ) -> Any:
        q_ref, v_ref, a_ref = ref
        e = self.robot.difference_unchecked(q, q_ref)
        de = v_ref - v
        r = self.robot
        M0 = r.mass_matrix_unchecked(q)
        C0 = np.array(r.coriolis_matrix_unchecked(q, v))
        G0 = np.array(r.gravity_unchecked(q))
        if self.friction_compensation:  # the nominal friction, for the law and the observer
            if lim is False:  # continuous time: G0(q) + F0(v_ref)
                G0 = self.known_torque(G0, v_ref)
            else:  # sampled: the share the loop can feed back (Controller.known_terms)
                M0, G0 = self.known_terms(M0, G0, v, ref, self._require_dt())
        u = self.kp * e + self.kd * de + self.ki * integral
        tau_hat = tau_hat_fn(M0, C0, G0, v)
        tau_cmd = M0 @ (a_ref + u) + C0 @ v + G0 - tau_hat
        if lim is False:  # continuous time: the controller's own limit
            tau = self._saturate(tau_cmd)
        else:
            tau = tau_cmd if lim is None else np.clip(tau_cmd, -lim, lim)
        self._tau_cmd = tau_cmd
        return e, M0, C0, G0, u, tau_hat, tau

    def _reset(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> None:
        self._integral = np.zeros(self.nv)
        self.observer.reset(self.robot.mass_matrix_unchecked(q0), v0)

    def _step(self, t: float, q: FloatArray, v: FloatArray, ref: Ref, lim: FloatArray | None) -> FloatArray:
        dt = self._require_dt()
        e, _, _, _, u, tau_hat, tau = self._terms(
            q, v, ref, self._integral, lambda M0, C0, G0, v: self.observer.estimate(M0, C0, G0, v, dt), lim
        )
        self.observer.applied(tau)
        self._integral = self._integral + dt * e
        self.signals = {"tau_cmd": self._tau_cmd, "tau_hat": tau_hat, "u": u}
        return tau

    @property
    def n_states(self) -> int:
        """Error integral plus observer states."""
        return self.nv * (1 + self.observer.n_states)

    def _cont_init(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> FloatArray:
        xo = self.observer.cont_init(self.robot.mass_matrix_unchecked(q0), v0)
        return np.concatenate([np.zeros(self.nv), xo])

    def cont_step(
        self, t: float, x: FloatArray, q: FloatArray, v: FloatArray, ref: Ref
    ) -> tuple[FloatArray, FloatArray]:
        """Effort and state derivative (error integral, observer): the reference form, one state."""
        q_ref, v_ref, a_ref = ref
        r = self.robot
        e = r.difference_unchecked(q, q_ref)
        M0 = r.mass_matrix_unchecked(q)
        C0 = np.array(r.coriolis_matrix_unchecked(q, v))
        G0 = np.array(r.gravity_unchecked(q))
        tau, dx, self.signals = self.cont_law(x, e, v_ref - v, a_ref, v, M0, C0, G0)
        return tau, dx

    def cont_law(
        self,
        x: FloatArray,
        e: FloatArray,
        de: FloatArray,
        a_ref: FloatArray,
        v: FloatArray,
        M0: FloatArray,
        C0: FloatArray,
        G0: FloatArray,
    ) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
        """``(tau, dx/dt, signals)`` from the error integral and observer states; batch axes allowed."""
        if self.friction_compensation:  # G0(q) + F0(v_ref) with v_ref = v + de, as in the sampled step
            G0 = self.known_torque(G0, v + de)
        nv = self.nv
        xi, xo = x[..., :nv], x[..., nv:]
        u = self.kp * e + self.kd * de + self.ki * xi
        tau_hat = self.observer.cont_estimate(xo, M0, v)
        tau_cmd = matvec(M0, a_ref + u) + matvec(C0, v) + G0 - tau_hat
        tau = self._saturate(tau_cmd)
        dx = np.concatenate([e, self.observer.cont_derivative(xo, M0, C0, G0, v, tau)], axis=-1)
        signals = {"tau_hat": tau_hat, "u": u, "e": e, "s": np.zeros_like(e), "tau_cmd": tau_cmd}
        return tau, dx, signals

    def cont_batch_reason(self) -> str | None:
        """None when the observer is batch-capable and no method is overridden, else why not."""
        return batch_ready(self)

    def params(self) -> dict[str, Any]:
        """Gains, period, observer."""
        return {
            "name": self.name,
            "dt": self.dt,
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "ki": self.ki.tolist(),
            "torque_limit": None if self.torque_limit is None else self.torque_limit.tolist(),
            "friction_compensation": self.friction_compensation,
            "friction_feedback": self.friction_feedback,
            **self.observer.params(),
        }


def boundary_layer_smc(
    robot: RobotModel,
    dt: float | None = None,
    *,
    lam: ArrayLike = 20.0,
    k: ArrayLike = 5.0,
    phi: ArrayLike = 0.05,
    eta: ArrayLike = 20.0,
    observer: DisturbanceObserver | None = None,
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    fast: bool = True,
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> SlidingModeController:
    """Classic sliding mode control with a boundary layer (Slotine's sat(s / phi)).

    ``s = de + lam e``, ``u = lam de + k sat(s / phi) + eta s``: inside the layer the error
    dynamics are linear with poles at ``-lam`` and ``-(eta + k / phi)``. ``fast`` and
    ``friction_compensation`` and ``friction_feedback`` as for :class:`~fnftsm.control.SlidingModeController`.
    """
    nv = robot.nv
    return SlidingModeController(
        robot,
        LinearSurface(nv, lam),
        BoundaryLayer(nv, k=k, phi=phi, eta=eta),
        observer,
        dt=dt,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        name="bl_smc",
        fast=fast,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )
