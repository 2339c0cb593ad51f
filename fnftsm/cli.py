"""Command-line interface: ``python -m fnftsm simulate|table1|tune|compare|replay|robots``.

A thin argparse layer over library calls; every option is documented in ``--help``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm.control.registry import controller_names

#: Every accepted ``--method`` name: the registry's names and aliases (fnftsm.control.registry).
CONTROLLERS = tuple(controller_names(aliases=True))


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of numbers (use '0.1,0.2' or '0.1 0.2')") from exc


def _torque_limit(text: str) -> Any:
    if text in {"none", "urdf"}:
        return None if text == "none" else "urdf"
    vals = _floats(text)
    return vals[0] if len(vals) == 1 else vals


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser."""
    parser = argparse.ArgumentParser(
        prog="python -m fnftsm",
        description="fnftsm: fractional-order sliding mode control of robot manipulators on Pinocchio.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="simulate one controller on a robot; writes metrics.json and run.npz",
        description="Simulate one controller tracking a joint-space reference.",
    )
    sim.add_argument(
        "--robot",
        default="two_link",
        help="built-in name (two_link), example-robot-data name (ur5, panda, ...) or URDF path",
    )
    sim.add_argument(
        "--lock",
        nargs="*",
        default=None,
        metavar="JOINT",
        help="joints to lock at the reference posture (e.g. panda_finger_joint1 panda_finger_joint2); "
        "for 'panda' the two finger joints are locked by default",
    )
    sim.add_argument(
        "--method",
        choices=CONTROLLERS,
        default="method1",
        help="the paper's methods 1-3 (eqs. 31-33) or a baseline: computed-torque PD/PID (ctc_pd, alias ctc, "
        "computed_torque; ctc_pid), boundary-layer SMC (bl_smc, alias boundary_layer_smc)",
    )
    sim.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="controller gains from a JSON file: the best.json of 'tune' or a plain object name -> value "
        "(they override the defaults and --c)",
    )
    sim.add_argument("--duration", type=float, default=5.0, help="simulated time [s] (default 5)")
    sim.add_argument("--dt", type=float, default=1e-3, help="control period [s] (sampled mode; default 1e-3)")
    sim.add_argument(
        "--mode",
        choices=["sampled", "continuous"],
        default="sampled",
        help="sampled: zero-order hold at --dt with an RK4 plant (default); continuous: controller "
        "states integrated with the plant by solve_ivp",
    )
    sim.add_argument(
        "--reference",
        choices=["auto", "paper", "sinusoid", "hold"],
        default="auto",
        help="paper: q1 = cos(pi t), q2 = sin(pi t) (two joints); sinusoid: per-joint sinusoids about "
        "the home posture; hold: stay at home; auto: paper for two_link, else sinusoid",
    )
    sim.add_argument("--amplitude", type=float, default=0.3, help="sinusoid amplitude [rad] (default 0.3)")
    sim.add_argument("--frequency", type=float, default=0.25, help="sinusoid frequency [Hz] (default 0.25)")
    sim.add_argument(
        "--q0",
        type=_floats,
        default=None,
        help="initial joint coordinates [rad], comma separated (default: the paper's for the paper "
        "reference, else the reference at t = 0)",
    )
    sim.add_argument("--v0", type=_floats, default=None, help="initial joint velocities [rad/s] (default zero)")
    sim.add_argument(
        "--disturbance",
        type=float,
        default=None,
        help="amplitude [N m] of a 1 Hz sinusoidal disturbance on each joint (default: 3 for the paper "
        "reference, else 0)",
    )
    sim.add_argument(
        "--payload",
        type=float,
        default=0.0,
        help="point-mass payload [kg] on the last frame of the plant (nominal model unchanged)",
    )
    sim.add_argument(
        "--torque-limit",
        type=_torque_limit,
        default=None,
        help="'none' (default), 'urdf' (the URDF's effort limits) or limits [N m]",
    )
    sim.add_argument("--noise-q", type=float, default=0.0, help="measurement noise std on q [rad] (sampled mode)")
    sim.add_argument("--noise-v", type=float, default=0.0, help="measurement noise std on v [rad/s] (sampled mode)")
    sim.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    sim.add_argument("--c", type=float, default=50.0, help="observer gain c [1/s] (default 50)")
    sim.add_argument(
        "--scheme",
        choices=["oustaloup", "soe", "l1", "gl"],
        default="oustaloup",
        help="fractional operator realization for methods 1 and 3 (sampled mode)",
    )
    sim.add_argument(
        "--semantics",
        choices=["rl", "caputo"],
        default="rl",
        help="fractional initial-value semantics (default rl, as FOMCON)",
    )
    sim.add_argument(
        "--allow-unstable", action="store_true", help="run a configuration that fails the sampled-data stability check"
    )
    sim.add_argument("--out", type=Path, required=True, help="output directory (metrics.json, run.npz)")
    sim.add_argument("--replay", type=Path, default=None, help="also write a Meshcat HTML replay to this path")
    sim.add_argument("--progress", action="store_true", help="show progress")

    tab = sub.add_parser(
        "table1",
        help="reproduce the paper's Table 1 (as examples/two_link.py)",
        description="Run the paper's three methods and print Table 1 beside the paper's values.",
    )
    from fnftsm.paper_cli import add_table1_arguments

    add_table1_arguments(tab)

    from fnftsm.tuning.cli import add_compare_arguments, add_tune_arguments

    add_tune_arguments(
        sub.add_parser(
            "tune",
            help="tune one controller's gains on a robot with Optuna; writes best.json, trials.csv, figures",
            description="Tune a controller's gains on a scenario (robust over sampled plants), then evaluate "
            "the default and tuned gains on held-out seeds.",
        )
    )
    add_compare_arguments(
        sub.add_parser(
            "compare",
            help="tune every (robot, method) with the same budget and compare held out; writes compare.json/.md",
            description="Tune every controller on every robot with the same budget and compare default and "
            "tuned gains on held-out seeds.",
        )
    )

    rep = sub.add_parser(
        "replay",
        help="record saved runs (.npz) into a standalone Meshcat HTML replay",
        description="Record one or more saved runs into a replay that plays offline.",
    )
    from fnftsm.replay.cli import add_replay_arguments

    add_replay_arguments(rep)

    sub.add_parser("robots", help="list the robot names load_robot accepts", description="List robot names.")
    return parser


