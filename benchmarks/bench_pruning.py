"""Trials per minute of a tuning study with and without pruning, in one process, on a pool of 2 workers.

Study: ``--method`` on ``--robot`` under the realistic scenario (``--duration`` s), K = ``--plants`` cases per
trial, objective ``--objective`` with the constraint ``--constraint`` (a budget of ``compare --search
constrained``). Pruned (:class:`fnftsm.tuning.Tuner` ``prune=True``), a trial's cases run one after the
other and the trial stops at a diverged case or when Optuna's median pruner finds the objective over its
first cases (the penalty while the budget is broken) worse than the earlier trials' median at that case;
unpruned, its K cases run at once. Each run is a fresh study (in-memory SQLite, the same seed) of
``--trials`` finished trials on one warmed pool; pruned and unpruned runs take turns ``--repeat`` times
and each pruned rate is divided by the unpruned one next to it (the load of other work drifts). Printed:
trials per minute of both, the ratios (min / median / max), the pruned share of trials and the cases run
per trial, and each run's best feasible tuning value (pruning must not make it worse).

Usage: ``python benchmarks/bench_pruning.py [--robot ur5] [--method method1] [--trials 24] [--plants 3]
[--constraint chattering<=2e4] [--duration 10] [--repeat 3] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_write_json
from fnftsm.scenarios import get_scenario
from fnftsm.tuning import Evaluator, Tuner
from fnftsm.tuning.budgets import Budget
from fnftsm.tuning.comparison import pick


def run(ev: Evaluator, args: argparse.Namespace, prune: bool, tag: str) -> dict[str, Any]:
    """One fresh study: trials per minute, pruned share, cases per trial, best feasible tuning value."""
    scenario = replace(get_scenario("realistic"), duration=args.duration)
    tuner = Tuner(args.robot, args.method, scenario, objective=args.objective, constraints=(args.constraint,),
                  plants=args.plants, seed=args.seed, prune=prune, storage="sqlite://", study_name=tag)  # fmt: skip
    start = time.perf_counter()
    study = tuner.optimize(args.trials, ev)
    elapsed = time.perf_counter() - start
    trials = tuner.finished(study)
    name, _, bound = args.constraint.partition("<=")
    best = pick(trials, args.objective, Budget(name.strip(), float(bound)))
    return {
        "trials_per_min": 60.0 * len(trials) / elapsed,
        "pruned": sum(t.state.name == "PRUNED" for t in trials) / len(trials),
        "cases_per_trial": statistics.fmean(len(t.user_attrs.get("case_runs", [])) for t in trials),
        "best_feasible": None if best is None else float(best.user_attrs["objectives"][args.objective]),
        "wall_s": elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--method", default="method1")
    parser.add_argument("--objective", default="rmse")
    parser.add_argument("--constraint", default="chattering<=2e4")
    parser.add_argument("--trials", type=int, default=24)
    parser.add_argument("--plants", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per case [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args()
    runs: dict[str, list[dict[str, Any]]] = {"unpruned": [], "pruned": []}
    with Evaluator("process", workers=2) as ev:
        warm = argparse.Namespace(**{**vars(args), "trials": 2})
        run(ev, warm, False, "warm")  # start the workers and load the compiled step in each
        for i in range(args.repeat):
            for prune in (False, True) if i % 2 == 0 else (True, False):
                key = "pruned" if prune else "unpruned"
                runs[key].append(run(ev, args, prune, f"{key}-{i}"))
                print(
                    key, json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in runs[key][-1].items()})
                )
    ratios = [p["trials_per_min"] / u["trials_per_min"] for u, p in zip(runs["unpruned"], runs["pruned"], strict=True)]
    figures: dict[str, Any] = {k: v for k, v in vars(args).items() if k != "out"}
    figures.update(runs)
    figures["ratio_pruned_over_unpruned"] = {
        "min": min(ratios),
        "median": statistics.median(ratios),
        "max": max(ratios),
        "all": ratios,
    }
    print(json.dumps(figures["ratio_pruned_over_unpruned"]))
    if args.out is not None:
        atomic_write_json(args.out, figures)


if __name__ == "__main__":
    main()
