"""
The controller's loop apart from ROS: everything the ``controller`` node decides (ROS-free).

The node decodes each message (:mod:`adaptive_rbf_control.cdr`) and hands it to a
`ControllerLoop` with integer-nanosecond times; the loop publishes, logs and reports through
the node's `LoopOutputs`, and `ControllerLoop.diagnostics` returns the status as plain data::

    loop = ControllerLoop(values, sim_time=False, outputs=node)
    loop.on_state(cdr.joint_state(data), clock_ns, time.monotonic_ns())

Its parts work alone: `TaylorShift`, `ReferenceHold`, `SetPointBlend`, `SetPointHold`,
`TickClock`, `SafeEffort`, `GainSwap`, `InputWatch`. The design is in docs/DESIGN.md, "Control
loop".
"""

import bisect
import math
import struct
import time
from typing import Callable, Dict, List, Mapping, Optional, Protocol, Sequence, Tuple

from adaptive_rbf_control import cdr, factory, guards, parameters, timebase
from adaptive_rbf_control.guards import ERROR, OK, Status, WARN
from adaptive_rbf_control.trajectories import Trajectory
import numpy as np
from plant_sims import make_plant

#: Appended to the law's internal names in ``controller/internals``, then
#: :data:`EFFORT_INTERNAL` of each of the plant's inputs. ``compute_time`` is wall time from
#: the start of the tick's work to the effort published, ``compute_cpu_time`` the thread's CPU
#: time over the same span: compute time beyond it is time the thread was preempted.
#: ``publish_time`` is the wall time of the effort's publish within it (the DDS write to every
#: reader): compute time less publish time is the tick's own work, state in to effort ready.
LOOP_INTERNALS = ('dt', 'compute_time', 'compute_cpu_time', 'publish_time', 'missed_ticks',
                  'late_ticks', 'rejected_messages')
#: The internal carrying the effort published on an input (so a watcher needs no ``effort``
#: subscription of its own: each reader of ``effort`` costs the loop's publish).
EFFORT_INTERNAL = 'effort_%s'
#: Refusals are logged at most this often (a flood of them must not slow the loop).
REFUSAL_LOG_PERIOD_S = 1.0
#: The most reference points held by instant, and in one message: 1 s at 10 kHz, far beyond
#: what the stamp check lets through (``stamp_tolerance_s`` ahead of the clock).
MAX_REFERENCE_POINTS = 16384
#: The inputs the loop watches, in the order they are checked and reported.
INPUTS = ('state', 'reference')

__all__ = ['ControllerLoop', 'effort_limits', 'EFFORT_INTERNAL', 'ERROR', 'GainSwap',
           'InputWatch', 'LOOP_INTERNALS', 'LoopOutputs', 'MAX_REFERENCE_POINTS', 'OK',
           'ReferenceHold', 'SafeEffort', 'SetPointBlend', 'SetPointHold', 'Status',
           'TaylorShift', 'TickClock', 'WARN']

Fields = Sequence[Sequence[float]]  # a point's (positions, velocities, accelerations, effort)


class LoopOutputs(Protocol):
    """What a `ControllerLoop` asks of its node: publish, log, report."""

    def publish_effort(self) -> None:
        """Publish the effort writer's current bytes on ``effort``."""

    def publish_internals(self) -> None:
        """Publish the internals writer's current bytes on ``controller/internals``."""

    def log(self, severity: str, text: str) -> None:
        """Log ``text`` at ``severity``: ``'info'``, ``'warning'`` or ``'error'``."""

    def report(self) -> None:
        """Publish the diagnostics now (an event: the watchdog tripped or cleared)."""


