"""Do two runs of the same comparison with different seeds name the same winner? Cell by cell, at several trial counts.

For each seed, the comparison (``fnftsm.tuning.compare``) runs at each ``--trials`` count in increasing order
in one output directory per seed: the studies grow from one count to the next (a rerun with more trials
resumes them) and the held-out evaluations already done are kept. After each count, ``compare.json`` is
copied to ``compare_T<count>.json``. Two runs agree on a (robot, budget) cell when they name the same
winner, or the same set of tied methods (``cells[].best``); budgets are matched by their position
(lowest, ..., highest), since auto levels come from each seed's tuning plants. The default-gains cells
are left out (tuning does not change them). Printed per count: the agreeing cells, their fraction, and
each cell's two answers; the target is 80 %.

Usage: ``python benchmarks/compare_agreement.py --robots ur5,two_link --methods method1,method3,bl_smc,ctc_pd
--trials 12,24,48 --seeds 0,1 --out DIR [--workers 2] [--plants 2] [--heldout 16] [--search front] [--prune]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_write_json
from fnftsm.tuning import Evaluator
from fnftsm.tuning.comparison import agreement, compare


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="ur5,two_link")
    parser.add_argument("--methods", default="method1,method3,bl_smc,ctc_pd")
    parser.add_argument("--trials", default="12,24,48")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--plants", type=int, default=2)
    parser.add_argument("--heldout", type=int, default=16)
    parser.add_argument("--search", default="front")
    parser.add_argument("--prune", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    robots, methods = args.robots.split(","), args.methods.split(",")
    counts = sorted(int(t) for t in args.trials.split(","))
    seeds = [int(s) for s in args.seeds.split(",")]
    tables: dict[tuple[int, int], dict[str, Any]] = {}
    walls: dict[str, float] = {}
    with Evaluator("process", workers=args.workers) as ev:
        for t in counts:  # each count for both seeds before the next: the smaller counts' answer comes first
            for seed in seeds:
                out = args.out / f"seed{seed}"
                start = time.perf_counter()
                tables[(seed, t)] = compare(robots, methods, t, out, ev, seed=seed, plants=args.plants,
                                            heldout=args.heldout, search=args.search, prune=args.prune,
                                            replays=False, figures=False)  # fmt: skip
                walls[f"seed{seed}_T{t}"] = time.perf_counter() - start
                shutil.copyfile(out / "compare.json", out / f"compare_T{t}.json")
                print(f"seed {seed}, {t} trials: {walls[f'seed{seed}_T{t}']:.0f} s", flush=True)
    summary: dict[str, Any] = {"settings": vars(args) | {"out": str(args.out)}, "wall_s": walls, "by_trials": {}}
    for t in counts:
        res = agreement(tables[(seeds[0], t)], tables[(seeds[1], t)])
        summary["by_trials"][str(t)] = res
        print(f"{t} trials: {res['same']}/{res['cells']} cells agree ({res['fraction']:.0%})")
        for c in res["details"]:
            print(f"  {c['robot']} budget {c['level']}: {c['a']} | {c['b']}{'' if c['same'] else '  <- differs'}")
    atomic_write_json(args.out / "agreement.json", json.loads(json.dumps(summary)))


if __name__ == "__main__":
    main()
