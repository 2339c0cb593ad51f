"""The paper in one place: its case (section 4), Table 1, Figures 2-5, and the files of its reproduction.

- :mod:`fnftsm.paper.case`: the paper's data (:data:`PAPER_TABLE1` as targets, never outputs; the
  readings of its initial state) and :func:`paper_case`, the one place its case is assembled;
- :mod:`fnftsm.paper.table1`: Table 1 and the realistic table from runs of that case, and
  :func:`save_table1_outputs`;
- :mod:`fnftsm.paper.figures`: Figures 2-5 from results (matplotlib imported when called).

``python -m fnftsm table1`` and ``examples/two_link.py`` are its command (:mod:`fnftsm.cli.table1`).
"""

from fnftsm.paper.case import (
    INITIAL_STATE_READINGS,
    METHODS,
    PAPER_TABLE1,
    paper_case,
    paper_controller,
    paper_params,
    run_paper_case,
    run_paper_cases,
    table1_case,
)
from fnftsm.paper.table1 import (
    CASE_DEFAULTS,
    REALISTIC_NOISE,
    format_table1,
    ranking_holds,
    realistic_options,
    report,
    run_realistic,
    run_table1,
    run_tables,
    save_table1_outputs,
    table1_cases,
    table1_from_results,
    table_rows,
)

__all__ = [
    "CASE_DEFAULTS",
    "INITIAL_STATE_READINGS",
    "METHODS",
    "PAPER_TABLE1",
    "REALISTIC_NOISE",
    "format_table1",
    "paper_case",
    "paper_controller",
    "paper_params",
    "ranking_holds",
    "realistic_options",
    "report",
    "run_paper_case",
    "run_paper_cases",
    "run_realistic",
    "run_table1",
    "run_tables",
    "save_table1_outputs",
    "table1_case",
    "table1_cases",
    "table1_from_results",
    "table_rows",
]
