"""Trial rate of a tuning study: a process pool of 2 workers against serial, in one process.

Study: ``--method`` on ``--robot`` under the realistic scenario shortened to ``--duration`` s, K = ``--plants``
cases per trial. Each executor runs ``--trials`` trials of a fresh study (in-memory SQLite storage, same
seed); the pool is started and warmed (each worker imports fnftsm and compiles the kernel once) before the
clock starts, as in a long study where start-up is paid once. Serial and pool runs take turns ``--repeat``
times and the best of each is kept, since the load of other work on a shared machine drifts. The ratio is
against the serial rate measured here; the target is at least 1.7x on 2 workers.

The driver asks, checks (builds the first case's controller) and tells every trial itself while the
workers wait, ~0.1 s per trial here: with 2 s cases that caps the ratio near 1.5. With 8 s cases (the
realistic scenario runs 10 s) five runs on the shared 2-core machine gave 0.94 to 1.86 (two_link,
method 1, 4 trials of 2 cases): the other work on the machine decides how much of the second core the
pool gets.

Usage: ``python benchmarks/bench_tuning.py [--trials 4] [--plants 2] [--duration 8] [--repeat 2] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from fnftsm._io import atomic_write_json
from fnftsm.scenarios import get_scenario
from fnftsm.tuning import Evaluator, Tuner


def rate(ev: Evaluator, args: argparse.Namespace, tag: str) -> float:
    """Trials per second of one fresh study on this evaluator."""
    scenario = replace(get_scenario("realistic"), name="bench", duration=args.duration, metric_t0=args.duration / 2)
    tuner = Tuner(args.robot, args.method, scenario, plants=args.plants, seed=3, storage="sqlite://", study_name=tag)
    start = time.perf_counter()
    tuner.optimize(args.trials, ev)
    return args.trials / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="two_link")
    parser.add_argument("--method", default="method1")
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--plants", type=int, default=2)
    parser.add_argument("--duration", type=float, default=8.0, help="simulated time per case [s]")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args()
    serial, pool = [], []
    with Evaluator("serial") as ser, Evaluator("process", workers=2) as proc:
        rate(ser, args, "warm-serial")  # compile the kernel in this process
        rate(proc, args, "warm-pool")  # start the workers and compile the kernel in each
        for i in range(args.repeat):
            serial.append(rate(ser, args, f"serial-{i}"))
            pool.append(rate(proc, args, f"pool-{i}"))
    figures = {
        "robot": args.robot,
        "method": args.method,
        "trials": args.trials,
        "plants": args.plants,
        "duration_s": args.duration,
        "serial_trials_per_s": max(serial),
        "process2_trials_per_s": max(pool),
        "ratio": max(pool) / max(serial),
        "target_ratio": 1.7,
    }
    print(json.dumps(figures, indent=2))
    if args.out is not None:
        atomic_write_json(args.out, figures)


if __name__ == "__main__":
    main()
