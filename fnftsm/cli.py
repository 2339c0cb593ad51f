"""Command-line interface: ``python -m fnftsm simulate|table1|tune|compare|replay|report|robots``.

A thin argparse layer over library calls; every option is documented in ``--help``.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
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


def add_progress_option(parser: argparse.ArgumentParser, what: str = "progress") -> None:
    """``--progress/--no-progress``, on by default when stderr is a terminal (every command and example)."""
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help=f"show {what} (default: when run in a terminal)",
    )


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's argument parser.

    Args:
        command: build only this command's options (the others keep their name and help, and are
            built when asked for); None: every command's. The options of ``table1``, ``tune``,
            ``compare``, ``replay`` and ``report`` live in their own modules, imported only here.
    """

    def wanted(name: str) -> bool:
        return command is None or command == name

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
        help="joints to lock at the reference posture, by name or glob pattern (e.g. 'panda_finger_*'); "
        "default: the model's default set (fnftsm.dynamics.DEFAULT_LOCKS, e.g. the Panda's fingers); "
        "--lock with no name locks nothing",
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
    add_progress_option(sim, "progress of the run")

    tab = sub.add_parser(
        "table1",
        help="reproduce the paper's Table 1 (as examples/two_link.py)",
        description="Run the paper's three methods and print Table 1 beside the paper's values.",
    )
    if wanted("table1"):
        from fnftsm.paper_cli import add_table1_arguments

        add_table1_arguments(tab)

    tune = sub.add_parser(
        "tune",
        help="tune one controller's gains on a robot with Optuna; writes best.json, trials.csv, figures",
        description="Tune a controller's gains on a scenario (robust over sampled plants), then evaluate "
        "the default and tuned gains on held-out seeds.",
    )
    compare = sub.add_parser(
        "compare",
        help="tune every (robot, method) with the same budget and compare held out; writes compare.json/.md",
        description="Tune every controller on every robot with the same budget and compare default and "
        "tuned gains on held-out seeds.",
    )
    if wanted("tune") or wanted("compare"):
        from fnftsm.tuning.cli import add_compare_arguments, add_tune_arguments

        add_tune_arguments(tune)
        add_compare_arguments(compare)

    rep = sub.add_parser(
        "replay",
        help="record saved runs (.npz) into a standalone Meshcat HTML replay",
        description="Record one or more saved runs into a replay that plays offline.",
    )
    if wanted("replay"):
        from fnftsm.replay.cli import add_replay_arguments

        add_replay_arguments(rep)

    rpt = sub.add_parser(
        "report", help="write one standalone HTML report of output directories (tables, figures, replay)"
    )
    if wanted("report"):
        from fnftsm.report.cli import add_report_arguments

        add_report_arguments(rpt)

    sub.add_parser(
        "robots",
        help="list the robot names load_robot accepts (and, separately, those it refuses)",
        description="List robot names: fixed-base ones first (one per line), then the floating-base and SDF "
        "models of example-robot-data, which load_robot refuses.",
    )
    return parser


