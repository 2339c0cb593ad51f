"""The robot model: Pinocchio's rigid-body dynamics behind a small, checked interface.

This subpackage (``fnftsm.dynamics``) is the only part of fnftsm that calls Pinocchio's
dynamics. Everything above it sees M(q), C(q, v), g(q), ABA and RNEA through
:class:`RobotModel`.

Conventions: ``q`` is a Pinocchio configuration (shape (nq,)), ``v`` a velocity and
``tau`` an effort (shape (nv,)). Continuous (unbounded revolute) joints have two
configuration entries (cos, sin) and one velocity entry, so nq != nv; use
:meth:`RobotModel.difference` and :meth:`RobotModel.integrate` for errors and steps, and
:meth:`RobotModel.configuration` to turn joint coordinates (one number per dof) into q.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import as_vector
from fnftsm.dynamics.friction import friction_torque
from fnftsm.dynamics.validity import check_model_physics
from fnftsm.errors import ModelTooLargeError, ParameterError, UnsupportedModelError

FloatArray = NDArray[np.float64]

#: Pinocchio joint types fnftsm supports, by ``JointModel.shortname()``.
SUPPORTED_JOINTS: dict[str, str] = {
    "JointModelRX": "revolute",
    "JointModelRY": "revolute",
    "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelPX": "prismatic",
    "JointModelPY": "prismatic",
    "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
    "JointModelRUBX": "continuous",
    "JointModelRUBY": "continuous",
    "JointModelRUBZ": "continuous",
    "JointModelRevoluteUnboundedUnaligned": "continuous",
}

#: SRDF reference postures :meth:`RobotModel.reference_posture` takes, in this order (example-robot-data's
#: names: panda "default", talos_arm "half_sitting", baxter "neutral", kinova and z1 "arm_up", ...); a model
#: with other names takes its first.
POSTURE_NAMES = ("default", "home", "neutral", "half_sitting", "standing", "arm_up", "hanging", "hold-up")

#: Position limits at or beyond this magnitude [rad or m] count as undeclared (URDFs write huge numbers).
UNBOUNDED = 1e3

_FLOATING = {
    "JointModelFreeFlyer",
    "JointModelPlanar",
    "JointModelSpherical",
    "JointModelSphericalZYX",
    "JointModelTranslation",
}


def check_model_structure(model: Any, source: str) -> None:
    """Raise :class:`UnsupportedModelError` unless ``model`` is a fixed-base arm fnftsm supports."""
    if model.nv == 0:
        raise UnsupportedModelError(
            f"{source}: the model has no actuated joint (nv = 0); fnftsm controls joint efforts, "
            "so the URDF needs at least one revolute, prismatic or continuous joint"
        )
    for jid in range(1, model.njoints):
        kind = model.joints[jid].shortname()
        name = model.names[jid]
        if kind in _FLOATING and model.parents[jid] == 0:
            raise UnsupportedModelError(
                f"{source}: joint {name!r} is a floating base ({kind}); fnftsm controls fixed-base arms. "
                "Load the URDF without a root joint (fnftsm.load_robot does so for URDF files), or pick a "
                "fixed-base robot such as 'ur5', 'panda' or 'kinova'"
            )
        if kind not in SUPPORTED_JOINTS:
            raise UnsupportedModelError(
                f"{source}: joint {name!r} has type {kind}, which fnftsm does not support; supported are "
                "revolute, prismatic and continuous joints. Lock it with lock=[...] if it is not to be controlled"
            )


class RobotModel:
    """A fixed-base manipulator: Pinocchio model, its own data, limits and joint friction.

    Build instances with :func:`fnftsm.load_robot`; derive perturbed plants with
    :func:`fnftsm.perturb`. Each instance owns its ``pin.Data``, so a nominal model in a
    controller and a true model in a simulator never share buffers.

    Joint friction (viscous ``damping`` [N m s/rad] and Coulomb ``coulomb`` [N m], both read
    from the URDF's ``<dynamics damping friction>`` and changeable by :func:`fnftsm.perturb`) acts in
    :meth:`forward_dynamics` as ``tau_f = damping * v + coulomb * tanh(v / coulomb_velocity)``,
    a smooth Coulomb model (``coulomb_velocity`` [rad/s] sets its width). Rotor armature
    [kg m^2] is Pinocchio's ``model.armature`` and enters M, RNEA and ABA.

    Args:
        model: the Pinocchio model (copied).
        name: a short name for messages and metadata.
        source: where the model came from (built-in name, example-robot-data name or path).
        visual_model: optional Pinocchio visual geometry model (for replays).
        collision_model: optional Pinocchio collision geometry model.
        coulomb: Coulomb friction per joint [N m].
        coulomb_velocity: smoothing velocity of the Coulomb model [rad/s].
        perturbation: a JSON-friendly record of how this model was derived from its nominal.
        spec: the loading recipe (used to rebuild the robot from saved results).
    """

    def __init__(
        self,
        model: Any,
        *,
        name: str,
        source: str,
        visual_model: Any = None,
        collision_model: Any = None,
        coulomb: ArrayLike | None = None,
        coulomb_velocity: float = 1e-2,
        perturbation: list[dict[str, Any]] | None = None,
        spec: dict[str, Any] | None = None,
    ) -> None:
        check_model_structure(model, source)
        self._model = pin.Model(model)
        try:
            self._data = self._model.createData()
        except MemoryError:
            raise ModelTooLargeError(source, int(model.nv), int(model.njoints) - 1) from None
        self.name = name
        self.source = source
        self.visual_model = visual_model
        self.collision_model = collision_model
        # Default Coulomb friction: the URDF's <dynamics friction>, which Pinocchio stores in model.friction.
        self.coulomb = (
            np.array(model.friction, dtype=float)
            if coulomb is None
            else np.array(coulomb, dtype=float).reshape(self.nv)
        )
        self.coulomb_velocity = float(coulomb_velocity)
        if not (np.isfinite(self.coulomb_velocity) and self.coulomb_velocity > 0):
            raise ParameterError(f"coulomb_velocity = {coulomb_velocity!r} [rad/s] must be a positive finite number")
        # Masses, inertias, axes, friction, gravity and M at the neutral configuration (fnftsm.dynamics.validity)
        check_model_physics(self._model, self._data, source, self.coulomb)
        self.perturbation: list[dict[str, Any]] = list(perturbation or [])
        self.spec: dict[str, Any] = dict(spec or {"robot": source})
        self._kinds = [SUPPORTED_JOINTS[self._model.joints[j].shortname()] for j in range(1, self._model.njoints)]
        self._neutral = pin.neutral(self._model)
        self._euclidean = self._model.nq == self._model.nv
        # Cached for the hot path; a RobotModel's friction is fixed at construction.
        self._damping = np.array(self._model.damping, dtype=float)
        self._has_friction = bool(np.any(self._damping != 0) or np.any(self.coulomb != 0))
        # Recent Pinocchio bindings return CRBA's matrix symmetrized; older ones only its upper triangle.
        try:
            probe = np.array(pin.crba(self._model, self._data, pin.randomConfiguration(self._model)))
            self._crba_full = bool(self.nv == 1 or np.any(np.tril(probe, -1) != 0))
        except (RuntimeError, ValueError):  # unbounded limits: symmetrize always (correct either way)
            self._crba_full = False

    # ------------------------------------------------------------------ description
    @property
    def model(self) -> Any:
        """The underlying ``pin.Model`` (owned by this object; copy before mutating)."""
        return self._model

    @property
    def data(self) -> Any:
        """This object's own ``pin.Data``."""
        return self._data

    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return int(self._model.nq)

    @property
    def nv(self) -> int:
        """Number of velocity degrees of freedom (size of v, a, tau)."""
        return int(self._model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in Pinocchio's order."""
        return [str(n) for n in list(self._model.names)[1:]]

    @property
    def joint_kinds(self) -> list[str]:
        """``"revolute"``, ``"prismatic"`` or ``"continuous"`` for each joint."""
        return list(self._kinds)

    @property
    def is_euclidean(self) -> bool:
        """True when nq == nv (no continuous joint): q - q_ref is then the error."""
        return bool(self._euclidean)

    @property
    def effort_limit(self) -> FloatArray:
        """Effort limits from the URDF [N m or N], shape (nv,)."""
        return np.array(self._model.effortLimit, dtype=float)

    @property
    def velocity_limit(self) -> FloatArray:
        """Velocity limits from the URDF [rad/s or m/s], shape (nv,)."""
        return np.array(self._model.velocityLimit, dtype=float)

    @property
    def lower_position_limit(self) -> FloatArray:
        """Lower position limits from the URDF, shape (nq,)."""
        return np.array(self._model.lowerPositionLimit, dtype=float)

    @property
    def upper_position_limit(self) -> FloatArray:
        """Upper position limits from the URDF, shape (nq,)."""
        return np.array(self._model.upperPositionLimit, dtype=float)

    def coordinate_limits(self) -> tuple[FloatArray, FloatArray]:
        """Position limits per joint coordinate [rad or m], shapes (nv,) and (nv,).

        Continuous joints, and limits at or beyond :data:`UNBOUNDED` (undeclared), are ``-inf``/``inf``.
        """
        lo, hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        lower, upper = self.lower_position_limit, self.upper_position_limit
        for jid, kind in zip(range(1, self._model.njoints), self._kinds, strict=True):
            if kind == "continuous":
                continue
            joint = self._model.joints[jid]
            a, b = float(lower[joint.idx_q]), float(upper[joint.idx_q])
            if abs(a) < UNBOUNDED and abs(b) < UNBOUNDED and a < b:
                lo[joint.idx_v], hi[joint.idx_v] = a, b
        return lo, hi

    def reference_posture(self) -> tuple[FloatArray, str]:
        """A posture to centre default references on, in joint coordinates (nv,), and where it comes from.

        The SRDF reference posture example-robot-data gives (:data:`POSTURE_NAMES`), when it lies inside
        the position limits; otherwise the middle of each joint's limits (zero for a joint without
        limits). The paper's arm and the UR arms, whose limits are symmetric, get the zero posture.
        """
        lo, hi = self.coordinate_limits()
        stored = {}
        for entry in self._model.referenceConfigurations:
            key = entry.key() if callable(entry.key) else entry.key
            stored[str(key)] = np.array(entry.data() if callable(entry.data) else entry.data, dtype=float)
        for key in (*[k for k in POSTURE_NAMES if k in stored], *sorted(set(stored) - set(POSTURE_NAMES))):
            q = stored[key]
            if q.shape != (self.nq,):
                continue
            theta = self.coordinates(q)
            if np.all((theta >= lo) & (theta <= hi)):
                return theta, f"the SRDF posture {key!r}"
        bounded = np.isfinite(lo) & np.isfinite(hi)
        mid = np.zeros(self.nv)
        mid[bounded] = 0.5 * (lo[bounded] + hi[bounded])
        return mid, "the zero posture" if not np.any(mid) else "the middle of the position limits"

    def limit_violation(self, coordinates: ArrayLike) -> dict[str, Any] | None:
        """How far joint coordinates (N, nv) leave the position limits, or None when they stay inside.

        Returns:
            ``{"joint", "fraction", "first_index", "lower", "upper", "worst", "unit", "joints"}`` of the joint
            out of its limits for the largest fraction of the samples (``worst``: the coordinate furthest
            outside, in ``unit``, ``"rad"`` or ``"m"``); ``joints``: every joint out of its limits, the
            most often out first.
        """
        return self._violation(coordinates, *self.coordinate_limits(), "")

    def velocity_violation(self, velocities: ArrayLike) -> dict[str, Any] | None:
        """:meth:`limit_violation` for joint velocities (N, nv) against the URDF's velocity limits.

        Joints whose URDF velocity limit is 0, negative or infinite (undeclared) have none.
        """
        vlim = self.velocity_limit
        hi = np.where((vlim > 0) & np.isfinite(vlim), vlim, np.inf)
        return self._violation(velocities, -hi, hi, "/s")

    def _violation(self, values: ArrayLike, lo: FloatArray, hi: FloatArray, per: str) -> dict[str, Any] | None:
        theta = np.atleast_2d(np.asarray(values, dtype=float))
        out = (theta < lo) | (theta > hi)
        if not out.any():
            return None
        share = out.mean(axis=0)
        j = int(np.argmax(share))  # the first of the joints out most often, as the stable sort below
        excess = np.maximum(lo[j] - theta[:, j], theta[:, j] - hi[j])
        joint = self._joint_of_velocity(j)
        return {
            "joint": self.joint_names[joint],
            "fraction": float(share[j]),
            "first_index": int(np.argmax(out[:, j])),
            "lower": float(lo[j]),
            "upper": float(hi[j]),
            "worst": float(theta[int(np.argmax(excess)), j]),
            "unit": ("m" if self._kinds[joint] == "prismatic" else "rad") + per,
            "joints": [
                self.joint_names[self._joint_of_velocity(int(i))]
                for i in np.argsort(-share, kind="stable")
                if share[i] > 0
            ],
        }

    def _joint_of_velocity(self, iv: int) -> int:
        for k, jid in enumerate(range(1, self._model.njoints)):
            joint = self._model.joints[jid]
            if joint.idx_v <= iv < joint.idx_v + joint.nv:
                return k
        raise IndexError(iv)  # pragma: no cover - iv < nv

    @property
    def damping(self) -> FloatArray:
        """Viscous joint friction [N m s/rad], shape (nv,)."""
        return np.array(self._model.damping, dtype=float)

    @property
    def armature(self) -> FloatArray:
        """Rotor armature added to the diagonal of M [kg m^2], shape (nv,)."""
        return np.array(self._model.armature, dtype=float)

    @property
    def gravity_vector(self) -> FloatArray:
        """Gravity acceleration in the world frame [m/s^2], shape (3,)."""
        return np.array(self._model.gravity.linear, dtype=float)

    @gravity_vector.setter
    def gravity_vector(self, g: ArrayLike) -> None:
        self._model.gravity.linear = as_vector("gravity_vector", g, 3)

    @property
    def has_friction(self) -> bool:
        """True when the model carries viscous or Coulomb joint friction."""
        return self._has_friction

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, joints={self.joint_names})"

    # ------------------------------------------------------------------ configuration space
    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        return as_vector(name, q, self.nq)

    def _v(self, v: ArrayLike, name: str = "v") -> FloatArray:
        return as_vector(name, v, self.nv)

    def neutral(self) -> FloatArray:
        """The neutral configuration (all joint coordinates zero), shape (nq,)."""
        return self._neutral.copy()

    def configuration(self, coordinates: ArrayLike) -> FloatArray:
        """Map joint coordinates (one angle or length per dof, shape (nv,)) to a configuration q."""
        theta = self._v(coordinates, "coordinates")
        if self._euclidean:
            return theta.copy()
        return np.asarray(pin.integrate(self._model, self._neutral, theta), dtype=float)

    def coordinates(self, q: ArrayLike) -> FloatArray:
        """Map a configuration q to joint coordinates (continuous joints wrapped to (-pi, pi])."""
        qq = self._q(q)
        if self._euclidean:
            return qq.copy()
        return np.asarray(pin.difference(self._model, self._neutral, qq), dtype=float)

    def difference(self, q0: ArrayLike, q1: ArrayLike) -> FloatArray:
        """Tangent vector ``q1 ⊖ q0`` (shape (nv,)); the tracking error is ``difference(q, q_ref)``."""
        a, b = self._q(q0, "q0"), self._q(q1, "q1")
        if self._euclidean:
            return b - a
        return np.asarray(pin.difference(self._model, a, b), dtype=float)

    def integrate(self, q: ArrayLike, dv: ArrayLike) -> FloatArray:
        """Configuration ``q ⊕ dv`` (shape (nq,))."""
        qq, d = self._q(q), self._v(dv, "dv")
        if self._euclidean:
            return qq + d
        return np.asarray(pin.integrate(self._model, qq, d), dtype=float)

    def interpolate(self, q0: ArrayLike, q1: ArrayLike, u: float) -> FloatArray:
        """Configuration a fraction ``u`` in [0, 1] of the way from q0 to q1 on the manifold."""
        return np.asarray(pin.interpolate(self._model, self._q(q0, "q0"), self._q(q1, "q1"), float(u)), dtype=float)

    def random_configuration(self, rng: np.random.Generator | None = None) -> FloatArray:
        """A configuration with coordinates drawn uniformly within the position limits (clipped to ±pi)."""
        rng = np.random.default_rng() if rng is None else rng
        lo = np.maximum(pin.difference(self._model, self._neutral, self._clip_limits(True)), -np.pi)
        hi = np.minimum(pin.difference(self._model, self._neutral, self._clip_limits(False)), np.pi)
        if not self._euclidean:
            for j, kind in zip(range(1, self._model.njoints), self._kinds, strict=True):
                if kind == "continuous":
                    iv = self._model.joints[j].idx_v
                    lo[iv], hi[iv] = -np.pi, np.pi
        return self.configuration(rng.uniform(lo, hi))

    def _clip_limits(self, lower: bool) -> FloatArray:
        lim = self.lower_position_limit if lower else self.upper_position_limit
        lim = np.clip(lim, -1e3, 1e3)
        if not self._euclidean:
            # continuous joints store (cos, sin) bounds; use the neutral there
            for j, kind in zip(range(1, self._model.njoints), self._kinds, strict=True):
                if kind == "continuous":
                    iq = self._model.joints[j].idx_q
                    lim[iq : iq + 2] = self._neutral[iq : iq + 2]
        return lim

    # ------------------------------------------------------------------ dynamics (checked)
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Joint-space inertia matrix M(q) (CRBA, full and symmetric, armature included), shape (nv, nv)."""
        return self.mass_matrix_unchecked(self._q(q))

    def coriolis_matrix(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Coriolis/centrifugal matrix C(q, v) in Christoffel form (dM/dt = C + C^T), shape (nv, nv)."""
        return np.array(pin.computeCoriolisMatrix(self._model, self._data, self._q(q), self._v(v)))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Generalized gravity g(q) [N m], shape (nv,)."""
        return np.array(pin.computeGeneralizedGravity(self._model, self._data, self._q(q)))

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """C(q, v) v + g(q) [N m], shape (nv,)."""
        return np.array(pin.nonLinearEffects(self._model, self._data, self._q(q), self._v(v)))

    def friction(self, v: ArrayLike) -> FloatArray:
        """Joint friction torque ``damping * v + coulomb * tanh(v / coulomb_velocity)`` [N m]."""
        return self.friction_unchecked(self._v(v))

    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> FloatArray:
        """Joint acceleration (ABA) under effort ``tau`` minus the joint friction, shape (nv,)."""
        return self.forward_dynamics_unchecked(self._q(q), self._v(v), self._v(tau, "tau"))

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """Effort (RNEA) that produces acceleration ``a``, plus the joint friction, shape (nv,)."""
        qq, vv, aa = self._q(q), self._v(v), self._v(a, "a")
        tau = np.array(pin.rnea(self._model, self._data, qq, vv, aa))
        if self.has_friction:
            tau += self.friction_unchecked(vv)
        return tau

    def frame_names(self) -> list[str]:
        """Names of all frames (links, joints, tools)."""
        return [f.name for f in self._model.frames]

    def frame_position(self, q: ArrayLike, frame: str) -> FloatArray:
        """World position of frame ``frame`` at configuration q [m], shape (3,)."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self._model, self._data, self._q(q))
        return np.array(self._data.oMf[fid].translation, dtype=float)

    def frame_placements(self, qs: ArrayLike, frame: str) -> tuple[FloatArray, FloatArray]:
        """World positions [m] (N, 3) and rotation matrices (N, 3, 3) of a frame at configurations (N, nq)."""
        fid = self.frame_id(frame)
        qq = np.asarray(qs, dtype=np.float64)
        if qq.ndim != 2 or qq.shape[1] != self.nq:
            raise ParameterError(f"qs has shape {qq.shape}; pass configurations of shape (N, nq = {self.nq})")
        pos = np.empty((qq.shape[0], 3))
        rot = np.empty((qq.shape[0], 3, 3))
        for k in range(qq.shape[0]):
            pin.framesForwardKinematics(self._model, self._data, qq[k])
            placement = self._data.oMf[fid]
            pos[k] = placement.translation
            rot[k] = placement.rotation
        return pos, rot

    def frame_jacobian(self, q: ArrayLike, frame: str) -> FloatArray:
        """Frame Jacobian in the world-aligned frame at the frame's origin (linear rows first), shape (6, nv)."""
        fid = self.frame_id(frame)
        qq = self._q(q)
        pin.computeJointJacobians(self._model, self._data, qq)
        pin.updateFramePlacements(self._model, self._data)
        return np.array(pin.getFrameJacobian(self._model, self._data, fid, pin.LOCAL_WORLD_ALIGNED))

    def frame_id(self, frame: str) -> int:
        """Pinocchio index of a frame, with a clear error listing the frames when unknown."""
        if not self._model.existFrame(frame):
            raise ParameterError(
                f"frame {frame!r} is not in robot {self.name!r}; frames are: {', '.join(self.frame_names())}"
            )
        return int(self._model.getFrameId(frame))

    def end_effector_frame(self) -> str:
        """Name of the last frame of the kinematic chain (a sensible default tool frame)."""
        return str(self._model.frames[len(self._model.frames) - 1].name)

    # ------------------------------------------------------------------ dynamics (hot path)
    # No shape or finiteness checks: for the simulator and controllers, which validate once.
    def mass_matrix_unchecked(self, q: FloatArray) -> FloatArray:
        """M(q) without input checks (hot path)."""
        M = pin.crba(self._model, self._data, q)
        if self._crba_full:
            return np.array(M)
        # Older bindings fill only the upper triangle.
        return np.triu(M) + np.triu(M, 1).T

    def coriolis_matrix_unchecked(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """C(q, v) without input checks (hot path); returns Pinocchio's buffer (copy to keep)."""
        return pin.computeCoriolisMatrix(self._model, self._data, q, v)

    def gravity_unchecked(self, q: FloatArray) -> FloatArray:
        """g(q) without input checks (hot path)."""
        return pin.computeGeneralizedGravity(self._model, self._data, q)

    def friction_unchecked(self, v: FloatArray) -> FloatArray:
        """Joint friction without input checks (hot path); v of shape (..., nv)."""
        return friction_torque(self._damping, self.coulomb, self.coulomb_velocity, v)

    def friction_parameters(self) -> tuple[FloatArray, FloatArray, float]:
        """``(damping [N m s/rad], coulomb [N m], coulomb_velocity [rad/s])`` as used by :meth:`friction` (copies)."""
        return self._damping.copy(), self.coulomb.copy(), self.coulomb_velocity

    def friction_stiffness(self, q: ArrayLike) -> float:
        """Largest eigenvalue of ``M(q)^-1 dF/dv`` at v = 0 [1/s], ``dF/dv = damping + coulomb / coulomb_velocity``.

        The rate at which joint friction alone damps the velocity: an explicit integrator step of
        length h is stable only when ``h`` times this rate is below its stability limit (about 2.8
        for RK4), so it decides whether the simulator must treat friction implicitly.
        """
        if not self._has_friction:
            return 0.0
        M = self.mass_matrix(q)
        root = np.sqrt(self._damping + self.coulomb / self.coulomb_velocity)
        # eig(M^-1 J) = eig(J^1/2 M^-1 J^1/2), symmetric
        sym = root[:, None] * np.linalg.solve(M, np.diag(root))
        return float(np.max(np.linalg.eigvalsh(0.5 * (sym + sym.T))))

    def forward_dynamics_unchecked(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        """ABA without input checks (hot path); returns Pinocchio's buffer (copy to keep)."""
        if self._has_friction:
            tau = tau - self.friction_unchecked(v)
        return pin.aba(self._model, self._data, q, v, tau)

    def integrate_unchecked(self, q: FloatArray, dv: FloatArray) -> FloatArray:
        """``q ⊕ dv`` without input checks (hot path)."""
        if self._euclidean:
            return q + dv
        return pin.integrate(self._model, q, dv)

    def configurations_unchecked(self, coordinates: FloatArray) -> FloatArray:
        """:meth:`configuration` of each row of ``coordinates`` (shape (n, nv)), shape (n, nq); no input checks."""
        if self._euclidean:
            return np.array(coordinates, dtype=float)
        model, neutral = self._model, self._neutral
        out = np.empty((coordinates.shape[0], self.nq))
        for i, theta in enumerate(coordinates):
            out[i] = pin.integrate(model, neutral, theta)
        return out

    def difference_unchecked(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """``q1 ⊖ q0`` without input checks (hot path)."""
        if self._euclidean:
            return q1 - q0
        return pin.difference(self._model, q0, q1)

    def differences_unchecked(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """:meth:`difference_unchecked` of each row pair (shapes (n, nq)), shape (n, nv); no input checks."""
        if self._euclidean:
            return q1 - q0
        out = np.empty((q0.shape[0], self.nv))
        for i in range(q0.shape[0]):
            out[i] = pin.difference(self._model, q0[i], q1[i])
        return out

    # ------------------------------------------------------------------ derived models
    def copy(self) -> RobotModel:
        """An independent copy (own ``pin.Model`` and ``pin.Data``)."""
        return self._derived(self._model, self.coulomb, self.coulomb_velocity, self.perturbation, self.spec)

    def _derived(self, model: Any, coulomb: Any, coulomb_velocity: float, perturbation: Any, spec: Any) -> RobotModel:
        """This robot (name, source, geometry) with another model, friction and record (all copied)."""
        return RobotModel(
            model,
            name=self.name,
            source=self.source,
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            coulomb=coulomb,
            coulomb_velocity=coulomb_velocity,
            perturbation=copy.deepcopy(perturbation),
            spec=copy.deepcopy(spec),
        )

    def joint_index(self, joint: str) -> int:
        """Pinocchio joint id of a moving joint, with an error listing the joints when unknown."""
        if not self._model.existJointName(joint):
            raise ParameterError(f"joint {joint!r} is not in robot {self.name!r}; joints are: {self.joint_names}")
        return int(self._model.getJointId(joint))

    def link_joint(self, link_or_joint: str) -> int:
        """Joint id that carries a link (by link/body name or by joint name)."""
        if self._model.existJointName(link_or_joint):
            return int(self._model.getJointId(link_or_joint))
        if self._model.existFrame(link_or_joint):
            return int(self._model.frames[self._model.getFrameId(link_or_joint)].parentJoint)
        raise ParameterError(
            f"{link_or_joint!r} is neither a joint nor a link of robot {self.name!r}; "
            f"joints are {self.joint_names}; links and frames are {self.frame_names()}"
        )
