"""Differential inverse kinematics with pink: a tool path becomes a joint reference.

:func:`solve_path` runs pink's differential IK (a QP per sample, solved by DAQP) on the *nominal*
model, the controller's knowledge of the robot: a frame task on the tool (position, and orientation
when the arm has 6 or more joints) plus a small posture task that pulls towards the start
configuration (it fixes a redundant arm's null space and keeps the QP strictly convex), under the
URDF's joint position limits (pink's ``ConfigurationLimit``) and velocity limits (``VelocityLimit``).
It steps at the IK period ``h`` (the control period or finer): at sample k the target is the path at
``t_k``, the QP is solved from the sample k-1 solution, and up to ``max_iterations`` Newton
refinements follow while the residual exceeds a tenth of the tolerance. The joint samples (continuous
joints unwrapped) are splined by :class:`~fnftsm.task.reference.TaskReference` into q, v, a.

A path that leaves the workspace or needs more than the joint limits is refused before any run,
by :class:`~fnftsm.errors.UnreachablePathError`, at the first sample whose residual exceeds the
tolerance: it names the time, the target and the distance missed, and what stopped the IK.

Results are cached in this process (:data:`CACHE`, at most :data:`CACHE_ENTRIES` references and
:data:`CACHE_BYTES` bytes, least recently used first out), keyed by the robot's kinematics and limits,
the frame, the path, the duration and the options: a study or a tuning run that repeats one path
computes it once per worker process.
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm.dynamics import RobotModel
from fnftsm.errors import MissingDependencyError, ParameterError, UnreachablePathError
from fnftsm.task.paths import PLANES, Path, ToolPose, rotation_to_quaternion
from fnftsm.task.reference import TaskReference

__all__ = [
    "CACHE",
    "CACHE_BYTES",
    "CACHE_ENTRIES",
    "MAX_SAMPLES",
    "IKOptions",
    "clear_cache",
    "solve_path",
    "task_home",
]

FloatArray = NDArray[np.float64]

#: Most IK samples one path may have (duration / h + 1): about 200 s at 1 kHz.
MAX_SAMPLES = 200_001
#: Most references the in-process cache keeps.
CACHE_ENTRIES = 8
#: Most bytes (joint samples and spline coefficients) the in-process cache keeps.
CACHE_BYTES = 256e6
#: The in-process IK cache: key -> TaskReference (see the module docstring).
CACHE: OrderedDict[str, TaskReference] = OrderedDict()
_CACHE_LOCK = threading.Lock()


@dataclass(frozen=True)
class IKOptions:
    """Settings of the task-space IK.

    Args:
        dt: IK period [s] (None: 1e-3 s, or the control period when :func:`solve_path` is given one).
        position_tolerance_mm: largest accepted distance between the IK's tool and the target [mm].
        orientation_tolerance_deg: largest accepted orientation error [deg] (when orientation is tracked).
        orientation: ``"auto"`` (tracked on arms with 6 or more joints), ``"on"`` or ``"off"`` (position only).
        posture_cost: weight of the posture task against the frame task [cost/rad] (small: a regulariser).
        max_iterations: QP solves per sample at most (1 step plus refinements).
        solver: the QP solver pink passes to qpsolvers.
    """

    dt: float | None = None
    position_tolerance_mm: float = 0.1
    orientation_tolerance_deg: float = 0.1
    orientation: str = "auto"
    posture_cost: float = 1e-3
    max_iterations: int = 4
    solver: str = "daqp"

    def __post_init__(self) -> None:
        for name in ("position_tolerance_mm", "orientation_tolerance_deg", "posture_cost"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ParameterError(f"IK option {name} = {value!r} must be a positive finite number")
        if self.dt is not None and not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            raise ParameterError(f"IK option dt = {self.dt!r} s must be a positive finite number, or None")
        if self.orientation not in {"auto", "on", "off"}:
            raise ParameterError(f"IK option orientation = {self.orientation!r} must be 'auto', 'on' or 'off'")
        if not (isinstance(self.max_iterations, int) and 1 <= self.max_iterations <= 100):
            raise ParameterError(f"IK option max_iterations = {self.max_iterations!r} must be an integer in [1, 100]")

    def tracks_orientation(self, nv: int) -> bool:
        """Whether the orientation is tracked on an arm of ``nv`` joints."""
        return self.orientation == "on" or (self.orientation == "auto" and nv >= 6)


def _pink() -> Any:
    try:
        import pink
        import pink.limits
        import pink.tasks
    except ImportError:
        raise MissingDependencyError("pin-pink", "task", "task-space paths (fnftsm.task)") from None
    return pink


def _bounded(robot: RobotModel) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Coordinate limits (nv,) and which joints have them (continuous and unlimited joints do not)."""
    model = robot.model
    lo, hi = np.full(robot.nv, -np.inf), np.full(robot.nv, np.inf)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != joint.nv:  # continuous: (cos, sin)
            continue
        a, b = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if np.isfinite(a) and np.isfinite(b) and b > a + 1e-10 and abs(a) < 1e10 and abs(b) < 1e10:
            lo[joint.idx_v], hi[joint.idx_v] = a, b
    return lo, hi, np.isfinite(lo)


