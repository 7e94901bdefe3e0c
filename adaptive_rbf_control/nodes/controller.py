"""
The ``controller`` node: one law of Kar and Behera (2009), or a baseline, as a ROS 2 loop.

Run it on a scenario file, or with no arguments for Example 1 with Theorem 2::

    ros2 run adaptive_rbf_control controller --ros-args --params-file config/<scenario>.yaml

Topics (relative names, so a namespace or a remap moves the whole loop):

- subscribes ``state`` (sensor_msgs/JointState, the plant's joints) and ``reference``
  (trajectory_msgs/JointTrajectory: points of y_d and its derivatives, each at header.stamp +
  its time_from_start);
- publishes ``effort`` (sensor_msgs/JointState: name = the plant's inputs, effort = u, stamped
  with the stamp of the state it was computed from), ``controller/internals``
  (sensor_msgs/JointState: name = the law's internals (e, r, u1, u2, f_hat, g_hat, weight
  norms, ...) then ``dt``, ``compute_time``, ``compute_cpu_time``, ``publish_time``,
  ``missed_ticks``, ``late_ticks``, ``rejected_messages`` and ``effort_<input>`` for each of
  the plant's inputs (the effort published); position = their values) every tick, and
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz and at once when the watchdog
  trips or clears;
- service ``~/reset_adaptation`` (std_srvs/Trigger): the initial weights, at the next tick.

Every gain is a parameter named after the paper's symbol (``kv``, ``lambda``, ``F``, ``G``,
``g_l``, ...; see :mod:`adaptive_rbf_control.parameters`), and can be changed while the loop
runs (``ros2 param set /controller kv 30.0``). Structural parameters are read-only.

Notes
-----
Trigger. ``trigger: state`` computes once per state stamp. With ``use_sim_time`` it computes
with the reference stamped exactly as the state, once both are in (whichever arrives second
triggers): with a lockstep simulator, that is one tick per simulated period, exactly, and the
loop gives the offline runner's numbers (the same calls on the same doubles: the state through
``plant.from_joint_state``, the reference as published, dt from :func:`timebase.tick_dt` of the
state stamps, t = stamp in seconds). The reference node publishes the samples of the next
steps ahead, several in a message, on the simulator's ``/clock``
(:mod:`adaptive_rbf_control.nodes.reference`), so a step's sample is usually in before its
state and a step waits for two DDS hops in series (state, effort), not three (/clock,
reference, then effort). The controller therefore holds every point by its instant (stamp +
time_from_start; as the arrays the law takes, made on arrival, off the critical path too),
drops those before the latest state, and holds at most :data:`MAX_REFERENCE_POINTS`. Its
reference subscription keeps :data:`REFERENCE_DEPTH` messages: two come back to back after a
``/clock`` the reference did not foresee, and a keep-last-1 reader would drop the one the
pending state needs. In wall time it computes at once, with the latest reference (its first
point). A repeated state stamp (the simulator waiting for an effort) re-sends the effort
computed for it.

``trigger: timer`` computes on a fixed-rate timer of the node's clock (a monotonic clock in
wall time, or ``/clock``) from the latest state and reference (with ``use_sim_time``, the
reference held for the state's stamp if there is one), dt measured between ticks.

When the reference's stamp differs from the state's (wall time), the reference is moved to
the state's instant with its own derivatives (a Taylor step), so e is the error at one instant.

Ticks. A tick whose measured interval is about k periods (rounded) counts k - 1 missed ticks;
one that comes more than half a period late (interval > 1.5 periods) is a late tick (the same
rule as :func:`adaptive_rbf_control.metrics.missed_ticks`).

Gains. A parameter change is checked in the on-set callback by building the gains of the
candidate values (:func:`factory.controller_gains`) and installing them in a spare controller
built like the live one, which runs every check of ``set_gains``; a rejection answers with the
reason (what is wrong and what is allowed) and changes nothing. Accepted gains are swapped into
the live controller at the start of the next tick, all together. The LQR's gain is designed
once, at start, so its parameters are all fixed while it runs.

Faults. A ``state`` or ``reference`` message is checked before any of it is used
(:mod:`adaptive_rbf_control.guards`): the plant's joint (output) names in order, one value per
joint (output and derivative the law needs) in every point of a reference, no NaN or Inf,
a stamp (a reference's last point's instant) no further than ``stamp_tolerance_s`` ahead of the
node's clock and not behind the last accepted one; with ``use_sim_time`` a reference may be
one period further ahead. (With a lockstep simulator the node's clock stands at the last
``/clock``, which comes every few steps: the states and the reference's points run ahead of
it by the simulator's /clock period and the reference's look-ahead, well within the default
tolerance.) Points of a reference at instants held or already passed are the reference node
sending steps again (the simulator re-sent a pending step, for a node that joined late): they
are skipped, not counted. A refused message is counted (``rejected_states``,
``rejected_references`` in the diagnostics, ``rejected_messages`` in the internals), logged
(at most once a second) and dropped: the tick uses the last valid one, so nothing of it
reaches the weights or the effort. A tick the law
itself refuses (``NonFiniteInput``, e.g. g(x) = 0) is counted in ``rejected_ticks`` and
answered with the safe effort; the weights stay as they were.

The safe effort (``safe_effort``) is zero (0 clipped into the effort limits) or hold (the last
effort computed). With no valid state or reference for ``state_timeout_s`` (wall time, since
the last valid one arrived) the watchdog trips: in wall time every tick publishes the safe
effort instead of computing (``trigger: state``: a steady timer does, at twice the timeout's
rate), so the weights are frozen; but not before the first effort computed, as there is no
command to replace then, and a simulator resting until its first effort would start on it
(measured: a state stall at start-up let the plant run open loop before the loop closed); the
episode is logged once and reported on
``/diagnostics`` (ERROR). When valid input comes again the loop resumes at once, the first
tick with the nominal dt. With ``use_sim_time`` a reference held for the state's instant counts
as a valid reference coming (the reference node sends the samples of several steps at once).
With ``use_sim_time`` nothing is published: a simulator in lockstep
integrates nothing without an effort, and a safe effort would be taken as the answer to its
pending step; the stall is only reported (WARN). A trip also forgets the last accepted stamps
and the held references, so a simulator restarted from t = 0 is followed, and makes the next
tick's dt the nominal period; it keeps the stamp computed last, so that a step the simulator
sends again after a stall (its effort was lost) is answered with the same effort, not computed
a second time. The safe effort is published once more when the node stops.

"""

