"""
What the real-time tests need of the machine: SCHED_FIFO 50 (CAP_SYS_NICE or an rtprio limit).

Without it they are skipped, saying so, except under CI (``CI`` set), where the priority is
expected and its absence must fail, not pass unseen::

    from privileges import NEEDS_FIFO

    @NEEDS_FIFO
    def test_...
"""

import os

from adaptive_rbf_control import realtime
import pytest

#: Skip a test that needs SCHED_FIFO 50 where it is not allowed (never under CI).
NEEDS_FIFO = pytest.mark.skipif(
    not realtime.fifo_allowed(50) and not os.environ.get('CI'),
    reason='needs SCHED_FIFO 50 (CAP_SYS_NICE or an rtprio limit; README, "Real time")')
