"""Run the ``replay`` command line: ``python -m adaptive_rbf_control.replay info FILE``."""

import sys

from adaptive_rbf_control.replay.cli import main

sys.exit(main())
