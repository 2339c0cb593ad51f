"""Trial rate of a tuning study: a process pool of 2 workers against serial, in one process.

Study: ``--method`` on ``--robot`` under the realistic scenario shortened to ``--duration`` s, K = ``--plants``
cases per trial. Each executor runs ``--trials`` trials of a fresh study (in-memory SQLite storage, same
seed); the pool is started and warmed (each worker imports fnftsm and compiles the kernel once) before the
clock starts, as in a long study where start-up is paid once. Serial and pool runs take turns ``--repeat``
times; each pool run is divided by the serial run next to it, and the min / median / max of those ratios
are printed with the ratio of the best runs, since the load of other work on a shared machine drifts. The
target is at least 1.7x on 2 workers.

What the driver does (:meth:`fnftsm.tuning.Tuner.optimize`): it keeps workers + 1 trials in flight, each
trial's K cases submitted as K tasks, so a worker that finishes a case finds the next one queued; the
controller's feasibility is checked by the worker that builds it, and Optuna is asked and told (in ask
order) while the workers compute. Its own work is ~0.14 s to open the study and ~0.07 s of ask, suggest,
user attributes and tell per trial, against ~0.5-0.7 s per 8 s case. Besides the rates, each run reports
``cpu_share`` (the cases' CPU time over their wall time: below 1 a case shared its core, with the driver
or other work), ``busy`` (the cases' summed wall time over workers x the run's wall time: 1 when no
worker ever waits), ``other_cores`` (the cores other work on the machine took meanwhile; a pair is
"quiet" below 0.15) and, as a ceiling, the same cases run without a study (``*_cases_*``,
``cases_only_ratios``): what the executor alone gives on this machine at that moment.

Measured on the shared 2-core KVM machine, all pairs quiet (other work < 0.03 cores), two_link, method 1,
4 trials of K = 2 cases of 8 s, ``python benchmarks/bench_tuning.py --repeat 5``, three runs (15 pairs):
process(2) / serial min 1.25, median 1.64, max 1.89 (run medians 1.50, 1.76, 1.64); the same cases
without a study gave 1.37 / 1.62 / 2.57 in the same runs, so the study now runs at the executor's own
rate (driver efficiency, ratio over the cases-only ratio, median 0.91 to 1.02 per run). The two vCPUs do
not give 2x: the same pure-Python loop takes 0.6 to 1.3 s of CPU on either from one minute to the next,
and in a traced pool run two 8 s cases at once took 0.6-0.9 s of CPU each against 0.5-0.6 s alone. The
batch driver it replaced (asked, checked and told W = 2 trials at a time while the workers waited),
measured in the same session and conditions: min 1.15, median 1.42, max 1.69 (10 pairs). The target,
1.7x, is reached by 5 of the 15 pairs, not by the median; the executor alone reaches it in 6 of 15.
With another job taking a core, both drivers fall to about 1.0 (0.84 to 1.15): the pool's two workers
share the one core left.

Usage: ``python benchmarks/bench_tuning.py [--trials 4] [--plants 2] [--duration 8] [--repeat 3] [--settle 20]
[--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

from fnftsm._io import atomic_write_json
from fnftsm.scenarios import get_scenario
from fnftsm.studies import Case
from fnftsm.tuning import Evaluator, Tuner

#: Other work below this many cores during both runs of a pair makes the pair "quiet".
QUIET_CORES = 0.15


def busy_cpu_s() -> float:
    """CPU time spent by every process of the machine since boot [s] (Linux ``/proc/stat``; 0 elsewhere)."""
    try:
        with open("/proc/stat") as fh:
            fields = [int(v) for v in fh.readline().split()[1:]]
    except OSError:
        return 0.0
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def settle(limit_s: float, quiet_cores: float = 0.1) -> None:
    """Wait, at most ``limit_s`` [s], for a second in which other work took less than ``quiet_cores`` cores."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        machine, own = busy_cpu_s(), time.process_time()
        time.sleep(1.0)
        if busy_cpu_s() - machine - (time.process_time() - own) < quiet_cores:
            return


class Run(NamedTuple):
    """One timed run: its rate [1/s], the cases' mean CPU share, the workers' busy share, other work [cores]."""

    rate: float
    cpu_share: float
    busy: float
    other_cores: float