def _reference(args: argparse.Namespace, robot: Any) -> tuple[Any, Any]:
    """The reference and, for the paper's reference, the paper's case (:func:`fnftsm.paper.paper_case`), else None."""
    from fnftsm.reference import ConstantReference, SinusoidReference

    kind = args.reference
    if kind == "auto":
        kind = "paper" if robot.nv == 2 and robot.name == "two_link" else "sinusoid"
    if kind == "paper":
        if robot.nv != 2:
            from fnftsm.errors import ParameterError

            raise ParameterError(
                f"--reference paper needs a two-joint robot; {robot.name} has nv = {robot.nv}: use --reference "
                "sinusoid or hold"
            )
        from fnftsm.paper import paper_case

        paper = paper_case(args.method)  # the paper's reference, disturbance and initial state
        return paper.make_reference(robot.nv), paper
    home = np.zeros(robot.nv)  # joint coordinates of the home posture [rad]
    if kind == "hold":
        return ConstantReference(home), None
    return SinusoidReference(home, args.amplitude, args.frequency), None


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
    """Run ``simulate`` and write metrics.json and run.npz together (the old pair or the new pair, never a mix).

    ``--out`` is checked writable before anything is simulated. SIGINT and SIGTERM stop the run at
    the current step; the partial run is saved marked ``interrupted`` as ``run.interrupted.npz`` and
    ``metrics.interrupted.json`` (so it never replaces a complete run) and the exit status is 130
    (SIGINT) or 143 (SIGTERM). A diverged run is saved as run.npz (exit 3).
    """
    import fnftsm
    from fnftsm import _guards, metrics
    from fnftsm._io import atomic_group, check_writable
    from fnftsm.disturbance import MeasurementNoise, SinusoidalDisturbance, check_seed
    from fnftsm.errors import FnftsmWarning, ParameterError, SimulationDiverged, SimulationInterrupted
    from fnftsm.simulation import simulate

    out = check_writable(args.out)  # before any work: a bad --out is found in a second, not after the run
    if args.replay is not None:
        check_writable(Path(args.replay).parent)
    seed = check_seed("--seed", args.seed)
    robot = fnftsm.load_robot(args.robot, lock=args.lock)
    ref, paper = _reference(args, robot)
    # the run's size before the controller is built (compiling it costs memory): a refused run stays small
    _guards.check_run(
        plant=robot, controller=None, disturbance=None, duration=args.duration, mode=args.mode, dt=args.dt,
        substeps=1, delay=0, log_dt=None, rtol=1e-6, atol=1e-8, max_speed=1e3, time_scale=False,
    )  # fmt: skip
    ctrl = _controller(args, robot)
    plant = robot.perturbed(payload=fnftsm.Payload(robot.end_effector_frame(), args.payload)) if args.payload else robot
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
                torque_limit=args.torque_limit,
                noise=noise,
                progress=args.progress,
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
        status = _EXIT_SIGNAL.get(stopped, 130)
    for w in caught:  # shown, and kept in the run's metadata and metrics: a degraded run says so
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    notes = [f"{w.category.__name__}: {w.message}" for w in caught if issubclass(w.category, FnftsmWarning)]
    if notes:
        result.metadata["warnings"] = list(dict.fromkeys(notes))
    # An interrupted run is kept beside the earlier files, never over a complete run.
    run_name, metrics_name = ("run.npz", "metrics.json") if stopped is None else _INTERRUPTED_NAMES
    replaced = (out / run_name).exists()
    summary: dict[str, Any] = {"status": result.metadata.get("status"), "robot": robot.name, "controller": ctrl.name}
    if notes:
        summary["warnings"] = result.metadata["warnings"]
    if len(result) >= 2:
        summary.update(metrics.summary(result, t0=min(2.0, float(result.t[-1]))))
    with atomic_group(out) as group:  # the run and its metrics replace the earlier pair together
        with group.open(run_name) as fh:
            result.save(fh)
        group.write_json(metrics_name, _strict(summary))
    if stopped is not None:
        print(
            f"interrupted by {stopped} at t = {float(result.t[-1]):.6g} s of {args.duration:g} s: kept the partial run "
            f"({len(result)} samples, status 'interrupted') in {out / run_name} and {out / metrics_name}",
            file=sys.stderr,
        )
        return status
    print(
        json.dumps({k: v for k, v in summary.items() if k in {"status", "first_reach_s"} or k.startswith("rmse_after")})
    )
    print(f"wrote {out / 'metrics.json'} and {out / 'run.npz'}" + (" (replacing the earlier run)" if replaced else ""))
    if args.replay is not None:
        from fnftsm.replay import record_replay

        print(f"wrote replay {record_replay(result, args.replay)}")
    return status


def cmd_robots() -> int:
    """Print the fixed-base robot names, one per line, then the refused ones, marked."""
    from fnftsm.dynamics.loading import DEFAULT_LOCKS, robot_catalog

    catalog = robot_catalog()
    for name, kind in catalog.items():
        if kind == "fixed":
            locks = DEFAULT_LOCKS.get(name)
            print(f"{name}  (locks by default: {' '.join(locks[0])})" if locks else name)
    refused = {"floating": "floating base", "sdf": "SDF model"}
    for kind, why in refused.items():
        names = [n for n, k in catalog.items() if k == kind]
        if names:
            print(f"# refused by load_robot ({why}; fnftsm controls fixed-base URDF arms): {' '.join(names)}")
    return 0


