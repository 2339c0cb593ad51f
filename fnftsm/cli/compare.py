"""``python -m fnftsm compare``: every method at the same effort budgets on every robot, paired held-out verdicts."""

from __future__ import annotations

import argparse

from fnftsm.cli._common import write_report
from fnftsm.cli.tune import add_study_options, interrupted, study_scenario, tuner_args

__all__ = ["add_compare_arguments", "run_compare"]


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def add_compare_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Options of ``python -m fnftsm compare``."""
    parser.add_argument(
        "--robots",
        type=_names,
        default=["ur5", "panda", "kinova", "two_link"],
        help="comma-separated robot names (default ur5,panda,kinova,two_link)",
    )
    parser.add_argument(
        "--methods",
        type=_names,
        default=["method1", "method3", "bl_smc", "ctc_pd"],
        help="comma-separated controller names (default method1,method3,bl_smc,ctc_pd)",
    )
    from fnftsm.tuning.budgets import BUDGET_METRICS
    from fnftsm.tuning.comparison import DEFAULT_SEARCH, SEARCHES

    add_study_options(parser, compare=True)
    parser.add_argument(
        "--budget",
        default="chattering=auto",
        metavar="METRIC=auto|V1,V2,...",
        help=f"the effort budgets every method is compared at; METRIC one of {', '.join(BUDGET_METRICS)}; 'auto' "
        "(3 levels from the methods' default gains on the tuning plants; auto:N for N) or the levels "
        "(default chattering=auto)",
    )
    parser.add_argument(
        "--search",
        choices=SEARCHES,
        default=DEFAULT_SEARCH,
        help=f"front: one two-objective study per method read at every budget; constrained: one study per "
        f"(method, budget) with trials/B trials each (default {DEFAULT_SEARCH}, chosen by measurement)",
    )
    parser.add_argument(
        "--confidence", type=float, default=0.95, help="level of the bootstrap intervals (default 0.95)"
    )
    parser.add_argument("--no-replays", action="store_true", help="skip the replays of the median held-out runs")
    return parser


def run_compare(args: argparse.Namespace) -> int:
    """Run ``compare``: every (robot, method) at the same budgets, held out; compare.json, compare.md, figures."""
    from fnftsm.studies.executor import Evaluator, check_workers
    from fnftsm.tuning.comparison import compare, compare_markdown

    try:
        check_workers(args.workers, "--workers")
        with Evaluator(args.executor, args.workers, args.scheduler) as ev:
            table = compare(
                args.robots,
                args.methods,
                args.trials,
                args.out,
                ev,
                scenario=study_scenario(args),
                heldout=args.heldout,
                storage=args.storage,
                progress=args.progress,
                replays=not args.no_replays,
                budget=args.budget,
                search=args.search,
                confidence=args.confidence,
                **tuner_args(args),
            )
    except KeyboardInterrupt as exc:
        return interrupted(args.out, exc)
    print(compare_markdown(table))
    print(f"wrote {args.out / 'compare.json'}, {args.out / 'compare.md'}, figures and replays")
    write_report(args.out)
    return 0
