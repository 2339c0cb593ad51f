"""Sensitivity of the paper's Table 1 to each unknown of its simulation, plus a small coordinate-wise search."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_write_json
from fnftsm.control import method1, method2, method3
from fnftsm.control.methods import stable_upper_corner
from fnftsm.dynamics import load_robot
from fnftsm.errors import SimulationDiverged, StabilityError
from fnftsm.paper import METHODS, PAPER_TABLE1, paper_case, table_rows

#: The library's default reading of every unknown (fnftsm.paper.run_table1's defaults).
DEFAULT: dict[str, Any] = {
    "c": 50.0,  # observer gain [1/s]
    "w_b": 1e-3,  # Oustaloup lower corner [rad/s], both operators
    "w_h": 1e3,  # Oustaloup upper corner [rad/s], both operators
    "N": 5,  # Oustaloup order
    "refined": False,  # FOMCON's refined Oustaloup filter
    "semantics": "rl",  # fractional initial-value semantics
    "T": 10.0,  # simulated time [s]
    "initial_state": "q1_dq1_q2_dq2",  # reading of [q1 q2 q3 q4] = [0 3 1 0]
    "paper_literal": False,  # keep the paper's extra sign(e) in the terminal derivative
    "eps": 1.0,  # tanh(s / eps) boundary layer of the reaching law (paper: tanh(s))
    "mode": "continuous",  # controller states integrated with the plant (FOMCON/Simulink-like) or 1 kHz sampled
}

#: One-at-a-time sweeps around DEFAULT.
SWEEPS: dict[str, list[Any]] = {
    "c": [20.0, 50.0, 100.0, 200.0, 500.0],
    "w_h": [1e2, 1e3, 1e4],
    "w_b": [1e-4, 1e-3, 1e-2],
    "N": [3, 5, 7],
    "refined": [False, True],
    "semantics": ["rl", "caputo"],
    "T": [5.0, 10.0, 20.0, 30.0],
    "initial_state": ["q1_dq1_q2_dq2", "q1_q2_dq1_dq2"],
    "paper_literal": [False, True],
    "eps": [0.1, 1.0, 10.0],
    "mode": ["continuous", "sampled"],
}

#: --quick: a 3 s horizon and a two-point sweep of c, no search (for the test).
QUICK_DEFAULT: dict[str, Any] = {**DEFAULT, "T": 3.0}
QUICK_SWEEPS: dict[str, list[Any]] = {"c": [50.0, 200.0]}

#: Candidate values of the coordinate-wise searches. Search "paper" keeps eps = 1 (the paper's tanh(s) of eq. 16)
#: and starts from the default. Searches "free" and "settling" start from two eps and vary the unknowns that
#: move the table (the band, N and the refined filter move every entry by < 6 %, see the sweeps). Caputo
#: semantics is left out of both: far off, see its sweep.
SEARCH_SPACE: dict[str, list[Any]] = {
    "c": [20.0, 50.0, 100.0, 200.0, 500.0],
    "T": [5.0, 7.5, 10.0, 15.0, 20.0],  # longer runs only shrink the decaying tail in the RMSE (see the T sweep)
    "paper_literal": [False, True],
    "initial_state": ["q1_dq1_q2_dq2", "q1_q2_dq1_dq2"],
    "mode": ["continuous", "sampled"],
    "w_h": [1e2, 1e3, 1e4],
    "w_b": [1e-4, 1e-3, 1e-2],
    "N": [3, 5, 7],
    "refined": [False, True],
}
EPS_STARTS = [0.1, 0.5]  # tanh(s / eps) boundary layers the eps-free searches start from
EPS_SPACE = [0.1, 0.2, 0.3, 0.5, 1.0]
#: The other initial-state reading and sampled mode never helped in the sweeps or in search "paper"; left out.
EPS_SEARCH_SPACE: dict[str, list[Any]] = {
    "c": SEARCH_SPACE["c"],
    "T": SEARCH_SPACE["T"],
    "paper_literal": SEARCH_SPACE["paper_literal"],
    "eps": EPS_SPACE,
}

#: Parameters that method 2 (integer-order surface) depends on; the rest only change methods 1 and 3.
METHOD2_KEYS = ("c", "T", "initial_state", "eps", "mode")

TABLE_KEYS = ("first_reach_s", "rmse_after_2s_rad")
TOL_30 = 0.30  # the goal: every entry within 30 % of the paper's
DT = 1e-3  # control period of the sampled mode [s]


def setting_key(name: str, setting: dict[str, Any]) -> str:
    keys = METHOD2_KEYS if name == "method2" else tuple(sorted(setting))
    return name + "|" + "|".join(f"{k}={setting[k]!r}" for k in keys)


class Runner:
    """Runs one method under one setting, caching by the parameters the method depends on."""

    def __init__(self) -> None:
        self.arm = load_robot("two_link")
        self.cache: dict[str, dict[str, Any]] = {}
        self.n_sim = 0
        self.sim_time = 0.0

    def controller(self, name: str, s: dict[str, Any]) -> Any:
        """The paper's method ``name`` with the unknowns of setting ``s``."""
        dt = DT if s["mode"] == "sampled" else None
        if name == "method2":
            return method2(self.arm, dt, c=s["c"], eps=s["eps"])
        band = surface_band = (s["w_b"], s["w_h"])
        if dt is not None:
            # Sampled data: D^(1-alpha)'s upper corner is capped at the widest stable one (docs/theory.md,
            # sampled-data stability; 22.8 rad/s at 1 kHz with a = 60), D^alpha's at 0.9 of the Nyquist
            # frequency. With the default lower corner the library picks the band itself (it also shrinks
            # it for the refined filter).
            corner = stable_upper_corner(dt, 60.0, 0.1)
            band = None if s["w_b"] == DEFAULT["w_b"] else (s["w_b"], min(s["w_h"], corner))
            surface_band = (s["w_b"], min(s["w_h"], 0.9 * math.pi / dt))
        factory = method1 if name == "method1" else method3
        return factory(
            self.arm,
            dt,
            c=s["c"],
            band=band,
            surface_band=surface_band,
            oustaloup_order=s["N"],
            refined=s["refined"],
            semantics=s["semantics"],
            paper_literal=s["paper_literal"],
            eps=s["eps"],
        )

    def run(self, name: str, s: dict[str, Any]) -> dict[str, Any]:
        """Table 1 rows of one method under setting ``s`` (None entries when the run diverged)."""
        key = setting_key(name, s)
        if key in self.cache:
            return self.cache[key]
        # The paper's case (reference, disturbance 3 sin(2 pi t) N m, initial state, horizon) from its one builder
        case = paper_case(
            name,
            initial_state=s["initial_state"],
            duration=s["T"],
            mode=s["mode"],
            dt=DT if s["mode"] == "sampled" else None,
        )
        wall = time.perf_counter()
        status = "complete"
        try:
            result = case.simulate(self.arm, self.controller(name, s), case.make_reference(2), case.make_disturbance(2))
            rows = {k: [None if x is None else float(f"{x:.6g}") for x in v] for k, v in table_rows(result).items()}
        except SimulationDiverged as exc:
            status = f"diverged at {exc.time:.3g} s: {exc.check}"
            rows = {k: [None, None] for k in ("first_reach_s", "settling_s", "rmse_after_2s_rad")}
        except StabilityError as exc:  # the library refuses a sampled loop that cannot be stable
            status = f"refused: {exc}"
            rows = {k: [None, None] for k in ("first_reach_s", "settling_s", "rmse_after_2s_rad")}
        dt = time.perf_counter() - wall
        self.n_sim += 1
        self.sim_time += dt
        out = {**rows, "status": status, "wall_s": round(dt, 2)}
        self.cache[key] = out
        return out


