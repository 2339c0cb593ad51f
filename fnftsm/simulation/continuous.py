"""Continuous-time mode: the controller's states integrated with the plant by ``solve_ivp``.

The right-hand side runs state by state (:func:`single_rhs`, the reference form) or batched
over the columns of a finite-difference Jacobian (:func:`batched_rhs`); the logged signals are
recomputed from the solver's output afterwards (:func:`log_single`, :func:`log_batched`).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._interrupts import STOP
from fnftsm._progress import Progress
from fnftsm.errors import ParameterError
from fnftsm.result import Result
from fnftsm.simulation.diagnosis import first_divergence
from fnftsm.simulation.run import Run, end_run, run_result

__all__ = ["batched_rhs", "log_batched", "log_single", "simulate_continuous", "single_rhs"]

FloatArray = NDArray[np.float64]


class _Stop(Exception):
    """Raised inside the ODE right-hand side when the state or the torque becomes non-finite."""

    def __init__(self, t: float, y: FloatArray, reason: str) -> None:
        super().__init__(reason)
        self.t, self.y, self.reason = t, y, reason


def _latch(fired: Callable[[], bool]) -> Callable[[float, FloatArray], float]:
    """A terminal ``solve_ivp`` event that turns at the first solver step where ``fired()`` holds.

    From then on it is ``t_seen - t``, continuous in t, so that the solver's root search lands on that
    step's end (``fired`` is not asked again).
    """
    t_seen = [math.inf]

    def event(t: float, y: FloatArray) -> float:
        if t_seen[0] == math.inf:
            if not fired():
                return 1.0
            t_seen[0] = t
        return t_seen[0] - t

    event.terminal = True  # type: ignore[attr-defined]
    return event


def simulate_continuous(run: Run, log_dt: float, method: str, rtol: float, atol: float, max_steps: int) -> Result:
    """Integrate the plant and the controller's states together with ``solve_ivp``; log every ``log_dt``.

    The run stops as diverged after ``max_steps`` solver steps (a terminal event counts them).
    """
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
    ctrl.cont_step(t0, xc0, q_init, v_init, ref_at(t0))
    missing = [name for name in ctrl.signal_names if name not in ctrl.signals]
    if missing:
        raise ParameterError(
            f"{ctrl.name} declares the signals {', '.join(missing)} in signal_names, but its continuous-time law "
            "(cont_step) does not set them in .signals; set them there or simulate with mode='sampled'"
        )
    y0 = np.concatenate([theta0, v_init, xc0])
    t_end = t0 + duration
    bar = Progress(100, progress, f"simulate {ctrl.name} (continuous)", "%")
    # Batched: the solver hands the right-hand side all columns of a finite-difference Jacobian at once
    # (vectorized=True) and the log is computed in one pass; state by state is the reference form.
    reason = ctrl.cont_batch_reason() if ctrl.cont_fast else "cont_fast = False"
    batched = reason is None
    meta["continuous_evaluation"] = "batched" if batched else f"state by state ({reason})"
    rhs, calls = (batched_rhs if batched else single_rhs)(run, ref_at, bar)

    def too_fast(t: float, y: FloatArray) -> float:
        return max_speed - float(np.max(np.abs(y[nv : 2 * nv])))

    too_fast.terminal = True  # type: ignore[attr-defined]
    interrupted = _latch(lambda: STOP.signal is not None)  # SIGINT/SIGTERM: the flag of STOP
    # The solver evaluates each event once per accepted step (and in a root search only once it has
    # turned): a count of the calls is a count of the steps.
    steps = [0]

    def over_budget() -> bool:
        steps[0] += 1
        return steps[0] > max_steps

    n_log = round(duration / log_dt) + 1
    t_eval = np.minimum(t0 + log_dt * np.arange(n_log), t_end)
    failure: str | None = None
    t_fail, y_fail = t0, y0

    def integrate(t_stop: float, te: FloatArray) -> Any:
        steps[0] = 0
        with np.errstate(over="ignore", invalid="ignore"):
            return solve_ivp(
                rhs,
                (t0, t_stop),
                y0,
                method=method,
                t_eval=te,
                rtol=rtol,
                atol=atol,
                events=(too_fast, interrupted, _latch(over_budget)),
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
            hit = 0 if sol.t_events[0].size else 2
            failure = (
                f"|v| exceeded max_speed = {max_speed:g}"
                if hit == 0
                else f"the ODE solver needed more than max_steps = {max_steps:,} steps (the closed loop is too fast "
                "for it: lower the gains, or raise max_steps)"
            )
            t_fail, y_fail = float(sol.t_events[hit][0]), np.asarray(sol.y_events[hit][0], dtype=np.float64)
        elif failure is None and sol.status < 0:
            failure = f"the ODE solver failed: {sol.message}"
            t_fail = float(sol.t[-1]) if sol.t.size else t0
            y_fail = np.asarray(sol.y[:, -1], dtype=np.float64) if sol.t.size else y0
    bar.set(round(100 * (float(times[-1][-1]) - t0) / duration))  # the time integrated: all of it, or to the stop
    bar.close()
    meta["wall_time_s"] = _time.perf_counter() - wall
    meta["solver_steps"] = min(steps[0], max_steps)
    meta["rhs_calls"] = calls[0]
    meta["rhs_batches"] = calls[1]
    T = np.concatenate(times)
    Y = np.concatenate(states, axis=1).T
    with np.errstate(over="ignore", invalid="ignore"):  # samples past a divergence may overflow
        log = (log_batched if batched else log_single)(run, T, Y, ref_at)
    m = T.size
    V = Y[:, nv : 2 * nv].copy() if m else np.zeros((0, nv))
    if failure is None:
        k_bad = first_divergence(log["q"], V, log["tau"], max_speed, plant)
        if k_bad is not None:
            failure, m, t_fail, y_fail = k_bad[1], k_bad[0] + 1, float(T[k_bad[0]]), Y[k_bad[0]]
    fields = {k_: log[k_][:m] for k_ in _LOG_KEYS}
    result = run_result(run, {k_: a_[:m] for k_, a_ in log["signals"].items()}, t=T[:m], v=V[:m], **fields)
    failed = None
    if failure is not None:
        theta_f, vf = y_fail[:nv], y_fail[nv : 2 * nv]
        failed = (t_fail, failure, (theta_f if euclid else cfg(theta_f)).tolist(), vf.tolist())
    return end_run(result, failed, (float(result.t[-1]) if m else t0) if was_interrupted else None)


#: The arrays a log holds besides the controller's declared signals (``"signals"``: name -> (N, nv)).
_LOG_KEYS = ("q", "tau", "q_ref", "v_ref", "a_ref", "e", "tau_dist")


def single_rhs(run: Run, ref_at: Callable[[float], Any], bar: Progress) -> tuple[Any, list[int]]:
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


def batched_rhs(run: Run, ref_at: Callable[[float], Any], bar: Progress) -> tuple[Any, list[int]]:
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
    single, _ = single_rhs(run, ref_at, bar)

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


def log_single(run: Run, T: FloatArray, Y: FloatArray, ref_at: Callable[[float], Any]) -> dict[str, Any]:
    """The logged signals, re-running ``cont_step`` at each sample (the reference form)."""
    plant, ctrl, dist = run.plant, run.ctrl, run.dist
    nv, nq, euclid, cfg = plant.nv, plant.nq, plant.is_euclidean, plant.configuration
    m = T.size
    out: dict[str, Any] = {key: np.zeros((m, nq if key in ("q", "q_ref") else nv)) for key in _LOG_KEYS}
    logged = {key: np.zeros((m, nv)) for key in ctrl.signal_names}
    for k in range(m):
        theta, v, xc = Y[k, :nv], Y[k, nv : 2 * nv], Y[k, 2 * nv :]
        q = theta.copy() if euclid else cfg(theta)
        ref = ref_at(T[k])
        tau, _ = ctrl.cont_step(T[k], xc, q, v, ref)
        out["q"][k], out["tau"][k], out["q_ref"][k], out["v_ref"][k], out["a_ref"][k] = q, tau, ref[0], ref[1], ref[2]
        out["e"][k] = plant.difference_unchecked(q, ref[0])
        out["tau_dist"][k] = dist(T[k], q, v)
        for key, column in logged.items():
            column[k] = ctrl.signals[key]
    out["signals"] = logged
    return out


def log_batched(run: Run, T: FloatArray, Y: FloatArray, ref_at: Callable[[float], Any]) -> dict[str, Any]:
    """The logged signals in one pass over all samples (``cont_step_many``, ``evaluate_many``)."""
    plant, ctrl, dist, reference = run.plant, run.ctrl, run.dist, run.reference
    nv, euclid, cfg = plant.nv, plant.is_euclidean, plant.configuration
    m = T.size
    if m == 0:
        return log_single(run, T, Y, ref_at)
    theta, V, X = Y[:, :nv], Y[:, nv : 2 * nv], Y[:, 2 * nv :]
    Q = theta.copy() if euclid else np.array([cfg(row) for row in theta])
    QR, VR, AR = reference.evaluate_many(T)
    if not euclid:
        QR = np.array([cfg(row) for row in QR])
    tau, _ = ctrl.cont_step_many(T, np.ascontiguousarray(X), Q, V, (QR, VR, AR))
    sig = ctrl.signals
    E = plant.differences_unchecked(Q, QR)
    if dist.time_only:
        TD = np.asarray(dist.evaluate_many(T), dtype=np.float64)
    else:
        TD = np.array([dist(float(T[k]), Q[k], V[k]) for k in range(m)])
    return {
        "q": Q,
        "tau": tau,
        "q_ref": QR,
        "v_ref": VR,
        "a_ref": AR,
        "e": E,
        "tau_dist": TD,
        "signals": {key: np.broadcast_to(sig[key], (m, nv)).copy() for key in ctrl.signal_names},
    }
