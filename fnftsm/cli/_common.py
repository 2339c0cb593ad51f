"""What every command of the CLI shares: the progress option, exit statuses, error and warning lines.

Below the commands: they import from here, never from the entry point (:mod:`fnftsm.cli`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, NoReturn, TextIO

__all__ = [
    "EXIT_SIGNAL",
    "OneLineParser",
    "add_progress_option",
    "add_replay_option",
    "interrupt_status",
    "one_line_warnings",
    "output_path",
    "output_text",
    "print_error",
    "replay_option_help",
    "write_report",
]

#: Exit status after a signal: 128 + its number, as a shell reports it.
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143, "KeyboardInterrupt": 130}


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line like every other error: ``error: ...; see ... --help`` (exit 2)."""

    def error(self, message: str) -> NoReturn:
        """Print one line naming the command, the option and the rule, then exit with status 2."""
        self.exit(2, f"error: {self.prog}: {' '.join(message.split())}; see {self.prog} --help\n")


def output_text(text: str) -> str:
    """The ``--out`` of a command as given (a trailing ``/`` kept: DIR/ means a directory); an empty one is refused.

    ``Path("")`` is the current directory: ``--out "$OUT"`` with ``OUT`` unset would write there.
    """
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is empty; name the output, e.g. --out out/run (--out . for here)")
    return text


def output_path(text: str) -> Path:
    """The ``--out`` directory of a command as a path (see :func:`output_text`)."""
    return Path(output_text(text))


def add_progress_option(parser: argparse.ArgumentParser, what: str = "progress") -> None:
    """``--progress/--no-progress``, on by default when stderr is a terminal (every command and example)."""
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help=f"show {what} (default: when run in a terminal)",
    )


def replay_option_help() -> str:
    """Help text of the ``--replay PATH`` option of the commands that write a run (they call ``record_replay``)."""
    return (
        "also write a standalone HTML replay of the run(s) to PATH (Meshcat viewer, plays offline; "
        "see fnftsm.replay.record_replay)"
    )


def add_replay_option(parser: argparse.ArgumentParser) -> None:
    """``--replay PATH``: a Meshcat HTML replay of what the command ran."""
    parser.add_argument("--replay", type=Path, default=None, metavar="PATH", help=replay_option_help())


def interrupt_status(exc: BaseException) -> tuple[str, int]:
    """The signal an interrupt stands for (``"SIGINT"``, ``"SIGTERM"``) and the exit status a shell would report."""
    name = getattr(exc, "signal_name", None) or (str(exc) if str(exc) in EXIT_SIGNAL else "SIGINT")
    return name, EXIT_SIGNAL.get(name, 130)


def print_error(exc: BaseException | str, prefix: str = "error", file: TextIO | None = None) -> None:
    """One ``prefix: message`` line on ``file`` (default stderr)."""
    print(f"{prefix}: {exc}", file=sys.stderr if file is None else file)


def one_line_warnings() -> None:
    """Show fnftsm's warnings as one ``warning: ...`` line (the library's own format shows a source line)."""
    import warnings

    from fnftsm.errors import FnftsmWarning

    plain = warnings.formatwarning

    def fmt(message: Any, category: Any, filename: str, lineno: int, line: str | None = None) -> str:
        if isinstance(category, type) and issubclass(category, FnftsmWarning):
            return f"warning: {message} ({category.__name__})\n"
        return plain(message, category, filename, lineno, line)

    warnings.formatwarning = fmt


def write_report(out: Path) -> None:
    """Write ``out/report.html`` (one page with the tables, figures and replays) or say why it was not written."""
    from fnftsm.errors import FnftsmError
    from fnftsm.report import report_directory

    try:
        print(f"wrote {report_directory(out)}")
    except (FnftsmError, OSError) as exc:  # the study's own outputs are complete: report the page's problem only
        stale = out / "report.html"
        removed = stale.is_file()
        if removed:  # it showed the earlier files, not the ones just written
            stale.unlink(missing_ok=True)
        print(
            f"warning: report.html not written: {exc}" + ("; the earlier report.html was removed" if removed else ""),
            file=sys.stderr,
        )
