"""
What a test over DDS waits on: messages stamped after an event, complete lines of a file.

A test waits for the condition itself, bounded: for the messages stamped after the event it
caused (a reset, a trip, a restart), never for a count of messages or a time after it, which
may still hold messages from before it (a subscription's queue can be a second behind on a
loaded machine). A file another process is writing is read up to its last complete line::

    from waiting import complete_lines, stamped_after
    event_ns = time.time_ns()  # once the event has happened
    probe.spin_until(lambda: len(stamped_after(probe.internals, event_ns)) >= 100, ...)

``spin_until`` is the probes' wait: it takes what has come before it looks again, so a
condition that reads all the messages so far does not slow the probe behind its topics.
"""

from pathlib import Path
import time
from typing import Iterable, List

from adaptive_rbf_control.ros_common import to_ns

#: Callbacks taken, at most, between two looks at a condition.
BATCH = 50


def complete_text(path: Path) -> str:
    """Return the text of ``path`` up to its last newline: the lines its writer finished."""
    data = Path(path).read_bytes()
    return data[:data.rfind(b'\n') + 1].decode()


def complete_lines(path: Path) -> List[str]:
    """Return the complete lines of ``path`` (each ended with a newline), without newlines."""
    return complete_text(path).splitlines()


def stamp_ns(msg) -> int:
    """Return a message's header stamp in nanoseconds."""
    return to_ns(msg.header.stamp)


def stamped_after(messages: Iterable, t_ns: int) -> list:
    """Return the messages stamped after ``t_ns``, in their order."""
    return [msg for msg in messages if stamp_ns(msg) > t_ns]


def spin_until(executor, condition, what: str, timeout_s: float) -> None:
    """Spin ``executor`` until ``condition()`` holds; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, 'timed out after %g s waiting for %s' % (
            timeout_s, what)
        executor.spin_once(timeout_sec=0.02)
        for _ in range(BATCH):  # what else is in, before the condition is evaluated again
            executor.spin_once(timeout_sec=0.0)
