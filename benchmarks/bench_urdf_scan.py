"""URDF pre-check cost against file size: fnftsm's byte-marker search versus ElementTree.parse.

Each file is a valid two-joint URDF preceded by one comment of S MB (the worst case for Python's
expat parsers, which re-scan the unfinished comment on every 1 MiB chunk). Printed per size: the time of
``fnftsm.dynamics.urdf.scan_urdf``, of ``xml.etree.ElementTree.parse`` and of Pinocchio's own parser,
and the ratios against the smallest size measured in the same process (linear growth doubles the
time when the size doubles; quadratic growth quadruples it).

Usage: python benchmarks/bench_urdf_scan.py [--sizes 4 8 16 32] [--out benchmarks/results/urdf_scan.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pinocchio as pin

from fnftsm._io import atomic_write, atomic_write_json
from fnftsm.dynamics.urdf import scan_urdf

BODY = (
    "<robot name='r'><link name='a'/><link name='b'><inertial><mass value='1'/>"
    "<inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link>"
    "<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
    "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>"
)


def best_of(fn: Any, repeat: int) -> float:
    """Fastest of ``repeat`` runs [s] (the others measure interference from other processes)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=float, nargs="*", default=[4.0, 8.0, 16.0], help="comment sizes [MB]")
    p.add_argument("--repeat", type=int, default=3, help="repetitions (best is kept)")
    p.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mb in args.sizes:
            path = Path(tmp) / f"comment_{mb:g}MB.urdf"
            atomic_write(path, "<?xml version='1.0'?>\n<!--" + "x" * int(mb * 2**20) + "-->\n" + BODY)
            row = {
                "size_mb": mb,
                "scan_s": best_of(lambda path=path: scan_urdf(path), args.repeat),
                "elementtree_s": best_of(lambda path=path: ET.parse(path), args.repeat),
                "pinocchio_s": best_of(lambda path=path: pin.buildModelFromUrdf(str(path)), args.repeat),
            }
            rows.append(row)
    base = rows[0]
    print(
        f"{'size [MB]':>10} {'scan [s]':>10} {'x':>6} {'ElementTree [s]':>16} {'x':>6} {'Pinocchio [s]':>14} {'x':>6}"
    )
    for r in rows:
        print(
            f"{r['size_mb']:>10g} {r['scan_s']:>10.3f} {r['scan_s'] / base['scan_s']:>6.1f} "
            f"{r['elementtree_s']:>16.3f} {r['elementtree_s'] / base['elementtree_s']:>6.1f} "
            f"{r['pinocchio_s']:>14.3f} {r['pinocchio_s'] / base['pinocchio_s']:>6.1f}"
        )
    if args.out is not None:
        atomic_write_json(args.out, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
