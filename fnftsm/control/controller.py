"""Controllers: the common interface and the sliding-mode controller composed from parts.

Sampled data (one call per control period, as a ros2_control effort controller does)::

    ctrl.reset(t0, q0, v0, ref0)
    tau = ctrl.step(t, q, v, ref)          # ref = (q_ref [nq], v_ref [nv], a_ref [nv])
    ctrl.signals["s"], ctrl.signals["tau_hat"], ...   # the names in ctrl.signal_names

A simulator calls ``step_unchecked(t, q, v, ref, torque_limit)`` instead: no input checks, and the
limit the actuators apply in this run passed explicitly.

Continuous time (controller states integrated together with the plant)::

    x = ctrl.cont_init(t0, q0, v0, ref0)
    tau, dx = ctrl.cont_step(t, x, q, v, ref)
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._compiled import behaviour_unchanged, compile_kernels
from fnftsm._validation import as_vector, flag, per_joint, positive_scalar
from fnftsm.control._continuous import batch_ready, nominal_dynamics
from fnftsm.control.law import known_friction_terms, torque_law
from fnftsm.control.observers import DisturbanceObserver, NullObserver
from fnftsm.control.reaching import ReachingLaw
from fnftsm.control.surfaces import FractionalNFTSMSurface, SlidingSurface
from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError, StabilityError, StabilityOverrideWarning

FloatArray = NDArray[np.float64]
Ref = tuple[FloatArray, FloatArray, FloatArray]

#: A sampled loop whose per-step velocity factor reaches this value cannot be stable.
STABILITY_LIMIT = 2.0


#: Default share beta of the nominal friction fed back from the measured velocity in the sampled step
#: (:meth:`Controller.known_terms`; docs/simulation.md, "Known friction").
FRICTION_FEEDBACK = 0.8


class Controller(ABC):
    """Abstract joint-effort controller on a nominal robot model.

    Args:
        robot: the nominal model (M0, C0, G0 come from it).
        dt: control period [s], or None for a controller used only in continuous time.
        torque_limit: symmetric effort limit [N m] (scalar or per joint), or None. The
            controller saturates its own output, so that its observer sees the applied torque.
        friction_compensation: compensate the nominal joint friction (None: when the model declares it).
        friction_feedback: share beta in [0, 1] of the nominal friction fed back from the measured
            velocity in the sampled step (:meth:`known_terms`; default :data:`FRICTION_FEEDBACK`).
    """

    name = "controller"
    #: Names of the signals (each shape (nv,)) the controller exposes after every step in
    #: ``signals``; a simulator logs each of them (``tau_cmd``, ``tau_hat`` and ``s`` into the
    #: result's fields of those names, the others into ``Result.signals``).
    signal_names: tuple[str, ...] = ()

    def __init__(
        self,
        robot: RobotModel,
        dt: float | None,
        torque_limit: ArrayLike | None = None,
        *,
        friction_compensation: bool | None = None,
        friction_feedback: float = FRICTION_FEEDBACK,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise ParameterError(f"robot must be a fnftsm.RobotModel (from fnftsm.load_robot), got {type(robot)!r}")
        compile_kernels()  # the law and the parts run compiled functions on every path
        self.robot = robot
        self.nv = robot.nv
        self.dt = None if dt is None else positive_scalar("dt", dt, "[s] (the control period; None: continuous time)")
        self.torque_limit: FloatArray | None = None
        self.set_torque_limit(torque_limit)
        self.signals: dict[str, FloatArray] = {}
        self._signal_buffer: FloatArray | None = None
        # Known joint friction of the nominal model, compensated as a feedforward (on by default when declared).
        self.friction_compensation = (
            robot.has_friction
            if friction_compensation is None
            else flag("friction_compensation", friction_compensation)
        )
        self._friction_parameters = robot.friction_parameters()
        beta = float(friction_feedback)
        if not 0.0 <= beta <= 1.0:
            raise ParameterError(
                f"friction_feedback = {friction_feedback!r} must lie in [0, 1]: the share of the nominal friction "
                f"fed back from the measured velocity (0: friction at the reference velocity only; default "
                f"{FRICTION_FEEDBACK}; above 1 the sampled loop over-compensates and can diverge)"
            )
        self._friction_feedback = beta

    def set_torque_limit(self, limit: ArrayLike | None) -> None:
        """Set the actuator limit [N m] the controller saturates to (None: no limit; inf: none on that joint)."""
        lim = None if limit is None else per_joint("torque_limit", limit, self.nv, positive=True, inf_ok=True)
        self.torque_limit = lim

    def _saturate(self, tau: FloatArray) -> FloatArray:
        if self.torque_limit is None:
            return tau
        return np.clip(tau, -self.torque_limit, self.torque_limit)

    def _check_state(self, q: ArrayLike, v: ArrayLike, ref: Any) -> tuple[FloatArray, FloatArray, Ref]:
        r = self.robot
        if not isinstance(ref, tuple | list) or len(ref) != 3:
            raise ParameterError("ref must be a tuple (q_ref [nq], v_ref [nv], a_ref [nv])")
        return (
            as_vector("q", q, r.nq),
            as_vector("v", v, r.nv),
            (as_vector("q_ref", ref[0], r.nq), as_vector("v_ref", ref[1], r.nv), as_vector("a_ref", ref[2], r.nv)),
        )

    def _require_dt(self) -> float:
        if self.dt is None:
            raise ParameterError(
                f"{self.name} was built for continuous time (dt=None); give it a control period dt to use step()"
            )
        return self.dt

    # -- sampled data
    def reset(self, t0: float, q0: ArrayLike, v0: ArrayLike, ref0: Any) -> None:
        """Clear the state before a run starting at (t0, q0, v0) with reference ``ref0``."""
        q, v, ref = self._check_state(q0, v0, ref0)
        self._reset(float(t0), q, v, ref)

    def step(self, t: float, q: ArrayLike, v: ArrayLike, ref: Any) -> FloatArray:
        """One control period: read the state, return the (saturated) effort [N m], shape (nv,)."""
        self._require_dt()
        qq, vv, rr = self._check_state(q, v, ref)
        return self._step(float(t), qq, vv, rr, self.torque_limit)

    def step_unchecked(
        self, t: float, q: FloatArray, v: FloatArray, ref: Ref, torque_limit: FloatArray | None
    ) -> FloatArray:
        """One control period without input checks (simulator hot path).

        Args:
            t: time [s].
            q: configuration, float64 of shape (nq,).
            v: velocity, float64 of shape (nv,).
            ref: ``(q_ref, v_ref, a_ref)``, float64 arrays.
            torque_limit: the limit [N m] the actuators apply in this run (the controller saturates
                to it so that its observer sees the applied torque), or None.

        Returns:
            The saturated effort [N m], shape (nv,); ``signals`` holds the step's signals.
        """
        return self._step(t, q, v, ref, torque_limit)

    def signal_values(self) -> FloatArray:
        """The last step's signals packed in ``signal_names`` order, shape (len(signal_names), nv).

        The array is reused by the next call (copy to keep).
        """
        buf = self._signal_buffer
        if buf is None or buf.shape[0] != len(self.signal_names):
            buf = self._signal_buffer = np.zeros((len(self.signal_names), self.nv))
        sig = self.signals
        for i, key in enumerate(self.signal_names):
            buf[i] = sig[key]
        return buf

    @property
    def friction_feedback(self) -> float:
        """Share beta of the nominal friction fed back from the measured velocity in the sampled step.

        A factory parameter, fixed for the controller's life (a compiled step packs it at construction).
        """
        return self._friction_feedback

    def known_torque(self, G0: FloatArray, v_ref: FloatArray) -> FloatArray:
        """``G0 + F0(v_ref)``: gravity plus the nominal joint friction at the reference velocity [N m].

        The continuous-time laws use this in place of G0 (in the torque law and in the observer's
        model). The sampled step uses :meth:`known_terms`, which also feeds back the share of the
        friction that a sampled loop can (docs/simulation.md, "Known friction").
        """
        return G0 + self.robot.friction_unchecked(v_ref)

    def known_terms(
        self, M0: FloatArray, G0: FloatArray, v: FloatArray, ref: Ref, dt: float
    ) -> tuple[FloatArray, FloatArray]:
        """The nominal friction in the sampled law and observer: ``(M0 + beta dt diag(S), G0 + F_k)`` [kg m^2, N m].

        ``F_k = F0(v_ref) + beta (F0(v) - F0(v_ref))``, ``beta`` = :attr:`friction_feedback`, S the
        secant slope of F0 from ``v`` to ``v_ref + dt a_ref``
        (:func:`~fnftsm.control.law.known_friction_terms`; why: docs/simulation.md, "Known friction").
        """
        damping, coulomb, vc = self._friction_parameters
        M = np.empty_like(M0)
        known = np.empty_like(G0)
        known_friction_terms(
            M0, G0, v, ref[1], ref[2], dt, float(self.friction_feedback), damping, coulomb, vc, M, known
        )
        return M, known

    @abstractmethod
    def _reset(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> None: ...

    @abstractmethod
    def _step(self, t: float, q: FloatArray, v: FloatArray, ref: Ref, lim: FloatArray | None) -> FloatArray: ...

    # -- continuous time
    @property
    def n_states(self) -> int:
        """Size of the continuous-time controller state."""
        return 0

    def cont_init(self, t0: float, q0: ArrayLike, v0: ArrayLike, ref0: Any) -> FloatArray:
        """Initial continuous-time controller state, shape (n_states,)."""
        q, v, ref = self._check_state(q0, v0, ref0)
        x = self._cont_init(float(t0), q, v, ref)
        self._batch_reason = self.cont_batch_reason()  # once per run: parts may have been swapped
        return x

    def _cont_init(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> FloatArray:
        return np.zeros(0)

    def cont_step(
        self, t: float, x: FloatArray, q: FloatArray, v: FloatArray, ref: Ref
    ) -> tuple[FloatArray, FloatArray]:
        """Effort and state derivative ``(tau, dx/dt)`` at time t (no input checks: simulator hot path)."""
        raise ParameterError(f"{self.name} has no continuous-time form; use sampled-data simulation (mode='sampled')")

    #: Continuous time: let the simulator evaluate batches of states at once (Jacobian columns, logged
    #: samples) when :attr:`cont_batchable`; False evaluates them one by one through :meth:`cont_step`.
    cont_fast: bool = True

    def cont_batch_reason(self) -> str | None:
        """Why :meth:`cont_step_many` evaluates state by state, or None when it runs one pass of :meth:`cont_law`."""
        return f"{type(self).__name__} has no batch-capable continuous-time law"

    @property
    def cont_batchable(self) -> bool:
        """Whether :meth:`cont_step_many` evaluates a batch in one pass of :meth:`cont_law` (else state by state)."""
        return self.cont_batch_reason() is None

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
        """The continuous-time law on given M0, C0, G0: ``(tau, dx/dt, signals)``, batch axes allowed."""
        raise ParameterError(f"{self.name} has no batch-capable continuous-time law; use cont_step")

    def cont_step_many(
        self, t: float | FloatArray, x: FloatArray, q: FloatArray, v: FloatArray, ref: Ref
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`cont_step` at k states: x (k, n_states), q (k, nq), v (k, nv), ref rows (k or 1, ...).

        ``t`` is one time or one per state (k,). Returns ``tau`` (k, nv) and ``dx/dt`` (k, n_states);
        ``signals`` then holds (k, nv) arrays. When :attr:`cont_batchable`, one pass of
        :meth:`cont_law` over the batch, with Pinocchio once per distinct configuration (M0, G0) and
        (configuration, velocity) (C0): in a finite-difference Jacobian only the columns that perturb
        q or v need new calls. Otherwise (and for one state) :meth:`cont_step` per state.
        """
        # checked by cont_init once per run (the check inspects every part's class)
        reason = self.__dict__["_batch_reason"] if "_batch_reason" in self.__dict__ else self.cont_batch_reason()
        if reason is None and x.shape[0] > 1:
            return self._cont_batch(x, q, v, ref)
        k = x.shape[0]
        ts = np.broadcast_to(np.asarray(t, dtype=np.float64), (k,))
        refs = [np.broadcast_to(r, (k, np.shape(r)[-1])) for r in ref]
        tau = np.empty((k, self.nv))
        dx = np.empty((k, x.shape[1]))
        rows: list[dict[str, FloatArray]] = []
        for j in range(k):
            tau[j], dx[j] = self.cont_step(float(ts[j]), x[j], q[j], v[j], (refs[0][j], refs[1][j], refs[2][j]))
            rows.append({key: np.array(val, dtype=np.float64) for key, val in self.signals.items()})
        self.signals = {key: np.stack([r[key] for r in rows]) for key in (rows[0] if rows else {})}
        return tau, dx

    def _cont_batch(self, x: FloatArray, q: FloatArray, v: FloatArray, ref: Ref) -> tuple[FloatArray, FloatArray]:
        q_ref, v_ref, a_ref = ref
        e = self.robot.differences_unchecked(q, np.broadcast_to(q_ref, q.shape))
        de = v_ref - v
        M0, C0, G0 = nominal_dynamics(self.robot, q, v)
        tau, dx, self.signals = self.cont_law(x, e, de, a_ref, v, M0, C0, G0)
        return tau, dx

    # -- stability
    def velocity_gain(self) -> float:
        """Largest linear gain from the velocity error to the acceleration correction [1/s] (0: none)."""
        return 0.0

    def per_step_factor(self) -> float:
        """``dt * velocity_gain()``: the sampled loop diverges when it reaches 2 (docs/theory.md)."""
        return 0.0 if self.dt is None else self.dt * self.velocity_gain()

    allow_unstable: bool = False

    def check_stability(self) -> None:
        """Raise :class:`StabilityError` when the sampled loop's per-step factor reaches 2."""
        rho = self.per_step_factor()
        if self.dt is None or rho < STABILITY_LIMIT:
            return
        gain = self.velocity_gain()
        self._unstable(
            f"{self.name}: the sampled loop cannot be stable at dt = {self.dt:g} s: the per-step velocity factor "
            f"dt * gain = {self.dt:g} * {gain:.4g} = {rho:.3g} is >= {STABILITY_LIMIT:g}. Lower the velocity gains or "
            f"use dt < {STABILITY_LIMIT / gain:.3g} s; allow_unstable=True runs it anyway."
        )

    def _unstable(self, msg: str) -> None:
        if not self.allow_unstable:
            raise StabilityError(msg)
        warnings.warn(msg, StabilityOverrideWarning, stacklevel=4)

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters (for result metadata)."""

    @property
    def path(self) -> str:
        """Which implementation runs the sampled step: ``"compiled"`` (numba) or ``"composed"`` (Python parts)."""
        return "composed"

    def describe(self) -> dict[str, Any]:
        """What this controller is and how it runs: name, class, execution path and parameters."""
        return {"name": self.name, "class": type(self).__name__, "path": self.path, "params": self.params()}


class SlidingModeController(Controller):
    """Sliding-mode controller composed of a surface, a reaching law and an observer.

    ``tau = M0(q) (a_ref + u) + C0(q, v) v + G0(q) - tau_hat`` (paper eq. 28 in general form),
    where ``u`` is the surface's correction for the reaching-law output ``R(s)``. M0, C0, G0
    come from the nominal ``robot``.

    On construction with a period ``dt`` the sampled-data stability condition of
    ``docs/theory.md`` ("Why method 1 needs a band-limited operator") is checked: the loop's per-step velocity factor
    ``dt * a * g`` (g: weight of the newest sample in the D^(1-alpha) operator) must be below 2.
    Otherwise :class:`StabilityError` explains what would make it stable; ``allow_unstable=True``
    runs it anyway, with a :class:`StabilityOverrideWarning`.

    Args:
        robot: the nominal model.
        surface: a :class:`SlidingSurface`.
        reaching: a :class:`ReachingLaw`.
        observer: a :class:`DisturbanceObserver` (default: none).
        dt: control period [s] or None (continuous time only).
        torque_limit: effort limit [N m] or None.
        allow_unstable: run a configuration that fails the stability check (expert override).
        name: display name.
        fast: run the compiled step assembled from the parts' compiled forms when every part has
            one (same numbers as the composed parts); ``False`` forces the composed parts.
            ``path`` and :meth:`describe` say which runs, and why. In continuous time ``False`` also
            makes the simulator evaluate states one by one through :meth:`cont_step` instead of in
            batches (:attr:`cont_fast`).
        friction_compensation: compensate the nominal model's joint friction (viscous and Coulomb,
            from the URDF); None (default): on when the model declares friction. See
            :meth:`Controller.known_terms` (sampled) and :meth:`Controller.known_torque` (continuous).
        friction_feedback: share beta in [0, 1] of the nominal friction fed back from the measured velocity
            in the sampled step (default 0.8; :meth:`Controller.known_terms`).

    With friction compensation the known terms enter the torque law and the observer's model alike:
    sampled, ``M0 <- M0 + beta dt S`` and ``G0 <- G0 + F0(v_ref) + beta (F0(v) - F0(v_ref))``;
    continuous, ``G0 <- G0 + F0(v_ref)``.
    """

    batch_capable = True

    def __init__(
        self,
        robot: RobotModel,
        surface: SlidingSurface,
        reaching: ReachingLaw,
        observer: DisturbanceObserver | None = None,
        *,
        dt: float | None = None,
        torque_limit: ArrayLike | None = None,
        allow_unstable: bool = False,
        name: str = "smc",
        fast: bool = True,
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
        self.surface = surface
        self.reaching = reaching
        self.observer = observer if observer is not None else NullObserver(robot.nv)
        for part, what in ((surface, "surface"), (reaching, "reaching law"), (self.observer, "observer")):
            if part.nv != robot.nv:
                raise ParameterError(f"the {what} is built for {part.nv} joints; the robot has nv = {robot.nv}")
        self.name = name
        self.allow_unstable = flag("allow_unstable", allow_unstable)
        self.signal_names = ("tau_cmd", "tau_hat", "s", "u", *surface.signal_names)
        self.check_stability()
        # The compiled step, assembled from the parts' compiled forms (None: a part has none).
        self._compiled: Any = None
        self._zero = np.zeros(robot.nv)  # read-only: the "x" of the compiled step on non-euclidean robots
        fast = flag("fast", fast)
        self.path_reason = "fast=False"
        if fast and not behaviour_unchanged(self, SlidingModeController, ("_step", "_reset", "signal_values")):
            self.path_reason = f"{type(self).__name__} overrides the sampled step (_step, _reset or signal_values)"
        elif fast:
            from fnftsm.control._kernels import compiled_law_for  # imports numba

            self._compiled, self.path_reason = compiled_law_for(self)
        self.cont_fast = fast  # continuous time: batched evaluations (False: state by state, the reference)

    @property
    def path(self) -> str:
        """``"compiled"`` when the compiled step runs, else ``"composed"`` (``path_reason`` says why)."""
        return "composed" if self._compiled is None else "compiled"

    def describe(self) -> dict[str, Any]:
        """Name, class, parts, execution path and why, parameters."""
        d = super().describe()
        d["parts"] = {
            "surface": type(self.surface).__name__,
            "reaching": type(self.reaching).__name__,
            "observer": type(self.observer).__name__,
        }
        d["path_reason"] = self.path_reason
        return d

    # -- stability
    def velocity_gain(self) -> float:
        """Linear gain from the velocity error to u at the sliding manifold [1/s] (the surface's, see its docs)."""
        return self.surface.velocity_gain(self.reaching, self.dt)

    def check_stability(self) -> None:
        """Raise :class:`StabilityError` when the sampled loop cannot be stable (docs/theory.md)."""
        if self.dt is None:
            return
        rho = self.per_step_factor()
        if rho < STABILITY_LIMIT:
            return
        s = self.surface
        if not isinstance(s, FractionalNFTSMSurface):
            super().check_stability()
            return
        a = float(np.max(s.a))
        one_minus_alpha = 1.0 - s.alpha
        g = float(s.d_1ma.gain)
        w_h = (1.0 / (self.dt * a)) ** (1.0 / one_minus_alpha)
        scheme = getattr(s.d_1ma, "scheme", type(s.d_1ma).__name__)
        if scheme == "oustaloup":
            # a band-limited operator's gain does not depend on dt
            period = f"a control period dt < {STABILITY_LIMIT / (a * g):.3g} s with this band"
        else:
            # accurate schemes weigh the newest sample by g ~ dt^-(1-alpha): the factor ~ a g0 dt0^(1-alpha) dt^alpha
            dt_max = (STABILITY_LIMIT / (a * g * self.dt**one_minus_alpha)) ** (1.0 / s.alpha)
            period = f"no practical control period (dt < {dt_max:.2g} s would be needed with scheme {scheme!r})"
        msg = (
            f"{self.name}: the sampled loop cannot be stable at dt = {self.dt:g} s: the D^{one_minus_alpha:g} operator "
            f"({scheme}) weighs the newest sample by g = {g:.4g}, so the per-step velocity factor dt * a * g = "
            f"{self.dt:g} * {a:g} * {g:.4g} = {rho:.3g} is >= {STABILITY_LIMIT:g} (docs/theory.md, 'Why method 1 "
            f"needs a band-limited operator': the term a e' inside "
            f"D^(1-alpha) is a velocity feedback of gain a g). To make it stable, use a band-limited operator, "
            f"scheme='oustaloup' with upper corner w_h <= {w_h:.3g} rad/s (per-step factor about 1 at this dt), or "
            f"{period}, or lower a; allow_unstable=True runs it anyway."
        )
        self._unstable(msg)

    # -- sampled data
    def _dynamics(self, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        # C0 and G0 are views into this model's pin.Data, valid for the rest of the step: every use
        # below happens before the next Pinocchio call on this model (no copies on the hot path).
        r = self.robot
        return r.mass_matrix_unchecked(q), r.coriolis_matrix_unchecked(q, v), r.gravity_unchecked(q)

    def _reset(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> None:
        e0 = self.robot.difference_unchecked(q0, ref0[0])
        de0 = ref0[1] - v0
        self.surface.reset(e0, de0)
        self.reaching.reset()
        self.observer.reset(self.robot.mass_matrix_unchecked(q0), v0)
        if self._compiled is not None:
            self._compiled.reset()
            self.signals = self._compiled.signal_views
        else:
            self.signals = {}

    def step(self, t: float, q: ArrayLike, v: ArrayLike, ref: Any) -> FloatArray:
        """One control period: read the state, return the (saturated) effort [N m], shape (nv,) (a new array)."""
        return np.array(super().step(t, q, v, ref))

    def signal_values(self) -> FloatArray:
        """The last step's signals in ``signal_names`` order, shape (len(signal_names), nv) (reused buffer)."""
        if self._compiled is not None:
            return self._compiled.signal_values()
        return super().signal_values()

    def _step(self, t: float, q: FloatArray, v: FloatArray, ref: Ref, lim: FloatArray | None) -> FloatArray:
        # Hot path: one call per control period; no checks (step() did them), no copies.
        q_ref, v_ref, a_ref = ref
        robot = self.robot
        M0, C0, G0 = self._dynamics(q, v)
        if self._compiled is not None:  # computes e = x_ref - x and the known terms (known_terms) itself
            if robot.is_euclidean:
                return self._compiled.step(q_ref, q, ref, v, M0, C0, G0, lim)
            e = robot.difference_unchecked(q, q_ref)  # the kernel forms e - 0
            return self._compiled.step(e, self._zero, ref, v, M0, C0, G0, lim)
        if self.friction_compensation:
            M0, G0 = self.known_terms(M0, G0, v, ref, self.dt)  # type: ignore[arg-type]
        e = q_ref - q if robot.is_euclidean else robot.difference_unchecked(q, q_ref)
        de = v_ref - v
        surface = self.surface
        s = surface.value(e, de)
        reach = self.reaching.value(s)
        u = surface.control(e, de, reach)
        dt: float = self.dt  # type: ignore[assignment]  # step() checked it
        tau_hat = self.observer.estimate(M0, C0, G0, v, dt)
        tau_cmd = torque_law(M0, C0, G0, v, a_ref, u, tau_hat)
        tau = tau_cmd if lim is None else np.clip(tau_cmd, -lim, lim)
        self.observer.applied(tau)
        self.reaching.advance(s, dt)
        surface.advance(e, de, dt)
        self.signals = {"tau_cmd": tau_cmd, "tau_hat": tau_hat, "s": s, "u": u, **surface.extra_signals()}
        return tau

    # -- continuous time: x = [surface states, reaching states, observer states]
    @property
    def n_states(self) -> int:
        """Surface, reaching-law and observer states."""
        nv = self.nv
        return nv * (self.surface.n_states + self.reaching.n_states + self.observer.n_states)

    def _slices(self) -> tuple[slice, slice, slice]:
        a = self.nv * self.surface.n_states
        b = a + self.nv * self.reaching.n_states
        return slice(0, a), slice(a, b), slice(b, self.n_states)

    def _cont_init(self, t0: float, q0: FloatArray, v0: FloatArray, ref0: Ref) -> FloatArray:
        e0 = self.robot.difference_unchecked(q0, ref0[0])
        de0 = ref0[1] - v0
        xs = self.surface.cont_init(e0, de0)
        xr = np.zeros(self.nv * self.reaching.n_states)
        M0 = self.robot.mass_matrix_unchecked(q0)
        xo = self.observer.cont_init(M0, v0)
        x = np.concatenate([xs, xr, xo])
        if isinstance(self.surface, FractionalNFTSMSurface) and self.surface.caputo:
            s0 = self.surface.cont_value(xs, e0, de0)
            self.surface.cont_set_bracket0(self.surface._bracket_of(e0, de0, self.reaching.cont_value(xr, s0)))
        return x

    def cont_step(
        self, t: float, x: FloatArray, q: FloatArray, v: FloatArray, ref: Ref
    ) -> tuple[FloatArray, FloatArray]:
        """Effort and controller-state derivative at time t (the reference form: one state)."""
        q_ref, v_ref, a_ref = ref
        e = self.robot.difference_unchecked(q, q_ref)
        de = v_ref - v
        M0, C0, G0 = self._dynamics(q, v)
        tau, dx, self.signals = self.cont_law(x, e, de, a_ref, v, M0, C0, G0)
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
        """The composed continuous-time law from the parts: ``(tau, dx/dt, signals)``.

        Every argument may carry leading batch axes (x (k, n_states), e (k, nv), M0 (k, nv, nv), ...):
        one state for :meth:`cont_step`, k states for :meth:`cont_step_many`, with the same code.
        """
        if self.friction_compensation:  # G0(q) + F0(v_ref) with v_ref = v + de, as in the sampled step
            G0 = self.known_torque(G0, v + de)
        ss, sr, so = self._slices()
        xs, xr, xo = x[..., ss], x[..., sr], x[..., so]
        s = self.surface.cont_value(xs, e, de)
        reach = self.reaching.cont_value(xr, s)
        u = self.surface.cont_control(xs, e, de, reach)
        tau_hat = self.observer.cont_estimate(xo, M0, v)
        tau_cmd = torque_law(M0, C0, G0, v, a_ref, u, tau_hat)
        tau = self._saturate(tau_cmd)
        dx = np.concatenate(
            [
                self.surface.cont_derivative(xs, e, de, reach),
                self.reaching.cont_derivative(xr, s),
                self.observer.cont_derivative(xo, M0, C0, G0, v, tau),
            ],
            axis=-1,
        )
        signals = {"s": s, "tau_hat": tau_hat, "u": u, "e": e, "tau_cmd": tau_cmd, **self.surface.extra_signals()}
        return tau, dx, signals

    def cont_batch_reason(self) -> str | None:
        """None when every part is batch-capable and overrides none of its class's methods, else why not."""
        parts = [("surface", self.surface), ("reaching law", self.reaching), ("observer", self.observer)]
        return batch_ready(self, parts + self.surface.cont_parts())

    def params(self) -> dict[str, Any]:
        """Surface, reaching-law and observer parameters, period, limit."""
        return {
            "name": self.name,
            "dt": self.dt,
            "torque_limit": None if self.torque_limit is None else self.torque_limit.tolist(),
            "friction_compensation": self.friction_compensation,
            "friction_feedback": self.friction_feedback,
            "path": self.path,
            **self.surface.params(),
            **self.reaching.params(),
            **self.observer.params(),
            **getattr(self, "operator_params", {}),
        }
