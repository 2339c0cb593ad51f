"""``simulate``: one closed-loop run, sampled data (zero-order hold, RK4 plant) or continuous time (solve_ivp).

``simulate`` returns a :class:`~fnftsm.result.Result` and never plots. A run that leaves the
admissible region raises :class:`~fnftsm.errors.SimulationDiverged` carrying the partial result.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._interrupts import STOP
from fnftsm._validation import as_vector, positive_scalar
from fnftsm.control.controller import Controller
from fnftsm.disturbance import Disturbance, MeasurementNoise
from fnftsm.dynamics import RobotModel
from fnftsm.errors import FnftsmWarning, ParameterError, ReferenceLimitWarning, ShapeError
from fnftsm.reference import Reference
from fnftsm.result import Result
from fnftsm.simulation.checks import check_run
from fnftsm.simulation.continuous import simulate_continuous
from fnftsm.simulation.diagnosis import MAX_SPEED, MAX_STEPS_PER_S
from fnftsm.simulation.run import Run, as_disturbance, run_metadata, torque_limit_of
from fnftsm.simulation.sampled import plant_integrator, simulate_sampled

__all__ = ["simulate"]

FloatArray = NDArray[np.float64]


#: Reference samples checked against the position limits before a run (evenly spaced over it).
LIMIT_CHECK_SAMPLES = 501


def warn_outside_limits(plant: RobotModel, reference: Reference, t0: float, duration: float) -> None:
    """Warn (:class:`~fnftsm.errors.ReferenceLimitWarning`) when the reference leaves the plant's limits.

    Position limits and the URDF's velocity limits: the simulated plant has no joint stops, so such a
    run tracks a motion the robot cannot make; the check samples the reference at
    :data:`LIMIT_CHECK_SAMPLES` times over the run.
    """
    ts = np.linspace(t0, t0 + duration, LIMIT_CHECK_SAMPLES)
    q, v, _ = reference.evaluate_many(ts)
    for what, found, fix in (
        ("position", plant.limit_violation(q), "centre it inside the limits (robot.reference_posture())"),
        ("velocity", plant.velocity_violation(v), "slow it down (lower its frequency)"),
    ):
        if found is None:
            continue
        u, others = found["unit"], [n for n in found["joints"] if n != found["joint"]]
        also = f"; also {', '.join(map(repr, others))}" if others else ""
        warnings.warn(
            f"the reference leaves the {what} limits of joint {found['joint']!r} ([{found['lower']:.4g}, "
            f"{found['upper']:.4g}] {u}) for {100 * found['fraction']:.0f} % of the run (first at "
            f"t = {ts[found['first_index']]:.4g} s, furthest at {found['worst']:.4g} {u}){also}; {fix} or reduce "
            "its amplitude (fnftsm.reference.amplitude_within with the robot's limits)",
            ReferenceLimitWarning,
            stacklevel=3,
        )


def _short(value: Any) -> str:
    """``repr(value)`` cut to one short line, with its type."""
    text = " ".join(repr(value).split())
    return f"{text[:60]}{'...' if len(text) > 60 else ''} ({type(value).__name__})"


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
    max_steps: int | None = None,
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
        torque_limit: None, ``"urdf"`` (the plant's effort limits) or limits [N m], ``inf`` for a joint
            without one (default: the controller's own limit); the controller is told the same limit
            (``step_unchecked``) so that its observer sees the applied torque.
        noise: Gaussian measurement noise on q and v (sampled mode only).
        delay: measurement delay in whole control periods (sampled mode only).
        log_dt: logging period [s] (continuous mode; default 1e-3 s).
        method: ``solve_ivp`` method (continuous mode); BDF by default, as the paper case is stiff
            (docs/simulation.md).
        rtol: relative tolerance (continuous mode).
        atol: absolute tolerance (continuous mode).
        max_speed: divergence bound on |v| [rad/s].
        max_steps: the most steps the ODE solver may take (continuous mode); default
            :data:`~fnftsm.simulation.diagnosis.MAX_STEPS_PER_S` per simulated second (at least 10,000).
            A run that needs more stops as diverged: its closed loop is too fast for the solver.
        progress: show progress (tqdm when installed).
        metadata: extra metadata merged into the result's.

    Returns:
        The :class:`Result`, time-major, one row per control period (sampled) or per ``log_dt``.

    Raises:
        SimulationDiverged: non-finite values, |v| > max_speed, |coordinate| > 1e3 or (continuous
            mode) more than ``max_steps`` solver steps; its
            ``result`` holds the run up to that time.
        SimulationInterrupted: KeyboardInterrupt (SIGINT) during a sampled run: it stops at the
            current step; ``result`` holds the completed periods (metadata status "interrupted").
    """
    if not isinstance(plant, RobotModel):
        raise ParameterError(f"plant must be a fnftsm.RobotModel, got {type(plant)!r}")
    if not isinstance(controller, Controller):
        raise ParameterError(
            f"controller = {_short(controller)} is not a fnftsm controller; build one for the robot, e.g. "
            "fnftsm.control.method1(robot, dt=1e-3)"
        )
    if not isinstance(reference, Reference):
        raise ParameterError(
            f"reference = {_short(reference)} is not a fnftsm.reference.Reference; pass one, e.g. "
            "SinusoidReference(home, amplitude=0.3, frequency=0.25)"
        )
    # time grids and the memory estimate, before anything is allocated
    check_run(
        plant=plant, controller=controller, disturbance=disturbance, duration=duration, mode=mode, dt=dt,
        substeps=substeps, delay=delay, log_dt=log_dt, rtol=rtol, atol=atol, max_speed=max_speed, t0=t0,
        reference=reference, q0=q0, max_steps=max_steps,
    )  # fmt: skip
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
    dist = as_disturbance(disturbance, plant.nv)
    d0 = np.asarray(dist(t0, q_init, v_init))
    if d0.shape != (plant.nv,):
        raise ShapeError("disturbance(t, q, v)", (plant.nv,), d0.shape, "return one torque [N m] per joint")
    lim = torque_limit_of(torque_limit, plant)
    warn_outside_limits(plant, reference, t0, duration)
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
    stop = contextlib.ExitStack()  # holds the stop request while the loop runs (installs nest: see StopRequest)
    try:
        meta = run_metadata(plant, controller, reference, dist, mode, duration, t0, q_init, v_init, lim)
        run = Run(plant, controller, reference, duration, t0, q_init, v_init, dist, lim, max_speed, progress, meta)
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
            plant_step = plant_integrator(run, h, int(substeps), integrator)
            meta.update(
                dt_s=h,
                substeps=int(substeps),
                delay_samples=int(delay),
                noise=None if noise is None else noise.to_dict(),
                **plant_step.metadata(),
                **(metadata or {}),
            )
            stop.callback(STOP.install().restore)  # SIGINT/SIGTERM stop the loop at the current step
            return simulate_sampled(run, h, int(substeps), noise, int(delay), plant_step)
        if mode == "continuous":
            if noise is not None or delay:
                raise ParameterError("noise and delay are sampled-data effects; use mode='sampled' for them")
            ld = 1e-3 if log_dt is None else positive_scalar("log_dt", log_dt, "[s]")
            controller.torque_limit = lim  # continuous time saturates to the controller's own limit
            steps = max(10_000, math.ceil(MAX_STEPS_PER_S * duration)) if max_steps is None else int(max_steps)
            meta.update(log_dt_s=ld, integrator=method, rtol=rtol, atol=atol, max_steps=steps, **(metadata or {}))
            stop.callback(STOP.install().restore)  # SIGINT/SIGTERM end the integration at the current step
            return simulate_continuous(run, ld, method, rtol, atol, steps)
        raise ParameterError(f"mode = {mode!r} must be 'sampled' or 'continuous'")
    finally:
        stop.close()
        controller.torque_limit = previous_limit
