"""``python -m laserturret`` runs the command-line interface."""

import sys

from laserturret.cli import main

sys.exit(main())
