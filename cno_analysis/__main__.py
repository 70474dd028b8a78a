"""``python -m cno_analysis`` runs the command line (Ctrl-C handled from here on: ``_entry``)."""

import sys

from ._entry import run

sys.exit(run())
