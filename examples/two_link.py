"""Reproduce the paper's Table 1 and Figures 2-5 on the built-in two-joint arm, plus a realistic variant."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fnftsm.paper import ranking_holds, report, run_realistic, run_table1, save_outputs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", type=Path, default=None, help="directory for table1.json/.md, figures and runs")
    p.add_argument(
        "--mode",
        choices=["continuous", "sampled"],
        default="continuous",
        help="continuous: controller states integrated with the plant, as the paper's FOMCON run "
        "(default); sampled: 1 kHz zero-order hold",
    )
    p.add_argument("--duration", type=float, default=10.0, help="simulated time T [s] (the paper gives none)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period [s] in sampled mode")
    p.add_argument("--c", type=float, default=50.0, help="observer gain c [1/s] (the paper gives none)")
    p.add_argument("--semantics", choices=["rl", "caputo"], default="rl", help="fractional initial-value semantics")
    p.add_argument(
        "--initial-state",
        choices=["q1_dq1_q2_dq2", "q1_q2_dq1_dq2"],
        default="q1_dq1_q2_dq2",
        help="reading of the paper's [q1 q2 q3 q4] = [0 3 1 0]",
    )
    p.add_argument("--quick", action="store_true", help="a 3 s run for CI (the ranking is still checked)")
    p.add_argument("--no-realistic", action="store_true", help="skip the realistic-conditions table")
    p.add_argument("--replay", type=Path, default=None, help="write a Meshcat HTML replay of the three methods")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="show progress of each run (default: when run in a terminal)",
    )
    args = p.parse_args(argv)

    t_start = time.perf_counter()
    duration = 3.0 if args.quick else args.duration  # [s]
    choices = {"c": args.c, "semantics": args.semantics, "initial_state": args.initial_state, "progress": args.progress}
    table, results = run_table1(mode=args.mode, duration=duration, dt=args.dt, **choices)
    realistic = None if args.no_realistic else run_realistic(duration, **choices)[0]
    print(report(table, realistic))
    if args.out is not None:
        written = save_outputs(args.out, table, results, realistic)
        print(f"\nwrote {', '.join(written)} in {args.out}")
    if args.replay is not None:
        from fnftsm.replay import record_replay

        print(f"wrote replay {record_replay(list(results.values()), args.replay, labels=list(results))}")
    print(f"done in {time.perf_counter() - t_start:.1f} s")
    return 0 if all(ranking_holds(table).values()) else 1


if __name__ == "__main__":
    sys.exit(main())