def _manipulability(
    robot: RobotModel, frame: str, q: FloatArray, rows: slice, reach: float
) -> tuple[float, float, float]:
    jac = robot.frame_jacobian(q, frame)[rows]
    jac[:3] /= reach  # linear rows [m/rad] over a length [m]: comparable with the angular rows [rad/rad]
    s = np.linalg.svd(jac, compute_uv=False)
    s = s[: min(robot.nv, s.size)]
    return float(np.sum(np.log(s + 1e-9))), float(s.min()), float(s.max())


_PREFERRED_CONFIGURATIONS = ("default", "ready", "arm_up", "home")


def _reference_coordinates(robot: RobotModel) -> FloatArray:
    """The model's preferred named configuration (SRDF) in joint coordinates, or zeros."""
    named = {str(e.key()): np.asarray(e.data(), dtype=np.float64) for e in robot.model.referenceConfigurations}
    named = {k: v for k, v in named.items() if v.shape == (robot.nq,) and np.all(np.isfinite(v))}
    for name in (*_PREFERRED_CONFIGURATIONS, *sorted(named)):
        if name in named:
            return robot.coordinates(named[name])
    return np.zeros(robot.nv)


def task_home(robot: RobotModel, frame: str, orientation: bool | None = None, iterations: int = 80) -> FloatArray:
    """A well-conditioned start configuration for task-space paths, in joint coordinates (nv,).

    The start is the URDF/SRDF reference configuration when the model has one (the first of ``default``,
    ``ready``, ``arm_up``, ``home``, then any), else the zero posture. The zero posture of many arms is
    singular (a stretched UR5, the paper's arm along x) or outside the limits (the Panda's elbow).
    Starting from the start, clipped into the limits with a 5 % margin, gradient
    ascent on the manipulability ``sum log σ_i`` of the task rows of the frame Jacobian moves the arm
    until its smallest singular value is a tenth of its largest (linear rows over the start's reach), or
    ``iterations`` steps of 0.05 rad.
    Deterministic: the same robot gives the same home.
    """
    orient = IKOptions().tracks_orientation(robot.nv) if orientation is None else bool(orientation)
    rows = slice(0, 6 if orient else 3)  # the frame task's rows of the Jacobian
    lo, hi, bounded = _bounded(robot)
    margin = np.where(bounded, 0.05 * (hi - lo), 0.0)
    lo_m, hi_m = np.where(bounded, lo + margin, -np.inf), np.where(bounded, hi - margin, np.inf)
    x = np.clip(_reference_coordinates(robot), lo_m, hi_m)
    reach = max(float(np.linalg.norm(robot.frame_placements(robot.configuration(x)[None, :], frame)[0][0])), 0.1)
    eps = 1e-4
    for _ in range(iterations):
        score, smin, smax = _manipulability(robot, frame, robot.configuration(x), rows, reach)
        if smin >= 0.1 * smax:
            break
        grad = np.empty(robot.nv)
        for j in range(robot.nv):
            dx = np.zeros(robot.nv)
            dx[j] = eps
            q_j = robot.configuration(np.clip(x + dx, lo_m, hi_m))
            grad[j] = (_manipulability(robot, frame, q_j, rows, reach)[0] - score) / eps
        norm = float(np.linalg.norm(grad))
        if not np.isfinite(norm) or norm < 1e-12:
            break
        x = np.clip(x + 0.05 * grad / norm, lo_m, hi_m)
    return x


def _home_pose(robot: RobotModel, frame: str, q: FloatArray) -> ToolPose:
    pos, rot = robot.frame_placements(q[None, :], frame)
    jac = robot.frame_jacobian(q, frame)[:3]
    u_svd, s, _ = np.linalg.svd(jac)
    if float(np.linalg.svd(jac[:2], compute_uv=False).min()) > 1e-3 * max(float(s.max()), 1e-12):
        u, w = np.array(PLANES["xy"][0]), np.array(PLANES["xy"][1])
    else:  # a planar arm: the plane of its two largest motion directions, named when it is a world plane
        normal = np.cross(u_svd[:, 0], u_svd[:, 1])
        u, w = u_svd[:, 0], np.cross(normal, u_svd[:, 0])
        for a, b in PLANES.values():
            n = np.cross(a, b)
            if abs(abs(float(np.dot(n, normal))) - 1.0) < 1e-6:
                u, w = np.array(a), np.array(b)
    return ToolPose(pos[0], rot[0], (u, w))


