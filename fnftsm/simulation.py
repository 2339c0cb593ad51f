"""Closed-loop simulation: sampled-data (zero-order hold, RK4 plant) and continuous time (solve_ivp).

``simulate`` returns a :class:`~fnftsm.result.Result` and never plots. A run that leaves the
admissible region raises :class:`~fnftsm.errors.SimulationDiverged` carrying the partial result.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm import _guards
from fnftsm._progress import Progress
from fnftsm._validation import as_vector, per_joint, positive_scalar
from fnftsm.control.controller import Controller
from fnftsm.disturbance import Disturbance, FunctionDisturbance, MeasurementNoise, NoDisturbance
from fnftsm.dynamics import RobotModel
from fnftsm.errors import FnftsmWarning, ParameterError, ShapeError, SimulationDiverged, SimulationInterrupted
from fnftsm.reference import Reference
from fnftsm.result import Result, package_versions

if TYPE_CHECKING:  # the integrator compiles with numba: imported when a sampled run starts, not by `import fnftsm`
    from fnftsm.dynamics.integrator import PlantIntegrator

FloatArray = NDArray[np.float64]

#: Default divergence bounds: joint speed [rad/s] and joint coordinate [rad] beyond which a run is stopped.
MAX_SPEED = 1e3
MAX_COORDINATE = 1e3


def _limit(torque_limit: Any, plant: RobotModel) -> FloatArray | None:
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
    return per_joint("torque_limit", torque_limit, plant.nv, positive=True)


def _disturbance(disturbance: Any, nv: int) -> Disturbance:
    if disturbance is None:
        return NoDisturbance(nv)
    if isinstance(disturbance, Disturbance):
        return disturbance
    return FunctionDisturbance(disturbance, nv=nv)


def simulate(
    plant: RobotModel,
    controller: Controller,
    reference: Reference,
    *,
    duration: float,
    q0: ArrayLike | None = None,
    v0: ArrayLike | None = None,
    t0: float = 0.0,
    mode: str = "sampled",
    dt: float | None = None,
    substeps: int = 1,
    integrator: str = "auto",
    disturbance: Disturbance | Callable[[float, FloatArray, FloatArray], ArrayLike] | None = None,
    torque_limit: ArrayLike | str | None = None,
    noise: MeasurementNoise | None = None,
    delay: int = 0,
    log_dt: float | None = None,
    method: str = "BDF",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_speed: float = MAX_SPEED,
    progress: bool = False,
    metadata: dict[str, Any] | None = None,
) -> Result:
    """Simulate ``controller`` on ``plant`` tracking ``reference``.

    Args:
        plant: the "true" robot (possibly a perturbed copy of the controller's nominal model).
        controller: a :class:`~fnftsm.control.Controller` on the nominal model.
        reference: joint-coordinate reference (mapped to configurations for continuous joints).
        duration: simulated time [s].
        q0: initial configuration, shape (nq,) (default: the reference at t0).
        v0: initial velocity, shape (nv,) (default: zero).
        t0: initial time [s].
        mode: ``"sampled"`` (controller at period dt, zero-order hold, RK4 plant) or
            ``"continuous"`` (controller states integrated with the plant by ``solve_ivp``).
        dt: control period [s] (default: the controller's).
        substeps: RK4 plant steps per control period (sampled mode).
        integrator: plant step (sampled mode): ``"rk4"``, ``"rk4_implicit_friction"`` (joint
            friction by implicit half steps around RK4, stable however stiff the URDF's damping and
            Coulomb friction are) or ``"auto"`` (the implicit scheme when explicit RK4 would be
            near its stability limit); see :mod:`fnftsm.dynamics.integrator`. Recorded in the
            metadata as ``integrator``.
        disturbance: ``tau_d(t, q, v)`` added to the applied torque (paper eq. 8), or None.
        torque_limit: None, ``"urdf"`` (the plant's effort limits) or limits [N m] (default: the
            controller's own limit); the controller is told the same limit (``step_unchecked``)
            so that its observer sees the applied torque.
        noise: Gaussian measurement noise on q and v (sampled mode only).
        delay: measurement delay in whole control periods (sampled mode only).
        log_dt: logging period [s] (continuous mode; default 1e-3 s).
        method: ``solve_ivp`` method (continuous mode). Default BDF: the Oustaloup filters (poles
            up to ~1e3 rad/s) and method 1's velocity gain (a w_h^0.9 ~ 3e4 1/s) make the paper
            case stiff; on it BDF needs ~2e4 right-hand sides per 10 s where RK45 needs ~6e5 and
            LSODA ~1.3e5, for the same Table 1 numbers (0.3 % apart at rtol 1e-6).
        rtol: relative tolerance (continuous mode).
        atol: absolute tolerance (continuous mode).
        max_speed: divergence bound on |v| [rad/s].
        progress: show progress (tqdm when installed).
        metadata: extra metadata merged into the result's.

    Returns:
        The :class:`Result`, time-major, one row per control period (sampled) or per ``log_dt``.

    Raises:
        SimulationDiverged: non-finite values, |v| > max_speed or |coordinate| > 1e3; its
            ``result`` holds the run up to that time.
        SimulationInterrupted: KeyboardInterrupt (SIGINT) during a sampled run: it stops at the
            current step; ``result`` holds the completed periods (metadata status "interrupted").
    """
    if not isinstance(plant, RobotModel):
        raise ParameterError(f"plant must be a fnftsm.RobotModel, got {type(plant)!r}")
    _guards.check_run(**locals())  # time grids and the memory estimate, before anything is allocated
    if plant.nv != controller.nv or plant.nq != controller.robot.nq:
        raise ParameterError(
            f"plant has nq={plant.nq}, nv={plant.nv} but the controller's model has nq={controller.robot.nq}, "
            f"nv={controller.nv}; build both from the same robot"
        )
    if reference.nv != plant.nv:
        raise ParameterError(f"reference has nv={reference.nv} but the robot has nv={plant.nv}")
    duration = positive_scalar("duration", duration, "[s]")
    t0 = float(t0)
    ref0 = reference.evaluate(t0)
    q_init = plant.configuration(ref0[0]) if q0 is None else as_vector("q0", q0, plant.nq)
    v_init = np.zeros(plant.nv) if v0 is None else as_vector("v0", v0, plant.nv)
    dist = _disturbance(disturbance, plant.nv)
    d0 = np.asarray(dist(t0, q_init, v_init))
    if d0.shape != (plant.nv,):
        raise ShapeError("disturbance(t, q, v)", (plant.nv,), d0.shape, "return one torque [N m] per joint")
    lim = _limit(torque_limit, plant)
    if mode == "sampled" and controller.dt is None:
        raise ParameterError(
            f"{controller.name} was built for continuous time (dt=None); build it with its control period "
            "(e.g. method1(robot, 1e-3)) for sampled-data simulation"
        )
    if mode == "continuous" and controller.dt is not None:
        warnings.warn(
            f"{controller.name} was built for sampled data at dt = {controller.dt:g} s; continuous mode integrates "
            "its continuous-time form with the operators chosen for that period (e.g. its Oustaloup band); build it "
            "with dt=None for the continuous-time defaults",
            FnftsmWarning,
            stacklevel=2,
        )
    # The limit the actuators apply in this run (given here, else the controller's own); the controller
    # saturates to it too (passed to step_unchecked) so that its observer sees the applied torque.
    if lim is None:
        lim = controller.torque_limit
    previous_limit = controller.torque_limit
    try:
        meta = _metadata(plant, controller, reference, dist, mode, duration, t0, q_init, v_init, lim)
        run = _Run(plant, controller, reference, duration, t0, q_init, v_init, dist, lim, max_speed, progress, meta)
        if mode == "sampled":
            h = controller.dt if dt is None else positive_scalar("dt", dt, "[s]")
            if h is None:
                raise ParameterError(
                    "sampled-data simulation needs a control period: pass dt= or build the controller with dt"
                )
            if controller.dt is not None and abs(h - controller.dt) > 1e-15 * h:
                raise ParameterError(
                    f"dt = {h!r} differs from the controller's period {controller.dt!r}; the controller's operators "
                    "are built for its own period: rebuild it with this dt"
                )
            if int(substeps) != substeps or substeps < 1:
                raise ParameterError(f"substeps = {substeps!r} must be a positive integer")
            if int(delay) != delay or delay < 0:
                raise ParameterError(f"delay = {delay!r} must be a non-negative integer number of control periods")
            plant_step = _plant_integrator(run, h, int(substeps), integrator)
            meta.update(
                dt_s=h,
                substeps=int(substeps),
                delay_samples=int(delay),
                noise=None if noise is None else noise.to_dict(),
                **plant_step.metadata(),
                **(metadata or {}),
            )
            _guards.STOP.install()  # SIGINT/SIGTERM stop the loop at the current step (restored below)
            return _simulate_sampled(run, h, int(substeps), noise, int(delay), plant_step)
        if mode == "continuous":
            if noise is not None or delay:
                raise ParameterError("noise and delay are sampled-data effects; use mode='sampled' for them")
            ld = 1e-3 if log_dt is None else positive_scalar("log_dt", log_dt, "[s]")
            controller.torque_limit = lim  # continuous time saturates to the controller's own limit
            meta.update(log_dt_s=ld, integrator=method, rtol=rtol, atol=atol, **(metadata or {}))
            _guards.STOP.install()  # SIGINT/SIGTERM end the integration at the current step (restored below)
            return _simulate_continuous(run, ld, method, rtol, atol)
        raise ParameterError(f"mode = {mode!r} must be 'sampled' or 'continuous'")
    finally:
        _guards.STOP.restore()
        controller.torque_limit = previous_limit


@dataclass(frozen=True)
class _Run:
    """What both simulation modes share (validated by :func:`simulate`)."""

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


def _plant_integrator(run: _Run, h: float, substeps: int, scheme: str) -> PlantIntegrator:
    """The plant step of a sampled run; time-only disturbances are evaluated on its stage grid here."""
    dist = run.dist
    grid = None
    if dist.time_only:
        n = round(run.duration / h) + 1
        hs = h / substeps
        times = run.t0 + hs * np.arange((n - 1) * substeps + 1, dtype=np.float64)
        mids = dist.evaluate_many(times[:-1] + 0.5 * hs) if n > 1 else np.zeros((0, run.plant.nv))
        grid = (dist.evaluate_many(times), mids)
    from fnftsm.dynamics.integrator import PlantIntegrator

    return PlantIntegrator(run.plant, h, substeps, scheme, q0=run.q0, disturbance=dist, grid=grid)


_VERSIONS: dict[str, str | None] = {}


def _versions() -> dict[str, str | None]:
    # installed-package metadata costs ~4 ms to read: once per process
    if not _VERSIONS:
        _VERSIONS.update(package_versions())
    return dict(_VERSIONS)


def _metadata(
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
        "torque_limit_Nm": None if lim is None else lim.tolist(),
        "joint_names": plant.joint_names,
        "versions": _versions(),
        "status": "complete",
    }


def _diverged(q: FloatArray, v: FloatArray, tau: FloatArray, max_speed: float, robot: RobotModel) -> str | None:
    # One reduction per array (hot path): a sum is non-finite when an entry is NaN or inf.
    if not (math.isfinite(float(q.sum())) and math.isfinite(float(v.sum()))):
        return "the state became non-finite (NaN or inf)"
    if not math.isfinite(float(tau.sum())):
        return "the controller returned a non-finite torque"
    speed = float(np.abs(v).max())
    if speed > max_speed:
        return f"|v| = {speed:.4g} exceeds max_speed = {max_speed:g}"
    if robot.is_euclidean:
        qmax = float(np.abs(q).max())
        if qmax > MAX_COORDINATE:
            return f"|q| = {qmax:.4g} exceeds {MAX_COORDINATE:g}"
    return None


#: Result fields filled from controller signals of the same name (every other signal goes to Result.signals).
FIELD_SIGNALS = ("tau_cmd", "tau_hat", "s")


def _simulate_sampled(
    run: _Run, h: float, substeps: int, noise: MeasurementNoise | None, delay: int, plant_step: PlantIntegrator
) -> Result:
    plant, ctrl, reference, lim = run.plant, run.ctrl, run.reference, run.lim
    duration, t0, q, v = run.duration, run.t0, run.q0, run.v0
    max_speed, progress, meta = run.max_speed, run.progress, run.meta
    n = round(duration / h) + 1
    nq, nv = plant.nq, plant.nv
    T: FloatArray = t0 + h * np.arange(n, dtype=np.float64)
    names = tuple(ctrl.signal_names)
    nsig = len(names)
    # One packed row per control period: [q (nq), v (nv), tau (nv), the controller's signals (nsig x nv)].
    width = nq + 2 * nv + nsig * nv
    LOG = np.full((n, width), np.nan)

    euclid = plant.is_euclidean
    # Reference (and time-only disturbances, on the stage grid) evaluated once, vectorized, before the loop.
    coords, VR, AR = reference.evaluate_many(T)
    for what, X in (("q_ref", coords), ("v_ref", VR), ("a_ref", AR)):
        bad = ~np.isfinite(X).all(axis=1)
        if bad.any():
            raise ParameterError(
                f"the reference {type(reference).__name__} gives a non-finite {what} at t = {T[bad.argmax()]:.6g} s; "
                "a Reference must return finite coordinates [rad or m], velocities and accelerations"
            )
    QR = coords if euclid else plant.configurations_unchecked(np.ascontiguousarray(coords, dtype=float))
    rng = np.random.default_rng(noise.seed) if noise is not None else None
    q_std = noise.q_std if noise is not None else 0.0
    v_std = noise.v_std if noise is not None else 0.0
    buffer: deque[tuple[FloatArray, FloatArray]] = deque(maxlen=delay + 1)
    integ = plant.integrate_unchecked

    def measure(qk: FloatArray, vk: FloatArray) -> tuple[FloatArray, FloatArray]:
        if rng is not None:
            if q_std > 0:
                qk = integ(qk, rng.normal(0.0, q_std, nv))
            if v_std > 0:
                vk = vk + rng.normal(0.0, v_std, nv)
        if delay:
            if not buffer:
                buffer.extend([(qk, vk)] * (delay + 1))
            else:
                buffer.append((qk, vk))
            return buffer[0]
        return qk, vk

    noisy = rng is not None or delay > 0
    qm, vm = measure(q, v)
    ctrl.reset(t0, qm, vm, (QR[0], VR[0], AR[0]))
    bar = Progress(n, progress, f"simulate {ctrl.name}", "step")
    wall = _time.perf_counter()
    failure: str | None = None
    interrupted = False
    k_done = 0
    step = ctrl.step_unchecked
    signal_values = ctrl.signal_values
    from fnftsm.dynamics.integrator import log_row

    advance = plant_step.step
    stop = _guards.STOP
    # divergence bounds on squared norms, checked while packing the row (NaN fails every comparison)
    v2max, q2max = max_speed**2, (MAX_COORDINATE**2 if euclid else math.inf)
    k = 0
    try:
        for k in range(n):
            t = T[k]
            if noisy:
                qm, vm = measure(q, v) if k else (qm, vm)
            else:
                qm, vm = q, v
            tau = step(t, qm, vm, (QR[k], VR[k], AR[k]), lim)  # saturated by the controller (told the limit)
            if lim is not None:  # the actuator saturates whatever a custom controller returns
                tau = np.clip(tau, -lim, lim)
            ok = log_row(LOG[k], q, v, tau, signal_values(), v2max, q2max)
            k_done = k + 1
            if not ok:
                failure = _diverged(q, v, tau, max_speed, plant)
                if failure is not None:
                    break
            if k == n - 1:
                break
            if stop.signal is not None:  # SIGINT/SIGTERM: stop at the end of this step, keep it
                interrupted = True
                break
            q, v = advance(q, v, tau, t, k)
            if progress and k % 500 == 0:
                bar.set(k)
    except KeyboardInterrupt:
        interrupted = True
    bar.set(k_done)  # the steps logged: all of them, or up to the stop
    bar.close()
    meta["wall_time_s"] = _time.perf_counter() - wall
    if plant_step.implicit:
        meta["friction_newton_iterations"] = plant_step.newton_iterations
    result = _sampled_result(run, T, LOG, QR, VR, AR, names, k_done, substeps, plant_step)
    if interrupted:
        t_stop = float(T[k_done - 1]) if k_done else t0
        result.metadata.update(status="interrupted", interrupted_at_s=t_stop)
        raise SimulationInterrupted(t_stop, _guards.STOP.signal or "SIGINT", result)
    if failure is not None:
        t_fail = float(T[k_done - 1])
        result.metadata.update(status="diverged", diverged_at_s=t_fail, divergence=failure)
        raise SimulationDiverged(t_fail, failure, result.q[-1].tolist(), result.v[-1].tolist(), result)
    return result


def _sampled_result(
    run: _Run,
    T: FloatArray,
    LOG: FloatArray,
    QR: FloatArray,
    VR: FloatArray,
    AR: FloatArray,
    names: tuple[str, ...],
    kd: int,
    substeps: int,
    plant_step: PlantIntegrator,
) -> Result:
    """Unpack the log rows of the first ``kd`` periods into a Result (errors and true disturbance vectorized)."""
    plant, dist = run.plant, run.dist
    nq, nv = plant.nq, plant.nv
    rows = LOG[:kd]
    Q = np.ascontiguousarray(rows[:, :nq])
    V = np.ascontiguousarray(rows[:, nq : nq + nv])
    TAU = np.ascontiguousarray(rows[:, nq + nv : nq + 2 * nv])
    base = nq + 2 * nv
    sig = {name: np.ascontiguousarray(rows[:, base + i * nv : base + (i + 1) * nv]) for i, name in enumerate(names)}
    if plant.is_euclidean:
        E = QR[:kd] - Q
    else:
        E = np.array([plant.difference_unchecked(Q[i], QR[i]) for i in range(kd)]).reshape(kd, nv)
    if plant_step.grid is not None:
        TD = plant_step.grid[0][: (kd - 1) * substeps + 1 : substeps].copy() if kd else np.zeros((0, nv))
    else:
        TD = np.array([dist(T[i], Q[i], V[i]) for i in range(kd)]).reshape(kd, nv)
    zeros = np.zeros((kd, nv))
    return Result(
        t=T[:kd],
        q=Q,
        v=V,
        tau=TAU,
        tau_cmd=sig.pop("tau_cmd", TAU),  # nothing saturates the request: tau_cmd is tau
        q_ref=QR[:kd],
        v_ref=VR[:kd],
        a_ref=AR[:kd],
        e=E,
        tau_dist=TD,
        tau_hat=sig.pop("tau_hat", zeros),
        s=sig.pop("s", zeros),
        signals=sig,
        metadata=run.meta,
    )


class _Stop(Exception):
    """Raised inside the ODE right-hand side when the state or the torque becomes non-finite."""

    def __init__(self, t: float, y: FloatArray, reason: str) -> None:
        super().__init__(reason)
        self.t, self.y, self.reason = t, y, reason


def _simulate_continuous(run: _Run, log_dt: float, method: str, rtol: float, atol: float) -> Result:
    plant, ctrl, reference = run.plant, run.ctrl, run.reference
    duration, t0, q_init, v_init = run.duration, run.t0, run.q0, run.v0
    max_speed, progress, meta = run.max_speed, run.progress, run.meta
    from scipy.integrate import solve_ivp

    nv = plant.nv
    euclid = plant.is_euclidean
    cfg = plant.configuration

    def ref_at(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        qr, vr, ar = reference.evaluate(t)
        return (qr if euclid else cfg(qr)), vr, ar

    # The integrator works on joint coordinates theta (nv), unwrapped for continuous joints.
    theta0 = plant.coordinates(q_init)
    xc0 = ctrl.cont_init(t0, q_init, v_init, ref_at(t0))
    y0 = np.concatenate([theta0, v_init, xc0])
    t_end = t0 + duration
    bar = Progress(100, progress, f"simulate {ctrl.name} (continuous)", "%")
    # Batched: the solver hands the right-hand side all columns of a finite-difference Jacobian at once
    # (vectorized=True) and the log is computed in one pass; state by state is the reference form.
    reason = ctrl.cont_batch_reason() if ctrl.cont_fast else "cont_fast = False"
    batched = reason is None
    meta["continuous_evaluation"] = "batched" if batched else f"state by state ({reason})"
    rhs, calls = (_batched_rhs if batched else _single_rhs)(run, ref_at, bar)

    def too_fast(t: float, y: FloatArray) -> float:
        return max_speed - float(np.max(np.abs(y[nv : 2 * nv])))

    too_fast.terminal = True  # type: ignore[attr-defined]
    # SIGINT/SIGTERM (the flag of _guards.STOP): a terminal event at the first solver step that sees it.
    # It is continuous in t (t_seen - t) so that the solver's root search lands on that step's end.
    stop_flag, t_seen = _guards.STOP, [math.inf]

    def interrupted(t: float, y: FloatArray) -> float:
        if stop_flag.signal is None:
            return 1.0
        if t_seen[0] == math.inf:
            t_seen[0] = t
        return t_seen[0] - t

    interrupted.terminal = True  # type: ignore[attr-defined]
    n_log = round(duration / log_dt) + 1
    t_eval = np.minimum(t0 + log_dt * np.arange(n_log), t_end)
    failure: str | None = None
    t_fail, y_fail = t0, y0

    def integrate(t_stop: float, te: FloatArray) -> Any:
        with np.errstate(over="ignore", invalid="ignore"):
            return solve_ivp(
                rhs,
                (t0, t_stop),
                y0,
                method=method,
                t_eval=te,
                rtol=rtol,
                atol=atol,
                events=(too_fast, interrupted),
                vectorized=batched,
            )

    wall = _time.perf_counter()
    was_interrupted = False
    try:
        sol = integrate(t_end, t_eval)
    except _Stop as stop:
        # solve_ivp returns nothing when its right-hand side raises: integrate again up to the last log
        # point before the failure (deterministic, so the same trajectory) to keep what was computed.
        failure, t_fail, y_fail = stop.reason, stop.t, stop.y
        sol = None
        # the solver may have probed past its last accepted step: back off until the rerun succeeds
        for frac in (1.0, 0.99, 0.9, 0.7, 0.5, 0.25):
            kept = t_eval[t_eval < t0 + frac * (t_fail - t0) - log_dt]
            if kept.size < 2:
                break
            try:
                sol = integrate(float(kept[-1]), kept)
                break
            except _Stop:
                continue
    if sol is None:
        times, states = [t_eval[:1]], [y0[:, None]]
    else:
        times, states = [np.asarray(sol.t, dtype=np.float64)], [np.asarray(sol.y, dtype=np.float64)]
        if failure is None and sol.status == 1 and sol.t_events[1].size:
            was_interrupted = True
        elif failure is None and sol.status == 1:
            failure = f"|v| exceeded max_speed = {max_speed:g}"
            t_fail, y_fail = float(sol.t_events[0][0]), np.asarray(sol.y_events[0][0], dtype=np.float64)
        elif failure is None and sol.status < 0:
            failure = f"the ODE solver failed: {sol.message}"
            t_fail = float(sol.t[-1]) if sol.t.size else t0
            y_fail = np.asarray(sol.y[:, -1], dtype=np.float64) if sol.t.size else y0
    bar.set(round(100 * (float(times[-1][-1]) - t0) / duration))  # the time integrated: all of it, or to the stop
    bar.close()
    meta["wall_time_s"] = _time.perf_counter() - wall
    meta["rhs_calls"] = calls[0]
    meta["rhs_batches"] = calls[1]
    T = np.concatenate(times)
    Y = np.concatenate(states, axis=1).T
    with np.errstate(over="ignore", invalid="ignore"):  # samples past a divergence may overflow
        log = (_log_batched if batched else _log_single)(run, T, Y, ref_at)
    m = T.size
    Q, TAU, TAUC, QR, VR, AR, E, TD, TH, S, extra = (log[k_] for k_ in _LOG_KEYS)
    V = Y[:, nv : 2 * nv].copy() if m else np.zeros((0, nv))
    if failure is None:
        k_bad = _first_divergence(Q, V, TAU, max_speed, plant)
        if k_bad is not None:
            failure, m, t_fail, y_fail = k_bad[1], k_bad[0] + 1, float(T[k_bad[0]]), Y[k_bad[0]]
    cut = slice(0, m)
    result = Result(
        t=T[cut],
        q=Q[cut],
        v=V[cut],
        tau=TAU[cut],
        tau_cmd=TAUC[cut],
        q_ref=QR[cut],
        v_ref=VR[cut],
        a_ref=AR[cut],
        e=E[cut],
        tau_dist=TD[cut],
        tau_hat=TH[cut],
        s=S[cut],
        signals={k_: a_[cut] for k_, a_ in extra.items()},
        metadata=meta,
    )
    if was_interrupted and failure is None:
        t_stop = float(result.t[-1]) if m else t0
        result.metadata.update(status="interrupted", interrupted_at_s=t_stop)
        raise SimulationInterrupted(t_stop, stop_flag.signal or "SIGINT", result)
    if failure is not None:
        result.metadata.update(status="diverged", diverged_at_s=t_fail, divergence=failure)
        theta_f, vf_arr = y_fail[:nv], y_fail[nv : 2 * nv]
        qf = (theta_f if euclid else cfg(theta_f)).tolist()
        vf = vf_arr.tolist()
        raise SimulationDiverged(t_fail, failure, qf, vf, result)
    return result


_LOG_KEYS = ("q", "tau", "tau_cmd", "q_ref", "v_ref", "a_ref", "e", "tau_dist", "tau_hat", "s", "extra")
_EXTRA_SIGNALS = ("dalpha_e", "bracket", "u")


def _single_rhs(run: _Run, ref_at: Callable[[float], Any], bar: Progress) -> tuple[Any, list[int]]:
    """The reference right-hand side: one state per call through ``cont_step``; counters [states, calls]."""
    plant, ctrl, dist, lim, progress = run.plant, run.ctrl, run.dist, run.lim, run.progress
    nv, euclid, cfg, fd = plant.nv, plant.is_euclidean, plant.configuration, plant.forward_dynamics_unchecked
    t0, duration = run.t0, run.duration
    calls = [0, 0]

    def rhs(t: float, y: FloatArray) -> FloatArray:
        calls[0] += 1
        calls[1] += 1
        theta, v, xc = y[:nv], y[nv : 2 * nv], y[2 * nv :]
        q = theta if euclid else cfg(theta)
        tau, dxc = ctrl.cont_step(t, xc, q, v, ref_at(t))
        if lim is not None:
            tau = np.clip(tau, -lim, lim)
        a = fd(q, v, tau + dist(t, q, v))
        if not math.isfinite(float(a.sum()) + float(tau.sum())):
            raise _Stop(t, y.copy(), "the state or the torque became non-finite (NaN or inf)")
        if progress and calls[0] % 2000 == 0:
            bar.set(int(100 * (t - t0) / duration))
        return np.concatenate([v, a, dxc])

    return rhs, calls


def _batched_rhs(run: _Run, ref_at: Callable[[float], Any], bar: Progress) -> tuple[Any, list[int]]:
    """The right-hand side at k states at once, y of shape (n, k) (``solve_ivp(vectorized=True)``).

    A finite-difference Jacobian of the paper case asks for 52 states at one time in one call. The
    controller evaluates them with one pass of its composed law (``cont_step_many``); the nominal
    model's M0, C0, G0 and a state-dependent disturbance are computed once per distinct (q, v): the
    columns that perturb controller states share the base point's. The plant's ABA runs per column.
    """
    plant, ctrl, dist, lim, progress = run.plant, run.ctrl, run.dist, run.lim, run.progress
    nv, euclid, cfg, fd = plant.nv, plant.is_euclidean, plant.configuration, plant.forward_dynamics_unchecked
    t0, duration = run.t0, run.duration
    from fnftsm.control._continuous import unique_rows

    calls = [0, 0]
    single, _ = _single_rhs(run, ref_at, bar)

    def rhs(t: float, y: FloatArray) -> FloatArray:
        if y.shape[1] == 1:  # the solver's own steps: one state, the reference form is the cheapest
            calls[0] += 1
            calls[1] += 1
            return single(t, y[:, 0])[:, None]
        Y = np.ascontiguousarray(y.T)  # (k, n): one state per row
        k, n = Y.shape
        before = calls[0]
        calls[0] += k
        calls[1] += 1
        theta, v, xc = Y[:, :nv], Y[:, nv : 2 * nv], Y[:, 2 * nv :]
        q = theta if euclid else np.array([cfg(row) for row in theta])
        tau, dxc = ctrl.cont_step_many(t, xc, q, v, ref_at(t))
        if lim is not None:
            tau = np.clip(tau, -lim, lim)
        if dist.time_only:
            tau_in = tau + dist(t, q[0], v[0])
        else:
            first, inv = unique_rows(q, v)
            tau_in = tau + np.array([dist(t, q[j], v[j]) for j in first])[inv]
        out = np.empty((k, n))
        out[:, :nv] = v
        for j in range(k):
            out[j, nv : 2 * nv] = fd(q[j], v[j], tau_in[j])
        out[:, 2 * nv :] = dxc
        if not math.isfinite(float(out[:, nv : 2 * nv].sum()) + float(tau.sum())):
            bad = ~(np.isfinite(out[:, nv : 2 * nv]).all(axis=1) & np.isfinite(tau).all(axis=1))
            j = int(np.argmax(bad))
            raise _Stop(t, Y[j].copy(), "the state or the torque became non-finite (NaN or inf)")
        if progress and calls[0] // 2000 > before // 2000:
            bar.set(int(100 * (t - t0) / duration))
        return out.T

    return rhs, calls


def _log_single(run: _Run, T: FloatArray, Y: FloatArray, ref_at: Callable[[float], Any]) -> dict[str, Any]:
    """The logged signals, re-running ``cont_step`` at each sample (the reference form)."""
    plant, ctrl, dist = run.plant, run.ctrl, run.dist
    nv, nq, euclid, cfg = plant.nv, plant.nq, plant.is_euclidean, plant.configuration
    m = T.size
    out: dict[str, Any] = {key: np.zeros((m, nq if key in ("q", "q_ref") else nv)) for key in _LOG_KEYS[:-1]}
    extra: dict[str, FloatArray] = {}
    for k in range(m):
        theta, v, xc = Y[k, :nv], Y[k, nv : 2 * nv], Y[k, 2 * nv :]
        q = theta.copy() if euclid else cfg(theta)
        ref = ref_at(T[k])
        tau, _ = ctrl.cont_step(T[k], xc, q, v, ref)
        sig = ctrl.signals
        out["tau_cmd"][k] = sig.get("tau_cmd", tau)
        out["q"][k], out["tau"][k], out["q_ref"][k], out["v_ref"][k], out["a_ref"][k] = q, tau, ref[0], ref[1], ref[2]
        out["e"][k] = plant.difference_unchecked(q, ref[0])
        out["tau_dist"][k] = dist(T[k], q, v)
        out["tau_hat"][k] = sig.get("tau_hat", 0.0)
        out["s"][k] = sig.get("s", 0.0)
        for key in _EXTRA_SIGNALS:
            if key in sig:
                extra.setdefault(key, np.zeros((m, nv)))[k] = sig[key]
    out["extra"] = extra
    return out


def _log_batched(run: _Run, T: FloatArray, Y: FloatArray, ref_at: Callable[[float], Any]) -> dict[str, Any]:
    """The logged signals in one pass over all samples (``cont_step_many``, ``evaluate_many``)."""
    plant, ctrl, dist, reference = run.plant, run.ctrl, run.dist, run.reference
    nv, euclid, cfg = plant.nv, plant.is_euclidean, plant.configuration
    m = T.size
    if m == 0:
        return _log_single(run, T, Y, ref_at)
    theta, V, X = Y[:, :nv], Y[:, nv : 2 * nv], Y[:, 2 * nv :]
    Q = theta.copy() if euclid else np.array([cfg(row) for row in theta])
    QR, VR, AR = reference.evaluate_many(T)
    if not euclid:
        QR = np.array([cfg(row) for row in QR])
    tau, _ = ctrl.cont_step_many(T, np.ascontiguousarray(X), Q, V, (QR, VR, AR))
    sig = ctrl.signals
    zero = np.zeros((m, nv))
    if euclid:
        E = QR - Q
    else:
        E = np.array([plant.difference_unchecked(Q[k], QR[k]) for k in range(m)])
    if dist.time_only:
        TD = np.asarray(dist.evaluate_many(T), dtype=np.float64)
    else:
        TD = np.array([dist(float(T[k]), Q[k], V[k]) for k in range(m)])
    return {
        "q": Q,
        "tau": tau,
        "tau_cmd": np.asarray(sig.get("tau_cmd", tau)),
        "q_ref": QR,
        "v_ref": VR,
        "a_ref": AR,
        "e": E,
        "tau_dist": TD,
        "tau_hat": np.broadcast_to(sig.get("tau_hat", zero), (m, nv)).copy(),
        "s": np.broadcast_to(sig.get("s", zero), (m, nv)).copy(),
        "extra": {key: np.asarray(sig[key]) for key in _EXTRA_SIGNALS if key in sig},
    }


def _first_divergence(
    Q: FloatArray, V: FloatArray, TAU: FloatArray, max_speed: float, robot: RobotModel
) -> tuple[int, str] | None:
    """The first logged sample that fails :func:`_diverged` and its reason, or None."""
    with np.errstate(invalid="ignore", over="ignore"):
        suspect = ~(np.isfinite(Q.sum(axis=1)) & np.isfinite(V.sum(axis=1)) & np.isfinite(TAU.sum(axis=1)))
        if V.size:
            suspect |= np.abs(V).max(axis=1) > max_speed
        if robot.is_euclidean and Q.size:
            suspect |= np.abs(Q).max(axis=1) > MAX_COORDINATE
    for k in np.flatnonzero(suspect):
        why = _diverged(Q[k], V[k], TAU[k], max_speed, robot)
        if why is not None:
            return int(k), why
    return None
