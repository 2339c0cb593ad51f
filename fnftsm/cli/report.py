"""``python -m fnftsm report PATH... --out report.html``: one standalone HTML page of output directories.

The entry point adds the options with :func:`add_report_arguments` and runs :func:`run_report`.
Errors are one line on stderr (the file, the rule and the fix), never a traceback, and nothing
is written.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import TextIO

from fnftsm.cli._common import output_text

__all__ = ["add_report_arguments", "run_report"]

#: Exit codes of :func:`run_report`.
EXIT_OK = 0
EXIT_INPUT = 2


def add_report_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``fnftsm report`` to ``parser`` and return it."""
    from fnftsm.report.builder import DEFAULT_MAX_BYTES, REPLAY_MODES

    parser.description = (
        "Write one standalone HTML report (tables, figures, replay, provenance) of fnftsm output directories: "
        "simulate runs, examples/two_link.py --out, Monte Carlo studies, tune and compare. It works offline."
    )
    parser.add_argument(
        "paths",
        nargs="+",
        type=Path,
        metavar="PATH",
        help="output directories (or files: run .npz, StudyResult JSON, table1.json, best.json, compare.json)",
    )
    parser.add_argument(
        "--out",
        "-o",
        type=output_text,
        required=True,
        help="HTML file to write (a directory, or DIR/: DIR/report.html)",
    )
    parser.add_argument("--title", default=None, help="page title (default: from the inputs)")
    parser.add_argument(
        "--replays",
        choices=REPLAY_MODES,
        default="auto",
        help="auto: embed replays while the page stays under --max-mib, else write them beside it and link; "
        "link: always beside; none: no replay",
    )
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate of the replays [1/s] (default 30)")
    parser.add_argument(
        "--max-mib",
        type=float,
        default=DEFAULT_MAX_BYTES / 2**20,
        help=f"size limit of the page with embedded replays [MiB] (default {DEFAULT_MAX_BYTES / 2**20:g})",
    )
    return parser


def run_report(args: argparse.Namespace, *, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """Run ``fnftsm report`` with parsed arguments.

    Returns:
        0 on success, 2 for bad input (an unreadable or foreign path, a missing extra, a bad option).
    """
    from fnftsm.errors import FnftsmError
    from fnftsm.report.builder import DEFAULT_HARD_MAX_BYTES, write_report

    out = sys.stdout if stdout is None else stdout
    err = sys.stderr if stderr is None else stderr
    start = time.perf_counter()
    if not args.max_mib > 0:
        print(f"error: --max-mib = {args.max_mib!r} must be > 0 (e.g. --max-mib 24)", file=err)
        return EXIT_INPUT
    max_bytes = int(args.max_mib * 2**20)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            path = write_report(
                args.paths,
                args.out,
                title=args.title,
                replays=args.replays,
                fps=args.fps,
                max_bytes=max_bytes,
                hard_max_bytes=max(DEFAULT_HARD_MAX_BYTES, max_bytes),
            )
        except (FnftsmError, OSError, ValueError) as exc:
            print(f"error: {' '.join(str(exc).split())}", file=err)
            return EXIT_INPUT
    for w in caught:
        print(f"warning: {' '.join(str(w.message).split())}", file=err)
    size = path.stat().st_size
    print(f"wrote {path} ({size / 2**20:.1f} MiB, {time.perf_counter() - start:.2f} s); open it in a browser", file=out)
    return EXIT_OK