def compare(methods: dict[str, dict[str, Any]], reach_key: str) -> dict[str, Any]:
    """Ratios of the 12 entries to the paper's, with the adjustment time read as ``reach_key``."""
    ratios: dict[str, dict[str, list[float | None]]] = {}
    within: list[str] = []
    off: dict[str, float | None] = {}
    log_dist = 0.0
    for name in METHODS:
        ratios[name] = {}
        for key in TABLE_KEYS:
            rr: list[float | None] = []
            for j in range(2):
                ours = methods[name][reach_key if key == "first_reach_s" else key][j]
                r = None if ours is None else ours / PAPER_TABLE1[name][key][j]
                rr.append(None if r is None else round(r, 4))
                label = f"{name}.{key}[{j}]"
                if r is not None and abs(r - 1.0) <= TOL_30:
                    within.append(label)
                else:
                    off[label] = None if r is None else round(r, 3)
                log_dist += 10.0 if r is None else abs(math.log(r))  # a missing entry costs like a 2e4 ratio
            ratios[name][key] = rr
    flat = [abs(r - 1.0) if r is not None else math.inf for m in ratios.values() for v in m.values() for r in v]
    return {
        "ratio_to_paper": ratios,
        "worst_abs_ratio_minus_1": None if math.isinf(max(flat)) else round(max(flat), 4),
        "n_within_30pct": len(within),
        "within_30pct": within,
        "off_30pct_ratio": off,
        "sum_abs_log_ratio": round(log_dist, 4),
    }