#: The commands (build_parser builds only the one asked for).
_COMMANDS = ("simulate", "table1", "tune", "compare", "replay", "report", "robots")
#: Files of an interrupted run (beside run.npz and metrics.json, which keep the last complete or diverged run).
_INTERRUPTED_NAMES = ("run.interrupted.npz", "metrics.interrupted.json")
#: Exit status after a signal: 128 + its number, as a shell reports it.
_EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143, "KeyboardInterrupt": 130}


def _strict(x: Any) -> Any:
    """``x`` with NaN and inf replaced by None (strict JSON)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_strict(v) for v in x]
    return x


def _one_line_warnings() -> None:
    """Show fnftsm's warnings as one ``warning: ...`` line (the library's own format shows a source line)."""
    import warnings

    from fnftsm.errors import FnftsmWarning

    plain = warnings.formatwarning

    def fmt(message: Any, category: Any, filename: str, lineno: int, line: str | None = None) -> str:
        if isinstance(category, type) and issubclass(category, FnftsmWarning):
            return f"warning: {message} ({category.__name__})\n"
        return plain(message, category, filename, lineno, line)

    warnings.formatwarning = fmt


def interrupt_status(exc: BaseException) -> tuple[str, int]:
    """The signal an interrupt stands for (``"SIGINT"``, ``"SIGTERM"``) and the exit status a shell would report."""
    name = getattr(exc, "signal_name", None) or (str(exc) if str(exc) in _EXIT_SIGNAL else "SIGINT")
    return name, _EXIT_SIGNAL.get(name, 130)


def _terminate(signum: int, frame: Any) -> None:
    from fnftsm.errors import Terminated

    raise Terminated("SIGTERM")


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line on stderr for every fnftsm error (exit 2) and for interrupts (exit 130/143).

    For the command's duration SIGTERM raises :class:`fnftsm.errors.Terminated` (a
    ``KeyboardInterrupt``) like SIGINT, so that cleanups run (temporary files removed, child
    processes stopped) before the process exits.
    """
    import signal

    from fnftsm.errors import FnftsmError

    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if not w.startswith("-")), None)  # the first word that is no option
    previous = signal.getsignal(signal.SIGTERM)
    if previous is not signal.SIG_IGN:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        # inside the try: building the parser imports the command's modules, which Ctrl-C may interrupt
        args = build_parser(command if command in _COMMANDS else None).parse_args(argv)
        _one_line_warnings()
        if args.command == "simulate":
            return cmd_simulate(args)
        if args.command == "table1":
            from fnftsm.paper_cli import run_table1_command

            return run_table1_command(args)
        if args.command in {"tune", "compare"}:
            from fnftsm.tuning.cli import run_compare, run_tune

            return run_tune(args) if args.command == "tune" else run_compare(args)
        if args.command == "report":
            from fnftsm.report.cli import run_report

            return run_report(args)
        if args.command == "replay":
            from fnftsm.replay.cli import run_replay

            return run_replay(args)
        return cmd_robots()
    except KeyboardInterrupt as exc:  # first: SimulationInterrupted is also an FnftsmError
        name, status = interrupt_status(exc)
        print(f"interrupted by {name}; nothing more was written", file=sys.stderr)
        return status
    except (FnftsmError, OSError) as exc:  # MissingDependencyError included: one line, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if previous is not signal.SIG_IGN and previous is not None:
            signal.signal(signal.SIGTERM, previous)


def entry() -> int:
    """The process entry point (``python -m fnftsm`` and the ``fnftsm`` script): :func:`main`, then a quick exit.

    When the command has returned, everything it wrote is closed, fsynced and renamed
    (:mod:`fnftsm._io`), its worker processes are stopped, and Python runs the exit handlers
    (logging, weak-reference finalizers, multiprocessing, numba's and llvmlite's shutdown flags).
    What is left of interpreter shutdown is freeing the objects of the loaded modules: with numba's
    compiler loaded, ~0.4 s of CPU on a 0.01 s run (``python benchmarks/bench_startup.py``). An exit
    handler registered here, before the command registers any, runs after all the others: it flushes
    stdout and stderr and ends the process with the command's exit status. Call :func:`main` (never
    this) to run a command inside a Python process.
    """
    import atexit
    import os

    status = 1  # an uncaught exception: Python prints the traceback, the status is 1

    def quick_exit() -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe: nothing more can be said
                pass
        os._exit(status)

    atexit.register(quick_exit)
    try:
        status = main()
    except SystemExit as exc:  # argparse: --help (0), bad arguments (2)
        status = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        raise
    return status
