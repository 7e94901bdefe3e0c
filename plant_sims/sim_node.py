"""
The simulator nodes ``siso_sim``, ``mems_sim`` and ``two_link_sim``: one plant each.

Run one on a scenario file, or with no arguments (the plant's default start)::

    ros2 run adaptive_rbf_control siso_sim --ros-args --params-file config/<scenario>.yaml

Topics (relative names): publishes ``state`` (sensor_msgs/JointState: name = the plant's
joints, position and velocity from ``plant.to_joint_state``, effort = the effort being applied,
stamped with the simulation time of the sample), in lockstep ``/clock`` (rosgraph_msgs/Clock,
every few steps: ``clock_rate_hz``), and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray)
at 1 Hz and at once when the effort watchdog trips or clears; subscribes ``effort``
(sensor_msgs/JointState, effort = u).

Notes
-----
Lockstep (``lockstep: true``). The simulator owns simulated time: at step k it publishes the
state stamped t_k = k * period (integer nanoseconds), then waits for the effort stamped t_k;
on it, it integrates one period with that effort held (:class:`plant_sims.integrator.Simulator`,
RK4 substeps, disturbances) and moves on. Nothing is assumed about how long anyone takes: the
run is deterministic and as fast as the loop goes. Every round(rate_hz / clock_rate_hz) steps
(from step 0) it also publishes ``/clock`` t_k, after the state, because the step waits for the
controller's answer to the state only: ``/clock`` moves the other nodes' clocks, and the
reference node answers it with the samples of the steps up to its look-ahead (see
:mod:`adaptive_rbf_control.nodes.reference`), which are not needed before then. Simulators
commonly publish their clock less often than they step; here it spares the other processes a
message per step (measured on Example 1 with Theorem 2, 2 cores: 1.8e3 steps/s with /clock
every step, 2.2e3 every 10 steps; see :data:`adaptive_rbf_control.parameters.CLOCK_RATE_HZ`).
In between, the other nodes' clocks stand at the last ``/clock``: the states run up to a
/clock period (and, before their ``/clock`` comes, one more) ahead of the controller's clock,
which its ``stamp_tolerance_s`` must allow, and a node that times itself on ``/clock`` (a
timer of ROS time) sees time advance in /clock steps.
Step 0 is published once the state has ``start_subscribers`` subscribers (or after
:data:`START_WAIT_S`), and the pending step is published again, with its ``/clock``, every
:data:`REPUBLISH_S` of wall time until its effort arrives, so a controller or reference that
joins late starts the loop.

Wall time (``lockstep: false``). A wall-clock timer at ``rate_hz`` integrates each period with
the effort held (zero-order hold) and publishes the state stamped with the node's clock at the
instant the state is of (t_k, not the moment it is sent). Simulated time starts at the first
tick after the first effort (the plant rests at its initial state until control starts) and
then follows the wall clock; periods the timer missed are integrated at the next tick, up to
:data:`MAX_CATCH_UP` of them: a longer stall (an overloaded machine) makes the plant fall
behind real time rather than run open loop through it.

The period [t_k, t_k+1] is integrated with the effort computed from the state of t_k, as in a
sampled-data loop whose computation fits in a period: at the tick of t_k+1 the simulator
waits for that effort if it is not there yet, and integrates as soon as it comes; if it has
not come by the next tick, the period is integrated with the latest effort there is (a period
of delay, counted in ``late_efforts``, logged when the node stops). Without the wait a round
trip through DDS of most of a period (Python nodes on a loaded machine) would delay the effort
by a whole period about every other tick, which alone triples Example 1's RMS error.

A plant that leaves its valid region (:class:`plant_sims.base.PlantOutOfRange`) stops the
simulation with one error message; the node stays up until it is stopped.

Faults. An effort whose names are not the plant's inputs, with the wrong number of values or
a NaN or Inf (:class:`adaptive_rbf_control.guards.EffortCheck`) is dropped, counted
(``rejected_efforts``) and logged at most once a second. Once control has started, a watchdog
measures the wall time since the last valid effort. In wall time, after ``effort_timeout_s``
without one, every period is integrated with the safe effort (``safe_effort``: zero, or hold
the last one), at once rather than after waiting for an effort, until an effort comes: the
plant never runs on a stale command for ever. Each episode is logged once and counted
(``effort_timeouts``, ``safe_periods``) and ``/diagnostics`` reports it (ERROR). In lockstep
the simulator waits for the effort of each step by design, so nothing is integrated without
one and the timeout only reports the stall (WARN).

"""

import math
import sys
import time
from typing import List, Optional

from adaptive_rbf_control import cdr, guards, parameters, ros_common, timebase
from adaptive_rbf_control.config import ConfigError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import plant_sims as factory  # make_plant, make_simulator
from plant_sims.base import PlantOutOfRange
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