def evaluate(runner: Runner, setting: dict[str, Any]) -> dict[str, Any]:
    """All 12 Table 1 entries (+ settling times), ratios to the paper, ranking and distance.

    The top-level comparison reads the paper's "adjustment time" as the first reach of |e| <= 0.01 rad
    (the library's reading); ``settling_reading`` compares the settling time (last exit) instead.
    """
    methods = {name: runner.run(name, setting) for name in METHODS}
    ranking = {}
    for key in TABLE_KEYS:
        for j in range(2):
            vals = [methods[m][key][j] for m in ("method1", "method3", "method2")]
            ranking[f"{key}[{j}]"] = all(v is not None for v in vals) and vals[0] < vals[1] < vals[2]
    settling = compare(methods, "settling_s")
    return {
        "setting": dict(setting),
        "methods": {
            m: {k: methods[m][k] for k in ("first_reach_s", "settling_s", "rmse_after_2s_rad", "status")}
            for m in METHODS
        },
        **compare(methods, "first_reach_s"),
        "ranking_holds": all(ranking.values()),
        "ranking_rows": ranking,
        "settling_reading": {k: settling[k] for k in ("ratio_to_paper", "n_within_30pct", "off_30pct_ratio")}
        | {"sum_abs_log_ratio": settling["sum_abs_log_ratio"]},
    }


def score(rec: dict[str, Any], reading: str = "first_reach") -> tuple[int, float]:
    """Search objective: most entries within 30 %, then the smallest sum of |log ratio|."""
    r = rec if reading == "first_reach" else rec["settling_reading"]
    return (r["n_within_30pct"], -r["sum_abs_log_ratio"])


def fmt_val(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:g}"
    return str(x)


def line(rec: dict[str, Any], reading: str = "first_reach") -> str:
    cells = []
    ratios = rec["ratio_to_paper"] if reading == "first_reach" else rec["settling_reading"]["ratio_to_paper"]
    n_within = rec["n_within_30pct"] if reading == "first_reach" else rec["settling_reading"]["n_within_30pct"]
    for m in METHODS:
        fr = ratios[m]["first_reach_s"]
        rm = ratios[m]["rmse_after_2s_rad"]
        cells.append(" ".join("  -  " if r is None else f"{r:5.2f}" for r in (*fr, *rm)))
    flat = [r for m in ratios.values() for v in m.values() for r in v]
    worst_s = "  inf" if None in flat else f"{max(abs(r - 1.0) for r in flat):5.2f}"
    return (
        " | ".join(cells) + f" | {n_within:2d}/12 | worst {worst_s} | "
        f"ranking {'yes' if rec['ranking_holds'] else 'NO '}"
    )


