"""``python -m gesturebot`` runs the command line (see :mod:`gesturebot.cli`)."""

import sys

from .cli import main

sys.exit(main())
