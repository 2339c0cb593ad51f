"""``compare``: every controller tuned on every robot at the same absolute effort budgets, held out, paired.

For each robot, every method is tuned (:class:`~fnftsm.tuning.Tuner`) and read at the same budgets of one
effort metric (:mod:`fnftsm.tuning.budgets`), then the default gains and the gains chosen at each budget
are evaluated on the **same** held-out cases (plant and noise seeds never used in tuning), so that the
methods of a (robot, budget) cell can be compared case by case (:mod:`fnftsm.tuning.statistics`).

Two ways of tuning a method for B budgets (``search``):

- ``"front"``: one two-objective study per method (tracking objective and budget metric); at each budget
  the trial with the lowest tuning objective among those within the budget on the tuning plants;
- ``"constrained"``: one constrained study per (method, budget), ``ceil(trials / B)`` trials each (the
  same trials per method as one front study), and its best trial within the budget.

``trials`` is the number of finished trials per (robot, method) either way. Which search gives the better
held-out front per trial spent was measured (``docs/compare.md``); the default follows it.

Outputs in ``out``: ``compare.json`` (rows, cells, fronts; rewritten after every robot), ``compare.md``,
``<robot>_fronts.png``, ``<robot>_median_runs.html`` and, per (robot, method), the studies' outputs and a
held-out cache ``<robot>/<method>/heldout.json``: rerunning the same command resumes the studies and
keeps every held-out evaluation already done.
"""

from __future__ import annotations

import json
import math
import time
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm import _limits
from fnftsm._interrupts import STOP
from fnftsm._io import atomic_write, atomic_write_json, check_writable, confined, jsonable, safe_name
from fnftsm._validation import bounded_count
from fnftsm.errors import ParameterError
from fnftsm.figures.base import Chart, figure, hide_unused, legend
from fnftsm.scenarios import Scenario, get_scenario, scenario_seeds
from fnftsm.studies.case import Case
from fnftsm.studies.executor import Batch, Evaluator
from fnftsm.tuning.budgets import BUDGET_METRICS, Budget, BudgetSpec, parse_budget
from fnftsm.tuning.fronts import hypervolume, pareto_front, reference_point
from fnftsm.tuning.objectives import OBJECTIVES, aggregate, case_values
from fnftsm.tuning.outputs import save_png
from fnftsm.tuning.statistics import cell_summary, cell_verdicts
from fnftsm.tuning.study import GRACE_PERIOD_S, SCORE_FIELDS, Tuner, case_summary, heldout_score, storage_url

__all__ = [
    "DEFAULT_SEARCH",
    "DEFAULT_TRIALS",
    "METRIC_FIELDS",
    "SEARCHES",
    "agreement",
    "compare",
    "compare_markdown",
    "method_entry",
    "pick",
]

#: How a method is tuned for several budgets (see the module docstring).
SEARCHES = ("front", "constrained")

#: The search ``compare`` uses unless told otherwise (chosen by measurement, ``docs/compare.md``).
DEFAULT_SEARCH = "front"

#: Finished trials per (robot, method) unless told otherwise: the count at which two seeds of the same
#: comparison name the same winner (or the same tie) in at least 80 % of the (robot, budget) cells
#: (measured, ``docs/compare.md``).
DEFAULT_TRIALS = 96

#: Budget metric -> the held-out score field of its median (``fnftsm.tuning.SCORE_FIELDS``).
METRIC_FIELDS = {
    "chattering": "chattering_median",
    "effort": "effort_rms_median",
    "peak_torque": "peak_torque_median",
    "saturation": "saturation_median",
}


def pick(trials: Sequence[Any], objective: str, budget: Budget) -> Any | None:
    """The trial with the lowest tuning ``objective`` among complete ones within ``budget`` (None if none).

    Values are the trials' aggregates over the K tuning plants (``user_attrs["objectives"]``); ties go to
    the earlier trial.
    """
    ok = [
        t
        for t in trials
        if t.state.name == "COMPLETE"
        and "objectives" in t.user_attrs
        and budget.metric in t.user_attrs["objectives"]
        and float(t.user_attrs["objectives"][budget.metric]) <= budget.value
    ]
    if not ok:
        return None
    return min(ok, key=lambda t: (float(t.user_attrs["objectives"][objective]), t.number))


