"""The paper's Table 1 (first reach and RMSE after 2 s per joint), the realistic table, and their files.

The paper's numbers in :data:`~fnftsm.paper.PAPER_TABLE1` are targets to compare against;
every number here is computed from simulations of :mod:`fnftsm.paper.case`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fnftsm import metrics
from fnftsm._io import atomic_path, atomic_write, atomic_write_json, check_writable
from fnftsm.control.methods import FOMCON_BAND
from fnftsm.disturbance import MeasurementNoise
from fnftsm.dynamics import load_robot
from fnftsm.errors import ParameterError
from fnftsm.paper.case import INITIAL_STATE_READINGS, METHODS, PAPER_TABLE1, run_paper_cases, table1_case
from fnftsm.result import Result
from fnftsm.studies.case import Case

__all__ = [
    "CASE_DEFAULTS",
    "REALISTIC_NOISE",
    "format_table1",
    "ranking_holds",
    "realistic_options",
    "report",
    "run_realistic",
    "run_table1",
    "run_tables",
    "save_table1_outputs",
    "table1_cases",
    "table1_from_results",
    "table_rows",
]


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
    head = "| " + _cell(title) + " | " + " | ".join(f"{m} (fnftsm / paper / ratio)" for m in METHODS) + " |"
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
        lines.append(f"| {_cell(label)} | " + " | ".join(map(_cell, cells)) + " |")
    return "\n".join(lines)


def _cell(text: str) -> str:
    """A Markdown table cell: a ``|`` inside it (as in ``|e|``) is escaped, or it would end the cell."""
    return text.replace("|", "\\|")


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


def save_table1_outputs(
    out: Any, table: dict[str, Any], results: dict[str, Result], realistic: dict[str, Any] | None = None
) -> list[str]:
    """Write ``table1.json``, ``table1.md``, ``fig2_tracking.png`` ... ``fig5_disturbance.png`` and the runs.

    Returns:
        The names of the files written in ``out``.
    """
    from fnftsm.paper import figures

    out = check_writable(out)
    written = ["table1.json", "table1.md"]
    atomic_write_json(out / "table1.json", table)
    md = format_table1(table, "Table 1 (paper case)")
    if realistic is not None:
        md += "\n\n" + format_table1(realistic, "Realistic: 1 kHz, |tau| <= 800/400 N m, noise")
        atomic_write_json(out / "table1_realistic.json", realistic)
        written.append("table1_realistic.json")
    atomic_write(out / "table1.md", md + "\n")
    for name, r in results.items():
        r.save(out / f"{name}.npz")
        written.append(f"{name}.npz")
    labelled = {name.replace("method", "method "): r for name, r in results.items()}
    for fname, fig in (
        ("fig2_tracking.png", figures.plot_tracking(labelled)),
        ("fig3_error.png", figures.plot_error(labelled)),
        ("fig4_control.png", figures.plot_control(results["method1"])),
        ("fig5_disturbance.png", figures.plot_disturbance(results["method1"])),
    ):
        with atomic_path(out / fname) as tmp:
            fig.savefig(tmp, dpi=120, format="png")
        figures.close(fig)
        written.append(fname)
    return written
