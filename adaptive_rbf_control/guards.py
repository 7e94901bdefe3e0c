"""
The checks a node makes on what it receives, and its watchdog (ROS-free).

A message of the loop is refused before any of it is used when it is not what the receiver
expects: names other than the plant's, the wrong number of values, a NaN or an infinity, or
(state and reference) a stamp ahead of the receiver's clock or behind the one accepted before.
The refused message is counted and dropped; the receiver goes on with the last valid one, and
its watchdog (:class:`Watchdog`) trips if no valid one comes for too long.

The checks take plain sequences (a message's ``name`` list and its float64 arrays), so they
are tested without ROS; each ``problem`` returns None for a valid message or a one-line reason
saying what is wrong and what is expected. They run on every message, so what can be is worked
out once, at construction (a few microseconds a message). `Throttle` paces the log lines of
refusals; `Status` is a node's diagnostics as plain data (the loop cores return one).
"""

import math
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

from adaptive_rbf_control.timebase import NS_PER_S


def _finite(values: Sequence[float]) -> bool:
    return all(map(math.isfinite, values))


class JointStateCheck:
    """
    Check a ``state`` JointState and take the plant's joints from it, by name.

    Parameters
    ----------
    joints : sequence of str
        The names of the plant's joints, in the plant's order (a robot's names, or the plant's).

    Notes
    -----
    The message may carry the joints in any order among others, as joint_state_broadcaster's
    ``/joint_states`` does: only the joints taken must have finite values (it publishes NaN
    for an interface a joint lacks). Each message needs one position and one velocity per name.

    """

    #: The most name orders remembered (one per publisher, in practice).
    MAX_ORDERS = 16

    def __init__(self, joints: Sequence[str]) -> None:
        self._joints = tuple(joints)
        self._orders: Dict[Tuple[str, ...], object] = {}

    def _order(self, names: Tuple[str, ...]):
        """Return the indices of the joints in ``names``, or why they are not all there."""
        order = self._orders.get(names)
        if order is None:
            where = {name: index for index, name in reversed(list(enumerate(names)))}
            missing = [joint for joint in self._joints if joint not in where]
            order = ('state has no joint %s (names %s; the joints are %s)' % (
                ', '.join(map(repr, missing)), list(names), list(self._joints)) if missing
                else tuple(where[joint] for joint in self._joints))
            if len(self._orders) >= self.MAX_ORDERS:
                self._orders.clear()
            self._orders[names] = order
        return order

    def take(self, names: Sequence[str], position: Sequence[float],
             velocity: Sequence[float]) -> Tuple[Optional[str], Sequence[float],
                                                 Sequence[float]]:
        """
        Return (None, positions, velocities) of the plant's joints in its order, or (why, (), ()).

        A message that names exactly the joints, in order, is returned as it is.
        """
        names = tuple(names)
        count = len(names)
        if len(position) != count or len(velocity) != count:
            return ('state must have a position and a velocity for each of its %d names (got '
                    '%d positions and %d velocities%s)' % (
                        count, len(position), len(velocity),
                        '; joint_state_broadcaster publishes velocities when the hardware '
                        'exports a velocity state interface' if not velocity else ''),
                    (), ())
        if names != self._joints:
            order = self._order(names)
            if isinstance(order, str):
                return order, (), ()
            position = tuple(position[i] for i in order)
            velocity = tuple(velocity[i] for i in order)
        if not (_finite(position) and _finite(velocity)):
            return ('state has NaN or Inf values: position %s, velocity %s of %s' % (
                list(position), list(velocity), list(self._joints)), (), ())
        return None, position, velocity


class EffortCheck:
    """Check an ``effort`` JointState: the plant's inputs in order, one value each."""

    def __init__(self, inputs: Sequence[str]) -> None:
        self._inputs = list(inputs)

    def problem(self, names: Sequence[str], effort: Sequence[float]) -> Optional[str]:
        """Return why the message's ``name`` and ``effort`` cannot be applied, or None."""
        if list(names) != self._inputs:
            return 'effort names %s are not the inputs %s' % (list(names), self._inputs)
        if len(effort) != len(self._inputs):
            return 'effort must have %d values (got %d)' % (len(self._inputs), len(effort))
        if not _finite(effort):
            return 'effort has NaN or Inf values: %s' % list(effort)
        return None


