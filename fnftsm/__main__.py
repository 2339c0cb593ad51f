"""``python -m fnftsm``: the command-line interface."""

import sys

from fnftsm.cli import entry

sys.exit(entry())