def effort_limits(values: Mapping, n_inputs: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return the effort limits of the parameters, one per input."""
    low = np.broadcast_to(np.asarray(values['effort_min'], dtype=float), (n_inputs,))
    high = np.broadcast_to(np.asarray(values['effort_max'], dtype=float), (n_inputs,))
    return low, high


class TaylorShift:
    """
    A reference point as the (m, order + 1) array the law takes, moved to another instant.

    Parameters
    ----------
    n_outputs : int
        m, the plant's outputs.

    """

    def __init__(self, n_outputs: int) -> None:
        self._n_outputs = n_outputs
        self._arrays: Dict[int, np.ndarray] = {}  # order -> preallocated (m, order + 1)

    def array(self, fields: Fields, shift_ns: int) -> np.ndarray:
        """
        Return y_d^(0..order) of a point ``shift_ns`` after its instant: y_d, y_d', ...

        ``fields`` are the point's (positions, velocities, accelerations, effort), filled from
        y_d up; each derivative is moved with the Taylor series of the ones above it,
        y_d^(k)(t + s) = sum_j y_d^(k+j)(t) s^j / j!. A shift of 0 copies the values as they
        are. The array is this object's, overwritten by the next call of the same order.
        """
        m = self._n_outputs
        order = 0
        while order < 3 and len(fields[order + 1]) == m:
            order += 1
        reference = self._arrays.get(order)
        if reference is None:
            reference = self._arrays[order] = np.empty((m, order + 1))
        if not shift_ns:
            for k in range(order + 1):
                reference[:, k] = fields[k]
            return reference
        # A few outputs and derivatives: plain floats are quicker than numpy calls here.
        shift = shift_ns / timebase.NS_PER_S
        for k in range(order + 1):
            moved = list(fields[k])
            term = 1.0
            for j in range(1, order - k + 1):
                term *= shift / j
                higher = fields[k + j]
                for i in range(m):
                    moved[i] += term * higher[i]
            reference[:, k] = moved
        return reference


class ReferenceHold:
    """
    The reference the loop follows: the latest message's points and, by instant, points.

    In wall time a message replaces the one before (as a trajectory replaces the one
    joint_trajectory_controller follows): the loop follows its latest point at or before the
    state's instant (`moved_to`), and the message is valid as long as it reaches that instant
    (`covers`). Its last point is the one :class:`SetPointHold` holds.

    Parameters
    ----------
    shift : TaylorShift
        Makes the law's arrays.
    by_instant : bool
        Hold every point by its instant (simulated time), as arrays ready for the law.
    max_points : int
        The most points held.

    Attributes
    ----------
    point : tuple or None
        The latest message's first point (its fields), None before one or after `clear`.
    point_ns : int
        Its instant (-1 without one).
    last_point : tuple or None
        The latest message's last point (its fields; the first for a message of one point).
    last_ns : int
        Its instant (-1 without one).
    held : dict of int to numpy.ndarray
        The points by instant, oldest first (instants never go back).

    """

    def __init__(self, shift: TaylorShift, by_instant: bool,
                 max_points: int = MAX_REFERENCE_POINTS) -> None:
        self._shift = shift
        self._by_instant = by_instant
        self._max_points = max_points
        self.point: Optional[Fields] = None
        self.point_ns = -1
        self.last_point: Optional[Fields] = None
        self.last_ns = -1
        self.held: Dict[int, np.ndarray] = {}
        self._until_ns = -1  # the latest instant held so far
        self._points: Sequence[Fields] = ()  # the latest message's, and their instants
        self._instants: List[int] = []

    def add(self, stamp_ns: int, times_from_start: Sequence[int],
            points: Sequence[Fields]) -> int:
        """
        Take a checked message's points; return the instant of its first.

        By instant, points at instants held already, or passed, are skipped: the reference
        node sending steps again. Otherwise the message replaces the one before.
        """
        first_ns = stamp_ns + times_from_start[0]
        self.point = points[0]
        self.point_ns = first_ns
        self.last_point = points[-1]
        self.last_ns = stamp_ns + times_from_start[-1]
        if not self._by_instant:
            if len(points) > 1:
                self._points = points
                self._instants = [stamp_ns + offset for offset in times_from_start]
            else:
                self._points = ()
        else:
            held = self.held
            for offset, fields in zip(times_from_start, points):
                t_ns = stamp_ns + offset
                if t_ns > self._until_ns:
                    held[t_ns] = self._shift.array(fields, 0).copy()
            self._until_ns = stamp_ns + times_from_start[-1]
            while len(held) > self._max_points:
                del held[next(iter(held))]
        return first_ns

    def drop_before(self, t_ns: int) -> bool:
        """Drop the points before ``t_ns`` (states never go back); say if one is held at it."""
        held = self.held
        while held and next(iter(held)) < t_ns:
            del held[next(iter(held))]
        return t_ns in held

    def covers(self, t_ns: int) -> bool:
        """Tell whether the latest message reaches the instant ``t_ns``."""
        return self.point is not None and self.last_ns >= t_ns

    def moved_to(self, t_ns: int) -> np.ndarray:
        """
        Return the latest message's point for the instant ``t_ns``, moved to it.

        The point is the latest at or before ``t_ns`` (the first, if all are after), moved by
        :class:`TaylorShift`.
        """
        if not self._points:
            return self._shift.array(self.point, t_ns - self.point_ns)
        k = max(bisect.bisect_right(self._instants, t_ns) - 1, 0)
        return self._shift.array(self._points[k], t_ns - self._instants[k])

    def clear(self) -> None:
        """Forget every point: a new time base."""
        self.point = None
        self.point_ns = -1
        self.last_point = None
        self.last_ns = -1
        self.held.clear()
        self._until_ns = -1
        self._points = ()


def _polynomial(coefficients: Sequence[float], s: float) -> float:
    """Return sum_p coefficients[p] s^p (Horner's rule, on plain floats)."""
    total = 0.0
    for coefficient in reversed(coefficients):
        total = total * s + coefficient
    return total


class SetPointBlend:
    """
    A move of each output from its y^(0..N) to a point at rest, by instant.

    Over the duration T from its start, y_i(s) (s the time since the start) is the polynomial
    of degree 2N + 1 with the start's y, y', ..., y^(N) at s = 0 and the end point, its
    derivatives 1..N zero, at s = T: for N = 2 the minimum-jerk quintic. From T on it is the
    end point, every derivative 0. N = max(order, 2), as for
    :class:`~adaptive_rbf_control.references.SmoothStepReference`: every derivative up to the
    law's order is continuous.

    Parameters
    ----------
    n_outputs : int
        m, the outputs moved.
    order : int
        The law's order: the derivatives it takes, y^(0..order).
    duration_ns : int
        T (> 0).

    Attributes
    ----------
    order : int
        N.
    start_ns : int or None
        The instant of the start (None: not started).

    """

    def __init__(self, n_outputs: int, order: int, duration_ns: int) -> None:
        self.order = n = max(order, 2)
        self.duration_ns = int(duration_ns)
        self.start_ns: Optional[int] = None
        self._end = [0.0] * n_outputs
        # In tau = s / T: the derivatives 0..N at tau = 1 of the coefficients N + 1..2N + 1,
        # inverted (the first N + 1 coefficients are the start's).
        self._free = np.linalg.inv(np.array([[float(math.perm(j, k)) for j in range(
            n + 1, 2 * n + 2)] for k in range(n + 1)]))
        # _terms[i][k][p]: the coefficient of s^p in y_i^(k), c_{k+p} (k+p)! / p!.
        self._terms = [[[0.0] * (2 * n + 2 - k) for k in range(n + 1)]
                       for _ in range(n_outputs)]

    def start(self, t_ns: int, start: Sequence[Sequence[float]],
              end: Sequence[float]) -> None:
        """Start at the instant ``t_ns`` from each output's y^(0..N) to its ``end``."""
        n = self.order
        span = self.duration_ns / timebase.NS_PER_S
        for terms, derivatives, target in zip(self._terms, start, end):
            # Coefficients of tau^j: the start's y^(j) T^j / j!, then those meeting the end.
            scaled = [derivatives[j] * span ** j / math.factorial(j) for j in range(n + 1)]
            missing = [(float(target) if k == 0 else 0.0)
                       - sum(c * math.perm(j, k) for j, c in enumerate(scaled))
                       for k in range(n + 1)]
            scaled += (self._free @ missing).tolist()
            coefficients = [c / span ** j for j, c in enumerate(scaled)]
            for k, row in enumerate(terms):
                for p in range(len(row)):
                    row[p] = coefficients[k + p] * math.perm(k + p, k)
        self._end[:] = map(float, end)
        self.start_ns = t_ns

    def value(self, output: int, k: int, t_ns: int) -> float:
        """Return y^(k) (k <= N) of ``output`` at the instant ``t_ns``."""
        elapsed_ns = max(t_ns - self.start_ns, 0)
        if elapsed_ns >= self.duration_ns:
            return self._end[output] if k == 0 else 0.0
        return _polynomial(self._terms[output][k], elapsed_ns / timebase.NS_PER_S)

    def write(self, out: np.ndarray, t_ns: int, add: bool = False) -> None:
        """Write (or ``add``) y^(0..columns - 1) of every output at ``t_ns`` into ``out``."""
        elapsed_ns = max(t_ns - self.start_ns, 0)
        columns = min(out.shape[1], self.order + 1)
        if elapsed_ns >= self.duration_ns:
            for i, end in enumerate(self._end):
                out[i, 0] = out[i, 0] + end if add else end
                if not add:
                    for k in range(1, columns):
                        out[i, k] = 0.0
            return
        s = elapsed_ns / timebase.NS_PER_S
        for i, terms in enumerate(self._terms):
            for k in range(columns):
                total = _polynomial(terms[k], s)
                out[i, k] = out[i, k] + total if add else total


class SetPointHold:
    """
    What the loop follows when the reference stops coming and the state is valid.

    `arm` (at the trip) takes the reference's last point; the first `reference` after it starts
    a :class:`SetPointBlend` from where the plant is to that point, which is a set point from
    the blend's end. The plant gives y^(0..n-1), its controller coordinates; y^(k) for k >= n
    (not measured) is the lost reference's, moved to that instant (`TaylorShift`), or 0 after
    a state outage. A new reference (`resume`) is joined by a second blend, added to it
    (`rejoin`), taking the difference between the held y_d and it to zero.

    Parameters
    ----------
    n_outputs : int
        m, the plant's outputs.
    relative_degree : int
        n: the plant's controller coordinates are y^(0..n-1) of each output, by derivative.
    order : int
        The law's order: it takes y_d^(0..order).
    duration_ns : int
        The blends' duration, ``hold_blend_s``.
    shift : TaylorShift
        Moves the lost reference to the blend's start.

    Attributes
    ----------
    armed : bool
        The reference is lost: `reference` gives what the loop follows.
    rejoining : bool
        A blend onto a new reference is due or under way (`rejoin`).
    point : numpy.ndarray
        The point held, y_d of each output.

    """

    def __init__(self, n_outputs: int, relative_degree: int, order: int, duration_ns: int,
                 shift: TaylorShift) -> None:
        self._n_outputs = n_outputs
        self._degree = relative_degree
        self._shift = shift
        self.armed = False
        self.rejoining = False
        self.point = np.zeros(n_outputs)
        self._blend = SetPointBlend(n_outputs, order, duration_ns)
        self._rejoin = SetPointBlend(n_outputs, order, duration_ns)
        self._rejoin_due = False
        self._array = np.zeros((n_outputs, order + 1))
        self._lost: Optional[Fields] = None  # the point followed when the reference was lost
        self._lost_ns = -1

    def arm(self, positions: Sequence[float], lost: Optional[Fields], lost_ns: int) -> None:
        """Hold ``positions``; ``lost`` is the point followed until now, of instant ``lost_ns``."""
        self.point[:] = positions
        self._lost, self._lost_ns = lost, lost_ns
        self._blend.start_ns = None
        self.armed = True
        self.rejoining = self._rejoin_due = False

    def restart(self) -> None:
        """
        Start the blend again at the next `reference`: the state was lost, the plant moved.

        A blend onto a new reference not started yet is dropped: the reference is followed
        at once, as after any state outage.
        """
        self._blend.start_ns = None
        self._lost = None
        if self._rejoin_due:
            self.rejoining = self._rejoin_due = False

    def reference(self, t_ns: int, coordinates: Callable[[], np.ndarray]) -> np.ndarray:
        """
        Return y_d^(0..order) at ``t_ns``; the first call after `arm` starts the blend there.

        ``coordinates`` returns the plant's controller coordinates now (called at the start
        only). The array is this object's, overwritten by the next call.
        """
        if self._blend.start_ns is None:
            self._start(t_ns, coordinates())
        self._blend.write(self._array, t_ns)
        return self._array

    def _start(self, t_ns: int, coordinates: np.ndarray) -> None:
        m, degree, derivatives = self._n_outputs, self._degree, self._blend.order + 1
        lost = None
        if self._lost is not None and degree < derivatives:
            lost = self._shift.array(self._lost, t_ns - self._lost_ns)
        start = [[0.0] * derivatives for _ in range(m)]
        for i, values in enumerate(start):
            for k in range(derivatives):
                if k < degree:
                    values[k] = float(coordinates[k * m + i])
                elif lost is not None and k < lost.shape[1]:
                    values[k] = float(lost[i, k])
        self._blend.start(t_ns, start, self.point)

    def resume(self) -> None:
        """Take a valid reference again: `rejoin` blends onto it from the held y_d, if any."""
        self.armed = False
        self.rejoining = self._rejoin_due = self._blend.start_ns is not None

    def rejoin(self, reference: np.ndarray, t_ns: int) -> np.ndarray:
        """
        Add to ``reference`` (y_d^(0..) at ``t_ns``, changed in place) the blend onto it.

        The first call after `resume` starts the blend with the held y_d less ``reference``.
        """
        blend = self._rejoin
        if self._rejoin_due:
            self._rejoin_due = False
            columns = reference.shape[1]
            held = self._blend
            blend.start(t_ns, [[held.value(i, k, t_ns)
                                - (float(reference[i, k]) if k < columns else 0.0)
                                for k in range(blend.order + 1)]
                               for i in range(self._n_outputs)], [0.0] * self._n_outputs)
        if t_ns - blend.start_ns >= blend.duration_ns:
            self.rejoining = False
        else:
            blend.write(reference, t_ns, add=True)
        return reference


class TickClock:
    """
    The ticks' dt, and the ticks counted, missed and late.

    A tick whose interval is about k periods (rounded) counts k - 1 missed ticks; one more than
    half a period late (interval > 1.5 periods) is a late tick
    (:func:`adaptive_rbf_control.metrics.missed_ticks`'s rule).
    """

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.ticks = 0
        self.missed = 0
        self.late = 0
        self.previous_ns: Optional[int] = None

    def tick(self, t_ns: int) -> float:
        """Count a tick at ``t_ns``; return its dt (s): the nominal period after a restart."""
        previous = self.previous_ns
        self.ticks += 1
        if previous is not None:
            interval = t_ns - previous
            periods = round(interval / self.period_ns)
            if periods > 1:
                self.missed += periods - 1
            if timebase.late(interval, self.period_ns):
                self.late += 1
        self.previous_ns = t_ns
        return timebase.tick_dt(t_ns, previous, self.period_ns)

    def restart(self) -> None:
        """Make the next tick's dt the nominal period (a new time base, an outage)."""
        self.previous_ns = None


class SafeEffort:
    """
    The effort sent instead of a computed one: zero (0 within the limits) or hold (the last).

    Parameters
    ----------
    low, high : numpy.ndarray
        The effort limits, one per input.
    hold : bool
        Hold the last effort computed (`record`), rather than zero.

    """

    def __init__(self, low: np.ndarray, high: np.ndarray, hold: bool) -> None:
        self.hold = hold
        self.zero = np.clip(np.zeros(len(low)), low, high)
        self.held = self.zero.copy()  # the last effort computed, apart from any output's bytes

    @property
    def effort(self) -> np.ndarray:
        """Return the safe effort now."""
        return self.held if self.hold else self.zero

    def record(self, effort: np.ndarray) -> None:
        """Take the effort just computed (the one hold sends)."""
        if self.hold:
            self.held[:] = effort

    def limit(self, low: np.ndarray, high: np.ndarray) -> None:
        """Apply new effort limits: zero clipped into them, the held effort too."""
        self.zero = np.clip(np.zeros(len(low)), low, high)
        np.clip(self.held, low, high, out=self.held)


class GainSwap:
    """
    Gains and a reset waiting for the next tick, installed there all together.

    Attributes
    ----------
    due : bool
        Something waits for the next tick.

    """

    def __init__(self) -> None:
        self.gains = None
        self.reset = False
        self.due = False

    def propose(self, gains) -> None:
        """Install ``gains`` (checked already) at the next tick, replacing any waiting."""
        self.gains = gains
        self.due = True

    def request_reset(self) -> None:
        """Restore the initial weights at the next tick."""
        self.reset = True
        self.due = True

    def apply(self, controller) -> bool:
        """Install what waits in ``controller``, gains first; return True if gains were."""
        installed = self.gains is not None
        if installed:
            controller.set_gains(self.gains)
            self.gains = None
        if self.reset:
            controller.reset()
            self.reset = False
        self.due = False
        return installed


class InputWatch:
    """The watchdogs of the loop's inputs (:data:`INPUTS`), one :class:`guards.Watchdog` each."""

    def __init__(self, timeout_ns: int) -> None:
        self.watchdogs = {topic: guards.Watchdog(timeout_ns) for topic in INPUTS}
        self.timeout_ns = timeout_ns

    def check(self, now_ns: int, count: bool = True) -> List[str]:
        """Return the inputs this call finds newly stale (``count``: as episodes)."""
        return [topic for topic, watchdog in self.watchdogs.items()
                if watchdog.check(now_ns, count)]

    def stale(self) -> List[str]:
        """Return the inputs stale now."""
        return [topic for topic, watchdog in self.watchdogs.items() if watchdog.tripped]


class ControllerLoop:
    """
    One controller of :mod:`adaptive_rbf_control.factory` closed on decoded messages.

    Parameters
    ----------
    values : dict
        The controller's parameters (:data:`adaptive_rbf_control.parameters.CONTROLLER`).
    sim_time : bool
        The node runs on ``/clock`` (``use_sim_time``).
    outputs : LoopOutputs
        The node: publishes the writers' bytes, logs, reports.
    table : sequence of ParameterSpec, optional
        The parameters the node declared, the ones it may change (default: the law's,
        :func:`adaptive_rbf_control.parameters.law_table`).
    now_ns : int, optional
        A monotonic clock's time now (default ``time.monotonic_ns()``).

    Raises
    ------
    ValueError
        A set of values the plant or the law refuses.

    Notes
    -----
    Times are integer nanoseconds: ``clock_ns`` the node's clock (ROS time: system time, or
    ``/clock``), ``now_ns`` a monotonic clock (the watchdogs, the refusal log, the rates).

    """

    def __init__(self, values: Mapping, sim_time: bool, outputs: LoopOutputs,
                 table: Optional[Sequence] = None,
                 now_ns: Optional[int] = None) -> None:
        self.values = dict(values)
        if table is None:
            table = parameters.law_table(values['law'])
        self.specs = {spec.name: spec for spec in table}
        self.plant = plant = make_plant(values['plant'])
        self.controller = factory.make_controller(values, plant)
        # A second controller built the same way: candidate gains are installed in it to run
        # every check of set_gains without touching the live one.
        self._spare = (factory.make_controller(values, plant)
                       if factory.REGISTRY[values['law']].tunable else None)
        self._controller_input = factory.controller_input(values, plant)
        self._outputs = outputs
        self.sim_time = sim_time
        self.trigger = values['trigger']
        self.period_ns = period_ns = timebase.period_ns(values['rate_hz'])
        self.clock = TickClock(period_ns)
        self.safe = SafeEffort(*effort_limits(values, plant.n_inputs),
                               hold=values['safe_effort'] == 'hold')
        self.swap = GainSwap()
        self.watch_inputs = InputWatch(round(values['state_timeout_s'] * timebase.NS_PER_S))
        shift = TaylorShift(plant.n_outputs)
        self.references = ReferenceHold(shift, by_instant=sim_time)
        self.joints = factory.robot_joints(values, plant)
        self._state_check = guards.JointStateCheck(self.joints)
        # Reference columns the law needs: y_d^(0..order) (the PID uses y_d and y_d').
        order = getattr(self.controller, 'order', 1)
        outputs = factory.robot_outputs(self.joints, plant)
        self._reference_check = guards.TrajectoryCheck(outputs, order + 1, MAX_REFERENCE_POINTS)
        # A planner's trajectory: positions at least; the derivatives are interpolated.
        self._trajectory_check = guards.TrajectoryCheck(outputs, 1, MAX_REFERENCE_POINTS)
        self._order = order
        self.trajectory: Optional[Trajectory] = None  # the planner's trajectory followed
        self._next_trajectory: Optional[Tuple[int, Sequence[int], Sequence[Fields]]] = None
        self._trajectory_out = np.empty((plant.n_outputs, order + 1))
        self._holds = not sim_time and values['reference_loss'] == 'hold'
        self.hold = SetPointHold(plant.n_outputs, plant.relative_degree, order,
                                 round(values['hold_blend_s'] * timebase.NS_PER_S), shift)
        tolerance_ns = round(values['stamp_tolerance_s'] * timebase.NS_PER_S)
        self._stamps = {'state': guards.StampCheck(tolerance_ns),
                        'reference': guards.StampCheck(
                            tolerance_ns + (period_ns if sim_time else 0))}
        self.rejected_messages = dict.fromkeys(INPUTS, 0)
        self.rejected_ticks = 0
        self.last_rejection = ''
        self._refusal_log = guards.Throttle(round(REFUSAL_LOG_PERIOD_S * timebase.NS_PER_S))

        names = tuple(self.controller.internal_names)
        self._n_internals = len(names)
        if values['effort_output'] == 'float64_multi_array':
            if self.trigger == 'state':
                raise ValueError('effort_output float64_multi_array has no stamp, so it cannot '
                                 'answer a state (trigger state, lockstep): use trigger timer, '
                                 'or effort_output joint_state')
            self.effort_out = cdr.Float64MultiArrayWriter(plant.n_inputs)
        else:
            self.effort_out = cdr.JointStateWriter(plant.input_names, effort=plant.n_inputs)
        self._effort = self.effort_out.effort
        loop_names = LOOP_INTERNALS + tuple(EFFORT_INTERNAL % name for name in plant.input_names)
        self.internal_names = names + loop_names
        self.internals_out = cdr.JointStateWriter(self.internal_names,
                                                  position=len(self.internal_names))
        self._internals = self.internals_out.position
        # Where the loop internals (dt, compute_time, ..., the effort) sit in the bytes.
        self._loop_offset = self.internals_out.offsets[0] + 8 * len(names)
        self._pack_loop = struct.Struct('<%dd' % len(loop_names)).pack_into

        self.state: Optional[cdr.JointStateSample] = None
        self.state_ns = -1
        self.computed_ns: Optional[int] = None  # trigger state: the stamp computed last
        self._first_tick_ns: Optional[int] = None
        self._timer_ns: Optional[int] = None  # the previous timer tick (monotonic)
        self.own_stalls = 0
        self._compute_sum = 0.0
        self._compute_max = 0.0
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        self._last_report = (now_ns, 0, 0, 0, 0)

    # ------------------------------------------------------------------ inputs, ticks
    def on_state(self, msg: cdr.JointStateSample, clock_ns: int, now_ns: int) -> None:
        """Take a ``state``; with ``trigger: state`` compute its tick, or re-send its effort."""
        stamp_ns = msg.sec * timebase.NS_PER_S + msg.nanosec
        stamps = self._stamps['state']
        problem, position, velocity = self._state_check.take(msg.name, msg.position,
                                                             msg.velocity)
        if problem is None:
            problem = stamps.problem(stamp_ns, clock_ns)
        if problem is not None:
            self.refuse('state', problem, now_ns)
            return
        stamps.accept(stamp_ns)
        self._fed('state', now_ns)
        if position is not msg.position:
            msg = msg._replace(name=self.joints, position=position, velocity=velocity)
        self.state = msg
        self.state_ns = stamp_ns
        if self.sim_time:
            if self.references.drop_before(stamp_ns):
                self._fed('reference', now_ns)
        elif self.references.covers(stamp_ns):
            self._fed('reference', now_ns)  # the samples sent ahead are valid until their end
        if self.trigger != 'state':
            return
        if stamp_ns == self.computed_ns:
            # The simulator is still waiting for this stamp's effort: send it again.
            self._outputs.publish_effort()
        elif (self.sim_time or self.references.point is not None or self.hold.armed
              or self._follows_trajectory):
            self._compute_on_state(now_ns)

    def on_reference(self, msg: cdr.TrajectorySample, clock_ns: int, now_ns: int) -> None:
        """Take a ``reference``; with ``trigger: state`` compute the tick it completes."""
        offsets = msg.times_from_start
        stamp_ns = msg.sec * timebase.NS_PER_S + msg.nanosec
        stamps = self._stamps['reference']
        check = self._reference_check
        joint_names, points = check.in_order(msg.joint_names, msg.points)
        if self._sparse(offsets):
            self._take_trajectory(stamp_ns, joint_names, points, offsets, clock_ns, now_ns)
            return
        problem = check.problem(joint_names, points, offsets)
        if problem is None:
            last_ns = stamp_ns + offsets[-1]
            problem = stamps.problem(last_ns, clock_ns)
        if problem is not None:
            self.refuse('reference', problem, now_ns)
            return
        stamps.accept(last_ns)
        self._fed('reference', now_ns)
        self.trajectory = self._next_trajectory = None  # a stream of samples takes over
        self.references.add(stamp_ns, offsets, points)
        if (self.trigger != 'state' or self.state is None
                or self.state_ns == self.computed_ns):
            return
        if self.sim_time or last_ns >= self.state_ns:
            self._compute_on_state(now_ns)

    def _sparse(self, offsets: Sequence[int]) -> bool:
        """
        Tell whether a reference is a planner's trajectory, not a stream of samples.

        Samples (the reference node's) are a period apart or closer, the first at the stamp;
        a trajectory has a point further than a period from the one before (or the stamp).
        """
        period_ns = self.period_ns
        if not offsets:
            return False  # refused as a reference without points
        if offsets[0] > period_ns:
            return True
        return any(later - earlier > period_ns for earlier, later in zip(offsets, offsets[1:]))

    def _take_trajectory(self, stamp_ns: int, joint_names: Sequence[str],
                         points: Sequence[Fields], offsets: Sequence[int], clock_ns: int,
                         now_ns: int) -> None:
        """
        Take a planner's trajectory: it replaces the one followed from its start time.

        A zero stamp means now (as joint_trajectory_controller reads it); a later one is
        waited for, following what was followed until then.
        """
        problem = self._trajectory_check.problem(joint_names, points, offsets)
        if problem is not None:
            self.refuse('reference', problem, now_ns)
            return
        self._fed('reference', now_ns)
        self._next_trajectory = (clock_ns if stamp_ns == 0 else stamp_ns, offsets, points)

    @property
    def _follows_trajectory(self) -> bool:
        """Tell whether a planner's trajectory is followed, or waits for its start."""
        return self.trajectory is not None or self._next_trajectory is not None

    def _following(self, t_ns: int) -> np.ndarray:
        """Return y_d^(0..order) at ``t_ns`` of the trajectory followed, or of the samples."""
        pending = self._next_trajectory
        if pending is not None:
            start_ns = pending[0]
            followed = self.trajectory is not None or self.references.point is not None
            if t_ns >= start_ns or not followed:
                # From the reference followed until now, else from where the plant is.
                if followed:
                    now = self._followed_now(t_ns)
                    before = tuple(now[:, k].copy() for k in range(min(3, now.shape[1])))
                else:
                    before = self._plant_fields()
                try:
                    self.trajectory = Trajectory(start_ns, pending[1], pending[2], before,
                                                 self._order)
                except ValueError as error:
                    self._log_refusal('reference trajectory refused: %s' % error, t_ns)
                self._next_trajectory = None
        return self._followed_now(t_ns)

    def _followed_now(self, t_ns: int) -> np.ndarray:
        if self.trajectory is not None:
            return self.trajectory.sample(t_ns, self._trajectory_out)
        return self.references.moved_to(t_ns)

    def _plant_fields(self) -> Tuple[np.ndarray, ...]:
        """Return the plant's outputs and their derivatives now: (y, y', y'' if measured)."""
        m = self.plant.n_outputs
        coordinates = self._plant_coordinates()
        degree = min(3, len(coordinates) // m)
        return tuple(np.array(coordinates[k * m:(k + 1) * m], dtype=float)
                     for k in range(degree))

    def _compute_on_state(self, now_ns: int) -> None:
        """Compute the latest state's tick (trigger state), if its reference is in."""
        started_ns, started_cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        t_ns = self.state_ns
        reference = self.references.held.get(t_ns) if self.sim_time else None
        if reference is None:
            if self.sim_time and not self._follows_trajectory:
                return
            reference = self._reference_at(t_ns)
        dt = self.clock.tick(t_ns)
        self._compute(timebase.seconds(t_ns), dt, reference, started_ns, started_cpu_ns,
                      now_ns)
        self.computed_ns = t_ns

    def on_timer(self, tick_ns: int, now_ns: int) -> None:
        """
        Tick on the timer: the latest state and reference, t counted from the first tick.

        ``tick_ns`` is the timer's clock (``/clock``, or monotonic in wall time).
        """
        started_ns, started_cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        if not self.sim_time:
            self._own_stall(now_ns)
        following = self._follows_trajectory
        if following:
            self._fed('reference', now_ns)  # a trajectory is valid to its end, and held after
        if self.watch(now_ns):
            return
        references = self.references
        if self.state is None or (references.point is None and not self.hold.armed
                                  and not following):
            return
        if self._first_tick_ns is None:
            self._first_tick_ns = tick_ns
        dt = self.clock.tick(tick_ns)
        reference = references.held.get(self.state_ns)
        if reference is None:
            reference = self._reference_at(self.state_ns)
        self._compute(timebase.seconds(tick_ns - self._first_tick_ns), dt, reference,
                      started_ns, started_cpu_ns, now_ns)

    def _own_stall(self, now_ns: int) -> None:
        """
        Wall time: count a timer tick more than half a period late as a stall of the loop's own.

        The inputs it may have left unread meanwhile are not missing: of the time since each
        was last fed within the interval, only one period counts towards its silence
        (:meth:`guards.Watchdog.excuse_stall`), as the simulator counts its own stalls.
        """
        previous_ns, self._timer_ns = self._timer_ns, now_ns
        if previous_ns is None or not timebase.late(now_ns - previous_ns, self.period_ns):
            return
        self.own_stalls += 1
        for watchdog in self.watch_inputs.watchdogs.values():
            watchdog.excuse_stall(previous_ns, now_ns, self.period_ns)

    def _reference_at(self, t_ns: int) -> np.ndarray:
        """Return y_d^(0..order) at the instant ``t_ns``: held, or the latest point moved."""
        hold = self.hold
        if hold.armed:
            return hold.reference(t_ns, self._plant_coordinates)
        reference = self._following(t_ns)
        if hold.rejoining:
            hold.rejoin(reference, t_ns)
        return reference

    def _plant_coordinates(self) -> np.ndarray:
        """Return the latest state's controller coordinates: y^(0..n-1) of every output."""
        state = self.state
        return self.plant.controller_state(self.plant.from_joint_state(state.position,
                                                                       state.velocity))

    def _compute(self, t: float, dt: float, reference: np.ndarray, started_ns: int,
                 started_cpu_ns: int, now_ns: int) -> None:
        """
        Run one step of the law and publish the effort and the internals.

        The state is the latest; ``reference`` is y_d^(0..order) at its instant. ``started_ns``
        (perf_counter) and ``started_cpu_ns`` (thread time) are when the tick's work began.
        """
        if self.swap.due and self.swap.apply(self.controller):
            self.safe.limit(*effort_limits(self.values, self.plant.n_inputs))
        state = self.state
        try:
            measured = self.plant.from_joint_state(state.position, state.velocity)
            result = self.controller.step(t, dt, self._controller_input(measured), reference)
            self._effort[:] = result.effort
            self._internals[:self._n_internals] = result.internals
            self.safe.record(result.effort)
        except ValueError as error:  # NonFiniteInput, or a message that does not fit
            self.rejected_ticks += 1
            self._effort[:] = self.safe.effort
            self._internals[:self._n_internals] = math.nan
            self._log_refusal('tick refused, safe effort sent: %s' % error, now_ns)
        self.effort_out.set_stamp(self.state_ns)
        publish_ns = time.perf_counter_ns()
        self._outputs.publish_effort()
        published_ns = time.perf_counter_ns()
        compute_cpu_s = (time.thread_time_ns() - started_cpu_ns) / timebase.NS_PER_S
        compute_s = (published_ns - started_ns) / timebase.NS_PER_S
        rejected = self.rejected_messages
        self._pack_loop(self.internals_out.buffer, self._loop_offset, dt, compute_s,
                        compute_cpu_s, (published_ns - publish_ns) / timebase.NS_PER_S,
                        self.clock.missed, self.clock.late,
                        rejected['state'] + rejected['reference'], *self._effort)
        self.internals_out.set_stamp(self.state_ns)
        self._outputs.publish_internals()
        self._compute_sum += compute_s
        if compute_s > self._compute_max:
            self._compute_max = compute_s

    # ------------------------------------------------------------------ faults
    def refuse(self, topic: str, problem: str, now_ns: int) -> None:
        """Count and log (at most once a second) a refused message; it is dropped."""
        self.rejected_messages[topic] += 1
        self.last_rejection = '%s: %s' % (topic, problem)
        self._log_refusal('%s refused: %s' % (topic, problem), now_ns)

    def _log_refusal(self, text: str, now_ns: int) -> None:
        if self._refusal_log.due(now_ns):
            refused = self.rejected_ticks + sum(self.rejected_messages.values())
            self._outputs.log('warning', '%s (%d refused so far)' % (text, refused))

    def _fed(self, topic: str, now_ns: int) -> None:
        """Feed the input's watchdog; say so when that ends an episode."""
        episode_ns = self.watch_inputs.watchdogs[topic].feed(now_ns)
        if episode_ns is None:
            return
        action = 'control resumes'
        if topic == 'reference' and self.hold.armed:
            self.hold.resume()
            action = 'following it again, blended from the held point over %g s' % (
                self.values['hold_blend_s'])
        self._outputs.log('info', 'valid %s again after %.3f s without: %s' % (
            topic, episode_ns / timebase.NS_PER_S, action))
        self._outputs.report()

    def watch(self, now_ns: int) -> bool:
        """
        Check the watchdogs; return whether the tick must not compute.

        It must not with an input stale, unless it is the reference and the loop holds it
        (`SetPointHold`); in wall time the safe effort is out then.
        """
        # In wall time a stale input before the first tick is a wait, not an episode.
        tripped = self.watch_inputs.check(now_ns, bool(self.clock.ticks) or self.sim_time)
        watchdogs = self.watch_inputs.watchdogs
        if watchdogs['state'].tripped:
            held = False
        elif watchdogs['reference'].tripped:
            held = self._holding()
        else:
            return False
        if not held and not self.sim_time and self.clock.ticks:
            self.publish_safe()
        for topic in tripped:  # after the safe effort is out: reporting takes longer
            self._trip(topic)
        return not held

    def _holding(self) -> bool:
        """Tell whether a stale reference is held: in wall time, once the loop has ticked."""
        return self._holds and self.clock.ticks > 0 and (
            self.hold.armed or self.references.point is not None)

    def _trip(self, topic: str) -> None:
        """Start a stale episode of ``topic``: forget what belonged to the old time base."""
        holds = topic == 'reference' and self._holding()
        if holds:
            references = self.references
            self.hold.arm(references.last_point[0], references.last_point, references.last_ns)
        if self.sim_time:
            action = 'waiting (simulated time: nothing is integrated without an effort)'
        elif not self.clock.ticks:
            action = 'waiting (no effort computed yet, so none to replace)'
        elif holds and self.watch_inputs.watchdogs['state'].tripped:
            action = 'holding its last point, y_d = %s, once a valid state comes,' % (
                self._held_point())
        elif holds:
            action = ('holding its last point, y_d = %s, reached from where the plant is over '
                      '%g s, adaptation running,' % (self._held_point(),
                                                     self.values['hold_blend_s']))
        else:
            action = 'publishing the safe effort (%s) and freezing adaptation' % (
                self.values['safe_effort'])
        self._outputs.log('warning', 'no valid %s for %g s: %s until one comes' % (
            topic, self.watch_inputs.timeout_ns / timebase.NS_PER_S, action))
        self._stamps[topic].restart()
        if topic == 'reference':
            self.references.clear()
            self.trajectory = self._next_trajectory = None
        else:
            self.hold.restart()
        if not holds:
            # The next tick's dt is the nominal period, not the outage's length. The step
            # computed is kept: one the simulator sends again after the stall is answered
            # with its effort.
            self.clock.restart()
        self._outputs.report()

    def _held_point(self) -> str:
        return '[%s]' % ', '.join('%g' % value for value in self.hold.point)

    def publish_safe(self) -> None:
        """Publish the safe effort, stamped with the last valid state's stamp."""
        self._effort[:] = self.safe.effort
        if self.state is not None:
            self.effort_out.set_stamp(self.state_ns)
        self._outputs.publish_effort()

    # ------------------------------------------------------------------ gains, reset
    def set_parameters(self, changes: Sequence[Tuple[str, object]]) -> Optional[str]:
        """
        Check parameter changes; accepted, their gains are installed at the next tick.

        ``changes`` are (name, value) pairs; names the loop does not own are ignored. Return
        None when accepted, else the reason (what is wrong and what is allowed), changing
        nothing.
        """
        mine = [(name, value) for name, value in changes if name in self.specs]
        if not mine:
            return None
        candidate = dict(self.values)
        try:
            for name, value in mine:
                candidate[name] = self.specs[name].check(value)
            parameters.check_relations(self.specs.values(), candidate)
            if self._spare is None:
                raise ValueError('law %s designs its gain once, at start, from %s; %s cannot '
                                 'change while it runs (restart the controller with new '
                                 'values)' % (self.values['law'], ', '.join(
                                     name for name, spec in self.specs.items()
                                     if spec.laws and spec.read_only),
                                     ', '.join(name for name, _ in mine)))
            gains = factory.controller_gains(candidate, self.plant)
            self._spare.set_gains(gains)
        except ValueError as error:
            return str(error)
        self.values = candidate
        self.swap.propose(gains)
        return None

    def request_reset(self) -> str:
        """Restore the initial weights at the next tick; return what the service answers."""
        self.swap.request_reset()
        return 'the initial weights are restored at the next tick'

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, now_ns: int, clock_ns: int, periodic: bool = True) -> Status:
        """
        Return the loop's status: the watchdogs, refusals, rates.

        A periodic report closes the window the rates and compute times are taken over; a
        report of an event (the watchdog tripping or clearing) leaves it open.
        """
        then_ns, ticks, missed, rejected, refused = self._last_report
        clock = self.clock
        elapsed = max((now_ns - then_ns) / timebase.NS_PER_S, 1e-9)
        new_ticks = clock.ticks - ticks
        refused_now = sum(self.rejected_messages.values())
        watchdogs = self.watch_inputs.watchdogs
        level, message = OK, 'running'
        stale = self.watch_inputs.stale()
        if stale:
            silence = max(watchdogs[topic].age_s(now_ns) for topic in stale)
            if self.sim_time:
                level, message = WARN, 'no valid %s for %.3f s: waiting' % (
                    ' or '.join(stale), silence)
            elif stale == ['reference'] and self.hold.armed:
                level, message = WARN, (
                    'no valid reference for %.3f s: holding its last point, y_d = %s, '
                    'adaptation running' % (silence, self._held_point()))
            else:
                level, message = ERROR, (
                    'no valid %s for %.3f s: safe effort (%s), adaptation frozen' % (
                        ' or '.join(stale), silence, self.values['safe_effort']))
        elif self.state is None or self.references.point is None:
            level, message = WARN, 'waiting for %s' % ' and '.join(
                name for name, missing in (('state', self.state is None),
                                           ('reference', self.references.point is None))
                if missing)
        elif self.rejected_ticks > rejected:
            level, message = ERROR, '%d ticks refused (non-finite or malformed input)' % (
                self.rejected_ticks - rejected)
        elif refused_now > refused:
            level, message = WARN, '%d messages refused (last: %s)' % (
                refused_now - refused, self.last_rejection)
        elif clock.missed > missed:
            level, message = WARN, '%d ticks missed' % (clock.missed - missed)
        age = math.inf
        if self.state is not None:
            age = (clock_ns - self.state_ns) / timebase.NS_PER_S
        entries = [
            ('law', self.values['law']), ('plant', self.plant.name),
            ('trigger', self.trigger), ('time', 'sim' if self.sim_time else 'wall'),
            ('rate_hz', '%.1f' % (new_ticks / elapsed)),
            ('nominal_rate_hz', '%g' % self.values['rate_hz']),
            ('ticks', str(clock.ticks)), ('missed_ticks', str(clock.missed)),
            ('late_ticks', str(clock.late)), ('own_stalls', str(self.own_stalls)),
            ('rejected_ticks', str(self.rejected_ticks)),
            ('rejected_states', str(self.rejected_messages['state'])),
            ('rejected_references', str(self.rejected_messages['reference'])),
            ('last_rejection', self.last_rejection),
            ('state_timeouts', str(watchdogs['state'].episodes)),
            ('reference_timeouts', str(watchdogs['reference'].episodes)),
            ('since_state_s', '%.6f' % watchdogs['state'].age_s(now_ns)),
            ('since_reference_s', '%.6f' % watchdogs['reference'].age_s(now_ns)),
            ('state_age_s', '%.6f' % age),
            ('compute_time_mean_s', '%.3e' % (self._compute_sum / new_ticks if new_ticks
                                              else 0.0)),
            ('compute_time_max_s', '%.3e' % self._compute_max),
        ]
        entries += [(name, str(self.values[name]))
                    for name, spec in self.specs.items() if not spec.read_only]
        if periodic:
            self._last_report = (now_ns, clock.ticks, clock.missed, self.rejected_ticks,
                                 refused_now)
            self._compute_sum = 0.0
            self._compute_max = 0.0
        return Status(level, message, tuple(entries))
