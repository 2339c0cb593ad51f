"""Physical validity of robot models, checked once at load and whenever a perturbed plant is built.

A model that breaks one of these rules cannot be simulated meaningfully by any controller at any step,
so it is refused with :class:`~fnftsm.errors.PhysicalModelError` naming the value, the rule and the fix
(instead of a later divergence that advises lowering the gains):

- every mass is finite and >= 0 [kg];
- every rotational inertia (about the c.o.m.) is finite, symmetric, positive semi-definite and its
  principal moments satisfy the triangle inequalities ``I1 + I2 >= I3`` (a rigid body's moments do),
  to a relative tolerance :data:`INERTIA_RTOL` of the trace (URDFs print rounded values);
- every joint axis is finite and non-zero; a revolute or prismatic joint's lower position limit is at most
  its upper one (urdfdom keeps swapped limits, which would otherwise read as no limit at all);
- joint damping, Coulomb friction and armature are finite and >= 0; gravity is finite;
- the joint-space mass matrix at the neutral configuration is positive definite with a condition
  number below :data:`CONDITION_LIMIT`. A moving joint whose subtree carries no inertia about its
  axis makes it singular (ABA then returns NaN); such joints are named and the fix is to lock them.
  Zero-mass links attached by fixed joints (tool frames, sensors) stay legal: Pinocchio merges them.

Messages name the joint that moves a body and the links merged into it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from fnftsm.dynamics.urdf import URDFScan
from fnftsm.errors import MimicJointError, PhysicalModelError

#: Relative tolerance (of the trace) on positive semi-definiteness and the triangle inequalities.
INERTIA_RTOL = 1e-6

#: Largest accepted condition number of M at the neutral configuration (double precision keeps
#: about 16 - log10(cond) digits of the accelerations ABA computes).
CONDITION_LIMIT = 1e10

#: A body whose mass or inertia exceeds the median body's by more than this factor is named as the cause of
#: an ill-conditioned mass matrix.
OUTLIER_RATIO = 1e8

_UNALIGNED = {"JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned", "JointModelRevoluteUnboundedUnaligned"}


def inertia_problem(mass: float, inertia: Any, shape: bool = True) -> str | None:
    """Why a body with ``mass`` [kg] and rotational inertia ``inertia`` (3, 3) [kg m^2] is not physical, or None.

    The check applies to the bodies that move (links merged by fixed joints), which is what the simulator
    integrates: real URDFs carry small non-physical inertias on links welded to the fixed base, which never
    enter the dynamics. With ``shape=False`` only finiteness and the sign of the mass are checked.
    """
    if not np.isfinite(mass):
        return f"mass {mass!r} kg is not finite"
    if mass < 0:
        return f"mass {mass!r} kg is negative (masses must be >= 0)"
    arr = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(arr)):
        return f"rotational inertia {arr.tolist()} kg m^2 is not finite"
    if arr.shape != (3, 3):  # pragma: no cover - the callers build (3, 3) matrices
        return f"rotational inertia has shape {arr.shape}, not (3, 3)"
    if not shape:
        return None
    scale = max(float(np.trace(np.abs(arr))), 1e-300)
    tol = INERTIA_RTOL * scale
    if not np.allclose(arr, arr.T, rtol=0.0, atol=tol):
        return f"rotational inertia {arr.tolist()} kg m^2 is not symmetric"
    lam = np.linalg.eigvalsh(0.5 * (arr + arr.T))
    if lam[0] < -tol:
        return (
            f"rotational inertia has principal moments {lam.tolist()} kg m^2: not positive semi-definite "
            "(a rigid body's moments are >= 0)"
        )
    if lam[0] + lam[1] < lam[2] - tol:
        return (
            f"rotational inertia has principal moments {lam.tolist()} kg m^2, which break the triangle inequality "
            f"I1 + I2 >= I3 ({lam[0] + lam[1]:.6g} < {lam[2]:.6g}); no rigid body has them"
        )
    return None


def check_mimic(scan: URDFScan | None, joint_names: list[str], source: str) -> None:
    """Refuse the model when a ``<mimic>`` follower, or the leader of one, is still a free joint."""
    if scan is None:
        return
    free = set(joint_names)
    # a follower that is locked (or merged away by Pinocchio as fixed) has nothing left to enforce
    left = {f: lead for f, lead in scan.mimics.items() if f in free}
    if left:
        raise MimicJointError(source, left)


def _nonneg(source: str, name: str, values: Any, joints: list[str], unit: str, fix: str) -> None:
    arr = np.asarray(values, dtype=float)
    bad = [k for k, x in enumerate(arr) if not (np.isfinite(x) and x >= 0)]
    if bad:
        which = ", ".join(f"{joints[k] if k < len(joints) else k}={arr[k]!r}" for k in bad[:5])
        raise PhysicalModelError(source, f"{name} must be finite and >= 0 {unit} (got {which})", fix)


def joint_axis(joint: Any, q: Any) -> Any:
    """The direction of a one-degree-of-freedom joint, from its motion subspace at ``q`` (shape (3,)).

    Read from ``S`` rather than the joint's ``axis`` attribute: Pinocchio's bindings give
    ``JointModelRevoluteUnboundedUnaligned`` (a continuous joint about any axis but x, y or z, e.g.
    ``0 -1 0`` or ``1 1 0``) no ``axis``. Pinocchio normalises the URDF's axis, so a zero axis shows
    as a zero (or non-finite) column.
    """
    jdata = joint.createData()
    joint.calc(jdata, q)
    motion = np.array(jdata.S, dtype=float).reshape(6, -1)[:, 0]
    return motion[:3] if "Prismatic" in joint.shortname() else motion[3:]


def velocity_joint_names(model: Any) -> list[str]:
    """The joint name of each velocity index of a Pinocchio model (shape (nv,))."""
    names = [""] * model.nv
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        for k in range(j.nv):
            names[j.idx_v + k] = str(model.names[jid])
    return names


def check_model_physics(model: Any, data: Any, source: str, coulomb: Any = None) -> None:
    """Check a Pinocchio model's bodies, axes, friction, armature, gravity and its mass matrix at neutral.

    Args:
        model: the ``pin.Model``.
        data: a ``pin.Data`` of it (used for CRBA).
        source: the robot, for messages.
        coulomb: Coulomb friction per joint [N m] (default: ``model.friction``).

    Raises:
        PhysicalModelError: the first rule broken (see the module docstring).
    """
    neutral = pin.neutral(model)
    for jid in range(1, model.njoints):
        body = model.inertias[jid]
        problem = inertia_problem(float(body.mass), np.array(body.inertia))
        if problem is None and not np.all(np.isfinite(np.array(body.lever))):
            problem = f"centre of mass {np.array(body.lever).tolist()} m is not finite"
        if problem is not None:
            links = [str(f.name) for f in model.frames if int(f.parentJoint) == jid and f.type == pin.FrameType.BODY]
            raise PhysicalModelError(
                source,
                f"the body moved by joint {model.names[jid]!r} (links {links}): {problem}",
                "correct those links' <inertial> values (or the perturbation that produced them), or lock the joint",
            )
        joint = model.joints[jid]
        if joint.nq == 1:  # revolute or prismatic; a continuous joint (nq = 2) has no position limit
            lo, hi = float(model.lowerPositionLimit[joint.idx_q]), float(model.upperPositionLimit[joint.idx_q])
            if lo > hi:  # urdfdom keeps them; the limits would then be read as undeclared, silently
                raise PhysicalModelError(
                    source,
                    f"joint {model.names[jid]!r} has lower limit {lo:g} > upper limit {hi:g}",
                    f"swap them: <limit lower='{hi:g}' upper='{lo:g}' .../> (or type='continuous' for no limit)",
                )
        if joint.shortname() in _UNALIGNED:
            axis = joint_axis(joint, neutral)
            if not np.all(np.isfinite(axis)) or float(np.linalg.norm(axis)) == 0.0:
                raise PhysicalModelError(
                    source,
                    f"joint {model.names[jid]!r} has axis {axis.tolist()}; a joint axis must be finite and non-zero",
                    "give the joint a direction, e.g. <axis xyz='0 0 1'/>",
                )
    names = velocity_joint_names(model)
    _nonneg(source, "joint damping", model.damping, names, "[N m s/rad]", "correct <dynamics damping> or `viscous`")
    _nonneg(
        source,
        "Coulomb friction",
        model.friction if coulomb is None else coulomb,
        names,
        "[N m]",
        "correct <dynamics friction> or `coulomb`",
    )
    _nonneg(source, "rotor armature", model.armature, names, "[kg m^2]", "correct the armature values")
    g = np.array(model.gravity.linear, dtype=float)
    if not np.all(np.isfinite(g)):
        raise PhysicalModelError(source, f"gravity {g.tolist()} m/s^2 is not finite", "pass finite gravity")
    check_mass_matrix(model, data, source)


def check_mass_matrix(model: Any, data: Any, source: str) -> None:
    """Refuse a mass matrix that is singular or ill-conditioned at the neutral configuration, naming the joints."""
    q = pin.neutral(model)
    M = np.array(pin.crba(model, data, q))
    M = np.triu(M) + np.triu(M, 1).T
    if not np.all(np.isfinite(M)):
        raise PhysicalModelError(  # pragma: no cover - the body checks above catch the causes
            source, "the mass matrix at the neutral configuration is not finite", "check the inertial values"
        )
    lam, vec = np.linalg.eigh(M)
    lam_max = float(lam[-1]) if lam.size else 0.0
    lam_min = float(lam[0]) if lam.size else 0.0
    if lam_max > 0 and lam_min > lam_max / CONDITION_LIMIT:
        return
    _check_outlier_body(model, source, lam_min, lam_max)
    names = velocity_joint_names(model)
    diag = np.diag(M)
    empty = [names[k] for k in range(model.nv) if diag[k] <= lam_max / CONDITION_LIMIT]
    if empty:
        culprits = sorted(set(empty), key=empty.index)
        why = "move(s) no inertia: their subtrees carry no mass or rotational inertia about their axes"
    else:
        weights = np.abs(vec[:, 0])
        culprits = sorted(
            {names[k] for k in range(model.nv) if weights[k] >= 0.1 * weights.max()},
            key=names.index,
        )
        why = "move(s) together along the (near-)null direction of M (e.g. coincident axes with no inertia between)"
    cond = np.inf if lam_min <= 0 else lam_max / lam_min
    raise PhysicalModelError(
        source,
        f"the mass matrix at the neutral configuration is singular or ill-conditioned (smallest eigenvalue "
        f"{lam_min:.3g}, largest {lam_max:.3g}, condition number {cond:.3g} > {CONDITION_LIMIT:.0e}): "
        f"joint(s) {', '.join(map(repr, culprits))} {why}, so forward dynamics is undefined",
        f"lock them: lock={culprits!r} (CLI: --lock {' '.join(culprits)}), or give their links inertia or "
        "rotor armature",
    )


def _check_outlier_body(model: Any, source: str, lam_min: float, lam_max: float) -> None:
    """Name a body whose mass or rotational inertia is out of scale with the others (a 1e300 kg link).

    Such a body makes M ill-conditioned too, but the joints that look empty against it are not the cause:
    without this check the message blamed a light joint below the heavy link.
    """
    bodies = [
        (jid, float(model.inertias[jid].mass), float(np.trace(np.array(model.inertias[jid].inertia))))
        for jid in range(1, model.njoints)
    ]
    for k, what, unit in ((1, "mass", "kg"), (2, "rotational inertia (trace)", "kg m^2")):
        values = np.array([b[k] for b in bodies])
        positive = values[values > 0]
        if positive.size < 2:
            continue
        median = float(np.median(positive))
        jid, top = max(((b[0], b[k]) for b in bodies), key=lambda x: x[1])
        if top > OUTLIER_RATIO * median:
            links = [str(f.name) for f in model.frames if int(f.parentJoint) == jid and f.type == pin.FrameType.BODY]
            raise PhysicalModelError(
                source,
                f"the mass matrix at the neutral configuration is ill-conditioned (eigenvalues {lam_min:.3g} to "
                f"{lam_max:.3g}) because the body moved by joint {model.names[jid]!r} (links {links}) has {what} "
                f"{top:.3g} {unit}, {top / median:.3g} times the median body's {median:.3g} {unit}",
                "correct those links' <inertial> values (a unit error?) or lock the joint",
            )


def check_lock_values(source: str, values: Mapping[str, float]) -> None:
    """Lock positions must be finite [rad or m]."""
    bad = {k: v for k, v in values.items() if not np.isfinite(v)}
    if bad:
        raise PhysicalModelError(source, f"lock values {bad} are not finite", "lock at finite positions [rad or m]")
