"""``python -m fnftsm compare``: every (robot, method) tuned with the same budget, compared held out."""

from __future__ import annotations

import argparse

from fnftsm.cli.tune import add_study_options, interrupted, study_scenario, tuner_args, write_report

__all__ = ["add_compare_arguments", "run_compare"]


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def add_compare_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Options of ``python -m fnftsm compare``."""
    parser.add_argument(
        "--robots", type=_names, default=["ur5", "panda", "kinova", "two_link"], help="comma-separated robot names"
    )
    parser.add_argument(
        "--methods",
        type=_names,
        default=["method1", "method3", "bl_smc", "ctc_pd"],
        help="comma-separated controller names",
    )
    add_study_options(parser)
    parser.add_argument("--no-replays", action="store_true", help="skip the replays of the median held-out runs")
    return parser


def run_compare(args: argparse.Namespace) -> int:
    """Run ``compare``: tune every (robot, method), write compare.json, compare.md, figures and replays."""
    from fnftsm.tuning.evaluator import Evaluator
    from fnftsm.tuning.run import compare, compare_markdown

    try:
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
                **tuner_args(args),
            )
    except KeyboardInterrupt as exc:
        return interrupted(args.out, exc)
    print(compare_markdown(table))
    print(f"wrote {args.out / 'compare.json'}, {args.out / 'compare.md'}, figures and replays")
    write_report(args.out)
    return 0
