"""``python -m fnftsm tune``: options and printing over :func:`fnftsm.tuning.tune`.

The options it shares with ``compare`` (:mod:`fnftsm.cli.compare`) are :func:`add_study_options`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fnftsm.cli._common import add_progress_option, interrupt_status, output_path, write_report
from fnftsm.errors import ParameterError

__all__ = ["add_study_options", "add_tune_arguments", "narrowed_space", "run_tune"]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from exc
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be a positive integer (>= 1)")
    return value


def _grace_period(text: str) -> int:
    value = _positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"{value} must be at least 2 s (a heartbeat is recorded every SECONDS/4)")
    return value


def add_study_options(parser: argparse.ArgumentParser, compare: bool = False) -> None:
    """The options of ``tune`` and ``compare``: budget, scenario, objective, storage, executor, output.

    With ``compare``, ``--trials`` has the measured default, ``--objective`` is one tracking objective,
    ``--heldout`` defaults to 16 and there is no ``--constraint`` (the budgets replace it).
    """
    from fnftsm.scenarios import SCENARIOS
    from fnftsm.tuning.objectives import AGGREGATES, OBJECTIVES
    from fnftsm.tuning.study import GRACE_PERIOD_S

    if compare:
        from fnftsm.tuning.comparison import DEFAULT_TRIALS

        parser.add_argument(
            "--trials",
            type=_positive_int,
            default=DEFAULT_TRIALS,
            help=f"finished trials per (robot, method), whatever the search (default {DEFAULT_TRIALS}: the count at "
            "which two seeds name the same winner in >= 80 %% of the cells, docs/compare.md)",
        )
    else:
        parser.add_argument(
            "--trials", type=_positive_int, required=True, help="finished trials per study (complete or infeasible)"
        )
    parser.add_argument(
        "--scenario",
        default="realistic",
        help=f"built-in scenario ({', '.join(SCENARIOS)}) or a .toml/.json file of scenario fields (default realistic)",
    )
    parser.add_argument(
        "--path",
        default=None,
        metavar="SPEC|FILE",
        help="the tool follows this Cartesian path (as simulate --path, e.g. circle:radius=0.1,period=4,plane=xy) "
        "instead of the scenario's joint reference; then --objective task_rmse tunes for the tool's error in mm",
    )
    parser.add_argument("--frame", default=None, help="tool frame of --path (default: the robot's last frame)")
    parser.add_argument(
        "--objective",
        default="rmse",
        help=f"the tracking objective the methods are ranked by: one of {', '.join(OBJECTIVES)} (default rmse)"
        if compare
        else f"objective(s) to minimise: one of {', '.join(OBJECTIVES)}; 'rmse,chattering' for a Pareto front; "
        "'rmse=1,chattering=1e-6' for a weighted sum (default rmse)",
    )
    parser.add_argument(
        "--aggregate", choices=AGGREGATES, default="mean", help="over the K cases of a trial (default mean)"
    )
    parser.add_argument("--cvar-level", type=float, default=None, help="level of --aggregate cvar (default 0.75)")
    plants = 2 if compare else 3  # compare: the K its default number of trials was measured with
    parser.add_argument(
        "--plants",
        type=_positive_int,
        default=plants,
        help=f"K: sampled plants and noise seeds per trial (default {plants})",
    )
    held = 16 if compare else 8
    parser.add_argument(
        "--heldout",
        type=_positive_int,
        default=held,
        help=f"held-out cases (seeds never used in tuning; the same for every method; default {held})",
    )
    parser.add_argument("--seed", type=int, default=0, help="master seed of the sampler and the case seeds")
    parser.add_argument(
        "--storage",
        default=None,
        metavar="PATH_OR_URL",
        help="Optuna storage: an SQLite file path or any SQLAlchemy URL (default OUT/study.db); rerun to resume",
    )
    parser.add_argument(
        "--grace-period",
        type=_grace_period,
        default=GRACE_PERIOD_S,
        metavar="SECONDS",
        help="a trial whose driver recorded no heartbeat in the storage for this long (a driver killed on another "
        f"host) is failed by the other drivers and run again; heartbeats every SECONDS/4 (default {GRACE_PERIOD_S})",
    )
    parser.add_argument(
        "--executor", choices=["serial", "process", "dask"], default="serial", help="where the cases run"
    )
    parser.add_argument("--workers", type=_positive_int, default=None, help="worker processes (process, local dask)")
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="address of a running Dask scheduler (implies dask)"
    )
    if not compare:
        parser.add_argument(
            "--constraint",
            action="append",
            default=[],
            metavar="NAME<=BOUND",
            help="keep an objective under a bound: a number or 'default' (the default gains' value), e.g. "
            "'chattering<=default'; a trial that breaks it is never the best; repeatable",
        )
    parser.add_argument(
        "--prune",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="run a trial's plants one after the other and stop it early: at a diverged case, and (one objective) "
        "when Optuna's median pruner finds it worse than the earlier trials (default off)",
    )
    parser.add_argument("--out", type=output_path, required=True, help="output directory")
    add_progress_option(parser, "a progress bar (tqdm)")


def add_tune_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Options of ``python -m fnftsm tune``."""
    from fnftsm.control.registry import controller_names

    parser.add_argument("--robot", required=True, help="robot name (two_link, ur5, panda, ...) or URDF path")
    parser.add_argument(
        "--method", required=True, choices=controller_names(aliases=True), help="controller to tune (registry name)"
    )
    add_study_options(parser)
    parser.add_argument("--study-name", default=None, help="study name in the storage (default ROBOT-METHOD-SCENARIO)")
    parser.add_argument(
        "--space",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH|NAME=A/B,...",
        help="narrow or fix a parameter of the space: 'a=10:100' (a range inside the default one), "
        "'pq=3/5,5/7' (choices), 'alpha=0.1' (fixed); repeatable",
    )
    return parser


