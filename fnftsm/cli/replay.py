"""``python -m fnftsm replay RUN.npz [RUN2.npz ...] --out replay.html``: saved runs into a Meshcat replay.

The entry point adds the options with :func:`add_replay_arguments` and runs :func:`run_replay`.
Other commands that offer ``--replay PATH`` (:func:`fnftsm.cli._common.add_replay_option`) call
:func:`fnftsm.replay.record_replay` on their results.
This module imports neither meshcat nor Pinocchio until a replay actually runs.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, TextIO

from fnftsm.cli._common import output_text

__all__ = ["add_replay_arguments", "run_replay"]

#: Exit codes of :func:`run_replay`.
EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
#: Longest ``--live-seconds`` [s]: a day (``time.sleep`` refuses what the platform's time_t cannot hold).
_MAX_LIVE_SECONDS = 86400.0


def add_replay_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``fnftsm replay`` to ``parser`` and return it.

    Args:
        parser: the (sub-)parser of the ``replay`` command.
    """
    parser.description = (
        "Replay saved runs (Result .npz files) in Meshcat: write one standalone HTML file that plays "
        "offline, or (--live) serve them from a local Meshcat server."
    )
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN.npz", help="saved results (Result.save)")
    parser.add_argument(
        "--out",
        "-o",
        type=output_text,
        default=None,
        metavar="PATH",
        help="HTML file to write, or a directory (or DIR/) to write it in (default: the first run's name with .html; "
        "not written with --live alone)",
    )
    parser.add_argument("--fps", type=float, default=30.0, help="animation frame rate [1/s] (default: 30)")
    parser.add_argument("--labels", nargs="+", default=None, metavar="LABEL", help="display names, one per run")
    parser.add_argument(
        "--reference",
        choices=("ghost", "markers", "none"),
        default="ghost",
        help="how to draw the reference: a translucent ghost robot, an end-effector marker, or not at all",
    )
    parser.add_argument("--spacing", type=float, default=None, help="distance between runs along x [m]")
    parser.add_argument("--no-autoplay", action="store_true", help="do not start playing when the page opens")
    parser.add_argument(
        "--force", action="store_true", help="write the file at --fps whatever its size (no decimation, no refusal)"
    )
    parser.add_argument(
        "--live",
        action="store_true",
        help="start a local Meshcat server, play the runs there and serve until Ctrl-C (or --live-seconds)",
    )
    parser.add_argument(
        "--live-seconds",
        type=float,
        default=None,
        metavar="S",
        help="with --live, stop the server after S seconds instead of waiting for Ctrl-C",
    )
    return parser


def run_replay(args: argparse.Namespace, *, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """Run ``fnftsm replay`` with parsed arguments.

    Args:
        args: the namespace from a parser set up by :func:`add_replay_arguments`.
        stdout: where to print the outcome (default ``sys.stdout``).
        stderr: where to print errors and warnings (default ``sys.stderr``).

    Returns:
        0 on success, 1 when the replay failed, 2 for bad input (missing file, bad argument).
    """
    from fnftsm.errors import FnftsmError, ParameterError, ResourceLimitError
    from fnftsm.result import Result

    out = sys.stdout if stdout is None else stdout
    err = sys.stderr if stderr is None else stderr
    try:
        results = [Result.load(p) for p in args.runs]
    except (FileNotFoundError, FnftsmError) as exc:
        print(f"error: {exc}", file=err)
        return EXIT_USAGE
    options: dict[str, Any] = {
        "labels": args.labels,
        "show_reference": args.reference != "none",
        "reference_style": "ghost" if args.reference == "none" else args.reference,
        "spacing": args.spacing,
        "autoplay": not args.no_autoplay,
    }
    seconds = args.live_seconds
    if seconds is not None and not (math.isfinite(seconds) and 0 < seconds <= _MAX_LIVE_SECONDS):
        print(
            f"error: --live-seconds {seconds:g} must be a number of seconds in (0, {_MAX_LIVE_SECONDS:g}] "
            "(one day); drop it to serve until Ctrl-C",
            file=err,
        )
        return EXIT_USAGE
    status = EXIT_OK
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if args.out is not None or not args.live:
                status = _record(args, results, options, out)
            if args.live and status == EXIT_OK:
                status = _live(args, results, options, out)
        except (ParameterError, ResourceLimitError) as exc:
            status = EXIT_USAGE
            print(f"error: {exc}", file=err)
        except FnftsmError as exc:
            status = EXIT_ERROR
            print(f"error: {exc}", file=err)
    for w in caught:
        print(f"warning: {w.message}", file=err)
    return status


def _record(args: argparse.Namespace, results: list[Any], options: dict[str, Any], out: TextIO) -> int:
    from fnftsm.replay.recorder import record_replay

    path = args.out if args.out is not None else Path(args.runs[0]).with_suffix(".html")
    if args.out is not None and (Path(args.out).is_dir() or str(args.out).endswith(("/", os.sep))):
        path = Path(args.out) / Path(args.runs[0]).with_suffix(".html").name  # --out DIR: a file inside it
    start = time.perf_counter()
    target = Path(path) if Path(path).suffix.lower() in {".html", ".htm"} else Path(f"{path}.html")
    replaced = target.exists()
    written = record_replay(results, path, fps=args.fps, force=args.force, **options)
    elapsed = time.perf_counter() - start
    size = written.stat().st_size
    note = " (replacing the earlier file)" if replaced else ""
    print(f"wrote {written}{note} ({size / 2**20:.1f} MiB, {elapsed:.2f} s); open it in a browser", file=out)
    return EXIT_OK


def _live(args: argparse.Namespace, results: list[Any], options: dict[str, Any], out: TextIO) -> int:
    from fnftsm.replay.live import play_live

    with play_live(results, fps=args.fps, **options) as live:
        print(f"Meshcat server at {live.url} (Ctrl-C to stop)", file=out, flush=True)
        try:
            if args.live_seconds is not None:
                time.sleep(float(args.live_seconds))
            else:  # pragma: no cover - interactive
                while True:
                    time.sleep(3600)
        except KeyboardInterrupt as exc:  # Ctrl-C is the way to stop serving; SIGTERM is reported (exit 143)
            if getattr(exc, "signal_name", None) == "SIGTERM":
                raise
    return EXIT_OK
