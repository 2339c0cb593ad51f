"""Cold start of the CLI: a one-step-scale run as a whole process, against floors measured in the same run.

Command timed (issue 12's case): ``python -m fnftsm simulate --robot two_link --method method1
--duration 0.01 --out DIR``, from the second process on (a warm-up run fills numba's on-disk cache and
Python's bytecode cache first). Baselines, each a whole process, taken in turn with the command so
that a drifting machine load hits all of them alike:

- ``python``: the interpreter alone (``python -c pass``);
- ``numpy+pinocchio``: importing the two libraries any Pinocchio tool needs;
- ``+numba``: the same, plus calling one cached compiled function of a one-line module (what any
  numba user pays in a new process: importing numba and initialising its typing and lowering
  registries to load the cached code);
- ``--baseline PATH`` (optional): the same command run from another checkout (``PYTHONPATH=PATH``),
  e.g. main before a change.

It also checks that the timed runs add no file to numba's cache (a cache miss compiles every time).
The floors end as the CLI does (:func:`fnftsm.cli.entry`: exit handlers run, interpreter teardown
skipped). Every process starts in an empty directory, so that ``python -m`` finds fnftsm on
``PYTHONPATH``, not in the current directory. Medians of ``--repeat`` runs are printed, in-process
phases (``--phases``) beside them.

Usage: ``python benchmarks/bench_startup.py [--repeat 7] [--baseline /path/to/old/checkout] [--phases]
[--out FILE]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fnftsm._io import atomic_write_json

ROOT = Path(__file__).resolve().parents[1]
#: A module with one cached compiled function: loading it is what any numba user pays in a new process.
FLOOR_MODULE = """
import numba

@numba.njit(cache=True)
def one(x):
    return x + 1.0
"""
#: The floors end as the CLI does (fnftsm.cli.entry: exit handlers, then no interpreter teardown).
QUICK_EXIT = "import atexit, os; atexit.register(os._exit, 0)\n"
PHASES = r"""
import sys, time
t = [time.perf_counter()]
def lap(name):
    now = time.perf_counter(); print(f"{name}\t{now - t[0]:.4f}"); t[0] = now
import numpy; lap("import numpy")
import pinocchio; lap("import pinocchio")
import fnftsm; lap("import fnftsm")
from fnftsm import cli
parser = cli.build_parser("simulate"); lap("import fnftsm.cli + build the simulate parser")
args = parser.parse_args(["simulate", "--duration", "0.01", "--out", sys.argv[1]])
robot = fnftsm.load_robot("two_link"); lap("load_robot('two_link')")
import numba; lap("import numba")
ctrl = cli._controller(args, robot); lap("build method1 (imports the kernels)")
from fnftsm.paper import paper_case
case = paper_case("method1", mode="sampled", dt=1e-3, duration=0.001, metric_t0=0.0); lap("paper_case")
ref, dist = case.make_reference(2), case.make_disturbance(2)
case.simulate(robot, ctrl, ref, dist); lap("first simulate (loads the cached kernels)")
case.simulate(robot, ctrl, ref, dist); lap("second simulate")
"""


def cache_files() -> set[Path]:
    """Numba's cache files of fnftsm (``__pycache__`` beside the sources, or NUMBA_CACHE_DIR)."""
    roots = [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else [ROOT / "fnftsm"]
    return {p for r in roots if r.exists() for p in r.rglob("*.nbc")}


def run(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one whole process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=cwd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.stderr:
        proc.stderr.close()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {err[-2000:]}")
    return wall, usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout to run the command from")
    parser.add_argument("--phases", action="store_true", help="also print the in-process phases")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args()
    py = sys.executable
    out = Path(tempfile.mkdtemp(prefix="fnftsm-startup-"))
    command = [py, "-m", "fnftsm", "simulate", "--robot", "two_link", "--method", "method1", "--duration", "0.01"]
    (out / "floor").mkdir()
    (out / "floor" / "floor_module.py").write_text(FLOOR_MODULE)  # a scratch module (not project output)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    floor_env = {**os.environ, "PYTHONPATH": str(out / "floor")}
    cases: dict[str, tuple[list[str], dict[str, str]]] = {
        "python": ([py, "-c", QUICK_EXIT], floor_env),
        "numpy+pinocchio": ([py, "-c", QUICK_EXIT + "import numpy, pinocchio"], floor_env),
        "+numba": ([py, "-c", QUICK_EXIT + "import numpy, pinocchio, floor_module; floor_module.one(1.0)"], floor_env),
        "fnftsm simulate": ([*command, "--out", str(out / "new")], env),
    }
    if args.baseline is not None:
        old_env = {**os.environ, "PYTHONPATH": str(args.baseline.resolve())}
        cases["baseline simulate"] = ([*command, "--out", str(out / "old")], old_env)
    cwd = out / "cwd"
    cwd.mkdir()
    for cmd, e in cases.values():  # warm-up: numba's cache and the bytecode caches are filled
        run(cmd, e, cwd)
    before = cache_files()
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeat):
        for name, (cmd, e) in cases.items():
            w, c = run(cmd, e, cwd)
            wall[name].append(w)
            cpu[name].append(c)
    added = sorted(str(p) for p in cache_files() - before)
    med = {k: statistics.median(v) for k, v in wall.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    new = med["fnftsm simulate"]
    print(f"whole processes, median of {args.repeat} (wall / CPU seconds), ratios of the command to each")
    for name in cases:
        ratio = f"{new / med[name]:6.2f}x" if name != "fnftsm simulate" else "      -"
        print(f"  {name:20s} {med[name]:7.3f} s  {med_cpu[name]:7.3f} s cpu   command / this: {ratio}")
    print(f"  the command beyond numpy+pinocchio+numba: {new - med['+numba']:.3f} s")
    print(f"  numba cache files added by the timed runs: {len(added)}" + (f" {added}" if added else ""))
    figures: dict[str, object] = {
        "repeat": args.repeat,
        "wall_median_s": med,
        "cpu_median_s": med_cpu,
        "wall_s": wall,
        "cache_files_added": added,
    }
    if args.phases:
        proc = subprocess.run([py, "-c", PHASES, str(out / "phases")], capture_output=True, text=True, env=env, cwd=cwd)
        if proc.returncode != 0:
            raise SystemExit(proc.stderr)
        print("in-process phases (one run):")
        phases = {}
        for line in proc.stdout.splitlines():
            name, sec = line.split("\t")
            phases[name] = float(sec)
            print(f"  {name:45s} {1e3 * float(sec):8.1f} ms")
        figures["phases_s"] = phases
    if args.out is not None:
        atomic_write_json(args.out, figures)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
