"""
The simulator's loop apart from ROS: what a simulator node decides (ROS-free).

The node decodes each ``effort`` (:mod:`adaptive_rbf_control.cdr`) and hands it to a
`SimulationLoop` with a monotonic clock's integer nanoseconds; the loop steps the plant in
lockstep (one period per effort) or in wall time, watches the effort, tells its own stalls (its
wall ticks late) from the controller's absence, and publishes, logs and reports through the
node's `SimulationOutputs`::

    loop = SimulationLoop(values, 'benchmark', outputs=node, clock_ns=node_clock_ns)
    loop.on_effort(cdr.joint_state(data), time.monotonic_ns())

The design is in docs/DESIGN.md, "Control loop" ("Simulator").
"""

import time
from typing import Callable, Mapping, Optional, Protocol

from adaptive_rbf_control import cdr, guards, timebase
from adaptive_rbf_control.guards import ERROR, OK, Status, WARN
import numpy as np
from plant_sims import make_plant, make_simulator
from plant_sims.base import PlantOutOfRange

#: Lockstep: longest wait for a subscriber of ``state`` before step 0 is published anyway.
START_WAIT_S = 5.0
#: Lockstep: the pending step is published again after this much wall time without effort.
REPUBLISH_S = 0.5
#: Wall time: most periods integrated in one go to catch up with the clock.
MAX_CATCH_UP = 5
#: Refused efforts are logged at most this often (a flood must not slow the loop).
REFUSAL_LOG_PERIOD_S = 1.0

__all__ = ['MAX_CATCH_UP', 'REPUBLISH_S', 'SimulationLoop', 'SimulationOutputs',
           'START_WAIT_S']


def _ns(seconds: float) -> int:
    return round(seconds * timebase.NS_PER_S)


class SimulationOutputs(Protocol):
    """What a `SimulationLoop` asks of its node: publish, log, report."""

    def publish_state(self) -> None:
        """Publish the state writer's current bytes on ``state``."""

    def publish_clock(self, t_ns: int) -> None:
        """Publish ``/clock`` at ``t_ns`` (lockstep)."""

    def log(self, severity: str, text: str) -> None:
        """Log ``text`` at ``severity``: ``'info'``, ``'warning'`` or ``'error'``."""

    def report(self) -> None:
        """Publish the diagnostics now (an event: the watchdog tripped or cleared)."""


