"""Reproduce the paper's Table 1 and Figures 2-5 on the built-in two-joint arm, plus a realistic variant.

The steps are library calls: ``fnftsm.paper.run_table1`` simulates the three methods on the paper's
case, ``run_realistic`` the same at 1 kHz with torque limits and sensor noise, ``report`` formats both
tables beside the paper's values with every assumption; ``fnftsm.cli.table1`` parses the options and prints,
``fnftsm.paper.save_table1_outputs`` writes ``table1.json``, ``table1.md``, the figures and the runs (as
``python -m fnftsm table1``);
with ``--out DIR``, ``fnftsm.report.report_directory`` then writes ``DIR/report.html``, one page with all of it.
This script and ``python -m fnftsm table1`` are the same command.
"""

from __future__ import annotations

import argparse
import sys

from fnftsm.cli.table1 import add_table1_arguments, run_table1_command

if __name__ == "__main__":
    args = add_table1_arguments(argparse.ArgumentParser(description=__doc__.splitlines()[0])).parse_args()
    sys.exit(run_table1_command(args))
