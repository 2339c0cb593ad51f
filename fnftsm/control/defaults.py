"""Default gains that fit the robot: the paper's gains, slowed down where the robot or the period requires.

The rule is here; each controller's reference gains and exponents are on its entry of
:mod:`fnftsm.control.registry` (:func:`~fnftsm.control.registry.default_params` applies it).

The paper's gains were set for one two-joint arm. Every controller here works in acceleration units
(``tau = M0 (a_ref + u) + ...``), so the gains do not depend on the inertia as such; what a robot and a
control period limit is how *fast* the closed loop may be. The rule (documented in docs/robots.md,
"Default gains"):

1. **Reference design.** The paper's gains (method 1-3, eqs. 31-33) and the baselines' defaults
   (computed torque ``kp = 400``, ``kd = 40``, i.e. both poles at -20 rad/s; boundary-layer SMC
   ``lam = eta = 20``) define a closed loop of bandwidth :data:`REFERENCE_BANDWIDTH` = 20 rad/s.
2. **Control period.** A sampled loop should be sampled at least ~16 times faster than its fastest
   closed-loop rate (the zero-order hold then lags by at most ``omega dt / 2 = 0.2`` rad there): the
   method's fastest rate must stay below ``PERIOD_FRACTION / dt`` (400 rad/s at 1 kHz). The fastest
   rate is the design bandwidth (20 rad/s) except for boundary-layer SMC, whose inner pole sits at
   ``eta + k / phi = 120`` rad/s. Continuous time (``dt=None``) sets no limit.
3. **Effort limits.** At the home posture (the neutral configuration, where the CLI's references are
   centred), joint ``j`` has the acceleration authority ``A_j = (tau_max_j - |g_j|) / M_jj`` left
   after holding gravity (URDF effort limit ``tau_max``, generalized gravity ``g``, mass matrix ``M``).
   A proportional action ``omega^2 e`` at the tracking tolerance ``e = TOLERANCE`` (0.01 rad, the
   paper's band) must fit in it: ``omega <= sqrt(min_j A_j / TOLERANCE)``. Joints without a declared
   (positive, finite) limit, or that cannot hold the home posture at all (``A_j <= 0``), set no limit.
4. **Scale.** ``sigma = min(1, omega_period / fastest, omega_effort / REFERENCE_BANDWIDTH)``: the paper's gains are
   a ceiling (never scaled up), and ``sigma = 1`` returns them exactly (the paper's arm at 1 kHz:
   omega_effort = 37.7 rad/s, omega_period = 400 rad/s, so Table 1 does not move).
5. **Time scaling.** Every gain is scaled so that the closed loop's error dynamics become those of the
   reference design run ``sigma`` times slower (``e(t) -> e(sigma t)``). For a surface ``s`` that
   scales as ``sigma^m`` and the reaching law ``ds/dt = -R(s)`` with
   ``R = k1 sqrt|s| phi(s / eps) + k2 int phi + k3 s``: ``k3 ~ sigma``, ``k1 ~ sigma^(1 + m/2)``,
   ``k2 ~ sigma^(2 + m)``, ``eps ~ sigma^m``. Method 1 (eq. 12, ``m = alpha``): ``a, b ~ sigma^alpha``;
   method 2 (eq. 11, ``m = 0``): ``lambda ~ sigma^-gamma``; computed torque: ``kp ~ sigma^2``,
   ``kd ~ sigma``, ``ki ~ sigma^3``; boundary-layer SMC: ``lam, eta ~ sigma``, ``k ~ sigma^2``,
   ``phi ~ sigma``; the observer gain ``c ~ sigma``. The scaling is exact for the integer-order parts
   and for ideal fractional operators (band-limited ones are scale-invariant only inside their band).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fnftsm.dynamics import RobotModel
from fnftsm.dynamics.validity import velocity_joint_names
from fnftsm.errors import ParameterError

#: Closed-loop bandwidth of the paper's gains and the baselines' defaults [rad/s].
REFERENCE_BANDWIDTH = 20.0

#: A method's fastest closed-loop rate must stay below PERIOD_FRACTION / dt [rad/s] (400 rad/s at 1 kHz).
PERIOD_FRACTION = 0.4

#: Tracking tolerance at which the proportional action must fit in the effort left after gravity [rad].
TOLERANCE = 0.01


@dataclass(frozen=True)
class GainScale:
    """The time scale of a robot's default gains and what sets it.

    Attributes:
        sigma: scale in (0, 1]; 1 keeps the paper's gains.
        bandwidth: the resulting design bandwidth ``sigma * REFERENCE_BANDWIDTH`` [rad/s].
        period_limit: limit ``PERIOD_FRACTION / dt`` on the fastest rate [rad/s] (inf in continuous time).
        effort_limit: bandwidth limit from the effort limits at home [rad/s] (inf when none applies).
        limiting_joint: the joint that sets ``effort_limit``, or None.
        reason: ``"paper"``, ``"control period"`` or ``"effort limit of <joint>"``.
    """

    sigma: float
    bandwidth: float
    period_limit: float
    effort_limit: float
    limiting_joint: str | None
    reason: str


def gain_scale(robot: RobotModel, dt: float | None, fastest: float = REFERENCE_BANDWIDTH) -> GainScale:
    """Apply rules 2-4 of the module docstring to ``robot`` at control period ``dt`` [s] (None: continuous).

    Args:
        robot: the nominal model.
        dt: control period [s] or None.
        fastest: the design's fastest closed-loop rate at ``sigma = 1`` [rad/s] (its registry entry's).
    """
    if not isinstance(robot, RobotModel):
        raise ParameterError(f"robot must be a fnftsm.RobotModel (from fnftsm.load_robot), got {type(robot)!r}")
    if dt is None:
        w_dt = math.inf
    else:
        try:
            dt_f = float(dt)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"dt = {dt!r} must be a control period [s] or None (continuous time)") from exc
        if not (math.isfinite(dt_f) and dt_f > 0):
            raise ParameterError(f"dt = {dt!r} [s] must be a positive finite number or None (continuous time)")
        w_dt = PERIOD_FRACTION / dt_f
    q = robot.neutral()
    M = robot.mass_matrix(q)
    g = robot.gravity(q)
    tau_max = robot.effort_limit
    w_eff, joint = math.inf, None
    names = velocity_joint_names(robot.model)
    for j in range(robot.nv):
        lim = float(tau_max[j])
        if not (math.isfinite(lim) and lim > 0) or M[j, j] <= 0:
            continue
        authority = (lim - abs(float(g[j]))) / float(M[j, j])
        if authority <= 0:
            continue
        w = math.sqrt(authority / TOLERANCE)
        if w < w_eff:
            w_eff, joint = w, names[j]
    s_dt = w_dt / fastest
    s_eff = w_eff / REFERENCE_BANDWIDTH
    sigma = min(1.0, s_dt, s_eff)
    if sigma == 1.0:
        reason = "paper"
    elif sigma == s_dt:
        reason = "control period"
    else:
        reason = f"effort limit of {joint}"
    return GainScale(sigma, sigma * REFERENCE_BANDWIDTH, w_dt, w_eff, joint, reason)


__all__ = ["PERIOD_FRACTION", "REFERENCE_BANDWIDTH", "TOLERANCE", "GainScale", "gain_scale"]