def _first(tuner: Tuner, study: Any, trials: int) -> list[Any]:
    """The study's first ``trials`` finished trials (a study resumed with more holds more)."""
    return sorted(tuner.finished(study), key=lambda t: t.number)[: int(trials)]


def method_entry(text: str, seed: int) -> tuple[str, int]:
    """A ``--methods`` entry: ``"bl_smc"`` -> ``("bl_smc", seed)``, ``"bl_smc@3"`` -> ``("bl_smc", 3)``.

    ``NAME@SEED`` is the same controller tuned with another sampler and tuning-plant seed; its held-out
    cases stay the comparison's.
    """
    name, sep, s = str(text).partition("@")
    if not sep:
        return name, int(seed)
    try:
        return name, int(s)
    except ValueError:
        raise ParameterError(f"method {text!r}: after '@' comes an integer tuning seed, e.g. 'bl_smc@1'") from None


def _label(text: str) -> str:
    from fnftsm.control.registry import get_controller

    name, sep, s = str(text).partition("@")
    method_entry(text, 0)  # a bad seed is named before the name is looked up
    return get_controller(name.strip()).name + (f"@{s}" if sep else "")


def _key(params: Mapping[str, Any]) -> str:
    return json.dumps(jsonable(dict(params)), sort_keys=True)


class _HeldoutCache:
    """Held-out evaluations of one (robot, method), kept in ``heldout.json`` and reused when the seeds match."""

    def __init__(self, path: Path, identity: Mapping[str, Any]) -> None:
        self.path = path
        self.identity = jsonable(dict(identity))
        self.entries: dict[str, dict[str, Any]] = {}
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):  # none yet, or unreadable: every evaluation runs (and rewrites it)
            data = None
        if isinstance(data, dict) and data.get("identity") == self.identity:
            self.entries = dict(data.get("evaluations", {}))

    def get(self, params: Mapping[str, Any]) -> dict[str, Any] | None:
        return self.entries.get(_key(params))

    def put(self, params: Mapping[str, Any], entry: dict[str, Any]) -> None:
        self.entries[_key(params)] = entry
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.path, {"identity": self.identity, "evaluations": self.entries})


def _entry(records: Sequence[Mapping[str, Any]], names: Sequence[str], t0: float) -> dict[str, Any]:
    """What a held-out evaluation keeps: per-case values (penalties for diverged cases) and the score S."""
    return {
        "cases": [case_values(r, names, t0) for r in records],
        "score": heldout_score(records, t0),
        "median_case": _median_index(records, t0),
    }


