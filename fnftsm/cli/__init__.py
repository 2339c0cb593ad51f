"""Command-line interface: ``python -m fnftsm simulate|table1|tune|compare|replay|report|robots``.

The entry point: the parser and the dispatch. Each command lives in its own module
(:mod:`fnftsm.cli.simulate`, :mod:`~fnftsm.cli.table1`, :mod:`~fnftsm.cli.tune`,
:mod:`~fnftsm.cli.compare`, :mod:`~fnftsm.cli.replay`, :mod:`~fnftsm.cli.report`,
:mod:`~fnftsm.cli.robots`), imported only when that command runs; what they share is in
:mod:`fnftsm.cli._common`. A thin argparse layer over library calls; every option is documented in ``--help``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from fnftsm.cli._common import OneLineParser, interrupt_status, one_line_warnings, print_error

__all__ = ["build_parser", "entry", "main"]

#: The commands (build_parser builds only the one asked for).
_COMMANDS = ("simulate", "table1", "tune", "compare", "replay", "report", "robots")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's argument parser.

    Args:
        command: build only this command's options (the others keep their name and help, and are
            built when asked for); None: every command's. Each command's options live in its
            module, imported only here.
    """

    def wanted(name: str) -> bool:
        return command is None or command == name

    from fnftsm import __version__

    parser = OneLineParser(
        prog="python -m fnftsm",
        description="fnftsm: fractional-order sliding mode control of robot manipulators on Pinocchio.",
    )
    parser.add_argument("--version", action="version", version=f"fnftsm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="simulate one controller on a robot; writes metrics.json and run.npz",
        description="Simulate one controller tracking a joint-space reference.",
    )
    if wanted("simulate"):
        from fnftsm.cli.simulate import add_simulate_arguments

        add_simulate_arguments(sim)

    tab = sub.add_parser(
        "table1",
        help="reproduce the paper's Table 1 (as examples/two_link.py)",
        description="Run the paper's three methods and print Table 1 beside the paper's values.",
    )
    if wanted("table1"):
        from fnftsm.cli.table1 import add_table1_arguments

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
    if wanted("tune"):
        from fnftsm.cli.tune import add_tune_arguments

        add_tune_arguments(tune)
    if wanted("compare"):
        from fnftsm.cli.compare import add_compare_arguments

        add_compare_arguments(compare)

    rep = sub.add_parser(
        "replay",
        help="record saved runs (.npz) into a standalone Meshcat HTML replay",
        description="Record one or more saved runs into a replay that plays offline.",
    )
    if wanted("replay"):
        from fnftsm.cli.replay import add_replay_arguments

        add_replay_arguments(rep)

    rpt = sub.add_parser(
        "report", help="write one standalone HTML report of output directories (tables, figures, replay)"
    )
    if wanted("report"):
        from fnftsm.cli.report import add_report_arguments

        add_report_arguments(rpt)

    sub.add_parser(
        "robots",
        help="list the robot names load_robot accepts (and, separately, those it refuses)",
        description="List robot names: fixed-base ones first (one per line), then the floating-base and SDF "
        "models of example-robot-data, which load_robot refuses.",
    )
    return parser


def _terminate(signum: int, frame: Any) -> None:
    from fnftsm.errors import Terminated

    raise Terminated("SIGTERM")


def _run(args: argparse.Namespace) -> int:
    """Run the parsed command."""
    if args.command == "simulate":
        from fnftsm.cli.simulate import run_simulate

        return run_simulate(args)
    if args.command == "table1":
        from fnftsm.cli.table1 import run_table1_command

        return run_table1_command(args)
    if args.command == "tune":
        from fnftsm.cli.tune import run_tune

        return run_tune(args)
    if args.command == "compare":
        from fnftsm.cli.compare import run_compare

        return run_compare(args)
    if args.command == "report":
        from fnftsm.cli.report import run_report

        return run_report(args)
    if args.command == "replay":
        from fnftsm.cli.replay import run_replay

        return run_replay(args)
    from fnftsm.cli.robots import run_robots

    return run_robots()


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
        one_line_warnings()
        return _run(args)
    except KeyboardInterrupt as exc:  # first: SimulationInterrupted is also an FnftsmError
        name, status = interrupt_status(exc)
        print(f"interrupted by {name}; nothing more was written", file=sys.stderr)
        return status
    except (FnftsmError, OSError) as exc:  # MissingDependencyError included: one line, no traceback
        print_error(exc)
        return 2
    finally:
        if previous is not signal.SIG_IGN and previous is not None:
            signal.signal(signal.SIGTERM, previous)


def entry() -> int:
    """The process entry point (``python -m fnftsm`` and the ``fnftsm`` script): :func:`main`, then a quick exit.

    An exit handler registered here, before the command registers any, runs after all the others
    (the command's files are closed and renamed, its workers stopped): it flushes stdout and stderr
    and ends the process with the command's exit status, skipping the freeing of the loaded modules'
    objects (docs/simulation.md, "Start-up of a process"). Call :func:`main` (never this) to run a command inside
    a Python process.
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
