"""``python -m adaptive_rbf_control.sweep``: the ``sweep`` command."""

import sys

from adaptive_rbf_control.sweep.cli import main

sys.exit(main())
