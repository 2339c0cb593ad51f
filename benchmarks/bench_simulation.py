"""Per-control-step cost of the sampled-data closed loop, with baselines measured in the same process.

Case: the paper's method 1 (Oustaloup operators, momentum NDO; compiled step, and the composed parts with
``fast=False`` beside it) and method 2 (compiled), 1 kHz control, one RK4 plant step per control
step, 10 s by default, on two_link, ur5, kinova, panda and the Unitree Z1 (stiff URDF friction: the
implicit-friction plant step). Baselines measured here, in this process:

- ``floor``: the Pinocchio calls one step needs and nothing else (crba, Coriolis matrix, gravity,
  four ABA calls): the cost no Python implementation can go below;
- ``numpy``: a plain numpy implementation of the same loop on the paper's closed-form M, C, G (two-link
  only): what a user would write by hand (about 100 us per step on an idle machine).

Each robot's runs and its floor are measured in interleaved rounds (``--repeat``; CPU time of this
process): the times printed are the best round's, the ratio to the floor the median of the rounds'
ratios (a step and its floor measured side by side share the machine's speed of that minute, which
drifts by up to 2x here).

Paired against another version of fnftsm (``--vs REF``, a git ref such as ``main``): the per-step
cost of methods 1 and 2, computed torque and the boundary-layer SMC on every robot, for this
checkout (or ``--this REF``) and for ``git archive REF`` unpacked in a temporary folder, in two
worker processes that time each (robot, controller) in turn (A B, then B A in the next round); the
ratio A / B is printed as the median of the rounds' ratios (a pair shares a few seconds of the machine)
and as the ratio of each side's best round (robust on a loaded machine).

Usage: ``python benchmarks/bench_simulation.py [--duration 10] [--repeat 3] [--out benchmarks/results/simulation.json]``
``[--vs main]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

import fnftsm
from fnftsm.control import ComputedTorque, boundary_layer_smc, method1, method2
from fnftsm.disturbance import SinusoidalDisturbance
from fnftsm.reference import PaperReference, SinusoidReference
from fnftsm.simulation import simulate

ROBOTS = [
    ("two_link", None),
    ("ur5", None),
    ("kinova", None),
    ("panda", ["panda_finger_joint1", "panda_finger_joint2"]),
]
ROBOTS.append(("z1", None))
#: The controllers the paired comparison (--vs) times, by the factories both versions have.
PAIRED = {"method1": method1, "method2": method2, "ctc_pd": ComputedTorque, "bl_smc": boundary_layer_smc}


def best_of(fn, repeat: int) -> float:
    # CPU time of this process: on a shared machine it is far less disturbed by other processes than wall time
    best = math.inf
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def floor_cost(robot: fnftsm.RobotModel, steps: int, repeat: int = 3) -> float:
    """Seconds per step of the bare Pinocchio calls of one control + RK4 step."""
    m, d = robot.model, robot.model.createData()
    q = pin.neutral(m)
    v = np.zeros(robot.nv)
    tau = np.zeros(robot.nv)

    def run() -> None:
        for _ in range(steps):
            pin.crba(m, d, q)
            pin.computeCoriolisMatrix(m, d, q, v)
            pin.computeGeneralizedGravity(m, d, q)
            for _ in range(4):
                pin.aba(m, d, q, v, tau)

    return best_of(run, repeat) / steps


def numpy_paper_loop(duration: float, h: float = 1e-3) -> int:
    """Hand-written method 1 on the closed-form two-link model (Oustaloup filters, momentum NDO, RK4)."""
    from fnftsm.fractional import OustaloupFilter

    vv, q01, q02, g = 13.33, 8.98, 8.75, 9.8

    def mcg(q, dq):
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        M = np.array([[vv + q01 + 2 * q02 * c2, q01 + q02 * c2], [q01 + q02 * c2, q01]])
        C = np.array([[-q02 * dq[1] * s2, -q02 * (dq[0] + dq[1]) * s2], [q02 * dq[0] * s2, 0.0]])
        G = np.array([15 * g * math.cos(q[0]) + 8.75 * g * math.cos(q[0] + q[1]), 8.75 * g * math.cos(q[0] + q[1])])
        return M, C, G

    def acc(q, dq, tau):
        M, C, G = mcg(q, dq)
        return np.linalg.solve(M, tau - C @ dq - G)

    w_h = (1.0 / (h * 60.0)) ** (1 / 0.9)
    fa, fb = OustaloupFilter(0.1, (1e-3, 1e3)), OustaloupFilter(0.9, (1e-3, w_h))
    ea, eb = np.exp(-fa.rates * h), np.exp(-fb.rates * h)
    xa, xb = np.zeros((2, fa.n_states)), np.zeros((2, fb.n_states))
    from fnftsm.paper import INITIAL_STATE_READINGS

    q0, v0 = INITIAL_STATE_READINGS["q1_dq1_q2_dq2"]  # the paper's initial state, as paper_case reads it
    q, dq = np.array(q0), np.array(v0)
    integral, tau_hat, prev = np.zeros(2), np.zeros(2), None
    n = round(duration / h)
    for k in range(n):
        t = k * h
        qr = np.array([math.cos(math.pi * t), math.sin(math.pi * t)])
        vr = math.pi * np.array([-math.sin(math.pi * t), math.cos(math.pi * t)])
        ar = -(math.pi**2) * qr
        e, de = qr - q, vr - dq
        da = fa.output(xa, e)
        xa = ea * xa + (1 - ea) * e[:, None]
        s = da + 60 * e + 5 * np.abs(e) ** (5 / 3) * np.sign(e)
        reach = 15 * np.sqrt(np.abs(s)) * np.tanh(s) + integral + 3 * s
        integral = integral + h * 30 * np.tanh(s)
        br = reach + 60 * de + 5 * 5 / 3 * np.abs(e) ** (2 / 3) * de
        u = fb.output(xb, br)
        xb = eb * xb + (1 - eb) * br[:, None]
        M, C, G = mcg(q, dq)
        p = M @ dq
        if prev is not None:
            ed = math.exp(-50 * h)
            tau_hat = ed * tau_hat + (1 - ed) * ((p - prev[0]) / h - prev[1] - prev[2])
        tau = M @ (ar + u) + C @ dq + G - tau_hat
        prev = (p, C.T @ dq - G, tau)
        td = 3 * np.sin(2 * np.pi * np.array([t, t + h / 2, t + h]))
        k1 = acc(q, dq, tau + td[0])
        k2 = acc(q + h / 2 * dq, dq + h / 2 * k1, tau + td[1])
        k3 = acc(q + h / 2 * (dq + h / 2 * k1), dq + h / 2 * k2, tau + td[1])
        k4 = acc(q + h * (dq + h / 2 * k2), dq + h * k3, tau + td[2])
        q = q + h / 6 * (dq + 2 * (dq + h / 2 * k1) + 2 * (dq + h / 2 * k2) + dq + h * k3)
        dq = dq + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return n


def paired_worker() -> None:
    """Serve timing requests on stdin (one JSON line ``[robot, controller, duration, repeat]`` each).

    Answers one line: the best of ``repeat`` runs' seconds per step, for the fnftsm on the path (one
    side of a --vs comparison; the robots and controllers are built once and kept).
    """
    warnings.simplefilter("ignore")  # a timing case: the zero-centred sinusoid leaves some joints' limits
    h, cases = 1e-3, {}
    for line in sys.stdin:
        name, key, duration, repeat = json.loads(line)
        if name not in cases:
            robot = fnftsm.load_robot(name, lock=dict(ROBOTS)[name], geometry=False)
            if name == "two_link":  # the paper's case: its reference, [q1, q1', q2, q2'] = [0, 3, 1, 0], 3 sin(2 pi t)
                cases[name] = robot, PaperReference(), [0.0, 1.0], [3.0, 0.0], SinusoidalDisturbance(2, 3.0, 1.0)
            else:
                ref = SinusoidReference(np.zeros(robot.nv), 0.3, 0.25)
                cases[name] = robot, ref, None, None, SinusoidalDisturbance(robot.nv, 0.0, 1.0)
        robot, ref, q0, v0, dist = cases[name]

        def run(robot=robot, ref=ref, q0=q0, v0=v0, dist=dist, make=PAIRED[key], duration=duration) -> None:
            simulate(robot, make(robot, h), ref, duration=duration, q0=q0, v0=v0, disturbance=dist)

        run()  # compile or load the numba functions
        print(json.dumps(best_of(run, repeat) / (round(duration / h) + 1)), flush=True)


def paired(ref: str, duration: float, repeat: int, this: str | None = None) -> dict[str, dict[str, dict[str, float]]]:
    """Ratios (this checkout, or git ref ``this``) / ``ref`` of the seconds per step, robot by robot.

    ``median``: the median of the rounds' ratios; ``best``: the best round of each side, divided (on a
    loaded machine a round's ratio swings by 2x while the best times stay within a few per cent).

    Two worker processes (A: this, B: ref) stay up; every (robot, controller) is timed in A and B in
    turn, ``repeat`` rounds, the order swapped every round, so each pair shares a few seconds of the
    machine.
    """
    here = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="fnftsm-bench-") as tmp:
        roots = [here, Path(tmp) / "b"]
        for r, name in zip([Path(tmp) / "a", roots[1]], [this, ref], strict=True):
            if name is not None:
                r.mkdir()
                archive = subprocess.run(["git", "-C", str(here), "archive", name], capture_output=True, check=True)
                subprocess.run(["tar", "-x", "-C", str(r)], input=archive.stdout, check=True)
        if this is not None:
            roots[0] = Path(tmp) / "a"
        script = [sys.executable, str(Path(__file__).resolve()), "--worker"]
        workers = [
            subprocess.Popen(script, env=dict(os.environ, PYTHONPATH=str(r)), cwd=tmp, stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
            for r in roots
        ]  # fmt: skip

        def ask(w: subprocess.Popen[str], robot: str, key: str) -> float:
            assert w.stdin is not None and w.stdout is not None
            w.stdin.write(json.dumps([robot, key, duration, 2]) + "\n")
            w.stdin.flush()
            return float(json.loads(w.stdout.readline()))

        times: dict[str, dict[str, list[tuple[float, float]]]] = {}
        try:
            for i in range(repeat):
                for robot, _ in ROBOTS:
                    for key in PAIRED:
                        order = (0, 1) if i % 2 == 0 else (1, 0)
                        t = {k: ask(workers[k], robot, key) for k in order}
                        times.setdefault(robot, {}).setdefault(key, []).append((t[0], t[1]))
        finally:
            for w in workers:
                w.kill()
                w.wait()
    what = f"{this or 'this checkout'} / {ref}"
    median = {r: {k: float(np.median([a / b for a, b in v])) for k, v in row.items()} for r, row in times.items()}
    best = {r: {k: min(a for a, _ in v) / min(b for _, b in v) for k, v in row.items()} for r, row in times.items()}
    for title, table in (("median of the paired rounds' ratios", median), ("ratio of the best rounds", best)):
        print(f"per-step cost, {what} ({title}, {repeat} rounds, {duration:g} s at 1 kHz)")
        print(f"{'robot':10s} " + " ".join(f"{k:>9s}" for k in PAIRED))
        for robot, row in table.items():
            print(f"{robot:10s} " + " ".join(f"{x:9.3f}" for x in row.values()))
    return {"median": median, "best": best}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    p.add_argument("--repeat", type=int, default=3, help="repetitions (best is kept)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write the rows as JSON (benchmarks/results/simulation.json is the recorded one)",
    )
    p.add_argument("--vs", metavar="REF", help="time this checkout against git ref REF, paired (see the module doc)")
    p.add_argument("--this", metavar="REF", help="with --vs: time git ref REF instead of this checkout")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        paired_worker()
        return
    from fnftsm._io import atomic_write_json
    from fnftsm.paper import paper_case

    if args.vs:
        result = paired(args.vs, args.duration, args.repeat, args.this)
        if args.out is not None:
            out = args.out.with_name(f"{args.out.stem}_vs_{args.vs.replace('/', '_')}.json")
            atomic_write_json(out, {"duration_s": args.duration, "vs": args.vs, "ratio": result})
            print(f"wrote {out}")
        return
    h = 1e-3
    rows = []
    cases = ROBOTS
    targets = {"two_link": 15.0, "ur5": 24.0, "panda": 28.0}  # issue 12, us per control step on an idle machine
    for name, lock in cases:
        robot = fnftsm.load_robot(name, lock=lock, geometry=False)
        if name == "two_link":  # the paper's case, from its one builder
            paper = paper_case("method1", mode="sampled", dt=h)
            ref, q0, v0, dist = paper.make_reference(2), paper.q0, paper.v0, paper.make_disturbance(2)
        else:
            ref, q0, v0 = SinusoidReference(np.zeros(robot.nv), 0.3, 0.25), None, None
            dist = SinusoidalDisturbance(robot.nv, 0.0, 1.0)

        def run(robot=robot, ref=ref, q0=q0, v0=v0, dist=dist, fast=True, make=method1) -> None:
            ctrl = make(robot, h, fast=fast)
            simulate(robot, ctrl, ref, duration=args.duration, q0=q0, v0=v0, disturbance=dist)

        steps = round(args.duration / h) + 1
        run()  # compile the numba step once (cached on disk afterwards)
        # Interleaved rounds, the best of each kept: this machine's speed drifts by 2x from one minute to
        # the next, so the step and its floor are measured side by side in every round, not one after the other.
        # The ratio to the floor is the median of the rounds' ratios (each round's pair shares its minute).
        per_step = composed = m2 = floor = math.inf
        ratios = []
        for _ in range(args.repeat):
            step_i = best_of(run, 1) / steps
            floor_i = floor_cost(robot, 2000, repeat=1)
            ratios.append(step_i / floor_i)
            per_step, floor = min(per_step, step_i), min(floor, floor_i)
            composed = min(composed, best_of(lambda run=run: run(fast=False), 1) / steps)
            m2 = min(m2, best_of(lambda run=run: run(make=method2), 1) / steps)
        meta = simulate(robot, method1(robot, h), ref, duration=0.01, q0=q0, v0=v0).metadata
        row = {
            "robot": name,
            "nv": robot.nv,
            "nq": robot.nq,
            "us_per_step": per_step * 1e6,
            "composed_parts_us_per_step": composed * 1e6,
            "method2_us_per_step": m2 * 1e6,
            "integrator": meta["integrator"],
            "floor_us_per_step": floor * 1e6,
            "ratio_to_floor": float(np.median(ratios)),
            "ratio_to_floor_per_round": ratios,
        }
        rows.append(row)
    t = best_of(lambda: numpy_paper_loop(args.duration), 1)
    numpy_us = t / round(args.duration / h) * 1e6
    rows[0]["numpy_closed_form_us_per_step"] = numpy_us
    rows[0]["speedup_vs_numpy"] = numpy_us / rows[0]["us_per_step"]
    print(f"sampled-data method 1, {args.duration:g} s at 1 kHz, one RK4 plant step per control step")
    print(
        f"{'robot':10s} {'nv':>3s} {'us/step':>9s} {'parts us':>9s} {'m2 us':>8s} {'floor us':>9s} {'x floor':>8s} "
        f"{'target x floor':>15s}  integrator"
    )
    for r in rows:
        # the targets are absolute (idle machine); as a ratio to the floor they survive a loaded machine
        goal = targets.get(r["robot"])
        floor_idle = {"two_link": 5.0, "ur5": 11.2, "panda": 12.7}.get(r["robot"])
        target = f"{goal / floor_idle:15.2f}" if goal and floor_idle else f"{'-':>15s}"
        print(
            f"{r['robot']:10s} {r['nv']:3d} {r['us_per_step']:9.1f} {r['composed_parts_us_per_step']:9.1f} "
            f"{r['method2_us_per_step']:8.1f} {r['floor_us_per_step']:9.1f} {r['ratio_to_floor']:8.2f} {target}  "
            f"{r['integrator']}"
        )
    speedup = rows[0]["speedup_vs_numpy"]
    print(f"plain numpy closed-form two-link loop: {numpy_us:.1f} us/step; fnftsm is {speedup:.2f}x faster")
    if args.out is not None:
        atomic_write_json(args.out, {"duration_s": args.duration, "dt_s": h, "rows": rows}, allow_nan=True)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