def timed(ev: Evaluator, count: int, work: Callable[[], list[dict[str, Any]]]) -> Run:
    """Time ``work`` (it returns the records of the cases it ran) and rate ``count`` units of it per second.

    The CPU share is the cases' mean CPU time over wall time; the busy share the cases' summed wall time over
    ``workers x`` the wall time (1 when no worker ever waits); the other cores, the machine's CPU time less
    this process's and its cases', over the wall time.
    """
    machine, own = busy_cpu_s(), time.process_time()
    start = time.perf_counter()
    runs = work()
    elapsed = time.perf_counter() - start
    machine, own = busy_cpu_s() - machine, time.process_time() - own
    share = statistics.fmean(r["cpu_s"] / (r["end_unix_s"] - r["start_unix_s"]) for r in runs)
    busy = sum(r["end_unix_s"] - r["start_unix_s"] for r in runs) / (ev.workers * elapsed)
    cases_cpu = sum(r["cpu_s"] for r in runs)
    own = max(own, cases_cpu) if ev.kind == "serial" else own + cases_cpu  # serially the cases ran in this process
    return Run(count / elapsed, share, busy, max(0.0, machine - own) / elapsed)


def study_run(ev: Evaluator, args: argparse.Namespace, tag: str) -> tuple[Run, list[Case]]:
    """A fresh study of ``args.trials`` trials on this evaluator, and the cases its trials ran."""
    scenario = replace(get_scenario("realistic"), name="bench", duration=args.duration, metric_t0=args.duration / 2)
    tuner = Tuner(args.robot, args.method, scenario, plants=args.plants, seed=3, storage="sqlite://", study_name=tag)
    studies: list[Any] = []

    def work() -> list[dict[str, Any]]:
        studies.append(tuner.optimize(args.trials, ev))
        return [r for t in studies[0].trials for r in t.user_attrs.get("case_runs", [])]

    run = timed(ev, args.trials, work)
    cases = [c for t in studies[0].trials for c in tuner.cases(t.user_attrs["params"], tuner.seeds)]
    return run, cases


def cases_run(ev: Evaluator, cases: list[Case]) -> Run:
    """The same cases without a study (no Optuna): what the executor alone gives on this machine now."""

    def work() -> list[dict[str, Any]]:
        records = ev.run(cases)
        return [
            {"cpu_s": r["cpu_time_s"], "start_unix_s": r["ran_unix_s"][0], "end_unix_s": r["ran_unix_s"][1]}
            for r in records
        ]

    return timed(ev, len(cases), work)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="two_link")
    parser.add_argument("--method", default="method1")
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--plants", type=int, default=2)
    parser.add_argument("--duration", type=float, default=8.0, help="simulated time per case [s]")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--settle", type=float, default=20.0, help="longest wait for a quiet second per run [s]")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args()
    runs: dict[str, list[Run]] = {"serial": [], "process2": [], "serial_cases": [], "process2_cases": []}
    with Evaluator("serial") as ser, Evaluator("process", workers=2) as proc:
        study_run(ser, args, "warm-serial")  # compile the kernel in this process
        study_run(proc, args, "warm-pool")  # start the workers and compile the kernel in each
        for i in range(args.repeat):
            settle(args.settle)
            run, cases = study_run(ser, args, f"serial-{i}")
            runs["serial"].append(run)
            settle(args.settle)
            runs["process2"].append(study_run(proc, args, f"pool-{i}")[0])
            settle(args.settle)
            runs["serial_cases"].append(cases_run(ser, cases))
            settle(args.settle)
            runs["process2_cases"].append(cases_run(proc, cases))
    ratios = [p.rate / s.rate for s, p in zip(runs["serial"], runs["process2"], strict=True)]
    ceiling = [p.rate / s.rate for s, p in zip(runs["serial_cases"], runs["process2_cases"], strict=True)]
    pairs = zip(ratios, runs["serial"], runs["process2"], strict=True)
    quiet = [r for r, s, p in pairs if max(s.other_cores, p.other_cores) < QUIET_CORES]
    figures: dict[str, Any] = {
        "robot": args.robot,
        "method": args.method,
        "trials": args.trials,
        "plants": args.plants,
        "duration_s": args.duration,
    }
    for name, values in runs.items():
        for field in Run._fields:
            figures[f"{name}_{field}"] = [round(getattr(v, field), 3) for v in values]
    figures.update(
        {
            "ratios": [round(r, 3) for r in ratios],
            "ratio_min": min(ratios),
            "ratio_median": statistics.median(ratios),
            "ratio_max": max(ratios),
            "ratio_best_runs": max(p.rate for p in runs["process2"]) / max(s.rate for s in runs["serial"]),
            "ratios_quiet": [round(r, 3) for r in quiet],
            "cases_only_ratios": [round(r, 3) for r in ceiling],
            "driver_efficiency_median": statistics.median(r / c for r, c in zip(ratios, ceiling, strict=True)),
            "target_ratio": 1.7,
        }
    )
    print(json.dumps(figures, indent=2))
    if args.out is not None:
        atomic_write_json(args.out, figures)


if __name__ == "__main__":
    main()
