"""Monte Carlo of methods 1 and 3 on the paper's arm with ±10 % mass and inertia and ±1 cm c.o.m. errors, at 1 kHz."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fnftsm._io import atomic_write
from fnftsm.dynamics import RandomPerturbation
from fnftsm.metrics import default_metric_t0
from fnftsm.paper import paper_case
from fnftsm.studies import monte_carlo

METHODS = ("method1", "method3")
BOUNDS = RandomPerturbation(mass=0.1, inertia=0.1, com=0.01)  # relative, relative, [m] per axis


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--n", type=int, default=20, help="samples per method")
    p.add_argument("--executor", choices=["serial", "process", "dask"], default="serial", help="where the runs go")
    p.add_argument("--workers", type=int, default=None, help="worker processes (process, dask; default: CPUs)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s]")
    p.add_argument("--seed", type=int, default=2024, help="master seed (same plants for both methods)")
    p.add_argument("--out", type=Path, default=None, help="directory for mc_<method>.json and mc.md")
    p.add_argument("--progress", action="store_true", help="show progress")
    args = p.parse_args(argv)

    t_start = time.perf_counter()
    tables, means = [], {}
    t0 = default_metric_t0(args.duration)  # 2 s, or the second half of a shorter run (never one sample)
    rmse = f"rmse_after_{t0:g}s_rad"
    for method in METHODS:
        # The paper's case (3 sin(2 pi t) N m on each joint), 1 kHz sampled; the same seed draws the
        # same plants for both methods, so their difference is not sampling noise.
        base = paper_case(method, mode="sampled", duration=args.duration, dt=1e-3, metric_t0=t0)
        study = monte_carlo(
            base,
            args.n,
            perturbation=BOUNDS,
            seed=args.seed,
            executor=args.executor,
            max_workers=args.workers,
            progress=args.progress,
        )
        tables.append(f"## {method}\n\n{study.table()}")
        means[method] = study.aggregate["metrics"].get(rmse, {}).get("mean")
        if args.out is not None:
            study.to_json(args.out / f"mc_{method}.json")
    text = "\n\n".join(tables)
    text += f"\n\nmean {rmse} per joint: " + "; ".join(
        f"{m}: " + " / ".join("-" if x is None else f"{x:.3g}" for x in (means[m] or [])) for m in METHODS
    )
    print(text)
    if args.out is not None:
        atomic_write(args.out / "mc.md", text + "\n")
        print(f"\nwrote mc_method1.json, mc_method3.json and mc.md in {args.out}")
    print(f"done in {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