class SimulationLoop:
    """
    One plant of :mod:`plant_sims` stepped for the loop, in lockstep or wall time.

    Parameters
    ----------
    values : dict
        The simulator's parameters (:data:`adaptive_rbf_control.parameters.SIMULATOR`).
    plant_name : str
        The plant (:func:`plant_sims.make_plant`).
    outputs : SimulationOutputs
        The node: publishes, logs, reports.
    clock_ns : callable
        The node's clock (ROS time) in integer nanoseconds: wall-time states are stamped on it.
    now_ns : int, optional
        A monotonic clock's time now (default ``time.monotonic_ns()``).

    Raises
    ------
    ValueError
        An initial state or disturbance the plant refuses.

    """

    def __init__(self, values: Mapping, plant_name: str, outputs: SimulationOutputs,
                 clock_ns: Callable[[], int],
                 now_ns: Optional[int] = None) -> None:
        self.values = dict(values)
        self.plant = plant = make_plant(plant_name)
        self.simulator = make_simulator(values, plant)
        self._outputs = outputs
        self._clock_ns = clock_ns
        self.period_ns = self.simulator.period_ns
        self.watchdog = guards.Watchdog(_ns(values['effort_timeout_s']))
        self._effort_check = guards.EffortCheck(plant.input_names)
        self.hold = values['safe_effort'] == 'hold'
        self.lockstep = values['lockstep']
        self._start_subscribers = values['start_subscribers']
        self._clock_steps = max(1, round(values['rate_hz'] / values['clock_rate_hz']))
        self.rejected_efforts = 0
        self.last_rejection = ''
        self._refusal_log = guards.Throttle(_ns(REFUSAL_LOG_PERIOD_S))
        self.safe_periods = 0
        self.command_interface = values['command_interface']
        if self.command_interface == 'float64_multi_array' and self.lockstep:
            raise ValueError('command_interface float64_multi_array has no stamp, so it cannot '
                             'answer a step (lockstep): use lockstep false, or command_interface '
                             'joint_state')
        published = tuple(values['published_joints']) or plant.joint_names
        missing = [joint for joint in plant.joint_names if joint not in published]
        if missing or len(set(published)) != len(published):
            raise ValueError('published_joints must name each joint of %s (%s) once, among '
                             'any others (got %s)' % (plant.name, ', '.join(plant.joint_names),
                                                      list(published)))
        if published == plant.joint_names:
            self._slots = self._input_slots = slice(None)
            self.state_out = cdr.JointStateWriter(published, position=len(published),
                                                  velocity=len(published),
                                                  effort=plant.n_inputs)
        else:
            # As joint_state_broadcaster: one effort per joint; input i on the plant's joint i.
            self._slots = [published.index(joint) for joint in plant.joint_names]
            self._input_slots = self._slots[:plant.n_inputs]
            self.state_out = cdr.JointStateWriter(published, *(len(published),) * 3)
        self._position, self._velocity, self._applied = self.state_out.views
        self.latest = np.zeros(plant.n_inputs)  # wall time: the effort applied next
        self._latest_ns = -1  # stamp of the state the latest effort was computed from
        self._published_ns = -2  # stamp of the latest state published after the start
        self._stamp_ns = 0  # stamp of the latest state published
        self._waiting = False
        self.late_efforts = 0
        self.own_stalls = 0  # wall ticks more than half a period late, from the first effort
        self.max_tick_interval_ns = 0
        self._tick_ns: Optional[int] = None  # the previous wall tick (monotonic)
        self.periods = 0
        self._have_effort = False
        self.failed = False
        self.started = False
        self._start_ns: Optional[int] = None
        self._created_ns = time.monotonic_ns() if now_ns is None else now_ns
        self._sent_ns = self._created_ns  # when a state was published last (monotonic)

    # ------------------------------------------------------------------ publishing
    def _publish_step(self, now_ns: int, clock: bool = False) -> None:
        """Publish the state of the current step and, when due or ``clock``, /clock: t_k."""
        t_ns = self.simulator.t_ns
        self._publish_state(t_ns, now_ns)
        if clock or not self.simulator.step_index % self._clock_steps:
            self._outputs.publish_clock(t_ns)

    def _publish_state(self, stamp_ns: int, now_ns: int) -> None:
        position, velocity = self.simulator.joint_state()
        self._position[self._slots] = position
        self._velocity[self._slots] = velocity
        # Stamps never go back (receivers refuse that): the instant of t_0 lies half a period
        # before the first tick that integrates, which can precede the last state at rest.
        stamp_ns = max(stamp_ns, self._stamp_ns)
        self._stamp_ns = stamp_ns
        self.state_out.set_stamp(stamp_ns)
        self._outputs.publish_state()
        self._sent_ns = now_ns

    # ------------------------------------------------------------------ efforts
    def refuse(self, problem: str, now_ns: int) -> None:
        """Count and log (at most once a second) a refused effort; it is dropped."""
        if self.failed:
            return
        self.rejected_efforts += 1
        self.last_rejection = problem
        if self._refusal_log.due(now_ns):
            self._outputs.log('error', 'effort refused: %s (%d so far)' % (
                problem, self.rejected_efforts))

    def _effort_of(self, names, effort, now_ns: int) -> Optional[np.ndarray]:
        """Return ``effort`` (of ``names``), or None (counted, and say why) if it does not fit."""
        problem = self._effort_check.problem(names, effort)
        if problem is not None:
            self.refuse(problem, now_ns)
            return None
        episode_ns = self.watchdog.feed(now_ns)
        if episode_ns is not None:
            self._outputs.log('info', 'effort again after %.3f s without: applying it' % (
                episode_ns / timebase.NS_PER_S))
            self._outputs.report()
        return np.array(effort)

    def _advance(self, effort: np.ndarray) -> bool:
        """Integrate one period; on leaving the valid region, stop the simulation."""
        try:
            self.simulator.advance(effort)
        except PlantOutOfRange as error:
            self.failed = True
            self._outputs.log('error', 'simulation stopped: %s' % error)
            return False
        return True

    def on_effort(self, msg: cdr.JointStateSample, now_ns: int) -> None:
        """Take an ``effort``: in lockstep, step with it if it answers the pending step."""
        if self.failed:
            return
        if self.lockstep:
            if msg.sec * timebase.NS_PER_S + msg.nanosec != self.simulator.t_ns:
                return  # an effort for an earlier step, sent again
            effort = self._effort_of(msg.name, msg.effort, now_ns)
            if effort is None or not self._advance(effort):
                return
            self._applied[self._input_slots] = effort
            self._publish_step(now_ns)
            return
        effort = self._effort_of(msg.name, msg.effort, now_ns)
        if effort is None:
            return
        self._take(effort, msg.sec * timebase.NS_PER_S + msg.nanosec, now_ns)

    def on_command(self, values, now_ns: int) -> None:
        """
        Wall time: take a ``float64_multi_array`` command, one effort per input in order.

        It has no stamp: it is taken as the answer to the latest state published (a
        ros2_control hardware loop applies the latest command it has, so does this).
        """
        if self.failed:
            return
        effort = self._effort_of(self.plant.input_names, values, now_ns)
        if effort is not None:
            self._take(effort, self._published_ns, now_ns)

    def _take(self, effort: np.ndarray, stamp_ns: int, now_ns: int) -> None:
        """Wall time: the effort computed from the state stamped ``stamp_ns`` is the latest."""
        self.latest[:] = effort
        self._latest_ns = stamp_ns
        self._have_effort = True
        if self._waiting and self._latest_ns == self._published_ns:
            self._waiting = False
            self._step_wall(now_ns)

    # ------------------------------------------------------------------ lockstep
    def watch(self, now_ns: int, subscribers: int) -> None:
        """
        Lockstep: publish step 0 once someone listens; re-send a step nobody answered.

        ``subscribers`` is how many subscriptions ``state`` has.
        """
        if self.failed:
            return
        if not self.started:
            if (subscribers >= self._start_subscribers
                    or now_ns - self._created_ns > _ns(START_WAIT_S)):
                self.started = True
                self.watchdog.feed(now_ns)  # armed: step 0 awaits its effort
                self._publish_step(now_ns, clock=True)
            return
        if self.watchdog.check(now_ns):
            self._outputs.log('warning', 'no effort for step %d (t = %.6f s) for %g s: '
                              'lockstep waits for it' % (
                                  self.simulator.step_index, self.simulator.t,
                                  self.watchdog.timeout_ns / timebase.NS_PER_S))
            self._outputs.report()
        if now_ns - self._sent_ns > _ns(REPUBLISH_S):
            self._publish_step(now_ns, clock=True)

    # ------------------------------------------------------------------ wall time
    def _own_stall(self, now_ns: int) -> bool:
        """
        Measure the interval since the previous wall tick; return whether it is an own stall.

        A tick more than half a period late (interval > 1.5 periods) is a stall of the
        simulator's own: it is counted, and of the time since the last effort within the
        interval only one period counts towards the controller's silence.
        """
        previous_ns, self._tick_ns = self._tick_ns, now_ns
        if previous_ns is None:
            return False
        interval_ns = now_ns - previous_ns
        self.max_tick_interval_ns = max(self.max_tick_interval_ns, interval_ns)
        if not timebase.late(interval_ns, self.period_ns):
            return False
        self.own_stalls += 1
        self.watchdog.excuse_stall(previous_ns, now_ns, self.period_ns)
        return True

    def on_wall_tick(self, now_ns: int) -> None:
        """Wall time: integrate the period due (waiting for its effort until the next tick)."""
        if self.failed or not self._have_effort:
            self._tick_ns = now_ns
            self._publish_state(self._clock_ns(), now_ns)  # at rest, t = 0
            return
        stalled = self._own_stall(now_ns)
        tripped = self.watchdog.check(now_ns)
        if tripped and not self.hold:
            self.latest[:] = 0.0
        if self._start_ns is None:
            # t = 0 half a period before this tick: a later tick's jitter (under half a
            # period) then never changes which period is due.
            self._start_ns = now_ns - self.period_ns // 2
        elif self.watchdog.tripped:
            self._waiting = False  # no effort is on its way: integrate the safe one at once
        elif self._waiting and not stalled:
            self._waiting = False  # the deadline: go on with the latest effort
            self.late_efforts += 1
        elif self._latest_ns != self._published_ns:
            self._waiting = True  # on its way, or unread after an own stall: until the next tick
            return
        self._step_wall(now_ns)
        if tripped:  # reported after the step: logging takes longer than a period
            self._outputs.log('warning', 'no effort for %g s: integrating %s effort %s until '
                              'one comes' % (self.watchdog.timeout_ns / timebase.NS_PER_S,
                                             'the last' if self.hold else 'zero',
                                             self.latest.tolist()))
            self._outputs.report()

    def _step_wall(self, now_ns: int) -> None:
        """Integrate the periods due by the wall clock and publish the state."""
        stamp_ns = self._clock_ns()
        due = (now_ns - self._start_ns) // self.period_ns
        behind = due - self.simulator.step_index
        if behind > MAX_CATCH_UP:
            self._start_ns += (behind - MAX_CATCH_UP) * self.period_ns
            behind = MAX_CATCH_UP
        for _ in range(behind):
            if not self._advance(self.latest):
                return
        self.periods += max(behind, 0)
        if self.watchdog.tripped:
            self.safe_periods += max(behind, 0)
        self._applied[self._input_slots] = self.latest
        # Stamp the instant the state is of (t_k), not the moment it is sent.
        stamp_ns -= now_ns - (self._start_ns + self.simulator.t_ns)
        self._publish_state(stamp_ns, now_ns)
        self._published_ns = self._stamp_ns

    # ------------------------------------------------------------------ reports
    def diagnostics(self, now_ns: int) -> Status:
        """Return the simulation's status: the effort watchdog, refusals, own stalls."""
        level, message = OK, 'running'
        silence = self.watchdog.age_s(now_ns)
        if self.failed:
            level, message = ERROR, 'stopped: the plant left its valid region'
        elif self.watchdog.tripped and self.lockstep:
            level, message = WARN, 'no effort for %.3f s: waiting at step %d' % (
                silence, self.simulator.step_index)
        elif self.watchdog.tripped:
            level, message = ERROR, 'no effort for %.3f s: integrating the safe effort (%s)' % (
                silence, self.values['safe_effort'])
        elif not (self.started or self._have_effort):
            level, message = WARN, 'waiting for the controller'
        entries = (
            ('mode', 'lockstep' if self.lockstep else 'wall'),
            ('t', '%.6f' % self.simulator.t), ('steps', str(self.simulator.step_index)),
            ('effort_timeouts', str(self.watchdog.episodes)),
            ('safe_periods', str(self.safe_periods)),
            ('rejected_efforts', str(self.rejected_efforts)),
            ('last_rejection', self.last_rejection),
            ('late_efforts', str(self.late_efforts)),
            ('own_stalls', str(self.own_stalls)),
            ('max_tick_interval_s', '%.6f' % (self.max_tick_interval_ns / timebase.NS_PER_S)),
            ('since_effort_s', '%.6f' % silence),
            ('safe_effort', self.values['safe_effort']),
        )
        return Status(level, message, entries)

    def summary(self) -> Optional[str]:
        """Return the wall-time periods with their own state's effort and the stalls (or None)."""
        if self.lockstep or not self.periods:
            return None
        return '%d of %d periods integrated with the effort of their own state; %d ' \
            'late_efforts (the controller late), %d effort_timeouts (the controller absent), ' \
            '%d own_stalls (the simulator late; longest tick interval %.1f ms)' % (
                self.periods - self.late_efforts, self.periods, self.late_efforts,
                self.watchdog.episodes, self.own_stalls, self.max_tick_interval_ns / 1e6)
