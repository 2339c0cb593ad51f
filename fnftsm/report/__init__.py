"""One standalone HTML page of an experiment: tables, figures, the robot moving, and what was assumed.

:func:`write_report` reads fnftsm's output directories (``simulate``, ``examples/two_link.py
--out``, Monte Carlo studies, ``tune``, ``compare``) and writes one file that works offline:
summary tables with units, figures as inline SVG, the Meshcat replay embedded (or linked past the
size guard), diverged and failed runs with their time and reason, and provenance.
:func:`report_directory` writes ``DIR/report.html`` for a directory a command has just filled.
The CLI is ``python -m fnftsm report PATH... --out report.html``.

``import fnftsm.report`` imports neither matplotlib nor meshcat; writing a report does.
"""

from fnftsm.report.builder import (
    DEFAULT_HARD_MAX_BYTES,
    DEFAULT_MAX_BYTES,
    REPLAY_MODES,
    report_directory,
    write_report,
)
from fnftsm.report.sources import load_sources

__all__ = [
    "DEFAULT_HARD_MAX_BYTES",
    "DEFAULT_MAX_BYTES",
    "REPLAY_MODES",
    "load_sources",
    "report_directory",
    "write_report",
]