def _median_index(records: Sequence[Mapping[str, Any]], t0: float) -> int | None:
    vals = [(case_summary(r, t0)["rmse"], i) for i, r in enumerate(records)]
    ok = sorted((v, i) for v, i in vals if v is not None)
    return None if not ok else ok[(len(ok) - 1) // 2][1]


def _check(
    robots: Sequence[str],
    methods: Sequence[str],
    objective: str,
    spec: BudgetSpec,
    search: str,
    heldout: int,
    confidence: float,
) -> None:
    for what, names in (("robot", robots), ("method", methods)):
        if isinstance(names, str) or not names or not all(isinstance(n, str) and n.strip() for n in names):
            raise ParameterError(
                f"{what}s = {names!r} must name at least one {what}; give --{what}s NAME,NAME"
                + (" (python -m fnftsm robots lists the robots)" if what == "robot" else "")
            )
        dup = sorted({n for n in names if list(names).count(n) > 1})
        if dup:
            raise ParameterError(f"{what} {dup[0]!r} is listed twice; name each {what} once")
    if objective not in OBJECTIVES or "," in objective or "=" in objective:
        raise ParameterError(
            f"objective = {objective!r}: compare ranks by one tracking objective, one of {', '.join(OBJECTIVES)}"
        )
    if objective == spec.metric:
        raise ParameterError(f"objective {objective!r} is also the budget metric; budget another metric")
    if search not in SEARCHES:
        raise ParameterError(f"search = {search!r} is unknown; valid searches: {', '.join(SEARCHES)}")
    if bounded_count("heldout", heldout, _limits.MAX_CASES, "held-out cases") < 2:
        raise ParameterError(f"heldout = {heldout!r}: paired statistics need at least 2 held-out cases (16 by default)")
    if isinstance(confidence, bool) or not isinstance(confidence, int | float) or not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence = {confidence!r} must lie in (0, 1), e.g. 0.95 (not 95)")


def compare(
    robots: Sequence[str],
    methods: Sequence[str],
    trials: int,
    out: str | Path,
    evaluator: Evaluator,
    *,
    scenario: str | Scenario = "realistic",
    objective: str = "rmse",
    budget: str | BudgetSpec = "chattering=auto",
    search: str = DEFAULT_SEARCH,
    prune: bool = False,
    aggregate: str = "mean",
    cvar_level: float = 0.75,
    plants: int = 2,
    heldout: int = 16,
    seed: int = 0,
    confidence: float = 0.95,
    storage: str | None = None,
    grace_period: int = GRACE_PERIOD_S,
    progress: bool = False,
    replays: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """Compare ``methods`` on every robot at the same effort budgets; write and return ``compare.json``.

    Args:
        robots: robot names (or URDF paths).
        methods: controller names of the registry.
        trials: finished trials per (robot, method), whatever the search.
        out: output directory.
        evaluator: the executor the cases run on (entered).
        scenario: the conditions (a name or a TOML/JSON path).
        objective: the tracking objective the methods are ranked by (one name, default ``rmse``).
        budget: ``"chattering=auto"``, ``"effort=20,40"``, ... (:func:`~fnftsm.tuning.budgets.parse_budget`).
        search: ``"front"`` or ``"constrained"`` (module docstring).
        prune: stop trials early (:class:`~fnftsm.tuning.Tuner` ``prune``).
        aggregate: aggregation over a trial's K plants (``mean``, ``worst``, ``cvar``).
        cvar_level: level of ``cvar``.
        plants: K, tuning plants per trial.
        heldout: held-out cases per evaluation (the same for every method; >= 2).
        seed: master seed (sampler, tuning and held-out cases, bootstrap).
        confidence: level of the intervals of the ratios of medians.
        storage: Optuna storage shared by the studies (default ``out/study.db``).
        grace_period: seconds without a heartbeat after which another driver's trial is failed
            (:class:`~fnftsm.tuning.Tuner` ``grace_period``).
        progress: progress bars.
        replays: write each robot's replay of the methods' median held-out runs.
        figures: write the figures (matplotlib).

    Returns:
        The ``compare.json`` content (see ``docs/compare.md``).
    """
    spec = parse_budget(budget) if isinstance(budget, str) else budget
    methods = [_label(m) for m in methods]  # registry names: "ctc" is "ctc_pd"
    _check(robots, methods, objective, spec, search, heldout, confidence)
    out = check_writable(out)
    scen = get_scenario(scenario)
    url = storage_url(storage, out)
    start = time.perf_counter()
    settings = {
        "scenario": scen.to_dict(),
        "objective": objective,
        "budget": spec.text(),
        "search": search,
        "prune": bool(prune),
        "aggregate": aggregate,
        "cvar_level": cvar_level if aggregate == "cvar" else None,
        "plants": plants,
        "heldout": int(heldout),
        "seed": int(seed),
        "trials": int(trials),
        "confidence": confidence,
    }

    def tuner(robot: str, label: str, b: Budget | None) -> Tuner:
        method, s = method_entry(label, seed)
        common: dict[str, Any] = {
            "aggregate": aggregate,
            "cvar_level": cvar_level,
            "plants": plants,
            "seed": s,
            "storage": url,
            "prune": prune,
            "grace_period": grace_period,
        }
        if b is None:
            return Tuner(
                robot, method, scen, objective=f"{objective},{spec.metric}",
                study_name=f"{robot}-{label}-{scen.name}-front-{objective}-{spec.metric}", **common,
            )  # fmt: skip
        return Tuner(
            robot, method, scen, objective=objective, constraints=(b.constraint,),
            study_name=f"{robot}-{label}-{scen.name}-{objective}-{b.constraint}", **common,
        )  # fmt: skip

    first = {(r, m): tuner(r, m, None) for r in robots for m in methods}  # every name checked before anything runs
    for robot in robots:
        from fnftsm.tuning.study import _nominal

        _nominal(robot)  # an unknown robot fails now, listing the valid names
    table: dict[str, Any] = {
        "scenario": scen.name,
        "trials": int(trials),
        "settings": settings,
        "executor": evaluator.description,
        "budgets": {},
        "cells": [],
        "fronts": {},
        "rows": [],
    }
    with STOP as stop:  # SIGINT/SIGTERM stop at a check point, never inside a storage call or a file write
        for robot in robots:
            _compare_robot(robot, methods, table, first, tuner, spec, search, trials, heldout, evaluator, out,
                           objective, confidence, seed, progress)  # fmt: skip
            table["wall_time_s"] = time.perf_counter() - start
            stop.check()
            atomic_write_json(out / "compare.json", table)  # after every robot: a partial comparison is kept
        atomic_write(out / "compare.md", compare_markdown(table))
        for robot in robots:
            rows = [r for r in table["rows"] if r["robot"] == robot]
            stop.check()
            if figures:
                figure = confined(out, f"{safe_name(robot)}_fronts.png")
                write_fronts_figure(figure, robot, rows, table["budgets"][robot], spec.metric)
            if replays:
                _replay(confined(out, f"{safe_name(robot)}_median_runs.html"), robot, rows, int(seed), first)
        table["wall_time_s"] = time.perf_counter() - start
        stop.check()
        atomic_write_json(out / "compare.json", table)
    return table


def _compare_robot(
    robot: str,
    methods: Sequence[str],
    table: dict[str, Any],
    first: Mapping[tuple[str, str], Tuner],
    tuner: Any,
    spec: BudgetSpec,
    search: str,
    trials: int,
    heldout: int,
    evaluator: Evaluator,
    out: Path,
    objective: str,
    confidence: float,
    seed: int,
    progress: bool,
) -> None:
    metric = spec.metric
    names = [objective, metric]
    base = {m: first[(robot, m)] for m in methods}
    scen = base[methods[0]].scenario
    assert isinstance(scen, Scenario)
    t0 = scen.metric_t0
    defaults = {m: base[m].default_gains() for m in methods}
    # -- tuning, and each method's default level of the budget metric on the tuning plants
    default_level: dict[str, float | None] = {}
    studies: dict[str, Any] = {}
    if search == "front":
        for m in methods:
            studies[m] = base[m].optimize(trials, evaluator, progress=progress)
            t_def = [t for t in _first(base[m], studies[m], trials) if t.user_attrs.get("default_gains")]
            default_level[m] = _level(t_def[0], metric) if t_def else None
        budgets = spec.budgets(default_level.values())
    else:
        if spec.values is None:
            batches = {m: evaluator.submit(base[m].cases(defaults[m], base[m].seeds)) for m in methods}
            for m in methods:
                recs = evaluator.gather(batches[m])
                vals = [case_values(r, [metric], t0)[metric] for r in recs]
                ok = all(r.get("status") == "complete" for r in recs)
                default_level[m] = aggregate(vals, base[m].aggregate, base[m].cvar_level) if ok else None
        budgets = spec.budgets(default_level.values())
    table["budgets"][robot] = [b.value for b in budgets]
    chosen: dict[tuple[str, float], Any] = {}  # (method, budget) -> trial or None
    for m in methods:
        for b in budgets:
            if search == "front":
                chosen[(m, b.value)] = pick(_first(base[m], studies[m], trials), objective, b)
            else:
                t = tuner(robot, m, b)
                n = math.ceil(int(trials) / len(budgets))
                chosen[(m, b.value)] = pick(_first(t, t.optimize(n, evaluator, progress=progress), n), objective, b)
    # -- held out: the default gains and every chosen parameter set, all on the same cases
    seeds = scenario_seeds(int(seed), int(heldout), "heldout")  # the comparison's, whatever a method's seed
    tuning = {x for m in methods for pair in base[m].seeds for x in pair}
    if tuning & {x for pair in seeds for x in pair}:  # pragma: no cover - 64-bit draws from independent streams
        raise ParameterError("held-out seeds also appear in tuning; pass another --seed")
    caches = {
        m: _HeldoutCache(
            confined(out, robot, m) / "heldout.json",  # never outside --out, whatever the robot string
            {"scenario": scen.to_dict(), "seeds": seeds, "names": names, "robot": robot, "method": m},
        )
        for m in methods
    }
    todo: dict[tuple[str, str], tuple[dict[str, Any], Batch]] = {}
    wanted = [(m, dict(defaults[m])) for m in methods] + [
        (m, dict(t.user_attrs["params"])) for (m, _), t in chosen.items() if t is not None
    ]
    for m, params in wanted:
        k = (m, _key(params))
        if caches[m].get(params) is None and k not in todo:
            todo[k] = (params, evaluator.submit(base[m].cases(params, seeds)))
    for (m, _), (params, batch) in todo.items():
        records = evaluator.gather(batch)
        STOP.check()  # a case stopped by a signal (serially, in this process) is not kept
        caches[m].put(params, _entry(records, names, t0))
    # -- rows, cells, fronts
    rows: list[dict[str, Any]] = []
    for m in methods:
        rows.append(_row(robot, m, None, defaults[m], caches[m].get(defaults[m]), None, objective, metric))
        rows[-1]["tuning"] = {metric: default_level.get(m)}
        for b in budgets:
            t = chosen[(m, b.value)]
            params = dict(t.user_attrs["params"]) if t is not None else None
            entry = caches[m].get(params) if params is not None else None
            rows.append(_row(robot, m, b, params, entry, t, objective, metric))
    cells = []
    levels: list[Budget | None] = [None, *budgets]
    for i, level in enumerate(levels):
        mine = [r for r in rows if r["budget"] == (None if level is None else level.to_dict())]
        done = [r for r in mine if r["feasible"]]
        # the bootstrap's stream: the comparison's seed, the robot and the cell (the same on a resumed run)
        stream = np.random.SeedSequence((int(seed), zlib.crc32(robot.encode()), i))
        verdicts = cell_verdicts(
            {r["method"]: [c[objective] for c in r["cases"]] for r in done},
            confidence=confidence,
            seed=int(stream.generate_state(1)[0]),
        ) if done else {}  # fmt: skip
        for r in done:
            r.update({k: v for k, v in verdicts[r["method"]].to_dict().items() if k != "median"})
        cells.append(
            {
                "robot": robot,
                "budget": None if level is None else level.to_dict(),
                "summary": cell_summary(verdicts) if verdicts else "no feasible trial",
                "best": [m for m, v in verdicts.items() if v.rank == 1 or (v.verdict == "tied" and v.rank > 1)],
                "infeasible": {r["method"]: r["reason"] for r in mine if not r["feasible"]},
            }
        )
    log = (True, BUDGET_METRICS[metric])
    points = [(r["objective_median"], r["metric_median"]) for r in rows if r["feasible"]]
    points = [(x, y) for x, y in points if x is not None and y is not None]
    front_info: dict[str, Any] = {"axes": [objective, metric], "log": list(log), "methods": {}}
    if points:
        ref = reference_point([(y, x) for x, y in points], (log[1], log[0]))  # (metric, objective)
        front_info["reference"] = {metric: ref[0], objective: ref[1]}
        for m in methods:
            pts = [(r["metric_median"], r["objective_median"]) for r in rows if r["method"] == m and r["feasible"]]
            pts = [(x, y) for x, y in pts if x is not None and y is not None]
            front_info["methods"][m] = {
                "hypervolume": hypervolume(pts, ref, (log[1], log[0])),
                "front": [{metric: pts[i][0], objective: pts[i][1]} for i in pareto_front(pts)],
            }
    table["rows"] = [r for r in table["rows"] if r["robot"] != robot] + rows
    table["cells"] = [c for c in table["cells"] if c["robot"] != robot] + cells
    table["fronts"][robot] = front_info


def _level(trial: Any, metric: str) -> float | None:
    if trial.state.name != "COMPLETE" or "objectives" not in trial.user_attrs:
        return None
    v = float(trial.user_attrs["objectives"][metric])
    return v if math.isfinite(v) and v < OBJECTIVES[metric].penalty else None


def _row(
    robot: str,
    method: str,
    budget: Budget | None,
    params: Mapping[str, Any] | None,
    entry: Mapping[str, Any] | None,
    trial: Any,
    objective: str,
    metric: str,
) -> dict[str, Any]:
    row: dict[str, Any] = {
        "robot": robot,
        "method": method,
        "gains": "default" if budget is None else "tuned",
        "budget": None if budget is None else budget.to_dict(),
        "rank": None,
        "verdict": None,
        "ci95_ratio_to_best": None,
        "p_value": None,
        "tied_with": [],
    }
    if entry is None:  # no trial within the budget on the tuning plants
        assert budget is not None
        row.update({k: None for k in SCORE_FIELDS})
        row.update(
            feasible=False,
            reason=f"no feasible trial at {budget.metric} <= {budget.value:g}",
            objective_median=None,
            metric_median=None,
            budget_held=None,
            params=None,
            trial=None,
            cases=[],
        )
        return row
    score = entry["score"]
    row.update({k: score[k] for k in SCORE_FIELDS})
    metric_median = score[METRIC_FIELDS[metric]]
    row.update(
        feasible=True,
        reason=None,
        objective_median=float(np.median([c[objective] for c in entry["cases"]])),
        metric_median=metric_median,
        budget_held=None if budget is None else budget.holds(metric_median),
        params=jsonable(dict(params or {})),
        trial=None if trial is None else int(trial.number),
        tuning=None if trial is None else {k: float(trial.user_attrs["objectives"][k]) for k in (objective, metric)},
        cases=entry["cases"],
        median_case=entry.get("median_case"),
    )
    return row


def agreement(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """Cell-by-cell agreement of two comparisons of the same robots and methods (e.g. two seeds).

    Two (robot, budget) cells agree when they name the same winner or the same set of tied methods
    (``cells[].best``). Budgets are matched by position (lowest first): auto levels come from each run's
    tuning plants. The default-gains cells are left out.

    Returns:
        ``{"cells", "same", "fraction", "details": [{"robot", "level", "a", "b", "same"}]}``.
    """
    details = []
    robots = [r for r in dict.fromkeys(c["robot"] for c in a["cells"]) if any(c["robot"] == r for c in b["cells"])]
    for robot in robots:
        ca = [c for c in a["cells"] if c["robot"] == robot and c["budget"] is not None]
        cb = [c for c in b["cells"] if c["robot"] == robot and c["budget"] is not None]
        for level, (x, y) in enumerate(zip(ca, cb, strict=False)):
            same = sorted(x["best"]) == sorted(y["best"])
            details.append({"robot": robot, "level": level, "a": x["summary"], "b": y["summary"], "same": same})
    agree = sum(bool(d["same"]) for d in details)
    return {
        "cells": len(details),
        "same": agree,
        "fraction": agree / len(details) if details else None,
        "details": details,
    }


# ----------------------------------------------------------------------------- outputs


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, int):
        return str(x)
    return f"{x:.2g}"


def _budget_text(b: Mapping[str, Any] | None) -> str:
    return "default gains" if b is None else f"{b['metric']} <= {b['value']:.3g}"


def cell_text(row: Mapping[str, Any]) -> str:
    """One method's entry in a cell of ``compare.md``: median, verdict, interval and p-value."""
    if not row["feasible"]:
        return "no feasible trial"
    text = f"{_fmt(row['objective_median'])} **{row['verdict']}**" if row["rank"] == 1 else (
        f"{_fmt(row['objective_median'])} {row['verdict']} x[{_fmt(row['ci95_ratio_to_best'][0])}, "
        f"{_fmt(row['ci95_ratio_to_best'][1])}] p={_fmt(row['p_value'])}"
    )  # fmt: skip
    if row["budget"] is not None and row["budget_held"] is False:
        text += f" (held out {_fmt(row['metric_median'])}: over budget)"
    return text


def compare_markdown(table: Mapping[str, Any]) -> str:
    """``compare.md``: per robot, the methods against the budgets, each cell's verdict, the hypervolumes."""
    s = table["settings"]
    lines = [
        f"# Compare: scenario {table['scenario']}, {table['trials']} trials per (robot, method)",
        "",
        f"Search `{s['search']}`{' with pruning' if s['prune'] else ''}, budget `{s['budget']}`, K = {s['plants']} "
        f"tuning plants, {s['heldout']} held-out cases (the same for every method), seed {s['seed']}. Each "
        f"entry: the held-out median of `{s['objective']}` (worst joint, a diverged case counting as the penalty), "
        f"the verdict, and for the others the {s['confidence']:.0%} bootstrap interval of the ratio of its median "
        "to the best's and the paired Wilcoxon p-value.",
    ]
    for robot in dict.fromkeys(r["robot"] for r in table["rows"]):
        rows = [r for r in table["rows"] if r["robot"] == robot]
        cols = [None] + [{"metric": s["budget"].split("=")[0], "value": v} for v in table["budgets"][robot]]
        lines += ["", f"## {robot}", "", "| method | " + " | ".join(_budget_text(c) for c in cols) + " |"]
        lines.append("|---" * (len(cols) + 1) + "|")
        for m in dict.fromkeys(r["method"] for r in rows):
            cells = []
            for c in cols:
                r = next((r for r in rows if r["method"] == m and r["budget"] == c), None)
                cells.append("-" if r is None else cell_text(r))
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
        for cell in (c for c in table["cells"] if c["robot"] == robot):
            lines.append(f"- {_budget_text(cell['budget'])}: {cell['summary']}")
        fr = table["fronts"].get(robot, {})
        if fr.get("methods"):
            ref = ", ".join(f"{k} {v:.3g}" for k, v in fr["reference"].items())
            hv = ", ".join(f"{m} {v['hypervolume']:.3g}" for m, v in fr["methods"].items())
            lines.append(f"- held-out front hypervolume (log-log, reference {ref}): {hv}")
    wall = table.get("wall_time_s")
    if wall is not None:
        lines += ["", f"Wall time {wall / 60:.1f} min on {table.get('executor')}."]
    return "\n".join(lines) + "\n"


def draw_fronts(ax: Any, rows: Sequence[Mapping[str, Any]], budgets: Sequence[float], metric: str,
                colors: Mapping[str, str] | None = None) -> None:  # fmt: skip
    """Draw one robot's held-out fronts on a matplotlib axes: effort metric (x) against tracking (y).

    Each method's default gains are a hollow circle, its tuned gains at the budgets filled ones, its front
    (the non-dominated points) a step line; the budgets are dashed vertical lines.
    """
    methods = list(dict.fromkeys(str(r["method"]) for r in rows))
    for i, m in enumerate(methods):
        color = (colors or {}).get(m, f"C{i}")
        mine = [r for r in rows if r["method"] == m and r["feasible"] and r["metric_median"] is not None]
        pts = [(float(r["metric_median"]), float(r["objective_median"])) for r in mine]
        for r, (x, y) in zip(mine, pts, strict=True):
            tuned = r["budget"] is not None
            ax.plot([x], [y], "o", ms=7 if tuned else 8, color=color, mfc=color if tuned else "white", mew=1.5)
        front = [pts[k] for k in pareto_front(pts)]
        if front:
            ax.step([p[0] for p in front], [p[1] for p in front], where="post", color=color, lw=1.2, label=m)
    for b in budgets:
        ax.axvline(b, color="0.5", ls="--", lw=0.8)
    xs = [float(r["metric_median"]) for r in rows if r["feasible"] and r["metric_median"] is not None]
    if xs and BUDGET_METRICS[metric] and min(xs) > 0 and min(budgets, default=1.0) > 0:
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{metric}, held-out median [{OBJECTIVES[metric].unit}]")
    ax.set_ylabel("tracking, held-out median")


def fronts_chart(
    rows: Sequence[Mapping[str, Any]], colors: Mapping[str, str], budgets: Mapping[str, Any], metric: str
) -> Chart | None:
    """Per robot, one panel of :func:`draw_fronts` (the report's figure and ``<robot>_fronts.png``), or None."""
    robots = list(dict.fromkeys(str(r["robot"]) for r in rows))
    if not robots or metric not in BUDGET_METRICS:
        return None
    ncols = min(2, len(robots))
    nrows = math.ceil(len(robots) / ncols)
    with figure(nrows, ncols, 0.8 + 3.4 * nrows) as (fig, axes):
        for k, robot in enumerate(robots):
            ax = axes.flat[k]
            mine = [r for r in rows if str(r["robot"]) == robot and "feasible" in r]
            draw_fronts(ax, mine, [float(b) for b in budgets.get(robot, [])], metric, colors)
            ax.set_title(robot)
        hide_unused(axes, len(robots))
        legend(fig, axes)
        return Chart(
            fig,
            f"Held-out fronts: tracking against {metric}",
            "Held-out medians per robot: hollow markers are the factory's default gains, filled ones the gains "
            "tuned at each budget (dashed lines), the step line each method's front (its non-dominated points).",
        )


def write_fronts_figure(
    path: Path, robot: str, rows: Sequence[Mapping[str, Any]], budgets: Sequence[float], metric: str
) -> bool:
    """``<robot>_fronts.png``: :func:`fronts_chart` of one robot (False when matplotlib is not installed)."""
    from fnftsm.errors import MissingDependencyError
    from fnftsm.figures.base import DEFAULT_COLORS, require_matplotlib

    try:
        require_matplotlib()
    except MissingDependencyError:
        return False
    methods = dict.fromkeys(str(r["method"]) for r in rows)
    colors = {m: DEFAULT_COLORS[i % len(DEFAULT_COLORS)] for i, m in enumerate(methods)}
    chart = fronts_chart([{**r, "robot": robot} for r in rows], colors, {robot: list(budgets)}, metric)
    if chart is not None:
        save_png(chart.figure, path)
    return chart is not None


def _replay(path: Path, robot: str, rows: Sequence[Mapping[str, Any]], seed: int,
            first: Mapping[tuple[str, str], Tuner]) -> str | None:  # fmt: skip
    """Re-run each method's median held-out run at the middle budget, in this process; record them side by side."""
    from fnftsm.replay import record_replay
    from fnftsm.studies.worker import run_case

    budgets = sorted({r["budget"]["value"] for r in rows if r["budget"] is not None})
    if not budgets:
        return None
    mid = budgets[(len(budgets) - 1) // 2]
    results, labels = [], []
    for r in rows:
        if r["budget"] is None or r["budget"]["value"] != mid or not r["feasible"] or r.get("median_case") is None:
            continue
        t = first[(robot, r["method"])]
        seeds = scenario_seeds(seed, len(r["cases"]), "heldout")
        case: Case = t.cases(r["params"], [seeds[r["median_case"]]])[0]
        results.append(run_case(case, keep_result=True)["result"])
        labels.append(f"{r['method']} (tuned at {r['budget']['metric']} <= {mid:.3g}, median held-out run)")
    if not results:
        return None
    return record_replay(results, path, labels=labels).name