class TrajectoryCheck:
    """
    Check a ``reference`` JointTrajectory: y_d and the derivatives the law needs, per point.

    Parameters
    ----------
    outputs : sequence of str
        The plant's output names: the message's joint_names, in order.
    min_columns : int
        How many derivatives (y_d included) the law needs.
    max_points : int
        The most points a message may carry.

    Notes
    -----
    One to ``max_points`` points, each the sample at header.stamp + its time_from_start
    (non-negative, strictly increasing from point to point): positions = y_d, velocities =
    y_d', accelerations = y_d'', effort = y_d''' (JointTrajectoryPoint has no jerk field), each
    with one value per output, from y_d up to at least ``min_columns`` fields, and the fields
    above the highest one empty; the same fields in every point. Every point is checked.

    """

    def __init__(self, outputs: Sequence[str], min_columns: int, max_points: int) -> None:
        self._outputs = list(outputs)
        self._min_columns = min_columns
        self._max_points = max_points
        count = len(self._outputs)
        # The field lengths allowed, (m, m, m, 0) and so on: one set lookup per message.
        self._shapes = {(count,) * filled + (0,) * (4 - filled)
                        for filled in range(min_columns, 5)}

    def problem(self, joint_names: Sequence[str], points: Sequence[Sequence[Sequence[float]]],
                times_from_start: Sequence[int]) -> Optional[str]:
        """
        Return why the message cannot be used, or None.

        ``points`` holds each point's (positions, velocities, accelerations, effort),
        ``times_from_start`` each point's time_from_start in nanoseconds.
        """
        if list(joint_names) != self._outputs:
            return 'reference joint_names %s are not the outputs %s (in any order)' % (
                list(joint_names), self._outputs)
        if not 1 <= len(points) <= self._max_points:
            return ('reference must have 1 to %d points (y_d and its derivatives at instants '
                    'from the stamp) (got %d)' % (self._max_points, len(points)))
        if times_from_start[0] < 0 or any(
                later <= earlier
                for earlier, later in zip(times_from_start, times_from_start[1:])):
            return ('reference points must have non-negative, strictly increasing '
                    'time_from_start (got %s ns)' % list(times_from_start))
        lengths = tuple(map(len, points[0]))
        if lengths not in self._shapes:
            return ('reference must give y_d and its first %d derivatives, %d values each, in '
                    'positions, velocities, accelerations, effort, with higher fields empty '
                    '(got lengths %s)' % (self._min_columns - 1, len(self._outputs),
                                          list(lengths)))
        for index, fields in enumerate(points):
            if index and tuple(map(len, fields)) != lengths:
                return 'reference point %d has field lengths %s, point 0 %s' % (
                    index, [len(f) for f in fields], list(lengths))
            if not all(map(_finite, fields)):
                return 'reference point %d has NaN or Inf values: %s' % (
                    index, [list(f) for f in fields if f])
        return None

    def in_order(self, joint_names: Sequence[str], points: Sequence[Sequence[Sequence[float]]]
                 ) -> Tuple[Sequence[str], Sequence[Sequence[Sequence[float]]]]:
        """
        Return the joint names and points with the joints in the outputs' order.

        A message that names the outputs in another order (a planner's) is reordered; any
        other is returned as it is, for `problem` to say what is wrong.
        """
        names = list(joint_names)
        if names == self._outputs or sorted(names) != sorted(self._outputs) \
                or len(set(names)) != len(names):
            return joint_names, points
        order = [names.index(output) for output in self._outputs]
        return self._outputs, tuple(
            tuple(tuple(field[i] for i in order) if len(field) == len(order) else field
                  for field in fields) for fields in points)