#: Simulator executables and their plants.
SIMULATORS = {'siso_sim': 'benchmark', 'mems_sim': 'mems', 'two_link_sim': 'two_link'}
#: Lockstep: longest wait for a subscriber of ``state`` before step 0 is published anyway.
START_WAIT_S = 5.0
#: Lockstep: the pending step is published again after this much wall time without effort.
REPUBLISH_S = 0.5
#: Wall time: most periods integrated in one go to catch up with the clock.
MAX_CATCH_UP = 5
DIAGNOSTICS_PERIOD_S = 1.0
#: Refused efforts are logged at most this often (rclpy's logger costs about 0.5 ms a call).
REFUSAL_LOG_PERIOD_S = 1.0
_WATCH_PERIOD_S = 0.05


class SimulatorNode(Node):
    """
    Simulate one plant of :mod:`plant_sims` for the loop, in lockstep or wall time.

    Parameters
    ----------
    node_name : str
        ``siso_sim``, ``mems_sim`` or ``two_link_sim`` (its section of a scenario file).
    plant_name : str
        The plant (:func:`plant_sims.make_plant`).
    argv : list of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Raises
    ------
    ConfigError
        A parameter of the wrong type, out of range, or an initial state or disturbance the
        plant refuses, as ``<file>: <key>: <reason>``.

    """

    def __init__(self, node_name: str, plant_name: str,
                 argv: Optional[List[str]] = None) -> None:
        super().__init__(node_name)
        values, sources = ros_common.declare_table(self, parameters.SIMULATOR, argv)
        try:
            plant = factory.make_plant(plant_name)
            self._simulator = factory.make_simulator(values, plant)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        period_ns = self._simulator.period_ns
        timeout_ns = round(values['effort_timeout_s'] * timebase.NS_PER_S)
        if timeout_ns < 2 * period_ns:
            raise ConfigError('%s: effort_timeout_s: must be at least 2 periods of rate_hz = '
                              '%g Hz, %g s (got %g)' % (
                                  sources.where('effort_timeout_s'), values['rate_hz'],
                                  2 * period_ns / timebase.NS_PER_S, values['effort_timeout_s']))
        self._watchdog = guards.Watchdog(timeout_ns)
        self._effort_check = guards.EffortCheck(plant.input_names)
        self._hold = values['safe_effort'] == 'hold'
        self._values = values
        self._rejected_efforts = 0
        self._last_rejection = ''
        self._refusal_logged = -math.inf
        self._safe_periods = 0
        self._plant = plant
        self._lockstep = values['lockstep']
        self._start_subscribers = values['start_subscribers']
        self._period_ns = self._simulator.period_ns
        self._clock_steps = max(1, round(values['rate_hz'] / values['clock_rate_hz']))
        n_joints = len(plant.joint_names)
        # Kept as bytes: each step writes the stamp and the values into them.
        self._state_out = cdr.JointStateWriter(
            plant.joint_names, position=n_joints, velocity=n_joints, effort=plant.n_inputs)
        self._position, self._velocity, self._applied = self._state_out.views
        self._clock_out = cdr.ClockWriter()
        self._latest = np.zeros(plant.n_inputs)
        self._latest_ns = -1  # stamp of the state the latest effort was computed from
        self._published_ns = -2  # stamp of the latest state published after the start
        self._stamp_ns = 0  # stamp of the latest state published
        self._waiting = False
        self._late_efforts = 0
        self._periods = 0
        self._have_effort = False
        self._failed = False
        self._started = False
        self._start_ns: Optional[int] = None
        self._created = time.monotonic()
        self._published = self._created

        self._state_pub = self.create_publisher(JointState, 'state', ros_common.PUBLISHER_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Raw: read from the bytes (cdr), an effort costs the loop's critical path about 13 us
        # less than as a message object.
        self.create_subscription(JointState, 'effort', self._on_effort, ros_common.LATEST_QOS,
                                 raw=True)
        steady = ros_common.steady_clock()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        if self._lockstep:
            self._clock_pub = self.create_publisher(Clock, '/clock', ros_common.CLOCK_QOS)
            self.create_timer(_WATCH_PERIOD_S, self._watch, clock=steady)
        else:
            self.create_timer(self._period_ns / timebase.NS_PER_S, self._on_wall_tick,
                              clock=steady)
        # The first log call of a process takes about 50 ms (rclpy's caller lookup fills
        # inspect's caches): made here, not when the watchdog trips.
        self.get_logger().info('%s, %s at %g Hz; effort watchdog %g s, safe effort %s' % (
            plant.name, 'lockstep' if self._lockstep else 'wall time', values['rate_hz'],
            values['effort_timeout_s'], values['safe_effort']))

    def _publish_step(self, clock: bool = False) -> None:
        """Publish the state of the current step and, when due or ``clock``, /clock: t_k."""
        t_ns = self._simulator.t_ns
        self._publish_state(t_ns)
        if clock or not self._simulator.step_index % self._clock_steps:
            self._clock_out.set_stamp(t_ns)
            self._clock_pub.publish(self._clock_out.data())

    def _publish_state(self, stamp_ns: int) -> None:
        position, velocity = self._simulator.joint_state()
        self._position[:] = position
        self._velocity[:] = velocity
        # Stamps never go back (receivers refuse that): the instant of t_0 lies half a period
        # before the first tick that integrates, which can precede the last state at rest.
        stamp_ns = max(stamp_ns, self._stamp_ns)
        self._stamp_ns = stamp_ns
        self._state_out.set_stamp(stamp_ns)
        self._state_pub.publish(self._state_out.data())
        self._published = time.monotonic()

    def _effort_of(self, msg: cdr.JointStateSample) -> Optional[np.ndarray]:
        """Return the message's effort, or None (counted, and say why) if it does not fit."""
        problem = self._effort_check.problem(msg.name, msg.effort)
        if problem is not None:
            self._refuse(problem)
            return None
        episode_ns = self._watchdog.feed(time.monotonic_ns())
        if episode_ns is not None:
            self.get_logger().info('effort again after %.3f s without: applying it' % (
                episode_ns / timebase.NS_PER_S))
            self._publish_diagnostics()
        return np.array(msg.effort)

    def _refuse(self, problem: str) -> None:
        """Count and log (at most once a second) a refused effort."""
        self._rejected_efforts += 1
        self._last_rejection = problem
        now = time.monotonic()
        if now - self._refusal_logged >= REFUSAL_LOG_PERIOD_S:
            self._refusal_logged = now
            self.get_logger().error('effort refused: %s (%d so far)' % (
                problem, self._rejected_efforts))

    def _advance(self, effort: np.ndarray) -> bool:
        """Integrate one period; on leaving the valid region, stop the simulation."""
        try:
            self._simulator.advance(effort)
        except PlantOutOfRange as error:
            self._failed = True
            self.get_logger().error('simulation stopped: %s' % error)
            return False
        return True

    def _on_effort(self, data: bytes) -> None:
        if self._failed:
            return
        try:
            msg = cdr.joint_state(data)
        except cdr.CdrError as error:
            self._refuse(str(error))
            return
        if self._lockstep:
            if msg.sec * timebase.NS_PER_S + msg.nanosec != self._simulator.t_ns:
                return  # an effort for an earlier step, sent again
            effort = self._effort_of(msg)
            if effort is None or not self._advance(effort):
                return
            self._applied[:] = effort
            self._publish_step()
            return
        effort = self._effort_of(msg)
        if effort is None:
            return
        self._latest[:] = effort
        self._latest_ns = msg.sec * timebase.NS_PER_S + msg.nanosec
        self._have_effort = True
        if self._waiting and self._latest_ns == self._published_ns:
            self._waiting = False
            self._step_wall()

    def _watch(self) -> None:
        """Lockstep: publish step 0 once someone listens; re-send a step nobody answered."""
        if self._failed:
            return
        now = time.monotonic()
        if not self._started:
            if (self._state_pub.get_subscription_count() >= self._start_subscribers
                    or now - self._created > START_WAIT_S):
                self._started = True
                self._watchdog.feed(time.monotonic_ns())  # armed: step 0 awaits its effort
                self._publish_step(clock=True)
            return
        if self._watchdog.check(time.monotonic_ns()):
            self.get_logger().warning(
                'no effort for step %d (t = %.6f s) for %g s: lockstep waits for it' % (
                    self._simulator.step_index, self._simulator.t,
                    self._watchdog.timeout_ns / timebase.NS_PER_S))
            self._publish_diagnostics()
        if now - self._published > REPUBLISH_S:
            self._publish_step(clock=True)

    def _on_wall_tick(self) -> None:
        if self._failed or not self._have_effort:
            self._publish_state(self.get_clock().now().nanoseconds)  # at rest, t = 0
            return
        tripped = self._watchdog.check(time.monotonic_ns())
        if tripped and not self._hold:
            self._latest[:] = 0.0
        if self._start_ns is None:
            # t = 0 half a period before this tick: a later tick's jitter (under half a
            # period) then never changes which period is due.
            self._start_ns = time.monotonic_ns() - self._period_ns // 2
        elif self._watchdog.tripped:
            self._waiting = False  # no effort is on its way: integrate the safe one at once
        elif self._waiting:
            self._waiting = False  # the deadline: go on with the latest effort
            self._late_efforts += 1
        elif self._latest_ns != self._published_ns:
            self._waiting = True  # the effort of the latest state is still on its way
            return
        self._step_wall()
        if tripped:  # reported after the step: logging takes longer than a period
            self._report_trip()

    def _step_wall(self) -> None:
        """Integrate the periods due by the wall clock and publish the state."""
        now_ns = time.monotonic_ns()
        stamp_ns = self.get_clock().now().nanoseconds
        due = (now_ns - self._start_ns) // self._period_ns
        behind = due - self._simulator.step_index
        if behind > MAX_CATCH_UP:
            self._start_ns += (behind - MAX_CATCH_UP) * self._period_ns
            behind = MAX_CATCH_UP
        for _ in range(behind):
            if not self._advance(self._latest):
                return
        self._periods += max(behind, 0)
        if self._watchdog.tripped:
            self._safe_periods += max(behind, 0)
        self._applied[:] = self._latest
        # Stamp the instant the state is of (t_k), not the moment it is sent.
        stamp_ns -= now_ns - (self._start_ns + self._simulator.t_ns)
        self._publish_state(stamp_ns)
        self._published_ns = self._stamp_ns

    def _report_trip(self) -> None:
        """Say that an episode without effort began: the safe effort is integrated from now."""
        self.get_logger().warning(
            'no effort for %g s: integrating %s effort %s until one comes' % (
                self._watchdog.timeout_ns / timebase.NS_PER_S,
                'the last' if self._hold else 'zero', list(self._latest)))
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        """Publish the simulation's status: the effort watchdog, refusals (1 Hz and on events)."""
        status = DiagnosticStatus(name='%s: simulation' % self.get_name(),
                                  hardware_id=self._plant.name)
        status.level = DiagnosticStatus.OK
        status.message = 'running'
        now_ns = time.monotonic_ns()
        silence = self._watchdog.age_s(now_ns)
        if self._failed:
            status.level = DiagnosticStatus.ERROR
            status.message = 'stopped: the plant left its valid region'
        elif self._watchdog.tripped and self._lockstep:
            status.level = DiagnosticStatus.WARN
            status.message = 'no effort for %.3f s: waiting at step %d' % (
                silence, self._simulator.step_index)
        elif self._watchdog.tripped:
            status.level = DiagnosticStatus.ERROR
            status.message = 'no effort for %.3f s: integrating the safe effort (%s)' % (
                silence, self._values['safe_effort'])
        elif not (self._started or self._have_effort):
            status.level = DiagnosticStatus.WARN
            status.message = 'waiting for the controller'
        entries = [
            ('mode', 'lockstep' if self._lockstep else 'wall'),
            ('t', '%.6f' % self._simulator.t), ('steps', str(self._simulator.step_index)),
            ('effort_timeouts', str(self._watchdog.episodes)),
            ('safe_periods', str(self._safe_periods)),
            ('rejected_efforts', str(self._rejected_efforts)),
            ('last_rejection', self._last_rejection),
            ('late_efforts', str(self._late_efforts)),
            ('since_effort_s', '%.6f' % silence),
            ('safe_effort', self._values['safe_effort']),
        ]
        status.values = [KeyValue(key=key, value=value) for key, value in entries]
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(message)

    def finish(self) -> None:
        """Say how many wall-time periods missed the effort of their own state."""
        if not self._lockstep and self._periods:
            self.get_logger().info('%d of %d periods integrated with the effort of their own '
                                   'state; %d late_efforts' % (
                                       self._periods - self._late_efforts, self._periods,
                                       self._late_efforts))


def _main(node_name: str, args: Optional[List[str]]) -> int:
    plant = SIMULATORS[node_name]
    return ros_common.run(lambda: SimulatorNode(node_name, plant, args), node_name, args)


def siso_main(args: Optional[List[str]] = None) -> int:
    """Run ``siso_sim`` (Example 1's benchmark plant (43)); return the exit status."""
    return _main('siso_sim', args)


def mems_main(args: Optional[List[str]] = None) -> int:
    """Run ``mems_sim`` (Example 2's MEMS actuator (44)-(45)); return the exit status."""
    return _main('mems_sim', args)


def two_link_main(args: Optional[List[str]] = None) -> int:
    """Run ``two_link_sim`` (Example 3's two-link arm (49)-(50)); return the exit status."""
    return _main('two_link_sim', args)


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator named by the first argument: ``python -m plant_sims.sim_node NAME``."""
    argv = sys.argv if args is None else args
    name = argv[1] if len(argv) > 1 else ''
    if name not in SIMULATORS:
        print('usage: python -m plant_sims.sim_node {%s} [--ros-args ...]'
              % ','.join(SIMULATORS), file=sys.stderr)
        return 2
    return _main(name, args)


if __name__ == '__main__':
    sys.exit(main())
