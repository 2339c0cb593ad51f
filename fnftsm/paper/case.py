"""The paper's simulation case (section 4): its data, its open choices, and running it.

The paper's numbers in :data:`PAPER_TABLE1` are *targets to compare against*; every number
fnftsm reports is computed by a simulation. Every assumption the paper leaves open is an
argument of :func:`fnftsm.paper.run_table1` and is reported with the table (see docs/reproduction.md):

- mode: continuous time (controller states integrated with the plant, as the paper's
  MATLAB/FOMCON run) or sampled data,
- duration T = 10 s (the paper does not give it),
- initial state "[q1 q2 q3 q4] = [0 3 1 0]" read as [q1, q1', q2, q2'] (default) or
  [q1, q2, q1', q2'],
- observer gain c = 50 1/s (momentum form), Oustaloup band [1e-3, 1e3] rad/s, N = 5,
  Riemann–Liouville semantics (FOMCON's filters start at rest),
- tau_d = 3 sin(2 pi t) applied to each joint, nominal model = true model,
- "adjustment time" read as the first time |e| <= 0.01 rad; the settling time (last exit
  from the band) is reported beside it.
"""

from __future__ import annotations

from typing import Any

from fnftsm.control.registry import get_controller, paper_methods, resolve_name
from fnftsm.disturbance import MeasurementNoise
from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError
from fnftsm.metrics import default_metric_t0
from fnftsm.result import Result
from fnftsm.studies.case import Case

__all__ = [
    "INITIAL_STATE_READINGS",
    "METHODS",
    "PAPER_TABLE1",
    "paper_case",
    "paper_controller",
    "paper_params",
    "run_paper_case",
    "run_paper_cases",
    "table1_case",
]

#: Table 1 of the paper (targets, not outputs): per method, [joint 1, joint 2].
PAPER_TABLE1: dict[str, dict[str, list[float]]] = {
    "method1": {"first_reach_s": [0.41, 0.39], "rmse_after_2s_rad": [2.66e-5, 8.86e-5]},
    "method2": {"first_reach_s": [2.11, 2.13], "rmse_after_2s_rad": [2.52e-3, 3.11e-3]},
    "method3": {"first_reach_s": [1.32, 1.35], "rmse_after_2s_rad": [1.69e-4, 1.71e-4]},
}

METHODS = paper_methods()

#: Readings of the paper's initial state "[q1 q2 q3 q4] = [0 3 1 0]" -> (q0, v0).
INITIAL_STATE_READINGS: dict[str, tuple[list[float], list[float]]] = {
    "q1_dq1_q2_dq2": ([0.0, 1.0], [3.0, 0.0]),  # the textbook two-link S-function ordering (default)
    "q1_q2_dq1_dq2": ([0.0, 3.0], [1.0, 0.0]),
}