import array
import math
import struct
import sys
import time
from typing import Dict, List, Optional, Tuple

from adaptive_rbf_control import cdr, factory, guards, parameters, ros_common, timebase
from adaptive_rbf_control.config import ConfigError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from plant_sims import make_plant
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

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
DIAGNOSTICS_PERIOD_S = 1.0
#: Refusals are logged at most this often: rclpy's logger costs about 0.5 ms a call (it
#: inspects the caller's frame), even when its own throttle then drops the message.
REFUSAL_LOG_PERIOD_S = 1.0
# How long the final safe effort may take to be acknowledged before the node goes.
FINAL_EFFORT_ACK_S = 0.5
#: With ``use_sim_time``, how many reference messages the subscription keeps (see the notes).
REFERENCE_DEPTH = 4
#: The most reference points held by instant, and in one message: 1 s at 10 kHz, far beyond
#: what the stamp check lets through (``stamp_tolerance_s`` ahead of the clock).
MAX_REFERENCE_POINTS = 16384


def _plain(value):
    """Return a parameter value with arrays as lists (rclpy gives array.array for doubles)."""
    return list(value) if isinstance(value, array.array) else value


def effort_limits(values: dict, n_inputs: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return the effort limits of the parameters, one per input."""
    low = np.broadcast_to(np.asarray(values['effort_min'], dtype=float), (n_inputs,))
    high = np.broadcast_to(np.asarray(values['effort_max'], dtype=float), (n_inputs,))
    return low, high


def safe_effort(values: dict, n_inputs: int) -> np.ndarray:
    """Return the zero safe effort: 0 within the limits."""
    return np.clip(np.zeros(n_inputs), *effort_limits(values, n_inputs))


class ControllerNode(Node):
    """
    Run one controller of :mod:`adaptive_rbf_control.factory` on the ``state`` topic.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Raises
    ------
    ConfigError
        A parameter of the wrong type, out of range, or a set of values the law refuses,
        as ``<file>: <key>: <reason>``.

    """

    def __init__(self, argv: Optional[List[str]] = None) -> None:
        super().__init__('controller')
        # Only the parameters of the law's own table are declared (parameters.law_table).
        values, sources = ros_common.declare_table(self, parameters.CONTROLLER, argv)
        self._specs = {spec.name: spec for spec in parameters.law_table(values['law'])}
        try:
            plant = make_plant(values['plant'])
            controller = factory.make_controller(values, plant)
            # A second controller built the same way: candidate gains are installed in it to
            # run every check of set_gains without touching the live one.
            spare = (factory.make_controller(values, plant)
                     if factory.REGISTRY[values['law']].tunable else None)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        period_ns = timebase.period_ns(values['rate_hz'])
        timeout_ns = round(values['state_timeout_s'] * timebase.NS_PER_S)
        self._values = values
        self._plant = plant
        self._controller = controller
        self._spare = spare
        self._controller_input = factory.controller_input(values, plant)
        self._period_ns = period_ns
        self._trigger = values['trigger']
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._n_outputs = plant.n_outputs
        self._safe = safe_effort(values, plant.n_inputs)
        # hold: the last effort computed, kept apart from the published bytes' view.
        self._hold = values['safe_effort'] == 'hold'
        self._held = self._safe.copy()
        self._state_check = guards.JointStateCheck(plant.joint_names)
        # Reference columns the law needs: y_d^(0..order) (the PID uses y_d and y_d').
        self._reference_check = guards.TrajectoryCheck(
            plant.output_names, getattr(controller, 'order', 1) + 1, MAX_REFERENCE_POINTS)
        tolerance_ns = round(values['stamp_tolerance_s'] * timebase.NS_PER_S)
        self._state_stamps = guards.StampCheck(tolerance_ns)
        self._reference_stamps = guards.StampCheck(
            tolerance_ns + (period_ns if self._sim_time else 0))
        self._watchdogs = {'state': guards.Watchdog(timeout_ns),
                           'reference': guards.Watchdog(timeout_ns)}
        self._rejected_messages = {'state': 0, 'reference': 0}
        self._last_rejection = ''
        self._refusal_logged = -math.inf

        names = tuple(controller.internal_names)
        self._n_internals = len(names)
        # Kept as bytes: each tick writes the stamp and the values into them.
        self._effort_out = cdr.JointStateWriter(plant.input_names, effort=plant.n_inputs)
        self._effort = self._effort_out.effort
        loop_names = LOOP_INTERNALS + tuple(EFFORT_INTERNAL % name for name in plant.input_names)
        self._internals_out = cdr.JointStateWriter(
            names + loop_names, position=len(names) + len(loop_names))
        self._internals = self._internals_out.position
        # Where the loop internals (dt, compute_time, ..., the effort) sit in the bytes.
        self._loop_offset = self._internals_out.offsets[0] + 8 * len(names)
        self._pack_loop = struct.Struct('<%dd' % len(loop_names)).pack_into
        self._reference_arrays = {}  # order -> preallocated (m, order + 1) reference array

        self._state_msg: Optional[cdr.JointStateSample] = None
        self._state_ns = -1
        # The latest reference's first point, (positions, velocities, ...), and its instant.
        self._reference_point: Optional[Tuple[Tuple[float, ...], ...]] = None
        self._reference_ns = -1
        # Sim time: the reference points by instant, oldest first (instants never go back), as
        # arrays ready for the law: made when they come, off the loop's critical path.
        self._held_references: Dict[int, np.ndarray] = {}
        self._held_until_ns = -1  # the latest instant held so far
        self._computed_ns: Optional[int] = None  # trigger state: the stamp computed last
        self._previous_ns: Optional[int] = None  # the last tick, for dt (None: nominal)
        self._first_tick_ns: Optional[int] = None
        self._pending_gains = None
        self._pending_reset = False
        self._ticks = 0
        self._missed = 0
        self._late = 0
        self._rejected = 0
        self._compute_sum = 0.0
        self._compute_max = 0.0
        self._last_report = (time.monotonic(), 0, 0, 0, 0)

        self._effort_pub = self.create_publisher(JointState, 'effort', ros_common.PUBLISHER_QOS)
        self._internals_pub = self.create_publisher(JointState, 'controller/internals',
                                                    ros_common.PUBLISHER_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Raw, as the reference: read from the bytes, a state costs the loop's critical path
        # about 13 us less than as a message object (measured: 6 against 19 us).
        self.create_subscription(JointState, 'state', self._on_state, ros_common.LATEST_QOS,
                                 raw=True)
        reference_qos = ros_common.LATEST_QOS
        if self._sim_time:
            reference_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REFERENCE_DEPTH,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.VOLATILE)
        # Raw: a message of many points read from its bytes (cdr) costs far less than as
        # message objects.
        self.create_subscription(JointTrajectory, 'reference', self._on_reference,
                                 reference_qos, raw=True)
        self.create_service(Trigger, '~/reset_adaptation', self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self._trigger == 'timer':
            # In wall time a monotonic timer and clock: an NTP step cannot move the ticks.
            self.create_timer(self._period_ns / timebase.NS_PER_S, self._on_timer,
                              clock=None if self._sim_time else ros_common.steady_clock())
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
                          clock=ros_common.steady_clock())
        # A tick of a wall-time timer checks the watchdog itself; otherwise nothing ticks
        # while the input is missing, so a steady timer does.
        if self._trigger != 'timer' or self._sim_time:
            self.create_timer(timeout_ns / 2 / timebase.NS_PER_S, self._watch,
                              clock=ros_common.steady_clock())
        # The first log call of a process takes about 50 ms (rclpy's caller lookup fills
        # inspect's caches): made here, not when the watchdog trips.
        self.get_logger().info('%s on %s, trigger %s at %g Hz; watchdog %g s, safe effort %s' % (
            values['law'], plant.name, self._trigger, values['rate_hz'],
            values['state_timeout_s'], values['safe_effort']))

    # ------------------------------------------------------------------ hot path
    def _clock_ns(self) -> int:
        """Return the node's clock (ROS time: system time, or /clock) in nanoseconds."""
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _on_state(self, data: bytes) -> None:
        try:
            msg = cdr.joint_state(data)
        except cdr.CdrError as error:
            self._refuse('state', str(error))
            return
        stamp_ns = msg.sec * timebase.NS_PER_S + msg.nanosec
        problem = (self._state_check.problem(msg.name, msg.position, msg.velocity)
                   or self._state_stamps.problem(stamp_ns, self._clock_ns()))
        if problem is not None:
            self._refuse('state', problem)
            return
        self._state_stamps.accept(stamp_ns)
        self._fed('state')
        self._state_msg = msg
        self._state_ns = stamp_ns
        if self._sim_time:
            held = self._held_references
            while held and next(iter(held)) < stamp_ns:
                del held[next(iter(held))]  # passed: states never go back
            if stamp_ns in held:
                self._fed('reference')
        if self._trigger != 'state':
            return
        if stamp_ns == self._computed_ns:
            # The simulator is still waiting for this stamp's effort: send it again.
            self._effort_pub.publish(self._effort_out.data())
        elif self._sim_time or self._reference_point is not None:
            self._compute_on_state()

    def _on_reference(self, data: bytes) -> None:
        try:
            msg = cdr.joint_trajectory(data)
        except cdr.CdrError as error:
            self._refuse('reference', str(error))
            return
        points = msg.points
        offsets = msg.times_from_start
        stamp_ns = msg.sec * timebase.NS_PER_S + msg.nanosec
        problem = self._reference_check.problem(msg.joint_names, points, offsets)
        if problem is None:
            last_ns = stamp_ns + offsets[-1]
            problem = self._reference_stamps.problem(last_ns, self._clock_ns())
        if problem is not None:
            self._refuse('reference', problem)
            return
        self._reference_stamps.accept(last_ns)
        self._fed('reference')
        first_ns = stamp_ns + offsets[0]
        self._reference_point = points[0]
        self._reference_ns = first_ns
        if self._sim_time:
            held = self._held_references
            for offset, fields in zip(offsets, points):
                t_ns = stamp_ns + offset
                if t_ns > self._held_until_ns:  # else held already, or passed: sent again
                    held[t_ns] = self._reference_array(fields, 0).copy()
            self._held_until_ns = last_ns
            while len(held) > MAX_REFERENCE_POINTS:
                del held[next(iter(held))]
        if (self._trigger != 'state' or self._state_msg is None
                or self._state_ns == self._computed_ns):
            return
        if self._sim_time or first_ns >= self._state_ns:
            self._compute_on_state()

    def _compute_on_state(self) -> None:
        """
        Compute the latest state's tick (trigger state), if its reference is in.

        With sim time, the reference held for the state's instant, if there is one yet; in
        wall time the latest, moved to the state's instant.
        """
        started_ns, started_cpu_ns = time.perf_counter_ns(), time.thread_time_ns()
        if self._sim_time:
            reference = self._held_references.get(self._state_ns)
            if reference is None:
                return
        else:
            reference = self._reference_array(self._reference_point,
                                              self._state_ns - self._reference_ns)
        t_ns = self._state_ns
        previous = self._previous_ns
        self._count(t_ns, previous)
        self._compute(timebase.seconds(t_ns), timebase.tick_dt(t_ns, previous, self._period_ns),
                      reference, started_ns, started_cpu_ns)
        self._computed_ns = self._previous_ns = t_ns

    def _on_timer(self) -> None:
        """Tick on the timer: the latest state and reference, t counted from the first tick."""
        started_ns = time.perf_counter_ns()
        started_cpu_ns = time.thread_time_ns()
        if self._watch():
            return
        if self._state_msg is None or self._reference_point is None:
            return
        if self._sim_time:
            now_ns = self.get_clock().now().nanoseconds
        else:
            now_ns = time.monotonic_ns()
        if self._first_tick_ns is None:
            self._first_tick_ns = now_ns
        previous = self._previous_ns
        self._count(now_ns, previous)
        self._previous_ns = now_ns
        reference = self._held_references.get(self._state_ns)
        if reference is None:
            reference = self._reference_array(self._reference_point,
                                              self._state_ns - self._reference_ns)
        self._compute(timebase.seconds(now_ns - self._first_tick_ns),
                      timebase.tick_dt(now_ns, previous, self._period_ns), reference, started_ns,
                      started_cpu_ns)

    def _count(self, t_ns: int, previous: Optional[int]) -> None:
        """Count the tick, and the missed and late ones, from its interval."""
        self._ticks += 1
        if previous is None:
            return
        interval = t_ns - previous
        periods = round(interval / self._period_ns)
        if periods > 1:
            self._missed += periods - 1
        if 2 * interval > 3 * self._period_ns:
            self._late += 1

    def _compute(self, t: float, dt: float, reference: np.ndarray, started_ns: int,
                 started_cpu_ns: int) -> None:
        """
        Run one step of the law and publish the effort and the internals.

        The state is the latest; ``reference`` is y_d^(0..order) at its instant, (m, order + 1)
        (see :meth:`_reference_array`). ``started_ns`` (perf_counter) and ``started_cpu_ns``
        (thread time) are when the tick's work began.
        """
        if self._pending_gains is not None:
            self._controller.set_gains(self._pending_gains)
            low, high = effort_limits(self._values, self._plant.n_inputs)
            self._safe = np.clip(np.zeros(self._plant.n_inputs), low, high)
            np.clip(self._held, low, high, out=self._held)
            self._pending_gains = None
        if self._pending_reset:
            self._controller.reset()
            self._pending_reset = False
        state = self._state_msg
        n = self._n_internals
        try:
            measured = self._plant.from_joint_state(state.position, state.velocity)
            result = self._controller.step(t, dt, self._controller_input(measured), reference)
            self._effort[:] = result.effort
            self._internals[:n] = result.internals
            if self._hold:
                self._held[:] = result.effort
        except ValueError as error:  # NonFiniteInput, or a message that does not fit
            self._reject(error)
        self._effort_out.set_stamp(self._state_ns)
        publish_ns = time.perf_counter_ns()
        self._effort_pub.publish(self._effort_out.data())
        published_ns = time.perf_counter_ns()
        compute_cpu_s = (time.thread_time_ns() - started_cpu_ns) / timebase.NS_PER_S
        compute_s = (published_ns - started_ns) / timebase.NS_PER_S
        rejected = self._rejected_messages
        self._pack_loop(self._internals_out.buffer, self._loop_offset, dt, compute_s,
                        compute_cpu_s, (published_ns - publish_ns) / timebase.NS_PER_S,
                        self._missed, self._late,
                        rejected['state'] + rejected['reference'], *self._effort)
        self._internals_out.set_stamp(self._state_ns)
        self._internals_pub.publish(self._internals_out.data())
        self._compute_sum += compute_s
        if compute_s > self._compute_max:
            self._compute_max = compute_s

    def _reference_array(self, fields: Tuple[Tuple[float, ...], ...],
                         shift_ns: int) -> np.ndarray:
        """
        Return the reference at the state's instant as (m, order + 1): y_d, y_d', ...

        ``fields`` are a point's (positions, velocities, accelerations, effort): y_d^(0..order)
        at its instant; when the state's stamp differs by
        ``shift_ns`` (wall time: the reference and the simulator run on their own timers), each
        derivative is moved to the state's instant with the Taylor series of the ones above it,
        y_d^(k)(t + s) = sum_j y_d^(k+j)(t) s^j / j!, so e is the error at the state's instant
        rather than the timers' phase difference times y_d'. Equal stamps (lockstep) leave the
        values as they are. The array is the node's, overwritten by the next call.
        """
        order = 0
        while order < 3 and len(fields[order + 1]) == self._n_outputs:
            order += 1
        reference = self._reference_arrays.get(order)
        if reference is None:
            reference = self._reference_arrays[order] = np.empty((self._n_outputs, order + 1))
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
                for i in range(self._n_outputs):
                    moved[i] += term * higher[i]
            reference[:, k] = moved
        return reference

    def _reject(self, error: ValueError) -> None:
        self._rejected += 1
        self._effort[:] = self._fallback()
        self._internals[:self._n_internals] = math.nan
        self._log_refusal('tick refused, safe effort sent: %s' % error)

    # ------------------------------------------------------------------ faults
    def _fallback(self) -> np.ndarray:
        """Return the safe effort: 0 within the limits, or (hold) the last one computed."""
        return self._held if self._hold else self._safe

    def _refuse(self, topic: str, problem: str) -> None:
        """Count and log a refused message; it is dropped (see the module notes)."""
        self._rejected_messages[topic] += 1
        self._last_rejection = '%s: %s' % (topic, problem)
        self._log_refusal('%s refused: %s' % (topic, problem))

    def _log_refusal(self, text: str) -> None:
        """Log a refusal, at most once per REFUSAL_LOG_PERIOD_S (a flood must not slow us)."""
        now = time.monotonic()
        if now - self._refusal_logged >= REFUSAL_LOG_PERIOD_S:
            self._refusal_logged = now
            refused = self._rejected + sum(self._rejected_messages.values())
            self.get_logger().warning('%s (%d refused so far)' % (text, refused))

    def _fed(self, topic: str) -> None:
        """Feed the topic's watchdog; say so when that ends an episode."""
        episode_ns = self._watchdogs[topic].feed(time.monotonic_ns())
        if episode_ns is not None:
            self.get_logger().info('valid %s again after %.3f s without: control resumes' % (
                topic, episode_ns / timebase.NS_PER_S))
            self._publish_diagnostics(periodic=False)

    def _watch(self) -> bool:
        """Check the watchdogs; while an input is stale publish the safe effort (wall time)."""
        now_ns = time.monotonic_ns()
        tripped = [topic for topic, watchdog in self._watchdogs.items()
                   if watchdog.check(now_ns)]
        stale = any(watchdog.tripped for watchdog in self._watchdogs.values())
        if stale and not self._sim_time and self._ticks:
            self._publish_safe()
        for topic in tripped:  # after the safe effort is out: reporting takes longer
            self._trip(topic)
        return stale

    def _trip(self, topic: str) -> None:
        """Start a stale episode of ``topic``: forget what belonged to the old time base."""
        timeout_s = self._watchdogs[topic].timeout_ns / timebase.NS_PER_S
        if self._sim_time:
            action = 'waiting (simulated time: nothing is integrated without an effort)'
        elif not self._ticks:
            action = 'waiting (no effort computed yet, so none to replace)'
        else:
            action = 'publishing the safe effort (%s) and freezing adaptation' % (
                self._values['safe_effort'])
        self.get_logger().warning('no valid %s for %g s: %s until one comes' % (
            topic, timeout_s, action))
        if topic == 'state':
            self._state_stamps.restart()
        else:
            self._reference_stamps.restart()
            self._reference_point = None
            self._reference_ns = -1
            self._held_references.clear()
            self._held_until_ns = -1
        # The next tick's dt is the nominal period, not the length of the outage. The step
        # computed is kept: one the simulator sends again after the stall is answered with
        # its effort, not computed twice (the law must see each step once).
        self._previous_ns = None
        self._publish_diagnostics(periodic=False)

    def _publish_safe(self) -> None:
        """Publish the safe effort, stamped with the last valid state's stamp."""
        self._effort[:] = self._fallback()
        if self._state_msg is not None:
            self._effort_out.set_stamp(self._state_ns)
        self._effort_pub.publish(self._effort_out.data())

    # ------------------------------------------------------------------ parameters, services
    def _on_set_parameters(self, changes: List[Parameter]) -> SetParametersResult:
        candidate = dict(self._values)
        mine = [p for p in changes if p.name in self._specs]
        if not mine:
            return SetParametersResult(successful=True)
        try:
            for change in mine:
                candidate[change.name] = self._specs[change.name].check(_plain(change.value))
            parameters.check_relations(self._specs.values(), candidate)
            if self._spare is None:
                raise ValueError('law %s designs its gain once, at start, from %s; %s cannot '
                                 'change while it runs (restart the controller with new '
                                 'values)' % (self._values['law'], ', '.join(
                                     name for name, spec in self._specs.items()
                                     if spec.laws and spec.read_only),
                                     ', '.join(p.name for p in mine)))
            gains = factory.controller_gains(candidate, self._plant)
            self._spare.set_gains(gains)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._values = candidate
        self._pending_gains = gains
        return SetParametersResult(successful=True)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        del request
        self._pending_reset = True
        response.success = True
        response.message = 'the initial weights are restored at the next tick'
        return response

    # ------------------------------------------------------------------ diagnostics, stop
    def _publish_diagnostics(self, periodic: bool = True) -> None:
        """
        Publish the loop's status: the watchdogs, refusals, rates.

        The 1 Hz timer's reports (``periodic``) close the window the rates and compute times
        are taken over; a report of an event (the watchdog tripping or clearing) leaves it open.
        """
        now = time.monotonic()
        then, ticks, missed, rejected, refused = self._last_report
        elapsed = max(now - then, 1e-9)
        new_ticks = self._ticks - ticks
        refused_now = sum(self._rejected_messages.values())
        status = DiagnosticStatus(name='%s: control loop' % self.get_name(),
                                  hardware_id=self._plant.name)
        status.level = DiagnosticStatus.OK
        status.message = 'running'
        now_ns = time.monotonic_ns()
        stale = [topic for topic, watchdog in self._watchdogs.items() if watchdog.tripped]
        if stale:
            silence = max(self._watchdogs[topic].age_s(now_ns) for topic in stale)
            if self._sim_time:
                status.level = DiagnosticStatus.WARN
                status.message = 'no valid %s for %.3f s: waiting' % (
                    ' or '.join(stale), silence)
            else:
                status.level = DiagnosticStatus.ERROR
                status.message = 'no valid %s for %.3f s: safe effort (%s), adaptation ' \
                    'frozen' % (' or '.join(stale), silence, self._values['safe_effort'])
        elif self._state_msg is None or self._reference_point is None:
            status.level = DiagnosticStatus.WARN
            status.message = 'waiting for %s' % ' and '.join(
                name for name, msg in (('state', self._state_msg),
                                       ('reference', self._reference_point)) if msg is None)
        elif self._rejected > rejected:
            status.level = DiagnosticStatus.ERROR
            status.message = '%d ticks refused (non-finite or malformed input)' % (
                self._rejected - rejected)
        elif refused_now > refused:
            status.level = DiagnosticStatus.WARN
            status.message = '%d messages refused (last: %s)' % (
                refused_now - refused, self._last_rejection)
        elif self._missed > missed:
            status.level = DiagnosticStatus.WARN
            status.message = '%d ticks missed' % (self._missed - missed)
        age = math.inf
        if self._state_msg is not None:
            age = (self.get_clock().now().nanoseconds - self._state_ns) / timebase.NS_PER_S
        entries = [
            ('law', self._values['law']), ('plant', self._plant.name),
            ('trigger', self._trigger), ('time', 'sim' if self._sim_time else 'wall'),
            ('rate_hz', '%.1f' % (new_ticks / elapsed)),
            ('nominal_rate_hz', '%g' % self._values['rate_hz']),
            ('ticks', str(self._ticks)), ('missed_ticks', str(self._missed)),
            ('late_ticks', str(self._late)), ('rejected_ticks', str(self._rejected)),
            ('rejected_states', str(self._rejected_messages['state'])),
            ('rejected_references', str(self._rejected_messages['reference'])),
            ('last_rejection', self._last_rejection),
            ('state_timeouts', str(self._watchdogs['state'].episodes)),
            ('reference_timeouts', str(self._watchdogs['reference'].episodes)),
            ('since_state_s', '%.6f' % self._watchdogs['state'].age_s(now_ns)),
            ('since_reference_s', '%.6f' % self._watchdogs['reference'].age_s(now_ns)),
            ('state_age_s', '%.6f' % age),
            ('compute_time_mean_s', '%.3e' % (self._compute_sum / new_ticks if new_ticks
                                              else 0.0)),
            ('compute_time_max_s', '%.3e' % self._compute_max),
        ]
        entries += [(name, str(self._values[name])) for name, spec in self._specs.items()
                    if not spec.read_only]
        status.values = [KeyValue(key=key, value=value) for key, value in entries]
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(message)
        if periodic:
            self._last_report = (now, self._ticks, self._missed, self._rejected, refused_now)
            self._compute_sum = 0.0
            self._compute_max = 0.0

    def finish(self) -> None:
        """Publish the safe effort once more before the node goes."""
        self._publish_safe()
        self._effort_pub.wait_for_all_acked(Duration(seconds=FINAL_EFFORT_ACK_S))


def main(args: Optional[List[str]] = None) -> int:
    """Run the controller node until SIGINT or SIGTERM; return the exit status."""
    return ros_common.run(lambda: ControllerNode(args), 'controller', args)


if __name__ == '__main__':
    sys.exit(main())
