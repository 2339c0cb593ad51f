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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm import _guards
from fnftsm._validation import as_vector, per_joint, positive_scalar
from fnftsm.control.controller import Controller
from fnftsm.disturbance import Disturbance, FunctionDisturbance, MeasurementNoise, NoDisturbance
from fnftsm.dynamics import RobotModel
from fnftsm.errors import FnftsmWarning, ParameterError, ShapeError, SimulationDiverged, SimulationInterrupted
from fnftsm.reference import Reference
from fnftsm.result import Result, package_versions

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


class _Progress:
    """Progress report for long runs (tqdm when installed, else a plain line every 10 %)."""

    def __init__(self, total: int, enabled: bool, desc: str) -> None:
        self.enabled = enabled
        self.total = total
        self.bar: Any = None
        self.next_pct = 10
        self.desc = desc
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc=desc, unit="step", mininterval=0.5)
            except ImportError:
                self.bar = None

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.n = k
            self.bar.refresh()
        elif 100 * k >= self.next_pct * self.total:
            print(f"{self.desc}: {self.next_pct} %", flush=True)
            self.next_pct += 10

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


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
        disturbance: ``tau_d(t, q, v)`` added to the applied torque (paper eq. 8), or None.
        torque_limit: None, ``"urdf"`` (the plant's effort limits) or limits [N m]; the
            controller is told the same limit so that its observer sees the applied torque.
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
    # The controller saturates to the limit in effect so that its observer sees the applied torque;
    # a limit given here holds for this run only.
    previous_limit = controller.torque_limit
    if lim is not None:
        controller.set_torque_limit(lim)
    lim = controller.torque_limit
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
            meta.update(
                dt_s=h,
                substeps=int(substeps),
                delay_samples=int(delay),
                noise=None if noise is None else noise.to_dict(),
                integrator="rk4",
                **(metadata or {}),
            )
            _guards.STOP.install()  # SIGINT/SIGTERM stop the loop at the current step (restored below)
            return _simulate_sampled(run, h, int(substeps), noise, int(delay))
        if mode == "continuous":
            if noise is not None or delay:
                raise ParameterError("noise and delay are sampled-data effects; use mode='sampled' for them")
            ld = 1e-3 if log_dt is None else positive_scalar("log_dt", log_dt, "[s]")
            meta.update(log_dt_s=ld, integrator=method, rtol=rtol, atol=atol, **(metadata or {}))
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
        "versions": package_versions(),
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


def _simulate_sampled(run: _Run, h: float, substeps: int, noise: MeasurementNoise | None, delay: int) -> Result:
    plant, ctrl, reference, dist, lim = run.plant, run.ctrl, run.reference, run.dist, run.lim
    duration, t0, q, v = run.duration, run.t0, run.q0, run.v0
    max_speed, progress, meta = run.max_speed, run.progress, run.meta
    n = round(duration / h) + 1
    nq, nv = plant.nq, plant.nv
    T: FloatArray = t0 + h * np.arange(n, dtype=np.float64)
    Q = np.full((n, nq), np.nan)
    V = np.full((n, nv), np.nan)
    TAU = np.zeros((n, nv))
    TAUC = np.zeros((n, nv))
    TH = np.zeros((n, nv))
    S = np.zeros((n, nv))
    extra: dict[str, FloatArray] = {}

    euclid = plant.is_euclidean
    fd1, fd2, fd3, fd4 = plant.forward_dynamics_functions(4)
    integ = plant.integrate_unchecked
    hs = h / substeps
    # The reference is evaluated once, vectorized (the controller reads rows of these arrays).
    coords, VR, AR = reference.evaluate_many(T)
    QR = coords if euclid else np.array([plant.configuration(c) for c in coords])
    # Time-only disturbances too, at the RK4 stage times t_k + j hs (j = 0 .. substeps, and midpoints).
    time_only = dist.time_only
    if time_only:
        grid = t0 + hs * np.arange((n - 1) * substeps + 1, dtype=np.float64)
        D_grid = dist.evaluate_many(grid)
        D_mid = dist.evaluate_many(grid[:-1] + 0.5 * hs) if n > 1 else np.zeros((0, nv))
    rng = np.random.default_rng(noise.seed) if noise is not None else None
    q_std = noise.q_std if noise is not None else 0.0
    v_std = noise.v_std if noise is not None else 0.0
    buffer: deque[tuple[FloatArray, FloatArray]] = deque(maxlen=delay + 1)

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
    bar = _Progress(n, progress, f"simulate {ctrl.name}")
    wall = _time.perf_counter()
    failure: str | None = None
    k_done = n
    step = ctrl._step
    half, sixth = 0.5 * hs, hs / 6.0
    # divergence bounds on squared norms: one dot product per array and step (NaN fails every comparison)
    v2max, q2max = max_speed**2, MAX_COORDINATE**2
    sinks: list[tuple[str, FloatArray]] | None = None
    for k in range(n):
        t = T[k]
        if noisy:
            qm, vm = measure(q, v) if k else (qm, vm)
        else:
            qm, vm = q, v
        tau = step(t, qm, vm, (QR[k], VR[k], AR[k]))  # saturated by the controller (it was told the limit)
        if lim is not None:  # the actuator saturates whatever a custom controller returns
            tau = np.clip(tau, -lim, lim)
        sig = ctrl.signals
        if sinks is None:  # the signals this controller logs, known after its first step
            sinks = [(key, arr) for key, arr in (("tau_cmd", TAUC), ("tau_hat", TH), ("s", S)) if key in sig]
            for key in ("dalpha_e", "bracket", "u"):
                if key in sig:
                    extra[key] = np.zeros((n, nv))
                    sinks.append((key, extra[key]))
            if "tau_cmd" not in sig:
                TAUC = TAU  # nothing saturates the request: tau_cmd is tau
        Q[k] = q
        V[k] = v
        TAU[k] = tau
        for key, arr in sinks:
            arr[k] = sig[key]
        if not (v.dot(v) <= v2max and q.dot(q) <= q2max and tau.dot(tau) < math.inf):
            failure = _diverged(q, v, tau, max_speed, plant)
            if failure is not None:
                k_done = k + 1
                break
        if k == n - 1 or _guards.STOP.signal is not None:
            k_done = k + 1
            break
        # RK4 plant steps over one control period, torque held, disturbance at the stage times.
        # Each stage has its own ABA function (own pin.Data), so no stage result needs a copy.
        for j in range(substeps):
            ts = t + j * hs
            if time_only:
                g = k * substeps + j
                d1, dm, d4 = D_grid[g], D_mid[g], D_grid[g + 1]
            else:
                d1 = dist(ts, q, v)
            a1 = fd1(q, v, tau + d1)
            if euclid:
                q2 = q + half * v
                v2 = v + half * a1
                if time_only:
                    tau_m = tau + dm
                    a2 = fd2(q2, v2, tau_m)
                    q3 = q + half * v2
                    v3 = v + half * a2
                    a3 = fd3(q3, v3, tau_m)
                    q4 = q + hs * v3
                    v4 = v + hs * a3
                    a4 = fd4(q4, v4, tau + d4)
                else:
                    a2 = fd2(q2, v2, tau + dist(ts + half, q2, v2))
                    q3 = q + half * v2
                    v3 = v + half * a2
                    a3 = fd3(q3, v3, tau + dist(ts + half, q3, v3))
                    q4 = q + hs * v3
                    v4 = v + hs * a3
                    a4 = fd4(q4, v4, tau + dist(ts + hs, q4, v4))
                q = q + sixth * (v + 2.0 * (v2 + v3) + v4)
            else:
                q2 = integ(q, half * v)
                v2 = v + half * a1
                a2 = fd2(q2, v2, tau + (dm if time_only else dist(ts + half, q2, v2)))
                q3 = integ(q, half * v2)
                v3 = v + half * a2
                a3 = fd3(q3, v3, tau + (dm if time_only else dist(ts + half, q3, v3)))
                q4 = integ(q, hs * v3)
                v4 = v + hs * a3
                a4 = fd4(q4, v4, tau + (d4 if time_only else dist(ts + hs, q4, v4)))
                q = integ(q, sixth * (v + 2.0 * (v2 + v3) + v4))
            v = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
        if progress and k % 500 == 0:
            bar.update(k)
    # Derived arrays, vectorized after the loop: errors and the true disturbance at the samples.
    kd = k_done
    if euclid:
        E = QR[:kd] - Q[:kd]
    else:
        E = np.array([plant.difference_unchecked(Q[i], QR[i]) for i in range(kd)])
    if time_only:
        TD = D_grid[: (kd - 1) * substeps + 1 : substeps].copy()
    else:
        TD = np.array([dist(T[i], Q[i], V[i]) for i in range(kd)])
    bar.close()
    meta["wall_time_s"] = _time.perf_counter() - wall
    signals = {key: arr[:k_done] for key, arr in extra.items()}
    result = Result(
        t=T[:k_done],
        q=Q[:k_done],
        v=V[:k_done],
        tau=TAU[:k_done],
        tau_cmd=TAUC[:k_done],
        q_ref=QR[:k_done],
        v_ref=VR[:k_done],
        a_ref=AR[:k_done],
        e=E[:k_done],
        tau_dist=TD[:k_done],
        tau_hat=TH[:k_done],
        s=S[:k_done],
        signals=signals,
        metadata=meta,
    )
    if failure is not None:
        t_fail = float(T[k_done - 1])
        result.metadata.update(status="diverged", diverged_at_s=t_fail, divergence=failure)
        raise SimulationDiverged(t_fail, failure, Q[k_done - 1].tolist(), V[k_done - 1].tolist(), result)
    if k_done < n:  # stopped by SIGINT/SIGTERM (StopRequest): keep the samples so far
        result.metadata.update(status="interrupted", interrupted_at_s=float(T[k_done - 1]))
        raise SimulationInterrupted(float(T[k_done - 1]), _guards.STOP.signal or "SIGINT", result)
    return result


class _Stop(Exception):
    """Raised inside the ODE right-hand side when the state or the torque becomes non-finite."""

    def __init__(self, t: float, y: FloatArray, reason: str) -> None:
        super().__init__(reason)
        self.t, self.y, self.reason = t, y, reason


def _simulate_continuous(run: _Run, log_dt: float, method: str, rtol: float, atol: float) -> Result:
    plant, ctrl, reference, dist, lim = run.plant, run.ctrl, run.reference, run.dist, run.lim
    duration, t0, q_init, v_init = run.duration, run.t0, run.q0, run.v0
    max_speed, progress, meta = run.max_speed, run.progress, run.meta
    from scipy.integrate import solve_ivp

    nv = plant.nv
    euclid = plant.is_euclidean
    cfg = plant.configuration
    fd = plant.forward_dynamics_unchecked

    def ref_at(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        qr, vr, ar = reference.evaluate(t)
        return (qr if euclid else cfg(qr)), vr, ar

    # The integrator works on joint coordinates theta (nv), unwrapped for continuous joints.
    theta0 = plant.coordinates(q_init)
    xc0 = ctrl.cont_init(t0, q_init, v_init, ref_at(t0))
    y0 = np.concatenate([theta0, v_init, xc0])
    t_end = t0 + duration
    bar = _Progress(100, progress, f"simulate {ctrl.name} (continuous)")
    calls = [0]

    def rhs(t: float, y: FloatArray) -> FloatArray:
        calls[0] += 1
        theta, v, xc = y[:nv], y[nv : 2 * nv], y[2 * nv :]
        q = theta if euclid else cfg(theta)
        tau, dxc = ctrl.cont_step(t, xc, q, v, ref_at(t))
        if lim is not None:
            tau = np.clip(tau, -lim, lim)
        a = fd(q, v, tau + dist(t, q, v))
        if not math.isfinite(float(a.sum()) + float(tau.sum())):
            raise _Stop(t, y.copy(), "the state or the torque became non-finite (NaN or inf)")
        if progress and calls[0] % 2000 == 0:
            bar.update(int(100 * (t - t0) / duration))
        return np.concatenate([v, a, dxc])

    def too_fast(t: float, y: FloatArray) -> float:
        return max_speed - float(np.max(np.abs(y[nv : 2 * nv])))

    too_fast.terminal = True  # type: ignore[attr-defined]
    n_log = round(duration / log_dt) + 1
    t_eval = np.minimum(t0 + log_dt * np.arange(n_log), t_end)
    failure: str | None = None
    t_fail, y_fail = t0, y0

    def integrate(t_stop: float, te: FloatArray) -> Any:
        with np.errstate(over="ignore", invalid="ignore"):
            return solve_ivp(rhs, (t0, t_stop), y0, method=method, t_eval=te, rtol=rtol, atol=atol, events=too_fast)

    wall = _time.perf_counter()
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
        if failure is None and sol.status == 1:
            failure = f"|v| exceeded max_speed = {max_speed:g}"
            t_fail, y_fail = float(sol.t_events[0][0]), np.asarray(sol.y_events[0][0], dtype=np.float64)
        elif failure is None and sol.status < 0:
            failure = f"the ODE solver failed: {sol.message}"
            t_fail = float(sol.t[-1]) if sol.t.size else t0
            y_fail = np.asarray(sol.y[:, -1], dtype=np.float64) if sol.t.size else y0
    bar.close()
    meta["wall_time_s"] = _time.perf_counter() - wall
    meta["rhs_calls"] = calls[0]
    T = np.concatenate(times)
    Y = np.concatenate(states, axis=1).T
    m = T.size
    nq = plant.nq
    Q = np.zeros((m, nq))
    V = Y[:, nv : 2 * nv].copy() if m else np.zeros((0, nv))
    TAU = np.zeros((m, nv))
    TAUC = np.zeros((m, nv))
    QR = np.zeros((m, nq))
    VR = np.zeros((m, nv))
    AR = np.zeros((m, nv))
    E = np.zeros((m, nv))
    TD = np.zeros((m, nv))
    TH = np.zeros((m, nv))
    S = np.zeros((m, nv))
    extra: dict[str, FloatArray] = {}
    for k in range(m):
        theta, v, xc = Y[k, :nv], Y[k, nv : 2 * nv], Y[k, 2 * nv :]
        q = theta.copy() if euclid else cfg(theta)
        ref = ref_at(T[k])
        tau, _ = ctrl.cont_step(T[k], xc, q, v, ref)
        TAUC[k] = ctrl.signals.get("tau_cmd", tau)
        Q[k], TAU[k], QR[k], VR[k], AR[k] = q, tau, ref[0], ref[1], ref[2]
        E[k] = plant.difference_unchecked(q, ref[0])
        TD[k] = dist(T[k], q, v)
        sig = ctrl.signals
        TH[k] = sig.get("tau_hat", 0.0)
        S[k] = sig.get("s", 0.0)
        for key in ("dalpha_e", "bracket", "u"):
            if key in sig:
                extra.setdefault(key, np.zeros((m, nv)))[k] = sig[key]
        if failure is None:
            why = _diverged(q, v, tau, max_speed, plant)
            if why is not None:
                failure, m, t_fail, y_fail = why, k + 1, float(T[k]), Y[k]
                break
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
    if failure is not None:
        result.metadata.update(status="diverged", diverged_at_s=t_fail, divergence=failure)
        theta_f, vf_arr = y_fail[:nv], y_fail[nv : 2 * nv]
        qf = (theta_f if euclid else cfg(theta_f)).tolist()
        vf = vf_arr.tolist()
        raise SimulationDiverged(t_fail, failure, qf, vf, result)
    return result