def paper_params(
    name: str,
    *,
    c: float = 50.0,
    band: tuple[float, float] | None = None,
    oustaloup_order: int = 5,
    semantics: str = "rl",
    scheme: str = "oustaloup",
    controller_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Factory keywords of one of the paper's methods with the paper's gains and the given open choices."""
    name = resolve_name(name)
    if name not in METHODS:
        raise ParameterError(f"method {name!r} is not one of the paper's methods {', '.join(METHODS)}")
    params: dict[str, Any] = {"c": c}
    if get_controller(name).scheme_options is not None:  # the fractional methods
        params.update(oustaloup_order=oustaloup_order, semantics=semantics, scheme=scheme)
        if band is not None:
            params.update(band=list(band), surface_band=list(band))
    params.update(_options_for(name, controller_options))
    return params


def paper_controller(name: str, robot: RobotModel, dt: float | None, **choices: Any) -> Any:
    """One of the paper's methods with the paper's gains (see :func:`paper_params` for ``choices``)."""
    return get_controller(name).build(robot, dt, **paper_params(name, **choices))


def paper_case(controller: str = "method1", *, initial_state: str = "q1_dq1_q2_dq2", **overrides: Any) -> Case:
    """The paper's case (section 4) as a :class:`~fnftsm.studies.Case`: the one place it is assembled.

    The paper's arm, ``q_ref = (cos πt, sin πt)``, ``tau_d = 3 sin(2πt)`` [N m] on each joint, the
    initial state of ``initial_state`` (:data:`INITIAL_STATE_READINGS`), T = 10 s, continuous time
    (the paper's FOMCON run; pass ``mode="sampled", dt=1e-3`` for 1 kHz sampled data).

    Args:
        controller: any registered controller name.
        initial_state: reading of the paper's "[q1 q2 q3 q4] = [0 3 1 0]".
        **overrides: any other :class:`~fnftsm.studies.Case` field (``params``, ``duration``, ...).
    """
    if initial_state not in INITIAL_STATE_READINGS:
        raise ParameterError(
            f"initial_state = {initial_state!r} is unknown; readings: {', '.join(INITIAL_STATE_READINGS)}"
        )
    q0, v0 = INITIAL_STATE_READINGS[initial_state]
    mode = overrides.get("mode", "continuous")
    base: dict[str, Any] = {
        "controller": controller,
        "robot": "two_link",
        "reference": {"type": "PaperReference"},
        "disturbance": {"type": "sinusoidal", "amplitude": 3.0, "frequency": 1.0},
        "q0": q0,
        "v0": v0,
        "duration": 10.0,
        "mode": mode,
        "dt": 1e-3 if mode == "sampled" else None,
        "label": resolve_name(controller),
    }
    base.update(overrides)
    base.setdefault("metric_t0", default_metric_t0(float(base["duration"])))
    return Case(**base)


def table1_case(
    name: str,
    *,
    mode: str = "continuous",
    duration: float = 10.0,
    dt: float = 1e-3,
    c: float = 50.0,
    band: tuple[float, float] | None = None,
    oustaloup_order: int = 5,
    semantics: str = "rl",
    initial_state: str = "q1_dq1_q2_dq2",
    torque_limit: Any = None,
    noise: MeasurementNoise | None = None,
    controller_options: dict[str, Any] | None = None,
) -> Case:
    """The paper's case (:func:`paper_case`) for one method with the open choices of Table 1.

    ``controller_options`` go to the method's factory (e.g. ``{"eps": 0.1}``, ``{"paper_literal": True}``,
    ``{"refined": True}``); for method 2 only its own parameters apply.
    """
    params = paper_params(
        name,
        c=c,
        band=band,
        oustaloup_order=oustaloup_order,
        semantics=semantics,
        controller_options=controller_options,
    )
    return paper_case(
        name,
        initial_state=initial_state,
        params=params,
        mode=mode,
        dt=dt if mode == "sampled" else None,
        duration=duration,
        torque_limit=torque_limit,
        noise=noise,
    )


def _paper_metadata(case: Case, initial_state: str) -> dict[str, Any]:
    return {"label": case.controller, "paper_case": True, "initial_state_reading": initial_state}


def run_paper_case(
    name: str,
    *,
    robot: RobotModel | None = None,
    progress: bool = False,
    initial_state: str = "q1_dq1_q2_dq2",
    **choices: Any,
) -> Result:
    """Simulate one method on the paper's case and return the result.

    Args:
        name: the method (any registered controller name).
        robot: the model to run on (plant and nominal alike), or None (the built-in arm).
        progress: show progress.
        initial_state: reading of the paper's "[q1 q2 q3 q4] = [0 3 1 0]".
        **choices: the other open choices of :func:`table1_case` (``mode``, ``duration``, ``dt``, ``c``,
            ``band``, ``oustaloup_order``, ``semantics``, ``torque_limit``, ``noise``, ``controller_options``).
    """
    return _simulate_paper(table1_case(name, initial_state=initial_state, **choices), robot, progress, initial_state)


def run_paper_cases(
    cases: dict[str, Case],
    initial_state: str,
    *,
    executor: Any = "serial",
    max_workers: int | None = None,
    progress: bool = False,
) -> dict[str, Result]:
    """Simulate several paper cases (of :func:`table1_case`), in this process or in parallel.

    ``executor`` and ``max_workers`` as for :func:`fnftsm.studies.run_batch` (``"serial"``,
    ``"process"``, ``"dask"``, ...). Every executor gives the same numbers: each case is built and
    simulated from its description alone, as :func:`run_paper_case` does. A diverged run raises
    :class:`~fnftsm.errors.SimulationDiverged` carrying the partial result, as in serial.
    """
    if executor == "serial":
        return {key: _simulate_paper(case, None, progress, initial_state) for key, case in cases.items()}
    from fnftsm.simulation.diagnosis import diverged_error
    from fnftsm.studies import run_batch

    # the longest runs first, so that the short ones fill the other workers
    order = sorted(cases, key=lambda k: (cases[k].mode != "continuous", cases[k].controller == "method2"))
    study = run_batch([cases[k] for k in order], executor=executor, max_workers=max_workers, keep_results=True)
    results: dict[str, Result] = {}
    for key, record in zip(order, study.records, strict=True):
        result = record["result"]
        result.metadata.update(_paper_metadata(cases[key], initial_state))
        if record["status"] != "complete":
            div = record["divergence"]
            raise diverged_error(div["time_s"], div["check"], result.q[-1].tolist(), result.v[-1].tolist(), result)
        results[key] = result
    return {key: results[key] for key in cases}


def _simulate_paper(case: Case, robot: RobotModel | None, progress: bool, initial_state: str) -> Result:
    """Build and simulate one paper case (on ``robot``, plant and nominal alike, when given)."""
    from fnftsm.studies.worker import build_case

    plant, ctrl, reference, disturbance = build_case(case)
    if robot is not None:
        plant, ctrl = robot, get_controller(case.controller).build(robot, case.dt, **case.params)
    meta = _paper_metadata(case, initial_state)
    return case.simulate(plant, ctrl, reference, disturbance, progress=progress, metadata=meta)


def _options_for(name: str, options: dict[str, Any] | None) -> dict[str, Any]:
    # the controller options that this method's factory accepts (its registry entry's parameters)
    if not options:
        return {}
    accepted = {m: set(get_controller(m).parameters()) for m in METHODS}
    unknown = sorted(set(options) - set().union(*accepted.values()))
    if unknown:
        raise ParameterError(
            f"controller option(s) {', '.join(unknown)} are parameters of none of the paper's methods; "
            f"valid: {', '.join(sorted(set().union(*accepted.values())))}"
        )
    return {k: v for k, v in options.items() if k in accepted[name]}