def _angle(r_target: FloatArray, r: FloatArray) -> float:
    """Rotation angle between two rotation matrices [rad] (atan2 form: accurate near 0 and π)."""
    m = r_target.T @ r
    s = 0.5 * math.sqrt((m[2, 1] - m[1, 2]) ** 2 + (m[0, 2] - m[2, 0]) ** 2 + (m[1, 0] - m[0, 1]) ** 2)
    return math.atan2(s, 0.5 * (m[0, 0] + m[1, 1] + m[2, 2] - 1.0))


def _fingerprint(robot: RobotModel, frame: str) -> str:
    model = robot.model
    parts: list[Any] = [robot.name, frame, [model.joints[j].shortname() for j in range(1, model.njoints)]]
    parts += [np.asarray(model.jointPlacements[j].homogeneous).round(12).tolist() for j in range(model.njoints)]
    parts += [np.asarray(model.frames[robot.frame_id(frame)].placement.homogeneous).round(12).tolist()]
    parts += [np.asarray(x).tolist() for x in (model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit)]
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()


def _nbytes(ref: TaskReference) -> int:
    return int(ref.samples.nbytes + ref._coef.nbytes + ref.residual_position.nbytes * 2)


def clear_cache() -> None:
    """Empty the in-process IK cache."""
    with _CACHE_LOCK:
        CACHE.clear()


def _cache_put(key: str, ref: TaskReference) -> None:
    with _CACHE_LOCK:
        CACHE[key] = ref
        CACHE.move_to_end(key)
        while len(CACHE) > CACHE_ENTRIES or (len(CACHE) > 1 and sum(_nbytes(r) for r in CACHE.values()) > CACHE_BYTES):
            CACHE.popitem(last=False)


def _diagnose(robot: RobotModel, x: FloatArray, x_prev: FloatArray, h: float) -> str:
    lo, hi, bounded = _bounded(robot)
    names = robot.joint_names
    tol = 1e-3 * np.where(bounded, hi - lo, 1.0)
    for j in np.flatnonzero(bounded & (x <= lo + tol)):
        return f"joint {names[j]!r} is at its lower position limit {lo[j]:.4g}"
    for j in np.flatnonzero(bounded & (x >= hi - tol)):
        return f"joint {names[j]!r} is at its upper position limit {hi[j]:.4g}"
    vmax = robot.velocity_limit
    speed = np.abs(x - x_prev) / h
    for j in np.flatnonzero(np.isfinite(vmax) & (vmax > 0) & (speed >= 0.98 * vmax)):
        return f"joint {names[j]!r} is at its velocity limit {vmax[j]:.4g} (URDF)"
    return "the target is beyond the arm's reach, or at a singularity"


def solve_path(
    robot: RobotModel,
    path: Path,
    *,
    duration: float,
    frame: str | None = None,
    options: IKOptions | None = None,
    home: ArrayLike | None = None,
    control_dt: float | None = None,
    use_cache: bool = True,
) -> TaskReference:
    """The joint reference that makes ``frame`` follow ``path`` on ``robot`` (the nominal model).

    Args:
        robot: the nominal robot (the controller's model).
        path: the tool path (relative paths are anchored at the tool's pose at ``home``).
        duration: the run's length [s]; the IK covers ``[0, duration]``.
        frame: the tool frame (default: the robot's last frame).
        options: IK settings (default :class:`IKOptions`).
        home: start configuration in joint coordinates (nv,), or None for :func:`task_home`.
        control_dt: the control period [s]; the IK period defaults to it (else 1e-3 s).
        use_cache: look the result up in, and store it into, :data:`CACHE`.

    Returns:
        The joint reference, with the anchored path and the IK residual.

    Raises:
        ParameterError: an unknown frame (the robot's frames are listed), a bad duration or home, or
            more than :data:`MAX_SAMPLES` IK samples.
        UnreachablePathError: the path leaves the workspace or needs more than the joint limits.
    """
    opts = options or IKOptions()
    frame = robot.end_effector_frame() if frame is None else str(frame)
    robot.frame_id(frame)  # an unknown frame lists the frames
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s must be a positive finite number")
    h = float(opts.dt if opts.dt is not None else (control_dt if control_dt is not None else 1e-3))
    n = math.ceil(duration / h - 1e-9) + 1
    n = max(n, 6)
    if n > MAX_SAMPLES:
        raise ParameterError(
            f"the IK would need {n} samples (duration {duration:g} s / IK period {h:g} s), over the bound of "
            f"{MAX_SAMPLES}; pass a coarser IK period (IKOptions(dt=...), --ik-dt) or a shorter run"
        )
    orient = opts.tracks_orientation(robot.nv)
    if home is None:
        x_home = task_home(robot, frame, orient)
    else:
        x_home = np.asarray(home, dtype=np.float64).reshape(-1)
        if x_home.shape != (robot.nv,) or not np.all(np.isfinite(x_home)):
            raise ParameterError(f"home = {home!r} must be {robot.nv} finite joint coordinates [rad or m]")
    key = hashlib.sha256(
        json.dumps(
            [_fingerprint(robot, frame), path.to_dict(), float(duration), h, asdict(opts), x_home.round(12).tolist()]
        ).encode()
    ).hexdigest()
    if use_cache:
        with _CACHE_LOCK:
            hit = CACHE.get(key)
            if hit is not None:
                CACHE.move_to_end(key)
                return hit
    ref = _solve(robot, path, frame, h, n, opts, orient, x_home)
    if use_cache:
        _cache_put(key, ref)
    return ref


