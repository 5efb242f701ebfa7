"""``python -m thrustalloc`` runs the command line."""

import sys

from thrustalloc.cli import main

sys.exit(main())
