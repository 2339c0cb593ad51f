"""Continuous-time paper runs: the batched evaluation against the state-by-state reference, in one process.

Case: Table 1's three runs (``fnftsm.paper``: continuous time, BDF, rtol 1e-6, 10 s, Oustaloup
filters on [1e-3, 1e3] rad/s, momentum NDO c = 50), each simulated twice per round, interleaved:

- ``batched`` (the default): ``solve_ivp(vectorized=True)`` hands the right-hand side all 52 columns
  of a finite-difference Jacobian at once and the controller evaluates them in one pass of its
  composed law (``cont_step_many``); the log is computed in one pass over the 10,001 samples;
- ``reference`` (``cont_fast = False``): one state per right-hand-side call through ``cont_step``
  and the controller re-run at every logged sample (the code path before the batched one existed).

Printed per method and in total: wall time of the whole run, of ``solve_ivp`` alone and of the rest
(the log), right-hand-side states and calls, the ratio reference / batched (best of ``--repeat``
rounds), and Table 1's entries from both runs with their largest relative difference.

Usage: ``python benchmarks/bench_continuous.py [--duration 10] [--repeat 2] [--out benchmarks/results/continuous.json]``
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

import fnftsm
from fnftsm._io import atomic_write_json
from fnftsm.disturbance import SinusoidalDisturbance
from fnftsm.paper import INITIAL_STATE_READINGS, METHODS, paper_controller, table_rows
from fnftsm.reference import PaperReference
from fnftsm.simulation import simulate


def paper_run(
    arm: fnftsm.RobotModel, name: str, fast: bool, duration: float, rtol: float = 1e-6, atol: float = 1e-8
) -> tuple[float, Any]:
    """One of Table 1's runs with the batched (fast) or the reference evaluation; (wall [s], result)."""
    q0, v0 = INITIAL_STATE_READINGS["q1_dq1_q2_dq2"]
    t = time.perf_counter()
    ctrl = paper_controller(name, arm, None)
    ctrl.cont_fast = fast
    result = simulate(
        arm,
        ctrl,
        PaperReference(),
        duration=duration,
        q0=q0,
        v0=v0,
        mode="continuous",
        disturbance=SinusoidalDisturbance(2, 3.0, 1.0),
        rtol=rtol,
        atol=atol,
    )
    return time.perf_counter() - t, result


def rel_diff(a: dict[str, list[float | None]], b: dict[str, list[float | None]]) -> float:
    """Largest relative difference between two sets of Table 1 rows."""
    worst = 0.0
    for key in a:
        for x, y in zip(a[key], b[key], strict=True):
            if x is None or y is None:
                worst = max(worst, 0.0 if x is y else math.inf)
            else:
                worst = max(worst, abs(x - y) / abs(y))
    return worst


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (Table 1: 10)")
    p.add_argument("--repeat", type=int, default=2, help="interleaved rounds; the best of each is kept")
    p.add_argument("--no-tight", action="store_true", help="skip the rtol = 1e-9 runs (integration-error scale)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write the rows as JSON (benchmarks/results/continuous.json is the recorded one)",
    )
    args = p.parse_args()
    arm = fnftsm.load_robot("two_link")
    paper_run(arm, "method2", True, 0.05)  # imports and first calls outside the timings
    best: dict[tuple[str, bool], tuple[float, Any]] = {}
    for _ in range(args.repeat):
        for name in METHODS:
            for fast in (True, False):
                wall, res = paper_run(arm, name, fast, args.duration)
                if (name, fast) not in best or wall < best[name, fast][0]:
                    best[name, fast] = (wall, res)
    rows: list[dict[str, Any]] = []
    header = f"{'run':8} {'path':9} {'total s':>8} {'solve s':>8} {'log s':>7} {'rhs states':>10} {'rhs calls':>9}"
    print(header)
    for name in METHODS:
        row: dict[str, Any] = {"method": name}
        for fast, label in ((True, "batched"), (False, "reference")):
            wall, res = best[name, fast]
            solve = float(res.metadata["wall_time_s"])
            row[label] = {
                "total_s": wall,
                "solve_ivp_s": solve,
                "rest_s": wall - solve,
                "rhs_states": int(res.metadata["rhs_calls"]),
                "rhs_calls": int(res.metadata["rhs_batches"]),
                "table1": table_rows(res),
            }
            print(
                f"{name:8} {label:9} {wall:8.3f} {solve:8.3f} {wall - solve:7.3f} "
                f"{res.metadata['rhs_calls']:10d} {res.metadata['rhs_batches']:9d}"
            )
        row["ratio_total"] = row["reference"]["total_s"] / row["batched"]["total_s"]
        row["table1_max_rel_diff"] = rel_diff(row["batched"]["table1"], row["reference"]["table1"])
        line = f"ratio reference / batched: {row['ratio_total']:.2f}; Table 1 max rel. diff "
        line += f"{row['table1_max_rel_diff']:.2e}"
        if not args.no_tight:
            # How far each rtol = 1e-6 run is from a tighter solution: the scale of the integration error.
            tight = table_rows(paper_run(arm, name, True, args.duration, rtol=1e-9, atol=1e-11)[1])
            row["table1_tight"] = tight
            row["batched_vs_tight"] = rel_diff(row["batched"]["table1"], tight)
            row["reference_vs_tight"] = rel_diff(row["reference"]["table1"], tight)
            line += f"; vs rtol 1e-9: batched {row['batched_vs_tight']:.2e}, reference {row['reference_vs_tight']:.2e}"
        print(f"{'':8} {line}")
        rows.append(row)
    tot_b = sum(r["batched"]["total_s"] for r in rows)
    tot_r = sum(r["reference"]["total_s"] for r in rows)
    print(f"three runs: batched {tot_b:.2f} s, reference {tot_r:.2f} s, ratio {tot_r / tot_b:.2f}")
    print("\nTable 1 (batched | reference):")
    for r in rows:
        for key in r["batched"]["table1"]:
            b, ref = r["batched"]["table1"][key], r["reference"]["table1"][key]
            print(f"  {r['method']} {key}: {np.array(b, dtype=float)} | {np.array(ref, dtype=float)}")
    out = {"duration_s": args.duration, "repeat": args.repeat, "rows": rows, "ratio_three_runs": tot_r / tot_b}
    if args.out is not None:
        print(f"wrote {atomic_write_json(args.out, out)}")


if __name__ == "__main__":
    main()
