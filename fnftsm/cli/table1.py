"""``python -m fnftsm table1`` and ``examples/two_link.py``: the options and printing of the paper reproduction.

The computation and the files are :mod:`fnftsm.paper` (``run_tables``, ``report``,
``save_table1_outputs``); this module only parses arguments and prints.
"""

from __future__ import annotations

import argparse
import os

from fnftsm._io import check_writable
from fnftsm.cli._common import add_progress_option, add_replay_option, output_path, write_report
from fnftsm.paper import INITIAL_STATE_READINGS, ranking_holds, report, run_tables, save_table1_outputs

__all__ = ["add_table1_arguments", "run_table1_command"]


def add_table1_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of the paper reproduction (``examples/two_link.py``, ``python -m fnftsm table1``)."""
    parser.add_argument("--out", type=output_path, default=None, help="directory for table1.json/.md, figures and runs")
    parser.add_argument(
        "--mode",
        choices=["continuous", "sampled"],
        default="continuous",
        help="continuous: controller states integrated with the plant, as the paper's FOMCON run "
        "(default); sampled: zero-order hold at --dt",
    )
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time T [s] (the paper gives none)")
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [s] in sampled mode")
    parser.add_argument("--c", type=float, default=50.0, help="observer gain c [1/s] (the paper gives none)")
    parser.add_argument(
        "--semantics",
        choices=["rl", "caputo"],
        default="rl",
        help="fractional initial-value semantics (default rl, as FOMCON's filters at rest)",
    )
    parser.add_argument(
        "--initial-state",
        choices=sorted(INITIAL_STATE_READINGS),
        default="q1_dq1_q2_dq2",
        help="reading of the paper's [q1 q2 q3 q4] = [0 3 1 0]",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes the three runs of each table go to (default: one per core, at most 3; 1: this "
        "process only); the numbers do not depend on it",
    )
    parser.add_argument("--quick", action="store_true", help="a 3 s run for CI (the ranking is still checked)")
    parser.add_argument("--no-realistic", action="store_true", help="skip the realistic-conditions table")
    add_replay_option(parser)
    add_progress_option(parser, "progress of each run")
    return parser


def run_table1_command(args: argparse.Namespace) -> int:
    """Run Table 1 (and the realistic table), print the report, write outputs, ``report.html`` and a replay.

    Returns:
        0 when the ranking method 1 < method 3 < method 2 holds on every row, else 1.
    """
    import time

    t_start = time.perf_counter()
    if args.out is not None:
        check_writable(args.out)
    duration = 3.0 if args.quick else args.duration
    from fnftsm.studies.executor import check_workers

    workers = check_workers(args.workers, "--workers") or min(3, os.cpu_count() or 1)
    where = {"executor": "serial"} if workers == 1 else {"executor": "process", "max_workers": workers}
    choices = {"c": args.c, "semantics": args.semantics, "initial_state": args.initial_state, **where}
    table, results, realistic = run_tables(
        realistic=not args.no_realistic,
        mode=args.mode,
        duration=duration,
        dt=args.dt,
        progress=args.progress,
        **choices,
    )
    print(report(table, realistic))
    if args.out is not None:
        print(f"\nwrote {', '.join(save_table1_outputs(args.out, table, results, realistic))} in {args.out}")
    if args.replay is not None:
        from fnftsm.replay import record_replay

        print(f"wrote replay {record_replay(list(results.values()), args.replay, labels=list(results))}")
    if args.out is not None:  # one page with the tables, figures and replay of what was just written
        write_report(args.out)
    print(f"done in {time.perf_counter() - t_start:.1f} s")
    return 0 if all(ranking_holds(table).values()) else 1
