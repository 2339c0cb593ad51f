"""``python -m fnftsm simulate``: one controller on one robot; writes metrics.json and run.npz."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm._io import jsonable
from fnftsm.cli._common import EXIT_SIGNAL, add_progress_option, add_replay_option, output_path
from fnftsm.control.registry import controller_names

__all__ = ["CONTROLLERS", "INTERRUPTED_NAMES", "add_simulate_arguments", "run_simulate"]

#: Every accepted ``--method`` name: the registry's names and aliases (fnftsm.control.registry).
CONTROLLERS = tuple(controller_names(aliases=True))
#: Default sinusoid frequency [Hz].
DEFAULT_FREQUENCY = 0.25
#: Default sinusoid amplitude [rad] (reduced per joint to stay inside the position and velocity limits).
DEFAULT_AMPLITUDE = 0.3
#: Files of an interrupted run (beside run.npz and metrics.json, which keep the last complete or diverged run).
INTERRUPTED_NAMES = ("run.interrupted.npz", "metrics.interrupted.json")


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of numbers (use '0.1,0.2' or '0.1 0.2')") from exc


def _torque_limit(text: str) -> Any:
    if text in {"none", "urdf", "auto"}:
        return None if text == "none" else text
    try:
        vals = [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        vals = []
    if not vals:
        raise argparse.ArgumentTypeError(
            f"{text!r} is none of: none (no limit), urdf (the URDF's effort limits), auto (urdf on real robots) "
            "or limits [N m] such as 87 or '87,87,12' (inf: no limit on that joint)"
        )
    return vals[0] if len(vals) == 1 else vals


def add_simulate_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of ``python -m fnftsm simulate`` to ``parser`` and return it."""
    parser.add_argument(
        "--robot",
        default="two_link",
        help="built-in name (two_link), example-robot-data name (ur5, panda, ...) or URDF path",
    )
    parser.add_argument(
        "--lock",
        nargs="*",
        default=None,
        metavar="JOINT",
        help="joints to lock at the reference posture, by name or glob pattern (e.g. 'panda_finger_*'); "
        "default: the model's default set (fnftsm.dynamics.DEFAULT_LOCKS, e.g. the Panda's fingers); "
        "--lock with no name locks nothing",
    )
    parser.add_argument(
        "--method",
        choices=CONTROLLERS,
        default="method1",
        help="the paper's methods 1-3 (eqs. 31-33) or a baseline: computed-torque PD/PID (ctc_pd, alias ctc, "
        "computed_torque; ctc_pid), boundary-layer SMC (bl_smc, alias boundary_layer_smc)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="controller gains from a JSON file: the best.json of 'tune' or a plain object name -> value "
        "(they override the defaults and --c)",
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s] (default 5)")
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [s] (sampled mode; default 1e-3)")
    parser.add_argument(
        "--mode",
        choices=["sampled", "continuous"],
        default="sampled",
        help="sampled: zero-order hold at --dt with an RK4 plant (default); continuous: controller "
        "states integrated with the plant by solve_ivp",
    )
    parser.add_argument(
        "--reference",
        choices=["auto", "paper", "sinusoid", "hold"],
        default="auto",
        help="paper: q1 = cos(pi t), q2 = sin(pi t) (two joints); sinusoid: per-joint sinusoids about "
        "the robot's reference posture (its SRDF posture, else the middle of its position limits); hold: stay "
        "there; auto: paper for two_link, else sinusoid",
    )
    parser.add_argument(
        "--amplitude",
        type=float,
        default=None,
        help="sinusoid amplitude [rad] (default 0.3, reduced per joint to stay inside the position and velocity "
        "limits; a given value is used as is, with a warning when the reference leaves the limits)",
    )
    parser.add_argument(
        "--path",
        default=None,
        metavar="SPEC|FILE",
        help="make the tool follow a Cartesian path instead (its IK on the nominal model is the reference): "
        "circle:radius=0.1,period=4,plane=xy (also center=x/y/z, sweep=RAD for an arc), "
        "lissajous:amplitude=0.1/0.05,frequency=0.25/0.5, line:offset=0.1/0/0,duration=2, or a .csv/.json "
        "file of t,x,y,z[,qx,qy,qz,qw]; a path without a centre starts at the tool's home position; the "
        "torque limit then defaults to the URDF's effort limits",
    )
    parser.add_argument("--frame", default=None, help="tool frame of --path (default: the robot's last frame)")
    parser.add_argument(
        "--ik-dt", type=float, default=None, help="IK period of --path [s] (default: the control period, or 1e-3)"
    )
    parser.add_argument("--frequency", type=float, default=None, help="sinusoid frequency [Hz] (default 0.25)")
    parser.add_argument(
        "--q0",
        type=_floats,
        default=None,
        help="initial joint coordinates [rad], comma separated (default: the paper's for the paper "
        "reference, else the reference at t = 0)",
    )
    parser.add_argument("--v0", type=_floats, default=None, help="initial joint velocities [rad/s] (default zero)")
    parser.add_argument(
        "--disturbance",
        type=float,
        default=None,
        help="amplitude [N m] of a 1 Hz sinusoidal disturbance on each joint (default: 3 for the paper "
        "reference, else 0)",
    )
    parser.add_argument(
        "--payload",
        type=float,
        default=0.0,
        help="point-mass payload [kg] on the last frame of the plant (nominal model unchanged)",
    )
    parser.add_argument(
        "--torque-limit",
        type=_torque_limit,
        default="auto",
        help="'auto' (default: the URDF's effort limits on real robots, none on the paper's two_link arm), "
        "'urdf' (the URDF's effort limits), 'none' (no limit) or limits [N m]",
    )
    parser.add_argument("--noise-q", type=float, default=0.0, help="measurement noise std on q [rad] (sampled mode)")
    parser.add_argument("--noise-v", type=float, default=0.0, help="measurement noise std on v [rad/s] (sampled mode)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    parser.add_argument("--c", type=float, default=50.0, help="observer gain c [1/s] (default 50)")
    parser.add_argument(
        "--scheme",
        choices=["oustaloup", "soe", "l1", "gl"],
        default="oustaloup",
        help="fractional operator realization for methods 1 and 3 (sampled mode)",
    )
    parser.add_argument(
        "--semantics",
        choices=["rl", "caputo"],
        default="rl",
        help="fractional initial-value semantics (default rl, as FOMCON)",
    )
    parser.add_argument(
        "--allow-unstable", action="store_true", help="run a configuration that fails the sampled-data stability check"
    )
    parser.add_argument(
        "--log-dt",
        type=float,
        default=None,
        help="logging period [s] of --mode continuous (default: 1e-3); a longer one logs fewer samples",
    )
    parser.add_argument("--out", type=output_path, required=True, help="output directory (metrics.json, run.npz)")
    add_replay_option(parser)
    add_progress_option(parser, "progress of the run")
    return parser


def _reference(args: argparse.Namespace, robot: Any) -> tuple[Any, Any]:
    """The reference and, for the paper's reference, the paper's case (:func:`fnftsm.paper.paper_case`), else None."""
    from fnftsm.errors import ParameterError
    from fnftsm.reference import ConstantReference, SinusoidReference, amplitude_within

    kind = args.reference
    if kind == "auto":
        kind = "paper" if robot.nv == 2 and robot.name == "two_link" else "sinusoid"
    given = (("amplitude", args.amplitude), ("frequency", args.frequency))
    shaping = [f"--{k} {v:g}" for k, v in given if v is not None]
    if shaping and (kind != "sinusoid" or getattr(args, "path", None) is not None):
        what = "--path" if getattr(args, "path", None) is not None else f"--reference {kind}"
        raise ParameterError(
            f"{' and '.join(shaping)} shape the sinusoid reference, which {what} does not use: drop them, or "
            "pass --reference sinusoid"
        )
    if args.amplitude is not None and not (math.isfinite(args.amplitude) and args.amplitude >= 0):
        raise ParameterError(f"--amplitude {args.amplitude:g} must be a finite number >= 0 [rad]")
    if args.frequency is not None and not (math.isfinite(args.frequency) and args.frequency > 0):
        raise ParameterError(f"--frequency {args.frequency:g} must be a finite number > 0 [Hz]")
    frequency = DEFAULT_FREQUENCY if args.frequency is None else args.frequency
    if getattr(args, "path", None) is not None:
        from fnftsm.task import IKOptions, solve_path
        from fnftsm.task.spec import parse_path

        home = None if args.q0 is None else robot.coordinates(robot.configuration(args.q0))
        ref = solve_path(
            robot,
            parse_path(args.path),
            duration=args.duration,
            frame=args.frame,
            options=IKOptions(dt=args.ik_dt),
            home=home,
            control_dt=args.dt if args.mode == "sampled" else None,
        )
        return ref, None
    if getattr(args, "frame", None) is not None:
        raise ParameterError(
            f"--frame {args.frame} is the tool frame of a path: pass --path too (e.g. circle:radius=0.1,period=4)"
        )
    if kind == "paper":
        if robot.nv != 2:
            raise ParameterError(
                f"--reference paper needs a two-joint robot; {robot.name} has nv = {robot.nv}: use --reference "
                "sinusoid or hold"
            )
        from fnftsm.paper import paper_case

        paper = paper_case(args.method)  # the paper's reference, disturbance and initial state
        return paper.make_reference(robot.nv), paper
    home, where = robot.reference_posture()  # joint coordinates [rad]: inside the position limits
    if kind == "hold":
        _note(args, f"reference: hold {where} of {robot.name}")
        return ConstantReference(home), None
    note = ""
    if args.amplitude is None:
        lo, hi = robot.coordinate_limits()
        amplitude: Any = amplitude_within(
            home, lo, hi, DEFAULT_AMPLITUDE, velocity_limit=robot.velocity_limit, frequency=frequency
        )
        pairs = list(zip(robot.joint_names, amplitude, strict=True))
        reduced = [n for n, a in pairs if 0 < a < DEFAULT_AMPLITUDE]
        held = [n for n, a in pairs if a <= 0]
        note += (
            f"; amplitude reduced to stay inside the position and velocity limits on {', '.join(reduced)}"
            if reduced
            else ""
        )
        note += f"; held still on {', '.join(held)} (the posture lies on a limit)" if held else ""
    else:
        amplitude = args.amplitude
    unit = "rad (m on prismatic joints)" if "prismatic" in robot.joint_kinds else "rad"
    shown = DEFAULT_AMPLITUDE if args.amplitude is None else args.amplitude
    _note(
        args,
        f"reference: sinusoid {shown:g} {unit} at {frequency:g} Hz about {where} of {robot.name}{note}",
    )
    return SinusoidReference(home, amplitude, frequency), None


def _note(args: argparse.Namespace, text: str) -> None:
    """A line saying what the command chose for the user (printed after the run's JSON line)."""
    args.notes = [*getattr(args, "notes", []), text]


def _torque_limit_for(args: argparse.Namespace, robot: Any) -> Any:
    """``--torque-limit``, ``auto`` resolved: the URDF's effort limits, but none on the paper's arm without a path."""
    if args.torque_limit != "auto":
        return args.torque_limit
    if args.robot == "two_link" and getattr(args, "path", None) is None:
        return None  # the paper's arm has no actuator limits (a tool path on it takes the URDF's, as on any robot)
    effort = robot.effort_limit
    given = (effort > 0) & np.isfinite(effort)  # URDF effort 0 or missing: no limit on that joint
    if not np.any(given):
        _note(args, "torque limit: none (the URDF gives no effort limit on any joint; give --torque-limit values)")
        return None
    lim = np.where(given, effort, np.inf)
    missing = [n for n, g in zip(robot.joint_names, given, strict=True) if not g]
    none_on = f"; none on {', '.join(missing)} (no effort limit in the URDF)" if missing else ""
    shown = ", ".join(f"{x:g}" for x in lim)
    _note(args, f"torque limit: the URDF's effort limits [{shown}] N m{none_on} (--torque-limit none lifts them)")
    return lim


def _file_record(path: Path) -> dict[str, Any]:
    """Path and SHA-256 of a file the run read (recorded in its metadata)."""
    import hashlib

    from fnftsm._io import read_input

    return {"path": str(Path(path).resolve()), "sha256": hashlib.sha256(read_input(path, "parameter file")).hexdigest()}


def _controller(args: argparse.Namespace, robot: Any) -> Any:
    from fnftsm.control.registry import get_controller, load_params

    spec = get_controller(args.method)
    dt = args.dt if args.mode == "sampled" else None
    names = set(spec.parameters(args.scheme))
    options = {"scheme": args.scheme, "semantics": args.semantics, "allow_unstable": args.allow_unstable, "c": args.c}
    params = {k: v for k, v in options.items() if k in names}
    if getattr(args, "params", None) is not None:
        params.update(load_params(args.params, args.method, args.robot))
    return spec.build(robot, dt, **params)


def run_simulate(args: argparse.Namespace) -> int:
    """Run ``simulate`` and write metrics.json and run.npz together (the old pair or the new pair, never a mix).

    ``--out`` is checked writable before anything is simulated. SIGINT and SIGTERM stop the run at
    the current step; the partial run is saved marked ``interrupted`` as ``run.interrupted.npz`` and
    ``metrics.interrupted.json`` (so it never replaces a complete run) and the exit status is 130
    (SIGINT) or 143 (SIGTERM). A diverged run is saved as run.npz (exit 3).
    """
    import fnftsm
    from fnftsm import metrics
    from fnftsm._interrupts import STOP
    from fnftsm._io import atomic_group, check_writable
    from fnftsm.disturbance import MeasurementNoise, SinusoidalDisturbance, check_seed
    from fnftsm.errors import FnftsmWarning, ParameterError, SimulationDiverged, SimulationInterrupted
    from fnftsm.simulation import simulate
    from fnftsm.simulation.checks import check_run

    out = check_writable(args.out)  # before any work: a bad --out is found in a second, not after the run
    if args.replay is not None:
        check_writable(Path(args.replay).parent)
    seed = check_seed("--seed", args.seed)
    robot = fnftsm.load_robot(args.robot, lock=args.lock)
    ref, paper = _reference(args, robot)
    # the run's size before the controller is built (compiling it costs memory): a refused run stays small
    if args.log_dt is not None and args.mode != "continuous":
        raise ParameterError(
            f"--log-dt {args.log_dt:g} sets the logging period of --mode continuous; a sampled run logs every "
            "--dt: drop --log-dt or pass --mode continuous"
        )
    check_run(
        plant=robot, controller=None, disturbance=None, duration=args.duration, mode=args.mode, dt=args.dt,
        substeps=1, delay=0, log_dt=args.log_dt, rtol=1e-6, atol=1e-8, max_speed=1e3, time_scale=False,
    )  # fmt: skip
    torque_limit = _torque_limit_for(args, robot)
    ctrl = _controller(args, robot)
    payload = fnftsm.Payload(robot.end_effector_frame(), args.payload) if args.payload else None
    plant = fnftsm.perturb(robot, payload=payload) if payload else robot
    if args.disturbance is not None:
        dist = SinusoidalDisturbance(robot.nv, args.disturbance, 1.0) if args.disturbance else None
    else:
        dist = paper.make_disturbance(robot.nv) if paper is not None else None
    try:
        if args.q0 is not None:
            q0 = robot.configuration(args.q0)
        elif paper is not None:
            q0 = robot.configuration(paper.q0)
        else:
            q0 = None
    except (ParameterError, ValueError) as exc:
        raise ParameterError(
            f"--q0 {' '.join(f'{x:g}' for x in args.q0 or [])}: {exc}; give one joint coordinate [rad] per "
            f"joint ({robot.nv} for {robot.name})"
        ) from exc
    v0 = args.v0 if args.v0 is not None else (paper.v0 if paper is not None else None)
    noise = MeasurementNoise(args.noise_q, args.noise_v, seed) if (args.noise_q or args.noise_v) else None
    status = 0
    stopped: str | None = None
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FnftsmWarning)
            result = simulate(
                plant,
                ctrl,
                ref,
                duration=args.duration,
                q0=q0,
                v0=v0,
                mode=args.mode,
                disturbance=dist,
                torque_limit=torque_limit,
                noise=noise,
                progress=args.progress,
                **({"log_dt": args.log_dt} if args.log_dt is not None else {}),
            )
    except SimulationDiverged as exc:
        print(f"error: {exc}", file=sys.stderr)
        result = exc.result
        status = 3
    except SimulationInterrupted as exc:
        stopped = exc.signal_name
        if exc.result is None:
            raise
        result = exc.result
        status = EXIT_SIGNAL.get(stopped, 130)
    # From here a signal waits until the run is saved: a finished run was discarded by a signal during its save.
    with STOP:
        if getattr(args, "params", None) is not None:  # which file the gains came from, to the byte
            result.metadata["params_file"] = _file_record(args.params)
        for w in caught:  # shown, and kept in the run's metadata and metrics: a degraded run says so
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        notes = [f"{w.category.__name__}: {w.message}" for w in caught if issubclass(w.category, FnftsmWarning)]
        if notes:
            result.metadata["warnings"] = list(dict.fromkeys(notes))
        # An interrupted run is kept beside the earlier files, never over a complete run.
        run_name, metrics_name = ("run.npz", "metrics.json") if stopped is None else INTERRUPTED_NAMES
        replaced = (out / run_name).exists()
        summary: dict[str, Any] = {
            "status": result.metadata.get("status"),
            "robot": robot.name,
            "controller": ctrl.name,
        }
        if notes:
            summary["warnings"] = result.metadata["warnings"]
        if len(result) >= 2:
            t0 = metrics.default_metric_t0(float(result.t[-1] - result.t[0]))
            if t0 != 2.0:
                _note(args, f"metrics after {t0:g} s, the second half of the run (2 s for runs of 2.5 s or more)")
            summary.update(metrics.summary(result, t0=t0))
            if args.path is not None:  # the tool's error through the true plant's forward kinematics [mm]
                from fnftsm.task.metrics import task_summary

                summary.update(task_summary(result, plant, t0=t0))
        with atomic_group(out) as group:  # the run and its metrics replace the earlier pair together
            with group.open(run_name) as fh:
                result.save(fh)
            group.write_json(metrics_name, jsonable(summary, strict=True))
        late = STOP.take()
    if late is not None and stopped is None:
        print(
            f"interrupted by {late} while saving: the finished run was saved whole in {out / run_name} and "
            f"{out / metrics_name}",
            file=sys.stderr,
        )
        return EXIT_SIGNAL.get(late, 130)
    if stopped is not None:
        print(
            f"interrupted by {stopped} at t = {float(result.t[-1]):.6g} s of {args.duration:g} s: kept the partial run "
            f"({len(result)} samples, status 'interrupted') in {out / run_name} and {out / metrics_name}",
            file=sys.stderr,
        )
        return status
    print(
        json.dumps(
            {
                k: v
                for k, v in summary.items()
                if k in {"status", "first_reach_s"} or k.startswith(("rmse_after", "task_rmse", "task_max_after"))
            }
        )
    )
    for line in getattr(args, "notes", []):
        print(line)
    print(f"wrote {out / 'metrics.json'} and {out / 'run.npz'}" + (" (replacing the earlier run)" if replaced else ""))
    if args.replay is not None:
        from fnftsm.replay import record_replay

        print(f"wrote replay {record_replay(result, args.replay)}")
    return status