def _number(text: str) -> Any:
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def narrowed_space(space: Any, items: list[str]) -> Any:
    """Apply ``--space`` items to a :class:`~fnftsm.control.registry.ParameterSpace`."""
    bounds: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not value:
            raise ParameterError(f"--space {item!r} must be NAME=LOW:HIGH, NAME=A,B or NAME=VALUE")
        param = space[name.strip()]
        if ":" in value and param.choices is None:
            low, _, high = value.partition(":")
            bounds[param.name] = (float(low), float(high))
        else:
            bounds[param.name] = [_number(v.strip()) for v in value.split(",")]
    return space.narrowed(**bounds)


def study_scenario(args: argparse.Namespace) -> Any:
    """The scenario, with --path/--frame in place of its joint reference when given."""
    from dataclasses import replace

    from fnftsm.errors import ParameterError
    from fnftsm.scenarios import get_scenario

    scenario = get_scenario(args.scenario)
    if args.path is None:
        if args.frame is not None:
            raise ParameterError(f"--frame {args.frame} is the tool frame of a path: pass --path too")
        return scenario
    from fnftsm.task.spec import path_description

    return replace(scenario, path=path_description(args.path), frame=args.frame)


def tuner_args(args: argparse.Namespace) -> dict[str, Any]:
    if args.cvar_level is not None and args.aggregate != "cvar":
        raise ParameterError(
            f"--cvar-level {args.cvar_level:g} is the level of --aggregate cvar, but --aggregate is "
            f"{args.aggregate}: add --aggregate cvar or drop --cvar-level"
        )
    return {
        "objective": args.objective,
        "aggregate": args.aggregate,
        "cvar_level": 0.75 if args.cvar_level is None else args.cvar_level,
        "plants": args.plants,
        "seed": args.seed,
        "prune": args.prune,
        "grace_period": args.grace_period,
    }


def _g(x: Any) -> str:
    """A score with four significant digits (best.json keeps every digit)."""
    return "n/a" if x is None else f"{x:.4g}"


def interrupted(out: Path, exc: KeyboardInterrupt) -> int:
    name, status = interrupt_status(exc)  # 130 for SIGINT, 143 for SIGTERM
    print(
        f"\ninterrupted by {name}: finished trials are stored; rerun the same command to resume (outputs in {out})",
        file=sys.stderr,
    )
    return status


def run_tune(args: argparse.Namespace) -> int:
    """Run ``tune``: print the tuned gains and the held-out scores; write best.json, trials.csv, figures."""
    from fnftsm._io import check_writable
    from fnftsm.control.registry import get_controller
    from fnftsm.studies.executor import Evaluator, check_workers
    from fnftsm.tuning.run import tune
    from fnftsm.tuning.study import Tuner, storage_url

    check_writable(args.out)
    space = narrowed_space(get_controller(args.method).space, args.space)
    tuner = Tuner(
        args.robot,
        args.method,
        study_scenario(args),
        space=space,
        storage=storage_url(args.storage, args.out),
        study_name=args.study_name,
        constraints=tuple(args.constraint),
        **tuner_args(args),
    )
    try:
        check_workers(args.workers, "--workers")
        with Evaluator(args.executor, args.workers, args.scheduler) as ev:
            best, _ = tune(tuner, args.trials, ev, args.out, heldout=args.heldout, progress=args.progress)
    except KeyboardInterrupt as exc:
        return interrupted(args.out, exc)
    print(json.dumps({"params": best["params"], "tuning": best["tuning"]["values"]}))
    for gains in ("default", "tuned"):
        s = best["heldout"][gains]
        tool = s.get("task_rmse_median_mm")
        print(
            f"held out, {gains} gains: RMSE median {_g(s['rmse_median_rad'])} rad (p95 {_g(s['rmse_p95_rad'])}), "
            f"chattering {_g(s['chattering_median'])} N m/s, diverged {s['diverged']}/{s['n']}"
            + (f", tool RMSE median {_g(tool)} mm" if tool is not None else "")
        )
    print(f"wrote {args.out / 'best.json'}, {args.out / 'trials.csv'} and figures")
    write_report(args.out)
    return 0
