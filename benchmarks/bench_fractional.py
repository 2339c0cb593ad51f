"""Per-step cost of the online fractional operators against run length (7 channels, dt = 1 ms).

For every scheme and run length N in 1e3, 1e4, 1e5, 1e6 the operator is brought to sample N - W
and the next W = 500 steps are timed, 15 times from the same snapshot; the table shows the
fastest repeat (timeit's convention: the others measure interference from other processes), the
JSON also holds the median. Constant-cost schemes ("soe", "oustaloup") really run the N - W steps; the full-memory
schemes ("gl", "l1") are brought there by restoring a snapshot with a random history of that
length, so the window is measured at the true history length without stepping through it.

Baseline, measured in the same process: one bare ``ndarray.dot`` of a (m,) vector with an (m, 7)
matrix, m = the linear SOE's number of rows, which is the floor of any numpy implementation.

Usage: python benchmarks/bench_fractional.py [--out benchmarks/results/fractional.json] [--quick]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm._io import atomic_write_json
from fnftsm.fractional import FractionalOperator, derivative

CHANNELS = 7
DT = 1e-3  # [s]
ORDER = 0.9
WINDOW = 500  # steps per timed window
REPEATS = 15
LENGTHS = (10**3, 10**4, 10**5, 10**6)
SCHEMES: list[tuple[str, str, dict[str, Any], bool]] = [
    # label, scheme, options, constant cost
    ("gl", "gl", {}, False),
    ("l1 linear", "l1", {}, False),
    ("l1 quadratic", "l1", {"variant": "quadratic"}, False),
    ("soe linear", "soe", {}, True),
    ("soe quadratic", "soe", {"variant": "quadratic"}, True),
    ("oustaloup N=5", "oustaloup", {}, True),
]
FLAT_LIMIT = 1.5  # slowest / fastest per-step cost of a constant-cost scheme
SOE_LIMIT_US = 10.0  # linear SOE at 1e6 steps, 7 channels


def _signal(n: int, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(n)[:, None] * DT
    return np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 6, CHANNELS)) + 0.1 * rng.standard_normal((n, CHANNELS))


def _time_window(op: FractionalOperator, xs: np.ndarray, checked: bool) -> tuple[float, float]:
    """Fastest and median per-step time [s] of len(xs) steps, repeated from the same state."""
    state = op.snapshot()
    step = op.step if checked else op.step_unchecked
    times = []
    for _ in range(REPEATS):
        op.restore(state)
        t0 = time.perf_counter()
        for x in xs:
            step(x)
        times.append((time.perf_counter() - t0) / len(xs))
    op.restore(state)
    return min(times), statistics.median(times)


def _measure(op: FractionalOperator, xs: np.ndarray) -> dict[str, float]:
    fast, med = _time_window(op, xs, True)
    fast_u, med_u = _time_window(op, xs, False)
    return {
        "step_us": 1e6 * fast,
        "step_unchecked_us": 1e6 * fast_u,
        "step_median_us": 1e6 * med,
        "step_unchecked_median_us": 1e6 * med_u,
    }


def _synthetic_history(op: FractionalOperator, n: int, rng: np.random.Generator) -> None:
    """Put a full-memory operator at sample n with a random history of that length."""
    state = op.snapshot()
    data = state["data"]
    rows_per_sample = 2 if getattr(op, "variant", "linear") == "quadratic" else 1
    rows = n if op.scheme == "gl" else (n - 1) * rows_per_sample
    data["history"] = 0.1 * rng.standard_normal((rows, CHANNELS))
    for key in ("x0", "xprev", "dprev"):
        if key in data:
            data[key] = rng.standard_normal(CHANNELS)
    state["n"] = n
    op.restore(state)


def _baseline(m: int) -> float:
    w = np.random.default_rng(1).standard_normal(m)
    b = np.random.default_rng(2).standard_normal((m, CHANNELS))
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(20_000):
            w.dot(b)
        times.append((time.perf_counter() - t0) / 20_000)
    return min(times)


def run(lengths: tuple[int, ...]) -> dict[str, Any]:
    rng = np.random.default_rng(42)
    xs_window = _signal(WINDOW, rng)
    results: dict[str, Any] = {"schemes": {}}
    for label, scheme, options, constant in SCHEMES:
        entry: dict[str, Any] = {"scheme": scheme, "options": options, "constant_cost": constant, "lengths": {}}
        op = derivative(ORDER, DT, scheme=scheme, semantics="rl", channels=CHANNELS, **options)
        if constant:
            done = 0
            for n in lengths:
                todo = n - WINDOW - done
                xs = _signal(todo, rng)
                step = op.step_unchecked
                for x in xs:
                    step(x)
                done += todo
                entry["lengths"][n] = _measure(op, xs_window)
            entry["states_per_channel"] = int(op._buf.shape[0] - 1) if hasattr(op, "_buf") else None
        else:
            for n in lengths:
                full = derivative(
                    ORDER, DT, scheme=scheme, semantics="rl", channels=CHANNELS, capacity=n + WINDOW + 1, **options
                )
                _synthetic_history(full, n - WINDOW, rng)
                entry["lengths"][n] = _measure(full, xs_window)
                rows = 2 if options.get("variant") == "quadratic" else 1
                entry["lengths"][n]["history_MB"] = n * rows * CHANNELS * 8 / 1e6  # at sample n
                del full
        costs = [v["step_unchecked_us"] for v in entry["lengths"].values()]
        entry["flatness"] = max(costs) / min(costs)
        results["schemes"][label] = entry
        print(f"  measured {label}", file=sys.stderr)
    soe = derivative(ORDER, DT, scheme="soe", channels=CHANNELS)
    m = soe._buf.shape[0]  # type: ignore[attr-defined]
    results["baseline"] = {"what": f"ndarray.dot of ({m},) by ({m}, {CHANNELS})", "us": 1e6 * _baseline(m)}
    results["soe_terms"] = soe.n_terms  # type: ignore[attr-defined]
    return results


def report(results: dict[str, Any], lengths: tuple[int, ...]) -> bool:
    base = results["baseline"]["us"]
    head = "scheme".ljust(16) + "".join(f"{n:>16.0e}" for n in lengths) + "   flat"
    print(
        f"\nper-step cost [us], 7 channels, order {ORDER}, dt = {DT} s; "
        f"fastest of {REPEATS} windows of {WINDOW} steps: step (step_unchecked)"
    )
    print(f"baseline: {results['baseline']['what']} = {base:.2f} us; SOE terms: {results['soe_terms']}")
    print(head)
    ok = True
    for label, e in results["schemes"].items():
        cells = []
        for n in lengths:
            v = e["lengths"][n]
            cells.append(f"{v['step_us']:7.1f} ({v['step_unchecked_us']:.1f})".rjust(16))
        line = label.ljust(16) + "".join(cells) + f"   {e['flatness']:.2f}"
        print(line)
    print("ratio to baseline (step_unchecked):")
    for label, e in results["schemes"].items():
        print(label.ljust(16) + "".join(f"{e['lengths'][n]['step_unchecked_us'] / base:16.1f}" for n in lengths))
    for label, e in results["schemes"].items():
        if e["constant_cost"] and e["flatness"] > FLAT_LIMIT:
            ok = False
            print(f"FAIL: {label} is not flat: slowest / fastest = {e['flatness']:.2f} > {FLAT_LIMIT}")
    last = results["schemes"]["soe linear"]["lengths"][lengths[-1]]["step_us"]
    if lengths[-1] == 10**6 and last > SOE_LIMIT_US:
        ok = False
        print(f"FAIL: linear SOE costs {last:.2f} us per step at 1e6 steps > {SOE_LIMIT_US} us")
    print("all checks passed" if ok else "some checks failed")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write the results as JSON (benchmarks/results/fractional.json is the recorded one)",
    )
    parser.add_argument("--quick", action="store_true", help="run lengths 1e3 and 1e4 only")
    args = parser.parse_args(argv)
    lengths = LENGTHS[:2] if args.quick else LENGTHS
    results = run(lengths)
    ok = report(results, lengths)
    results["machine"] = {"python": platform.python_version(), "numpy": np.__version__, "platform": platform.platform()}
    results["settings"] = {"channels": CHANNELS, "dt": DT, "order": ORDER, "window": WINDOW, "repeats": REPEATS}
    if args.out is not None:
        atomic_write_json(args.out, results, default=str, allow_nan=True)
        print(f"written {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
