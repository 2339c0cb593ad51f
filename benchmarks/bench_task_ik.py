"""What the task-space IK adds to a run: solve_path against the simulation it feeds, in the same process.

Case: a 0.1 m circle (period 4 s, plane xy) with the tool frame of the UR5 and of the Panda, 10 s at the
1 kHz control rate (10 001 IK samples), then the 10 s sampled run of ``method1`` (compiled) tracking the
resulting reference under the ``realistic`` scenario (URDF torque limits, 1 kg payload, ±10 % masses,
noise). Both are measured in interleaved rounds (``--repeat``; CPU time of this process, the IK with its
cache bypassed, the first import of pink and qpsolvers excluded); the times printed are the best round's,
the ratio IK / run the median of the rounds' ratios. Also printed: the one-off import of pink, and the
cost of a cache hit.

Usage: ``python benchmarks/bench_task_ik.py [--duration 10] [--repeat 3] [--out benchmarks/results/task_ik.json]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import fnftsm
from fnftsm._io import atomic_write_json
from fnftsm.scenarios import get_scenario
from fnftsm.studies.worker import build_case
from fnftsm.task import CirclePath, solve_path


def cpu(fn, *args, **kwargs) -> float:
    start = time.process_time()
    fn(*args, **kwargs)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--robots", default="ur5,panda")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write the rows as JSON (benchmarks/results/task_ik.json is the recorded one)",
    )
    args = parser.parse_args()
    start = time.perf_counter()
    import pink  # noqa: F401 - the one-off import, measured apart

    import_s = time.perf_counter() - start
    rows = {}
    path = CirclePath(0.1, 4.0, plane="xy")
    for name in args.robots.split(","):
        case = get_scenario("realistic").base_case(name, "method1", path=path, duration=args.duration)
        plant, ctrl, _, dist = build_case(case)  # warms the compiled step and the IK cache
        nominal = fnftsm.load_robot(name, lock=case.lock)
        ik, run = [], []
        for _ in range(args.repeat):
            ik.append(cpu(solve_path, nominal, path, duration=args.duration, control_dt=1e-3, use_cache=False))
            ref = solve_path(nominal, path, duration=args.duration, control_dt=1e-3)
            run.append(cpu(case.simulate, plant, ctrl, ref, dist))
        hit = cpu(solve_path, nominal, path, duration=args.duration, control_dt=1e-3)
        rows[name] = {
            "ik_s": min(ik),
            "run_s": min(run),
            "ik_over_run": statistics.median(a / b for a, b in zip(ik, run, strict=True)),
            "ik_per_sample_us": min(ik) / (round(args.duration / 1e-3) + 1) * 1e6,
            "cache_hit_s": hit,
        }
        r = rows[name]
        print(
            f"{name}: IK {r['ik_s']:.2f} s for {args.duration:g} s ({r['ik_per_sample_us']:.0f} us per 1 ms sample), "
            f"run {r['run_s']:.2f} s, IK / run {r['ik_over_run']:.2f}; cache hit {r['cache_hit_s'] * 1e3:.2f} ms"
        )
    print(f"import pink + qpsolvers + daqp: {import_s:.2f} s (once per process)")
    if args.out is not None:
        figures = {"duration_s": args.duration, "repeat": args.repeat, "import_s": import_s, "robots": rows}
        print(f"wrote {atomic_write_json(args.out, figures)}")


if __name__ == "__main__":
    main()