def _solve(
    robot: RobotModel, path: Path, frame: str, h: float, n: int, opts: IKOptions, orient: bool, x_home: FloatArray
) -> TaskReference:
    pink = _pink()
    import pinocchio as pin  # pink's targets are pin.SE3; every dynamics call stays in fnftsm.dynamics

    start = time.perf_counter()
    q_home = robot.configuration(x_home)
    absolute = path.anchored(_home_pose(robot, frame, q_home))
    ts = h * np.arange(n)
    targets_p = absolute.positions(ts)
    targets_r = absolute.rotations(ts)
    model = robot.model
    configuration = pink.Configuration(model, model.createData(), q_home, copy_data=False)
    frame_task = pink.tasks.FrameTask(frame, position_cost=1.0, orientation_cost=1.0 if orient else 0.0)
    posture = pink.tasks.PostureTask(cost=opts.posture_cost)
    posture.set_target(q_home)
    tasks = [frame_task, posture]
    limits = [pink.limits.ConfigurationLimit(model), pink.limits.VelocityLimit(model)]
    tol_p = opts.position_tolerance_mm * 1e-3
    tol_o = math.radians(opts.orientation_tolerance_deg) if orient else math.inf
    coords = np.empty((n, robot.nv))
    res_p, res_o = np.zeros(n), np.zeros(n)
    q_prev = q_home
    x_prev = x_home.copy()

    def errors(k: int) -> tuple[float, float]:
        placement = configuration.get_transform_frame_to_world(frame)
        pe = float(np.linalg.norm(np.asarray(placement.translation) - targets_p[k]))
        oe = _angle(targets_r[k], np.asarray(placement.rotation)) if orient else 0.0
        return pe, oe

    def step(k: int, dt: float, iterations: int) -> tuple[float, float]:
        frame_task.set_target(pin.SE3(targets_r[k], targets_p[k]))
        pe, oe = errors(k) if k == 0 else (math.inf, math.inf)  # a moving target: always one step
        for _ in range(iterations):
            if pe <= 0.1 * tol_p and oe <= 0.1 * tol_o:
                break
            v = pink.solve_ik(configuration, tasks, dt, solver=opts.solver, limits=limits, safety_break=False)
            configuration.integrate_inplace(v, dt)
            pe, oe = errors(k)
        return pe, oe

    # Sample 0: converge from the home configuration (a large step: this is a static IK problem).
    for k in range(n):
        if k == 0:
            pe, oe = step(0, 0.1, 300)
        else:
            pe, oe = step(k, h, opts.max_iterations)
        q = np.array(configuration.q, dtype=np.float64)
        x = robot.coordinates(q) if k == 0 else x_prev + robot.difference(q_prev, q)
        if pe > tol_p or oe > tol_o:
            raise UnreachablePathError(
                ts[k],
                targets_p[k],
                pe * 1e3,
                math.degrees(oe),
                _diagnose(robot, x, x_prev, h if k else 0.1),
                "Move the path within reach (a centre nearer the base, a smaller radius), slow it down "
                f"(a longer period), or relax the IK tolerance ({opts.position_tolerance_mm:g} mm, "
                f"{opts.orientation_tolerance_deg:g} deg)",
                rotation_to_quaternion(targets_r[k]) if orient else None,
            )
        coords[k], res_p[k], res_o[k] = x, pe, oe
        q_prev, x_prev = q, x
    return TaskReference(
        0.0,
        h,
        coords,
        frame=frame,
        path=absolute,
        residual_position=res_p,
        residual_orientation=res_o,
        orientation_tracked=orient,
        home=x_home,
        robot=robot.name,
        seconds=time.perf_counter() - start,
    )
