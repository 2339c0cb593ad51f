"""The paper's simulation case (section 4) and its Table 1, as a library function.

The paper's numbers in :data:`PAPER_TABLE1` are *targets to compare against*; every number
fnftsm reports is computed by a simulation. Every assumption the paper leaves open is an
argument of :func:`run_table1` and is reported with the table (see docs/reproduction.md):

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

import numpy as np

from fnftsm import metrics
from fnftsm.control.methods import FOMCON_BAND
from fnftsm.control.registry import get_controller, resolve_name
from fnftsm.disturbance import MeasurementNoise
from fnftsm.dynamics import RobotModel, load_robot
from fnftsm.errors import ParameterError
from fnftsm.result import Result
from fnftsm.studies.case import Case

#: Table 1 of the paper (targets, not outputs): per method, [joint 1, joint 2].
PAPER_TABLE1: dict[str, dict[str, list[float]]] = {
    "method1": {"first_reach_s": [0.41, 0.39], "rmse_after_2s_rad": [2.66e-5, 8.86e-5]},
    "method2": {"first_reach_s": [2.11, 2.13], "rmse_after_2s_rad": [2.52e-3, 3.11e-3]},
    "method3": {"first_reach_s": [1.32, 1.35], "rmse_after_2s_rad": [1.69e-4, 1.71e-4]},
}

METHODS = ("method1", "method2", "method3")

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
    if name != "method2":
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
    base.setdefault("metric_t0", min(2.0, float(base["duration"])))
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
    from fnftsm.errors import SimulationDiverged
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
            raise SimulationDiverged(div["time_s"], div["check"], result.q[-1].tolist(), result.v[-1].tolist(), result)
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


_METHOD2_OPTIONS = {"lam", "gamma", "k1", "k2", "k3", "eps", "observer", "torque_limit"}


def _options_for(name: str, options: dict[str, Any] | None) -> dict[str, Any]:
    if not options:
        return {}
    if name == "method2":
        return {k: v for k, v in options.items() if k in _METHOD2_OPTIONS}
    return {k: v for k, v in options.items() if k not in {"lam", "gamma"}}


def table_rows(result: Result, tol: float = 0.01, t0: float = 2.0) -> dict[str, list[float | None]]:
    """Table 1's rows for one result: first reach, settling time [s], RMSE after t0 [rad], per joint."""

    def clean(x: Any) -> list[float | None]:
        return [None if not np.isfinite(v) else float(v) for v in np.asarray(x, dtype=float)]

    return {
        "first_reach_s": clean(metrics.first_reach_time(result, tol)),
        "settling_s": clean(metrics.settling_time(result, tol)),
        "rmse_after_2s_rad": clean(metrics.rmse(result, t0)),
    }


#: Defaults of the paper case's open choices (the keyword arguments of :func:`run_paper_case`).
CASE_DEFAULTS: dict[str, Any] = {
    "mode": "continuous",
    "duration": 10.0,
    "dt": 1e-3,
    "c": 50.0,
    "band": None,
    "oustaloup_order": 5,
    "semantics": "rl",
    "initial_state": "q1_dq1_q2_dq2",
    "torque_limit": None,
    "noise": None,
    "controller_options": None,
}


def run_table1(
    *, progress: bool = False, executor: Any = "serial", max_workers: int | None = None, **options: Any
) -> tuple[dict[str, Any], dict[str, Result]]:
    """Run the three methods and build Table 1 (``table1.json`` layout) plus the results.

    Args:
        progress: show progress of each run.
        executor: where the three runs go: ``"serial"`` (this process, default), ``"process"`` (a pool
            of ``max_workers`` processes), ... as for :func:`run_paper_cases`; the numbers are the same.
        max_workers: workers of the ``"process"`` or ``"dask"`` executor (None: one per core, at most 3).
        **options: the open choices of :func:`run_paper_case` (``mode``, ``duration``, ``dt``, ``c``,
            ``band``, ``oustaloup_order``, ``semantics``, ``initial_state``, ``torque_limit``,
            ``noise``); defaults in :data:`CASE_DEFAULTS`.

    Returns:
        ``(table, results)``: ``table`` has ``assumptions``, ``paper`` and ``methods``.
    """
    opts = _table1_options(options)
    cases = table1_cases(**opts)
    results = run_paper_cases(
        cases, opts["initial_state"], executor=executor, max_workers=max_workers, progress=progress
    )
    return table1_from_results(results, **opts), results


def _table1_options(options: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(CASE_DEFAULTS))
    if unknown:
        raise ParameterError(f"unknown option(s) {', '.join(unknown)}; valid: {', '.join(CASE_DEFAULTS)}")
    return {**CASE_DEFAULTS, **options}


