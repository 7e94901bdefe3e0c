"""
A node process's real-time options and Python's own pauses (ROS-free).

The options are controller_manager's: ``thread_priority`` (SCHED_FIFO), ``cpu_affinity``,
``lock_memory`` (mlockall). `apply` sets them on every thread of the process and says what the
system refused, and how to allow it, instead of failing. `Pauses` keeps the cyclic garbage
collector out of the callbacks: what start-up made is frozen, and the young objects are
collected between callbacks, when `Pauses.slack` is called::

    outcome = apply(Options.of(values))       # values: the node's parameters
    for line in outcome.refused: logger.warning(line)
    pauses = Pauses(); pauses.start()           # after start-up
    while running: spin_once(); pauses.slack()

The design is in docs/DESIGN.md, "Real time".
"""

import ctypes
import errno
import gc
import os
from pathlib import Path
from typing import List, Mapping, NamedTuple, Optional, Sequence, Tuple

#: How to allow what the system refused, as controller_manager's documentation says it.
HOW_TO_ALLOW = (
    'To allow it: sudo groupadd realtime; sudo usermod -aG realtime $USER; in '
    '/etc/security/limits.conf: "@realtime - rtprio 99" and "@realtime - memlock unlimited"; '
    'log in again (in a container: --cap-add=sys_nice --ulimit rtprio=99 '
    '--ulimit memlock=-1)')
#: The capability that grants any SCHED_FIFO priority (Linux).
CAP_SYS_NICE = 23
#: mlockall's flags (Linux): the pages mapped now and every page mapped later.
MCL_CURRENT, MCL_FUTURE = 1, 2
#: The kernel's budget for real-time threads: each CPU runs them at most runtime us of every
#: period us (Linux's RT throttling; runtime -1: no limit).
RT_BUDGET_FILES = ('/proc/sys/kernel/sched_rt_runtime_us', '/proc/sys/kernel/sched_rt_period_us')
#: How the collector runs, by ``ADAPTIVE_RBF_GC`` (for comparisons): between callbacks after
#: freezing start-up (default), Python's own after freezing, or Python's own untouched.
GC_VARIABLE = 'ADAPTIVE_RBF_GC'
GC_MODES = ('slack', 'freeze', 'python')

__all__ = ['apply', 'budget', 'fifo_allowed', 'GC_MODES', 'GC_VARIABLE', 'HOW_TO_ALLOW', 'Options',
           'Outcome', 'Pauses', 'threads']


class Options(NamedTuple):
    """
    A process's real-time options.

    Attributes
    ----------
    thread_priority : int
        SCHED_FIFO priority, 1 to 99; 0 leaves the scheduling as the process started.
    cpu_affinity : tuple of int
        The CPUs to run on; empty: any.
    lock_memory : bool
        Lock every page of the process in RAM (mlockall).

    """

    thread_priority: int = 0
    cpu_affinity: Tuple[int, ...] = ()
    lock_memory: bool = False

    @classmethod
    def of(cls, values: Mapping) -> 'Options':
        """Return the options of a node's parameters (:data:`parameters.REALTIME`)."""
        return cls(int(values['thread_priority']), tuple(values['cpu_affinity']),
                   bool(values['lock_memory']))


class Outcome(NamedTuple):
    """What `apply` did (``applied``) and what the system refused (``refused``), in items."""

    applied: Tuple[str, ...]
    refused: Tuple[str, ...]

    def warning(self) -> Optional[str]:
        """Return the one line that says what was refused and how to allow it, or None."""
        if not self.refused:
            return None
        return 'refused: %s; the loop runs on. %s' % ('; '.join(self.refused), HOW_TO_ALLOW)


def fifo_allowed(priority: int) -> bool:
    """Tell whether this process may take SCHED_FIFO ``priority`` (CAP_SYS_NICE or rtprio)."""
    try:
        with open('/proc/self/status') as status:
            caps = next(line for line in status if line.startswith('CapEff'))
        if int(caps.split()[1], 16) & (1 << CAP_SYS_NICE):
            return True
        import resource
        return resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= priority
    except (OSError, StopIteration, ValueError, AttributeError):
        return False


def budget(files: Sequence[str] = RT_BUDGET_FILES) -> Optional[str]:
    """
    Return what the kernel's RT throttling allows FIFO threads per CPU, or None if no limit.

    Once the FIFO threads on a CPU have run ``runtime`` of a ``period``, the kernel stops them
    all for the rest of that period (``period - runtime``: 50 ms by default): a loop near the
    budget sees stalls of that length (docs/DESIGN.md, "Real time").
    """
    try:
        runtime, period = (int(Path(name).read_text()) for name in files)
    except (OSError, ValueError):
        return None
    if runtime < 0 or period <= 0:
        return None
    return ('the kernel runs FIFO threads at most %g ms of every %g ms per CPU, then stops '
            'them for %g ms (kernel.sched_rt_runtime_us)' % (
                runtime / 1000.0, period / 1000.0, (period - runtime) / 1000.0))


