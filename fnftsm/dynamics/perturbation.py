"""Nominal versus true: declared, reproducible perturbations of a robot model.

A controller holds the nominal :class:`~fnftsm.dynamics.robot.RobotModel`; the simulated
plant holds a perturbed copy made by :func:`perturb`. Every perturbation is recorded in the
copy's ``perturbation`` list (and in its ``spec``), so a saved result can rebuild its plant.

Inertial parameters live per joint body in Pinocchio (links joined by fixed joints are
merged into the body of their moving joint), so a link name resolves to the joint that
carries it and a scale applies to that whole body.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fnftsm._validation import as_vector, is_number, per_joint
from fnftsm.dynamics.robot import RobotModel
from fnftsm.errors import ParameterError


@dataclass(frozen=True)
class Payload:
    """A point mass rigidly attached to a frame.

    Args:
        frame: name of the frame (link or tool frame) it is attached to.
        mass: payload mass [kg], > 0.
        offset: position of the mass in that frame [m], shape (3,).
    """

    frame: str
    mass: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        try:
            mass = float(self.mass)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"Payload.mass = {self.mass!r} must be a number [kg]") from exc
        if not np.isfinite(mass) or mass <= 0:
            raise ParameterError(f"Payload.mass = {self.mass!r} [kg] must be a positive finite number")
        as_vector("Payload.offset", self.offset, 3)


@dataclass(frozen=True)
class RandomPerturbation:
    """Seeded uniform perturbation of every body within relative and absolute bounds.

    Each body's mass is multiplied by a factor in [1 - mass, 1 + mass] (its rotational
    inertia with it), its rotational inertia about the c.o.m. additionally by a factor in
    [1 - inertia, 1 + inertia], and its c.o.m. moved by up to ``com`` [m] along each axis.

    Args:
        mass: relative mass bound, in [0, 1).
        inertia: relative rotational-inertia bound, in [0, 1).
        com: c.o.m. shift bound per axis [m], >= 0.
        seed: seed of ``numpy.random.default_rng``.
    """

    mass: float = 0.0
    inertia: float = 0.0
    com: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for fname in ("mass", "inertia"):
            bound = getattr(self, fname)
            if not is_number(bound):
                raise ParameterError(f"RandomPerturbation.{fname} = {bound!r} must be a number in [0, 1)")
            if not 0.0 <= float(bound) < 1.0:  # NaN fails this comparison too
                raise ParameterError(
                    f"RandomPerturbation.{fname} = {bound!r} must satisfy 0 <= bound < 1 (a relative bound; "
                    "1 would allow a zero mass or inertia)"
                )
        com = self.com
        if not (is_number(com) and np.isfinite(com) and com >= 0):
            raise ParameterError(f"RandomPerturbation.com = {com!r} [m] must be a finite number >= 0")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"RandomPerturbation.seed = {seed!r} must be an integer >= 0 (numpy's seed rule)")


def _body_factor(robot: RobotModel, value: float | Mapping[str, float]) -> dict[int, float]:
    """Map a scalar (all bodies) or a {link/joint: value} mapping to {joint id: value}."""
    if isinstance(value, Mapping):
        return {robot.link_joint(k): float(v) for k, v in value.items()}
    return dict.fromkeys(range(1, robot.model.njoints), float(value))


def _check_factor(name: str, factors: Mapping[int, float]) -> None:
    for jid, f in factors.items():
        if not np.isfinite(f) or f <= 0:
            raise ParameterError(f"{name} = {f!r} for joint body {jid} must be a positive finite factor")


def perturb(
    robot: RobotModel,
    *,
    mass_scale: float | Mapping[str, float] = 1.0,
    inertia_scale: float | Mapping[str, float] = 1.0,
    com_shift: Mapping[str, ArrayLike] | None = None,
    payload: Payload | Sequence[Payload] | None = None,
    viscous: float | ArrayLike = 0.0,
    coulomb: float | ArrayLike = 0.0,
    armature: float | ArrayLike = 0.0,
    random: RandomPerturbation | None = None,
    coulomb_velocity: float | None = None,
) -> RobotModel:
    """Return a perturbed copy of ``robot`` (the "true" plant of a nominal model).

    Applied in this order: ``mass_scale``, ``inertia_scale``, ``com_shift``, ``random``,
    ``payload``, then friction and armature (added to what the model already has).

    Args:
        robot: the nominal model (left unchanged).
        mass_scale: factor on mass and rotational inertia (a density scale): a scalar for
            every body or a mapping link/joint name -> factor.
        inertia_scale: factor on the rotational inertia about the c.o.m. only.
        com_shift: mapping link/joint name -> c.o.m. displacement in the body frame [m].
        payload: one or several :class:`Payload`.
        viscous: added viscous friction per joint [N m s/rad], >= 0.
        coulomb: added Coulomb friction per joint [N m], >= 0.
        armature: added rotor armature per joint [kg m^2], >= 0.
        random: a seeded :class:`RandomPerturbation`.
        coulomb_velocity: smoothing velocity of the Coulomb model [rad/s] (default: keep).

    Returns:
        A new :class:`RobotModel` whose ``perturbation`` lists what was applied.
    """
    record: dict[str, Any] = {}
    model = pin.Model(robot.model)
    nv = robot.nv

    ms = _body_factor(robot, mass_scale)
    _check_factor("mass_scale", ms)
    ins = _body_factor(robot, inertia_scale)
    _check_factor("inertia_scale", ins)
    for jid in range(1, model.njoints):
        inertia = model.inertias[jid]
        k_m, k_i = ms.get(jid, 1.0), ins.get(jid, 1.0)
        if k_m != 1.0 or k_i != 1.0:
            model.inertias[jid] = pin.Inertia(inertia.mass * k_m, inertia.lever.copy(), inertia.inertia * (k_m * k_i))
    if mass_scale != 1.0:
        record["mass_scale"] = mass_scale if not isinstance(mass_scale, Mapping) else dict(mass_scale)
    if inertia_scale != 1.0:
        record["inertia_scale"] = inertia_scale if not isinstance(inertia_scale, Mapping) else dict(inertia_scale)

    if com_shift:
        shifts = {k: as_vector(f"com_shift[{k!r}]", v, 3) for k, v in com_shift.items()}
        for k, d in shifts.items():
            jid = robot.link_joint(k)
            inertia = model.inertias[jid]
            model.inertias[jid] = pin.Inertia(inertia.mass, inertia.lever + d, inertia.inertia.copy())
        record["com_shift"] = {k: v.tolist() for k, v in shifts.items()}

    if random is not None:
        if not isinstance(random, RandomPerturbation):
            raise ParameterError(f"random={random!r} must be a fnftsm.dynamics.RandomPerturbation")
        rng = np.random.default_rng(random.seed)
        drawn = []
        for jid in range(1, model.njoints):
            k_m = rng.uniform(1 - random.mass, 1 + random.mass)
            k_i = rng.uniform(1 - random.inertia, 1 + random.inertia)
            d = rng.uniform(-random.com, random.com, size=3)
            inertia = model.inertias[jid]
            model.inertias[jid] = pin.Inertia(inertia.mass * k_m, inertia.lever + d, inertia.inertia * (k_m * k_i))
            drawn.append(
                {
                    "joint": str(model.names[jid]),
                    "mass_factor": k_m,
                    "inertia_factor": k_i,
                    "com_shift_m": d.tolist(),
                }
            )
        record["random"] = asdict(random)
        record["random_drawn"] = drawn

    payloads: list[Payload] = []
    if payload is not None:
        payloads = [payload] if isinstance(payload, Payload) else list(payload)
    for p in payloads:
        if not isinstance(p, Payload):
            raise ParameterError(f"payload entries must be fnftsm.Payload, got {p!r}")
        fid = robot.frame_id(p.frame)
        frame = model.frames[fid]
        point = pin.Inertia(float(p.mass), as_vector("Payload.offset", p.offset, 3), np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(point)
    if payloads:
        record["payload"] = [asdict(p) | {"offset": list(p.offset)} for p in payloads]

    visc = per_joint("viscous", viscous, nv, nonnegative=True)
    coul = per_joint("coulomb", coulomb, nv, nonnegative=True)
    arm = per_joint("armature", armature, nv, nonnegative=True)
    model.damping = model.damping + visc
    model.armature = model.armature + arm
    for key, arr in (("viscous", visc), ("coulomb", coul), ("armature", arm)):
        if np.any(arr != 0):
            record[key] = arr.tolist()
    if coulomb_velocity is not None:
        if not np.isfinite(coulomb_velocity) or coulomb_velocity <= 0:
            raise ParameterError(f"coulomb_velocity = {coulomb_velocity!r} [rad/s] must be > 0")
        record["coulomb_velocity"] = float(coulomb_velocity)

    history = [*robot.perturbation, record]
    velocity = robot.coulomb_velocity if coulomb_velocity is None else float(coulomb_velocity)
    return robot._derived(model, robot.coulomb + coul, velocity, history, robot.spec | {"perturbation": history})


def perturb_from_record(robot: RobotModel, history: Sequence[Mapping[str, Any]]) -> RobotModel:
    """Re-apply a ``perturbation`` history (as stored in results) to a nominal model."""
    out = robot
    for rec in history:
        kwargs: dict[str, Any] = {k: v for k, v in rec.items() if k not in {"random_drawn"}}
        if "random" in kwargs:
            kwargs["random"] = RandomPerturbation(**kwargs["random"])
        if "payload" in kwargs:
            kwargs["payload"] = [Payload(p["frame"], p["mass"], tuple(p["offset"])) for p in kwargs["payload"]]
        out = perturb(out, **kwargs)
    return out
