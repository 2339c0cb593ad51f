"""Default gains that fit the robot: the paper's gains, slowed down where the robot or the period requires.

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
from typing import Any

from fnftsm.dynamics import RobotModel
from fnftsm.dynamics.validity import velocity_joint_names
from fnftsm.errors import ParameterError

#: Closed-loop bandwidth of the paper's gains and the baselines' defaults [rad/s].
REFERENCE_BANDWIDTH = 20.0

#: A method's fastest closed-loop rate must stay below PERIOD_FRACTION / dt [rad/s] (400 rad/s at 1 kHz).
PERIOD_FRACTION = 0.4

#: Tracking tolerance at which the proportional action must fit in the effort left after gravity [rad].
TOLERANCE = 0.01

#: The paper's gains (eqs. 31-33, c: this project's observer default) and the baselines' defaults.
PAPER_GAINS: dict[str, dict[str, float]] = {
    "method1": {"a": 60.0, "b": 5.0, "k1": 15.0, "k2": 30.0, "k3": 3.0, "eps": 1.0, "c": 50.0},
    "method3": {"a": 60.0, "b": 5.0, "k1": 15.0, "k2": 30.0, "eps": 1.0, "c": 50.0},
    "method2": {"lam": 0.8, "k1": 15.0, "k2": 30.0, "k3": 3.0, "eps": 1.0, "c": 50.0},
    "ctc_pd": {"kp": 400.0, "kd": 40.0},
    "ctc_pid": {"kp": 400.0, "kd": 40.0, "ki": 2000.0},
    "bl_smc": {"lam": 20.0, "k": 5.0, "phi": 0.05, "eta": 20.0},
}

#: Fixed exponents of the surfaces (the paper's alpha = 0.1 of eq. 12 and gamma = 1.5 of eq. 11).
_ALPHA = 0.1
_GAMMA = 1.5

#: Exponent of sigma for each gain (from the time-scaling law in the module docstring).
_EXPONENTS: dict[str, dict[str, float]] = {
    "method1": {"a": _ALPHA, "b": _ALPHA, "k1": 1 + _ALPHA / 2, "k2": 2 + _ALPHA, "k3": 1.0, "eps": _ALPHA, "c": 1.0},
    "method3": {"a": _ALPHA, "b": _ALPHA, "k1": 1 + _ALPHA / 2, "k2": 2 + _ALPHA, "eps": _ALPHA, "c": 1.0},
    "method2": {"lam": -_GAMMA, "k1": 1.0, "k2": 2.0, "k3": 1.0, "eps": 0.0, "c": 1.0},
    "ctc_pd": {"kp": 2.0, "kd": 1.0},
    "ctc_pid": {"kp": 2.0, "kd": 1.0, "ki": 3.0},
    "bl_smc": {"lam": 1.0, "k": 2.0, "phi": 1.0, "eta": 1.0},
}

#: Fastest closed-loop rate of each reference design [rad/s] (default: REFERENCE_BANDWIDTH).
FASTEST_RATE: dict[str, float] = {"bl_smc": 20.0 + 5.0 / 0.05}

#: Names accepted by :func:`default_params` (aliases of the same design map to one entry).
METHODS: tuple[str, ...] = tuple(PAPER_GAINS)
_ALIASES = {"computed_torque": "ctc_pd", "ctc": "ctc_pd", "boundary_layer_smc": "bl_smc"}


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
        fastest: the design's fastest closed-loop rate at ``sigma = 1`` [rad/s] (:data:`FASTEST_RATE`).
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


def default_params(robot: RobotModel, method: str, dt: float | None) -> dict[str, Any]:
    """Default gains of ``method`` for ``robot`` at control period ``dt`` [s], as factory keyword arguments.

    ``fnftsm.control.method1(robot, dt, **default_params(robot, "method1", dt))`` (likewise
    ``method2``, ``method3``, ``ComputedTorque`` for ``"ctc_pd"`` / ``"ctc_pid"`` and
    ``boundary_layer_smc`` for ``"bl_smc"``). The rule is in the module docstring; for the paper's
    arm at 1 kHz it returns the paper's gains exactly.

    Args:
        robot: the nominal model.
        method: one of :data:`METHODS` (or ``"computed_torque"``, ``"boundary_layer_smc"``).
        dt: control period [s], or None for continuous time.

    Returns:
        A dict of floats, e.g. ``{"a": 60.0, "b": 5.0, ...}`` for method 1.
    """
    key = _ALIASES.get(method, method) if isinstance(method, str) else method
    if key not in PAPER_GAINS:
        raise ParameterError(
            f"method = {method!r} has no default gains; valid: {', '.join(map(repr, [*METHODS, *_ALIASES]))}"
        )
    sigma = gain_scale(robot, dt, FASTEST_RATE.get(key, REFERENCE_BANDWIDTH)).sigma
    exps = _EXPONENTS[key]
    return {name: value * sigma ** exps[name] for name, value in PAPER_GAINS[key].items()}


__all__ = ["FASTEST_RATE", "METHODS", "PAPER_GAINS", "GainScale", "default_params", "gain_scale"]