def threads() -> List[int]:
    """Return the ids of every thread of this process (Linux: ``/proc/self/task``)."""
    try:
        return sorted(int(name) for name in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def _reason(error: OSError) -> str:
    code = errno.errorcode.get(error.errno, str(error.errno))
    return '%s: %s' % (code, os.strerror(error.errno)) if error.errno else str(error)


def _priority(priority: int, tids: Sequence[int]) -> Optional[str]:
    """Set SCHED_FIFO ``priority`` on ``tids``; return why the system refused, or None."""
    try:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except ProcessLookupError:
        return None  # the thread ended meanwhile
    except (OSError, AttributeError) as error:
        reason = _reason(error) if isinstance(error, OSError) else 'no SCHED_FIFO here'
        return 'thread_priority %d (%s: normal priority instead)' % (priority, reason)
    return None


def _affinity(cpus: Sequence[int], tids: Sequence[int]) -> Optional[str]:
    """Pin ``tids`` to ``cpus``; return why that was refused, or None."""
    try:
        usable = sorted(os.sched_getaffinity(0))
        unknown = sorted(set(cpus) - set(usable))
        if unknown:
            return 'cpu_affinity %s (CPU %s not available: it may use %s; any instead)' % (
                list(cpus), ', '.join(map(str, unknown)), usable)
        for tid in tids:
            os.sched_setaffinity(tid, cpus)
    except ProcessLookupError:
        return None
    except (OSError, AttributeError) as error:
        reason = _reason(error) if isinstance(error, OSError) else 'no CPU affinity here'
        return 'cpu_affinity %s (%s: any CPU instead)' % (list(cpus), reason)
    return None


def _lock_memory() -> Optional[str]:
    """Lock the process's memory (mlockall); return why that was refused, or None."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            return None
        error = OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        reason = _reason(error)
    except (OSError, AttributeError):
        reason = 'no mlockall here'
    return 'lock_memory (%s: memory not locked)' % reason


def apply(options: Options, tids: Optional[Sequence[int]] = None) -> Outcome:
    """
    Apply ``options`` to every thread of the process (or ``tids``); never raise for a refusal.

    Threads made later inherit the scheduling and affinity of the thread that makes them.

    Returns
    -------
    Outcome
        An item for each option applied, and for each the system refused (what, why and what
        runs instead); `Outcome.warning` says them in one line, with how to allow them.

    """
    tids = threads() if tids is None else list(tids)
    applied: List[str] = []
    refused: List[str] = []
    if options.cpu_affinity:
        problem = _affinity(options.cpu_affinity, tids)
        if problem is None:
            applied.append('pinned to CPU %s' % ', '.join(map(str, options.cpu_affinity)))
        else:
            refused.append(problem)
    if options.lock_memory:
        problem = _lock_memory()
        if problem is None:
            applied.append('memory locked')
        else:
            refused.append(problem)
    if options.thread_priority:
        problem = _priority(options.thread_priority, tids)
        if problem is None:
            applied.append('SCHED_FIFO priority %d on %d threads' % (
                options.thread_priority, len(tids)))
            limit = budget()
            if limit is not None:
                applied.append(limit)
        else:
            refused.append(problem)
    return Outcome(tuple(applied), tuple(refused))


class Pauses:
    """
    The cyclic garbage collector kept out of the callbacks.

    Parameters
    ----------
    mode : str, optional
        One of :data:`GC_MODES` (default: ``ADAPTIVE_RBF_GC``, else ``slack``).

    Raises
    ------
    ValueError
        If ``mode`` is not one of :data:`GC_MODES`.

    Notes
    -----
    ``slack``: `start` collects, freezes what start-up made (the collector never scans it
    again) and disables the automatic collector; `slack` then collects the generations
    Python's thresholds say are due, the youngest in most calls, between callbacks only.
    ``freeze``: `start` freezes, and the automatic collector runs where it falls.
    ``python``: nothing changes.

    """

    def __init__(self, mode: Optional[str] = None) -> None:
        mode = os.environ.get(GC_VARIABLE, 'slack') if mode is None else mode
        if mode not in GC_MODES:
            raise ValueError('%s must be one of %s (got %r)' % (
                GC_VARIABLE, ', '.join(GC_MODES), mode))
        self.mode = mode
        self.collections = 0
        self._thresholds = gc.get_threshold()

    def start(self) -> None:
        """Freeze what start-up made; in ``slack`` mode, disable the automatic collector."""
        if self.mode == 'python':
            return
        gc.collect()
        gc.freeze()
        if self.mode == 'slack':
            gc.disable()

    def slack(self) -> None:
        """Collect what is due (``slack`` mode): call between callbacks, never inside one."""
        if self.mode != 'slack':
            return
        young, middle, old = gc.get_count()
        low, mid, high = self._thresholds
        if young < low:
            return
        generation = 2 if old >= high else 1 if middle >= mid else 0
        gc.collect(generation)
        self.collections += 1

    def stop(self) -> None:
        """Give the collector back to Python (``gc.enable``; frozen objects stay frozen)."""
        if self.mode == 'slack':
            gc.enable()