def table1_cases(**options: Any) -> dict[str, Case]:
    """The three methods' cases of Table 1 under ``options`` (:data:`CASE_DEFAULTS` for the others)."""
    opts = _table1_options(options)
    choices = {k: v for k, v in opts.items() if k != "initial_state"}
    return {name: table1_case(name, initial_state=opts["initial_state"], **choices) for name in METHODS}


def table1_from_results(results: dict[str, Result], **options: Any) -> dict[str, Any]:
    """Table 1 (``table1.json`` layout: ``assumptions``, ``paper``, ``methods``, ``diagnostics``) from the runs."""
    opts = _table1_options(options)
    mode, duration, dt, c = opts["mode"], opts["duration"], opts["dt"], opts["c"]
    band, oustaloup_order, semantics = opts["band"], opts["oustaloup_order"], opts["semantics"]
    initial_state, torque_limit, noise = opts["initial_state"], opts["torque_limit"], opts["noise"]
    m1 = results["method1"].metadata["controller_params"]
    q0, v0 = INITIAL_STATE_READINGS[initial_state]
    table: dict[str, Any] = {
        "assumptions": {
            "mode": mode,
            "duration_s": duration,
            "control_period_s": dt if mode == "sampled" else None,
            "ndo_gain": c,
            "observer": "momentum form of eq. (18), L = c I",
            "fractional_scheme": m1.get("fractional_scheme", "oustaloup"),
            "semantics": semantics,
            "oustaloup_band_rad_s": m1.get("oustaloup_band_rad_s", list(band or FOMCON_BAND)),
            "oustaloup_order": oustaloup_order,
            "initial_state_q1_dq1_q2_dq2": [q0[0], v0[0], q0[1], v0[1]],
            "initial_state_reading": initial_state,
            "disturbance": "3 sin(2 pi t) N m on each joint",
            "nominal_equals_true": True,
            "first_reach": "first time |e| <= 0.01 rad (the paper's 'adjustment time')",
            "settling": "time after which |e| stays <= 0.01 rad (last exit from the band)",
            "rmse_window": "t >= 2 s",
            "torque_limit_Nm": None
            if torque_limit is None
            else np.broadcast_to(
                np.asarray(
                    load_robot("two_link", geometry=False).effort_limit if torque_limit == "urdf" else torque_limit,
                    dtype=float,
                ),
                (2,),
            ).tolist(),
            "noise": None if noise is None else noise.to_dict(),
            "correct_terminal_derivative": "b q/p |e|^(q/p-1) e' (the paper's extra sign(e) dropped)",
            "controller_options": opts["controller_options"],
        },
        "paper": PAPER_TABLE1,
        "methods": {name: table_rows(r) for name, r in results.items()},
        "diagnostics": {
            name: {
                "peak_requested_torque_Nm": np.abs(r.tau_cmd).max(axis=0).tolist(),
                "peak_applied_torque_Nm": np.abs(r.tau).max(axis=0).tolist(),
                "saturation_fraction": metrics.saturation_fraction(r).tolist(),
            }
            for name, r in results.items()
        },
    }
    return table


def _fmt(x: float | None, sci: bool) -> str:
    if x is None:
        return "never"
    return f"{x:.3g}" if sci else f"{x:.3f}"