class StampCheck:
    """
    Refuse a stamp ahead of the clock by more than a tolerance, or behind the last accepted.

    Parameters
    ----------
    tolerance_ns : int
        How far ahead of the receiver's clock a stamp may be (clock offsets between hosts,
        ``/clock`` arriving after the state it stamps).

    Notes
    -----
    A stamp equal to the last is accepted: a lockstep simulator publishes a pending step
    again. :meth:`restart` forgets the last stamp, for a new time base (a simulator that
    restarted from t = 0); the nodes call it when their watchdog trips, so a stamp accepted by
    mistake far ahead cannot lock out the real ones for longer than the watchdog's timeout.

    """

    def __init__(self, tolerance_ns: int) -> None:
        self.tolerance_ns = int(tolerance_ns)
        self.last_ns: Optional[int] = None

    def problem(self, stamp_ns: int, now_ns: int) -> Optional[str]:
        """Return why ``stamp_ns`` is refused at clock time ``now_ns``, or None."""
        if stamp_ns > now_ns + self.tolerance_ns:
            return 'stamped %.6f s ahead of the clock (at most %g s allowed)' % (
                (stamp_ns - now_ns) / NS_PER_S, self.tolerance_ns / NS_PER_S)
        if self.last_ns is not None and stamp_ns < self.last_ns:
            return 'stamped %.6f s before the previous message (stamps must not go back)' % (
                (self.last_ns - stamp_ns) / NS_PER_S)
        return None

    def accept(self, stamp_ns: int) -> None:
        """Record ``stamp_ns`` as the last accepted stamp."""
        self.last_ns = stamp_ns

    def restart(self) -> None:
        """Accept any stamp next (within the tolerance ahead)."""
        self.last_ns = None


class Watchdog:
    """
    Trip when nothing valid has been fed for ``timeout_ns``; count the episodes.

    Times are a monotonic clock's integer nanoseconds, passed in by the caller. The watchdog
    is armed by the first :meth:`feed`: before that there is nothing to go stale. Time the
    caller itself was not running can be left out of the silence (:meth:`excuse`).

    Attributes
    ----------
    tripped : bool
        True from :meth:`check` seeing the timeout until the next :meth:`feed`.
    episodes : int
        How many times it has tripped.
    tripped_ns : int or None
        When the current or last episode began (the last feed plus the timeout and the time
        excused).
    excused_ns : int
        Time since the last feed left out of the silence.

    """

    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = int(timeout_ns)
        self.last_fed_ns: Optional[int] = None
        self.tripped = False
        self.episodes = 0
        self.tripped_ns: Optional[int] = None
        self.excused_ns = 0

    def feed(self, now_ns: int) -> Optional[int]:
        """Record a valid input; return the length (ns) of the episode it ends, else None."""
        self.last_fed_ns = now_ns
        self.excused_ns = 0
        if not self.tripped:
            return None
        self.tripped = False
        return now_ns - self.tripped_ns

    def check(self, now_ns: int, count: bool = True) -> bool:
        """
        Return True exactly when this call finds the timeout newly passed.

        ``count`` False trips without counting an episode (a wait before there was anything
        to lose, such as a loop's input before its first tick).
        """
        if self.tripped or self.last_fed_ns is None:
            return False
        if now_ns - self.last_fed_ns - self.excused_ns <= self.timeout_ns:
            return False
        self.tripped = True
        self.episodes += count
        self.tripped_ns = self.last_fed_ns + self.excused_ns + self.timeout_ns
        return True

    def excuse(self, ns: int) -> None:
        """Leave ``ns`` more of the time since the last feed out of the silence (if untripped)."""
        if self.last_fed_ns is not None and not self.tripped:
            self.excused_ns += max(int(ns), 0)

    def excuse_stall(self, previous_ns: int, now_ns: int, period_ns: int) -> None:
        """
        Leave a stall of the caller's own, from ``previous_ns`` to ``now_ns``, out of the silence.

        Of the time since the later of ``previous_ns`` and the last feed, one period counts.
        """
        if self.last_fed_ns is not None:
            self.excuse(now_ns - max(previous_ns, self.last_fed_ns) - period_ns)

    def age_s(self, now_ns: int) -> float:
        """Return the time since the last feed (s), infinite before the first."""
        if self.last_fed_ns is None:
            return math.inf
        return (now_ns - self.last_fed_ns) / NS_PER_S


class Throttle:
    """Say when something (a log line) is due again, at most once per ``period_ns``."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self._last_ns: Optional[int] = None

    def due(self, now_ns: int) -> bool:
        """Return True, and start a new period, when ``period_ns`` has passed since the last."""
        if self._last_ns is not None and now_ns - self._last_ns < self.period_ns:
            return False
        self._last_ns = now_ns
        return True


#: Diagnostic levels, as diagnostic_msgs/DiagnosticStatus numbers them.
OK, WARN, ERROR = 0, 1, 2


class Status(NamedTuple):
    """A node's status, as plain data: a level (`OK`, `WARN`, `ERROR`), a message, key/values."""

    level: int
    message: str
    entries: Tuple[Tuple[str, str], ...]
