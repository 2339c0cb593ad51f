"""Wall time per case of one Monte Carlo batch on the serial, process-pool and Dask executors, in one process.

Batch: the paper's case, method 1, 1 kHz sampled, ``--duration`` s per run, ``--n`` seeded plant
perturbations (±10 % mass and inertia, ±1 cm c.o.m.). Every executor runs the same batch; ratios are
against the serial time measured here, in this process. Measured:

- ``serial``: in this process;
- ``process``: ``executor="process"`` as a user calls it (pool start-up included);
- ``dask``: a ``LocalCluster`` of ``--workers`` single-threaded worker processes: its start-up, a cold
  batch (each worker imports fnftsm and Pinocchio on its first task), then warm batches through the
  same client; ``dask_owned`` is ``executor="dask"`` (start-up, cold batch and shutdown, as a user
  calls it);
- serial and process batches take turns ``--repeat`` times, then serial and warm Dask batches; the
  best of each is kept, since the load of other work on a shared machine drifts;
- Dask scheduling overhead per task: the round trip of ``--noop`` no-op tasks through ``client.map`` /
  ``as_completed``; ``workers * elapsed - sum(case wall times)`` of a warm batch, per case; and the CPU
  that this process (client and scheduler), the nannies and the workers spend beyond the cases' own
  CPU time, per case.

Usage: ``python benchmarks/bench_studies.py [--n 16] [--duration 2] [--workers 2] [--repeat 3] [--out FILE]``
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_write_json
from fnftsm.dynamics import RandomPerturbation
from fnftsm.paper import paper_case
from fnftsm.studies import execute, monte_carlo

BOUNDS = RandomPerturbation(mass=0.1, inertia=0.1, com=0.01)  # relative, relative, [m]


def timed(fn: Any) -> tuple[float, Any]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def best(fn: Any, repeat: int) -> tuple[float, Any]:
    runs = [timed(fn) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def cpu_of_tree() -> float:
    """CPU time [s] of this process and all its descendants so far (psutil ships with distributed)."""
    import psutil

    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += t.user + t.system
    return total


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=16, help="cases in the batch")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time per case [s]")
    p.add_argument("--workers", type=int, default=2, help="worker processes (process and dask)")
    p.add_argument("--repeat", type=int, default=3, help="turns of the serial, process and warm Dask batches")
    p.add_argument("--noop", type=int, default=200, help="no-op tasks for the Dask overhead")
    p.add_argument("--out", type=Path, default=None, help="write the numbers as JSON")
    args = p.parse_args()

    base = paper_case("method1", mode="sampled", duration=args.duration, metric_t0=min(2.0, args.duration))
    monte_carlo(base, 1, perturbation=BOUNDS, seed=0)  # warm-up: imports and the robot cache of this process
    study = monte_carlo(base, args.n, perturbation=BOUNDS, seed=0)
    cases = study.cases()
    n, w = len(cases), args.workers
    rows: dict[str, float] = {}
    load_before = os.getloadavg()[0]  # other work on the machine takes cores from the workers

    # The executors take turns, best of --repeat each, since the load of other work drifts. The
    # process pools are forked before any Dask thread exists in this process.
    runs: dict[str, list[tuple[float, Any]]] = {"serial": [], "process": [], "dask_warm": []}
    for _ in range(args.repeat):
        runs["serial"].append(timed(lambda: execute(cases)[0]))
        runs["process"].append(timed(lambda: execute(cases, executor="process", max_workers=w)[0]))

    import distributed

    rows["dask_owned"], _ = timed(lambda: execute(cases, executor="dask", max_workers=w))
    t_start, cluster = timed(
        lambda: distributed.LocalCluster(
            n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
        )
    )
    client = distributed.Client(cluster)
    try:
        rows["dask_cold"], _ = timed(lambda: execute(cases, executor=client))
        for _ in range(args.repeat):
            runs["serial"].append(timed(lambda: execute(cases)[0]))
            runs["dask_warm"].append(timed(lambda: execute(cases, executor=client)[0]))
        fastest = {name: min(r, key=lambda x: x[0]) for name, r in runs.items()}
        rows.update({name: f[0] for name, f in fastest.items()})
        serial_records, warm = fastest["serial"][1], fastest["dask_warm"][1]

        # CPU of this process (client and scheduler) and of every nanny and worker, over one more warm batch.
        tree_before = cpu_of_tree()
        extra = execute(cases, executor=client)[0]
        dask_cpu_overhead = (cpu_of_tree() - tree_before - sum(r["cpu_time_s"] for r in extra)) / n

        def noop() -> None:
            futures = client.map(abs, range(-args.noop, 0), pure=False)
            for fut in distributed.as_completed(futures):
                fut.result()

        noop()  # warm-up
        t_noop, _ = best(noop, args.repeat)
    finally:
        client.close()
        cluster.close()
    rows = {k: rows[k] for k in ("serial", "process", "dask_owned", "dask_cold", "dask_warm")}

    busy = sum(r["wall_time_s"] for r in warm)
    serial_case = rows["serial"] / n
    out: dict[str, Any] = {
        "batch": {"n": n, "duration_s": args.duration, "dt_s": base.dt, "controller": base.controller},
        "workers": w,
        "cpus": os.cpu_count(),
        "load_average_1min": [load_before, os.getloadavg()[0]],
        "serial_s_per_case": serial_case,
        "rows": {
            name: {"s_per_case": t / n, "time_ratio_vs_serial": t / rows["serial"], "speedup": rows["serial"] / t}
            for name, t in rows.items()
        },
        "dask_cluster_start_s": t_start,
        "dask_noop_ms_per_task": 1e3 * t_noop / args.noop,
        "dask_cpu_overhead_ms_per_case": 1e3 * dask_cpu_overhead,
        "dask_idle_ms_per_case_warm": 1e3 * max(0.0, w * rows["dask_warm"] - busy) / n,
        "mean_case_wall_s_in_workers": busy / n,
        "mean_case_wall_s_serial": sum(r["wall_time_s"] for r in serial_records) / n,
        "mean_case_cpu_s_in_workers": sum(r["cpu_time_s"] for r in warm) / n,
        "mean_case_cpu_s_serial": sum(r["cpu_time_s"] for r in serial_records) / n,
    }
    print(
        f"batch: {n} cases of {args.duration:g} s (method 1, 1 kHz), {w} workers, {os.cpu_count()} CPUs, "
        f"1-min load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    print(f"{'executor':<12}{'s/case':>10}{'time/serial':>14}{'speedup':>10}")
    for name, row in out["rows"].items():
        print(f"{name:<12}{row['s_per_case']:>10.4f}{row['time_ratio_vs_serial']:>14.3f}{row['speedup']:>10.2f}")
    print(f"dask cluster start-up: {t_start:.2f} s")
    print(f"dask no-op round trip: {out['dask_noop_ms_per_task']:.2f} ms/task ({args.noop} tasks)")
    print(
        f"dask CPU overhead per case (client, scheduler, nannies, workers minus the cases): "
        f"{out['dask_cpu_overhead_ms_per_case']:.1f} ms"
    )
    print(f"dask idle time per case (warm batch, workers x elapsed - busy): {out['dask_idle_ms_per_case_warm']:.1f} ms")
    print(
        f"per case, wall / CPU: serial {out['mean_case_wall_s_serial']:.4f} / {out['mean_case_cpu_s_serial']:.4f} s, "
        f"Dask workers {out['mean_case_wall_s_in_workers']:.4f} / {out['mean_case_cpu_s_in_workers']:.4f} s "
        "(wall > CPU: the core was shared)"
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.out, out, allow_nan=True)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
