"""Sampled-data mode: the controller at its period (zero-order hold), the plant by RK4 steps in between.

Each period logs one packed row ``[q, v, tau, the controller's signals]``; :func:`sampled_result`
unpacks the rows into a :class:`~fnftsm.result.Result`.
"""

from __future__ import annotations

import math
import time as _time
from collections import deque
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fnftsm._interrupts import STOP
from fnftsm._progress import Progress
from fnftsm.disturbance import MeasurementNoise
from fnftsm.errors import ParameterError
from fnftsm.result import Result
from fnftsm.simulation.diagnosis import MAX_COORDINATE, diverged
from fnftsm.simulation.run import Run, end_run, run_result

if TYPE_CHECKING:  # the integrator compiles with numba: imported when a sampled run starts, not by `import fnftsm`
    from fnftsm.dynamics.integrator import PlantIntegrator

__all__ = ["plant_integrator", "sampled_result", "simulate_sampled"]

FloatArray = NDArray[np.float64]


def plant_integrator(run: Run, h: float, substeps: int, scheme: str) -> PlantIntegrator:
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


def simulate_sampled(
    run: Run, h: float, substeps: int, noise: MeasurementNoise | None, delay: int, plant_step: PlantIntegrator
) -> Result:
    """Run the zero-order-hold loop: the controller once per period ``h``, the plant by ``plant_step``."""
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
    stop = STOP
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
                failure = diverged(q, v, tau, max_speed, plant)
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
    result = sampled_result(run, T, LOG, QR, VR, AR, names, k_done, substeps, plant_step)
    t_last = float(T[k_done - 1]) if k_done else t0
    failed = None if failure is None else (t_last, failure, result.q[-1].tolist(), result.v[-1].tolist())
    return end_run(result, failed, t_last if interrupted else None)


def sampled_result(
    run: Run,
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
    E = plant.differences_unchecked(Q, QR[:kd])
    if plant_step.grid is not None:
        TD = plant_step.grid[0][: (kd - 1) * substeps + 1 : substeps].copy() if kd else np.zeros((0, nv))
    else:
        TD = np.array([dist(T[i], Q[i], V[i]) for i in range(kd)]).reshape(kd, nv)
    return run_result(
        run, sig, t=T[:kd], q=Q, v=V, tau=TAU, q_ref=QR[:kd], v_ref=VR[:kd], a_ref=AR[:kd], e=E, tau_dist=TD
    )