HEADER = (
    "ratios to the paper, per method: reach1 reach2 rmse1 rmse2 (method1 | method2 | method3) | within 30 % | "
    "worst |ratio-1| | ranking m1 < m3 < m2"
)


def sweeps(runner: Runner, default: dict[str, Any], grid: dict[str, list[Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for param, values in grid.items():
        print(f"\n-- {param} (default {fmt_val(default[param])})", flush=True)
        out[param] = []
        for value in values:
            rec = evaluate(runner, {**default, param: value})
            rec["value"] = value
            out[param].append(rec)
            print(f"{param:>14} = {fmt_val(value):>14} : {line(rec)}", flush=True)
    return out


def summary(rec: dict[str, Any], reading: str) -> dict[str, Any]:
    """Compact record of one evaluated setting for a search's history: setting, score and the 12 ratios."""
    ratios = rec["ratio_to_paper"] if reading == "first_reach" else rec["settling_reading"]["ratio_to_paper"]
    flat = {f"{m}.{k}[{j}]": v[j] for m, rows in ratios.items() for k, v in rows.items() for j in range(2)}
    return {"setting": dict(rec["setting"]), "score": list(score(rec, reading)), "ratios": flat}


def search(
    runner: Runner,
    starts: list[dict[str, Any]],
    space: dict[str, list[Any]],
    max_settings: int,
    label: str,
    reading: str = "first_reach",
) -> dict[str, Any]:
    """Coordinate-wise search from each start: for each unknown in turn keep the value with the best score.

    Up to two passes per start and ``max_settings`` settings per start; the best over all starts is returned.
    """
    history: list[dict[str, Any]] = []
    sims0 = runner.n_sim
    overall: dict[str, Any] | None = None
    for i, start in enumerate(starts):
        best = evaluate(runner, start)
        n_start = 1
        history.append({"start": i, **summary(best, reading)})
        for sweep_pass in range(2):
            improved = False
            for param, values in space.items():
                for value in values:
                    candidate = {**best["setting"], param: value}
                    if value == best["setting"][param] or any(h["setting"] == candidate for h in history):
                        continue
                    if n_start >= max_settings:
                        break
                    rec = evaluate(runner, candidate)
                    n_start += 1
                    history.append({"start": i, **summary(rec, reading)})
                    if score(rec, reading) > score(best, reading):
                        best, improved = rec, True
                        print(f"  [{label} start {i}] pass {sweep_pass + 1}: {param} = {fmt_val(value)} -> ", end="")
                        print(line(rec, reading), flush=True)
            if not improved:
                break
        if overall is None or score(best, reading) > score(overall, reading):
            overall = best
    return {
        "best": overall,
        "reading": reading,
        "starts": starts,
        "space": space,
        "objective": "most entries within 30 %, then the smallest sum over the 12 entries of |log(ratio)|",
        "n_evaluated_settings": len(history),
        "n_new_simulations": runner.n_sim - sims0,
        "history": history,
    }


def prune(runner: Runner, rec: dict[str, Any], default: dict[str, Any], reading: str) -> dict[str, Any]:
    """Revert each changed unknown to its default when that keeps as many entries within 30 % (and the ranking).

    The search's tie-break (sum of |log ratio|) also picks values that move the table by < 1 %; this keeps only
    the changes that matter. Low-impact unknowns are tried first.
    """
    order = ["refined", "N", "w_b", "w_h", "mode", "initial_state", "paper_literal", "T", "c", "eps"]
    best = rec
    reverted = []
    for param in order:
        if best["setting"][param] == default[param]:
            continue
        cand = evaluate(runner, {**best["setting"], param: default[param]})
        if cand["ranking_holds"] and score(cand, reading)[0] >= score(best, reading)[0]:
            best = cand
            reverted.append(param)
    changed = {k: v for k, v in best["setting"].items() if v != default[k]}
    return {"minimal": best, "reverted_to_default": reverted, "changed_from_default": changed}


def table_text(rec: dict[str, Any], reading: str = "first_reach") -> str:
    rows = []
    ratios = rec["ratio_to_paper"] if reading == "first_reach" else rec["settling_reading"]["ratio_to_paper"]
    for m in METHODS:
        for key, unit in (("first_reach_s", "s"), ("rmse_after_2s_rad", "rad")):
            for j in range(2):
                column = "settling_s" if reading != "first_reach" and key == "first_reach_s" else key
                ours = rec["methods"][m][column][j]
                paper = PAPER_TABLE1[m][key][j]
                r = ratios[m][key][j]
                mark = "ok" if r is not None and abs(r - 1.0) <= TOL_30 else "OFF"
                ours_s = "never" if ours is None else f"{ours:.4g}"
                rows.append(f"  {m} {key}[{j}] [{unit}]: {ours_s} (paper {paper:.3g}, ratio {r}) {mark}")
        st = rec["methods"][m]["settling_s"]
        rows.append(f"  {m} settling_s: {st}")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", type=Path, default=Path("docs/data"), help="directory for table1_sensitivity.json")
    p.add_argument("--quick", action="store_true", help="tiny grid (3 s runs, two values of c, no search)")
    p.add_argument(
        "--max-search-settings",
        type=int,
        default=26,
        help="settings the search from the default may evaluate (the eps-free searches: half of it per start)",
    )
    args = p.parse_args(argv)

    t_start = time.perf_counter()
    runner = Runner()
    default = QUICK_DEFAULT if args.quick else DEFAULT
    grid = QUICK_SWEEPS if args.quick else SWEEPS
    print(HEADER)
    base = evaluate(runner, default)
    print(f"{'default':>31} : {line(base)}")
    sweep_records = sweeps(runner, default, grid)
    timing = {"sweeps_s": round(time.perf_counter() - t_start, 1)}
    searches: dict[str, Any] = {}
    if not args.quick:
        eps_starts = [{**default, "eps": e} for e in EPS_STARTS]
        plans = (
            ("paper", [dict(default)], SEARCH_SPACE, "first_reach", args.max_search_settings),
            ("free", eps_starts, EPS_SEARCH_SPACE, "first_reach", args.max_search_settings // 2),
            ("settling", eps_starts, EPS_SEARCH_SPACE, "settling", args.max_search_settings // 2),  # last exit
        )
        for label, starts, space, reading, budget in plans:
            print(f"\n-- coordinate-wise search '{label}' (adjustment time read as {reading})")
            wall = time.perf_counter()
            found = search(runner, starts, space, budget, label, reading)
            found.update(prune(runner, found["best"], default, reading))
            found["wall_s"] = round(time.perf_counter() - wall, 1)
            searches[label] = found
            timing[f"search_{label}_s"] = found["wall_s"]
            print(f"best ({label}), minimal changes from the default:", json.dumps(found["changed_from_default"]))
            print(line(found["minimal"], reading))
            print(table_text(found["minimal"], reading))
    total = time.perf_counter() - t_start
    doc = {
        "description": "One-at-a-time sensitivity of Table 1 to the paper's unknowns and coordinate-wise searches; "
        "continuous time (BDF, rtol 1e-6) unless mode = sampled (1 kHz, RK4 plant); tau_d = 3 sin(2 pi t) N m on "
        "each joint; ratio = fnftsm / paper; 'within' means |ratio - 1| <= 0.3.",
        "command": "python examples/two_link_sensitivity.py" + (" --quick" if args.quick else ""),
        "paper": PAPER_TABLE1,
        "default_setting": default,
        "tolerance_for_within": TOL_30,
        "default": base,
        "sweeps": sweep_records,
        "search": searches,
        "n_simulations": runner.n_sim,
        "simulation_time_s": round(runner.sim_time, 1),
        "total_time_s": round(total, 1),
        "timing": timing,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "table1_sensitivity.json"
    atomic_write_json(path, doc, indent=1, allow_nan=True)
    print(f"\n{runner.n_sim} simulations, {total:.0f} s; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