def _reference(args: argparse.Namespace, robot: Any) -> Any:
    from fnftsm.reference import ConstantReference, PaperReference, SinusoidReference

    kind = args.reference
    if kind == "auto":
        kind = "paper" if robot.nv == 2 and robot.name == "two_link" else "sinusoid"
    if kind == "paper":
        if robot.nv != 2:
            raise SystemExit(f"error: --reference paper needs a two-joint robot; {robot.name} has nv = {robot.nv}")
        return PaperReference(), kind
    home = np.zeros(robot.nv)  # joint coordinates of the home posture [rad]
    if kind == "hold":
        return ConstantReference(home), kind
    return SinusoidReference(home, args.amplitude, args.frequency), kind


def _controller(args: argparse.Namespace, robot: Any) -> Any:
    from fnftsm.control.registry import get_controller, load_params

    spec = get_controller(args.method)
    dt = args.dt if args.mode == "sampled" else None
    names = set(spec.parameters(args.scheme))
    options = {"scheme": args.scheme, "semantics": args.semantics, "allow_unstable": args.allow_unstable, "c": args.c}
    params = {k: v for k, v in options.items() if k in names}
    if getattr(args, "params", None) is not None:
        params.update(load_params(args.params, args.method))
    return spec.build(robot, dt, **params)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``simulate`` and write metrics.json and run.npz."""
    import fnftsm
    from fnftsm import metrics
    from fnftsm.disturbance import MeasurementNoise, SinusoidalDisturbance
    from fnftsm.errors import SimulationDiverged
    from fnftsm.simulation import simulate

    lock = args.lock
    if lock is None and args.robot == "panda":
        lock = ["panda_finger_joint1", "panda_finger_joint2"]
    robot = fnftsm.load_robot(args.robot, lock=lock or None)
    ref, kind = _reference(args, robot)
    ctrl = _controller(args, robot)
    plant = robot.perturbed(payload=fnftsm.Payload(robot.end_effector_frame(), args.payload)) if args.payload else robot
    amp = args.disturbance if args.disturbance is not None else (3.0 if kind == "paper" else 0.0)
    dist = SinusoidalDisturbance(robot.nv, amp, 1.0) if amp else None
    if args.q0 is not None:
        q0 = robot.configuration(args.q0)
    elif kind == "paper":
        q0 = robot.configuration([0.0, 1.0])
    else:
        q0 = None
    v0 = args.v0 if args.v0 is not None else ([3.0, 0.0] if kind == "paper" else None)
    noise = MeasurementNoise(args.noise_q, args.noise_v, args.seed) if (args.noise_q or args.noise_v) else None
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    status = 0
    try:
        result = simulate(
            plant,
            ctrl,
            ref,
            duration=args.duration,
            q0=q0,
            v0=v0,
            mode=args.mode,
            disturbance=dist,
            torque_limit=args.torque_limit,
            noise=noise,
            progress=args.progress,
        )
    except SimulationDiverged as exc:
        print(f"error: {exc}", file=sys.stderr)
        result = exc.result
        status = 3
    result.save(out / "run.npz")
    summary: dict[str, Any] = {"status": result.metadata.get("status"), "robot": robot.name, "controller": ctrl.name}
    if len(result) >= 2:
        summary.update(metrics.summary(result, t0=min(2.0, float(result.t[-1]))))
    (out / "metrics.json").write_text(json.dumps(summary, indent=2))
    print(
        json.dumps({k: v for k, v in summary.items() if k in {"status", "first_reach_s"} or k.startswith("rmse_after")})
    )
    print(f"wrote {out / 'metrics.json'} and {out / 'run.npz'}")
    if args.replay is not None:
        from fnftsm.replay import record_replay

        print(f"wrote replay {record_replay(result, args.replay)}")
    return status


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    from fnftsm.errors import FnftsmError

    args = build_parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return cmd_simulate(args)
        if args.command == "table1":
            from fnftsm.paper_cli import run_table1_command

            return run_table1_command(args)
        if args.command in {"tune", "compare"}:
            from fnftsm.tuning.cli import run_compare, run_tune

            return run_tune(args) if args.command == "tune" else run_compare(args)
        if args.command == "replay":
            from fnftsm.replay.cli import run_replay

            return run_replay(args)
        from fnftsm.dynamics import available_robots

        print("\n".join(available_robots()))
        return 0
    except (FnftsmError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
