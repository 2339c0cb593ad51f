"""Every example-robot-data model: load it (or say why not), run method 1 and computed-torque PD for 2 s.

Writes the table of docs/robots.md ("Every example-robot-data model") between its markers with
``--docs docs/robots.md``, and the rows as JSON with ``--json PATH``. Each fixed-base model is loaded
with its default locks (fnftsm.dynamics.DEFAULT_LOCKS), tracks a 0.2 rad, 0.25 Hz sinusoid about its
reference posture (``RobotModel.reference_posture``), each joint's amplitude reduced to stay inside its
position and velocity limits, at 1 kHz with the robot's default gains (fnftsm.control.defaults), and the
worst joint's RMSE after 1 s is reported. Nominal = true model and no torque limit: the table checks that
the dynamics, the integrator and both controllers work on every model, not what its actuators can do.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import fnftsm
from fnftsm import metrics
from fnftsm._io import atomic_write, atomic_write_json
from fnftsm.control import ComputedTorque, MomentumObserver, method1
from fnftsm.control.registry import default_params
from fnftsm.dynamics.loading import robot_catalog
from fnftsm.errors import FnftsmError, SimulationDiverged
from fnftsm.reference import SinusoidReference, amplitude_within
from fnftsm.simulation import simulate

DT = 1e-3  # control period [s]
DURATION = 2.0  # simulated time [s]
AMPLITUDE = 0.2  # reference amplitude [rad or m]
FREQUENCY = 0.25  # reference frequency [Hz]
METRIC_T0 = 1.0  # RMSE window start [s]
START, END = "<!-- robot-zoo:start -->", "<!-- robot-zoo:end -->"


def zoo_reference(robot: fnftsm.RobotModel) -> SinusoidReference:
    """The 0.2 rad, 0.25 Hz sinusoid about the robot's reference posture, inside its position and velocity limits."""
    home, _ = robot.reference_posture()
    lo, hi = robot.coordinate_limits()
    amplitude = amplitude_within(home, lo, hi, AMPLITUDE, velocity_limit=robot.velocity_limit, frequency=FREQUENCY)
    return SinusoidReference(home, amplitude, FREQUENCY)


def run_robot(name: str, substeps: int = 1) -> dict[str, Any]:
    """Load ``name`` and run both controllers with ``substeps`` plant steps per period; a row of the table."""
    row: dict[str, Any] = {"robot": name, "kind": robot_catalog().get(name, "urdf file")}
    try:
        robot = fnftsm.load_robot(name, geometry=False)
    except FnftsmError as exc:
        row["refused"] = f"{type(exc).__name__}: {exc}"
        return row
    row.update(nq=robot.nq, nv=robot.nv, locked=sorted(robot.spec["lock"]))
    n_sub = int(substeps)
    row["substeps"] = n_sub
    ref = zoo_reference(robot)
    builders = {
        "method1": lambda: method1(robot, DT, **default_params(robot, "method1", DT)),
        "ctc_pd": lambda: ComputedTorque(
            robot, DT, observer=MomentumObserver(robot.nv, 50.0), **default_params(robot, "ctc_pd", DT)
        ),
    }
    for method, build in builders.items():
        try:
            res = simulate(robot, build(), ref, duration=DURATION, substeps=n_sub)
            row[method] = float(np.max(metrics.rmse(res, t0=METRIC_T0)))
            row["plant_step"] = res.metadata["integrator"]
        except SimulationDiverged as exc:
            row[method] = f"diverged at {exc.time:.3g} s"
    return row


def _cell(x: Any) -> str:
    return f"{x:.2e}" if isinstance(x, float) else str(x)


def markdown(rows: list[dict[str, Any]]) -> str:
    """The docs table."""
    lines = [
        "| robot | nq / nv | locked by default | plant step | method 1: worst RMSE after 1 s [rad] | CTC-PD [rad] |",
        "|---|---|---|---|---|---|",
    ]
    refused = []
    for r in rows:
        if "refused" in r:
            refused.append(r)
            continue
        locked = f"{len(r['locked'])} joints" if len(r["locked"]) > 3 else (", ".join(r["locked"]) or "none")
        lines.append(
            f"| `{r['robot']}` | {r['nq']} / {r['nv']} | {locked} | {r.get('plant_step', '-')} | "
            f"{_cell(r['method1'])} | {_cell(r['ctc_pd'])} |"
        )
    why = {"floating": "floating base", "sdf": "SDF model"}
    kinds: dict[str, list[str]] = {}
    for r in refused:
        kind = r.get("kind", "")
        kinds.setdefault(why.get(kind, r["refused"].split(":")[0]), []).append(f"`{r['robot']}`")
    for kind, names in kinds.items():
        lines.append("")
        lines.append(f"Refused at load, {kind} ({len(names)}): {', '.join(names)}.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="*", default=None, help="names (default: every name `fnftsm robots` lists)")
    p.add_argument("--substeps", type=int, default=1, help="plant steps per control period")
    p.add_argument("--docs", type=Path, default=None, help="rewrite the table between the markers of this file")
    p.add_argument("--json", type=Path, default=None, help="write the rows to this JSON file")
    p.add_argument("--rows", type=Path, default=None, help="render rows saved by --json instead of running")
    args = p.parse_args(argv)
    names = args.robots or list(robot_catalog())
    rows = json.loads(args.rows.read_text(encoding="utf-8")) if args.rows is not None else []
    t_start = time.perf_counter()
    for name in names if args.rows is None else []:
        row = run_robot(name, args.substeps)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(f"{len(rows)} robots in {time.perf_counter() - t_start:.1f} s", file=sys.stderr)
    if args.json is not None:
        atomic_write_json(args.json, rows)
    if args.docs is not None:
        text = args.docs.read_text(encoding="utf-8")
        if START not in text or END not in text:
            print(f"error: {args.docs} has no {START} ... {END} markers", file=sys.stderr)
            return 2
        head, rest = text.split(START, 1)
        _, tail = rest.split(END, 1)
        atomic_write(args.docs, f"{head}{START}\n{markdown(rows)}{END}{tail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