def format_table1(table: dict[str, Any], title: str = "Table 1") -> str:
    """Markdown table: each entry as measured | paper | ratio, per joint, plus settling times."""
    rows = [
        ("first reach |e|<=0.01 rad, joint 1 [s]", "first_reach_s", 0, False),
        ("first reach |e|<=0.01 rad, joint 2 [s]", "first_reach_s", 1, False),
        ("RMSE after 2 s, joint 1 [rad]", "rmse_after_2s_rad", 0, True),
        ("RMSE after 2 s, joint 2 [rad]", "rmse_after_2s_rad", 1, True),
        ("settling (last exit), joint 1 [s]", "settling_s", 0, False),
        ("settling (last exit), joint 2 [s]", "settling_s", 1, False),
    ]
    head = "| " + title + " | " + " | ".join(f"{m} (fnftsm / paper / ratio)" for m in METHODS) + " |"
    lines = [head, "|---|" + "---|" * len(METHODS)]
    for label, key, j, sci in rows:
        cells = []
        for m in METHODS:
            ours = table["methods"][m][key][j]
            paper = PAPER_TABLE1[m].get(key)
            if paper is None:
                cells.append(f"{_fmt(ours, sci)} / - / -")
            else:
                ratio = "-" if ours is None else f"{ours / paper[j]:.2f}"
                cells.append(f"{_fmt(ours, sci)} / {_fmt(paper[j], sci)} / {ratio}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ranking_holds(table: dict[str, Any]) -> dict[str, bool]:
    """Whether method 1 < method 3 < method 2 holds on each row of Table 1 (per joint)."""
    out: dict[str, bool] = {}
    for key in ("first_reach_s", "rmse_after_2s_rad"):
        for j in range(2):
            vals = [table["methods"][m][key][j] for m in ("method1", "method3", "method2")]
            out[f"{key}[{j}]"] = all(v is not None for v in vals) and vals[0] < vals[1] < vals[2]
    return out


REALISTIC_NOISE = MeasurementNoise(q_std=1e-4, v_std=1e-2, seed=1)
"""Sensor noise of the realistic study: a 16-bit absolute encoder (~1e-4 rad) and a filtered velocity
estimate (~1e-2 rad/s)."""


def realistic_options(duration: float = 10.0, **kwargs: Any) -> dict[str, Any]:
    """The options of :func:`run_table1` for the realistic table (1 kHz, URDF limits, noise unless given)."""
    kwargs.setdefault("noise", REALISTIC_NOISE)
    return {"mode": "sampled", "duration": duration, "dt": 1e-3, "torque_limit": "urdf", **kwargs}


def run_realistic(
    duration: float = 10.0,
    *,
    progress: bool = False,
    executor: Any = "serial",
    max_workers: int | None = None,
    **kwargs: Any,
) -> tuple[dict[str, Any], dict[str, Result]]:
    """The paper case under realistic conditions: 1 kHz sampled data, the URDF's effort limits, noise.

    The URDF's limits (800 / 400 N m) are 1.5 and 1.8 times the peak torque inverse dynamics needs
    along the reference (541 / 222 N m).
    """
    opts = realistic_options(duration, **kwargs)
    return run_table1(progress=progress, executor=executor, max_workers=max_workers, **opts)


def run_tables(
    *,
    realistic: bool = True,
    progress: bool = False,
    executor: Any = "serial",
    max_workers: int | None = None,
    **options: Any,
) -> tuple[dict[str, Any], dict[str, Result], dict[str, Any] | None]:
    """Table 1 under ``options`` and (``realistic``) the realistic table of the same choices, in one batch.

    The six runs go to one executor together (the longest first), so that on a pool the short
    sampled-data runs fill the workers while the continuous-time ones finish; each table is the one
    :func:`run_table1` and :func:`run_realistic` give.

    Returns:
        ``(table, results, realistic_table)``; ``realistic_table`` is None without ``realistic``.
    """
    opts = _table1_options(options)
    real_opts = realistic_options(
        opts["duration"], c=opts["c"], semantics=opts["semantics"], initial_state=opts["initial_state"]
    )
    cases = {f"table1/{k}": c for k, c in table1_cases(**opts).items()}
    if realistic:
        cases.update({f"realistic/{k}": c for k, c in table1_cases(**real_opts).items()})
    runs = run_paper_cases(cases, opts["initial_state"], executor=executor, max_workers=max_workers, progress=progress)
    results = {k.split("/", 1)[1]: r for k, r in runs.items() if k.startswith("table1/")}
    table = table1_from_results(results, **opts)
    if not realistic:
        return table, results, None
    real = {k.split("/", 1)[1]: r for k, r in runs.items() if k.startswith("realistic/")}
    return table, results, table1_from_results(real, **real_opts)


def report(table: dict[str, Any], realistic: dict[str, Any] | None = None) -> str:
    """The text the example and ``python -m fnftsm table1`` print: tables, assumptions, ranking."""
    lines = [format_table1(table, "Table 1 (paper case)"), "", "Assumptions (the paper leaves these open):"]
    lines += [f"  {k}: {v}" for k, v in table["assumptions"].items()]
    ranking = ranking_holds(table)
    lines += ["", f"Ranking method 1 < method 3 < method 2 on every row: {all(ranking.values())} {ranking}"]
    if realistic is not None:
        lines += [
            "",
            format_table1(realistic, "Realistic: 1 kHz, |tau| <= 800/400 N m, noise"),
        ]
        for name, d in realistic.get("diagnostics", {}).items():
            peak = max(d["peak_requested_torque_Nm"])
            sat = ", ".join(f"{100 * f:.0f} %" for f in d["saturation_fraction"])
            lines.append(f"  {name}: peak requested torque {peak:.3g} N m, samples saturated per joint {sat}")
        lines += [
            "  The Riemann–Liouville kick of e(0) != 0 asks far more than the limits at the first samples and",
            "  saturates, so convergence is slower; velocity noise through D^(1-alpha)(a e') with saturation",
            "  sets the floor under the RMSE.",
        ]
    return "\n".join(lines)
