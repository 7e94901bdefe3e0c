"""
The nodes as separate processes over DDS: start-up on defaults, retuning, reset, shutdown.

Every test runs in a ROS domain of its own on loopback (the ``ros_env`` fixture) and waits for
its peers by bounded polling. Parameters are set through the controller's standard parameter
services with an rclpy client, which is what ``ros2 param set`` does. Two lockstep tests play
the simulator (``/clock``, ``state``) and, for the controller, the reference node themselves,
so the order in which messages come is the test's: the reference is a period ahead of the
loop, not a hop of it.
"""

import math
from pathlib import Path
import signal
import time

from adaptive_rbf_control import factory, parameters, ros_common, timebase
from adaptive_rbf_control.loop import LOOP_INTERNALS
from diagnostic_msgs.msg import DiagnosticArray
from plant_sims import make_plant
import pytest
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from waiting import spin_until, stamp_ns, stamped_after

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
CONTROLLER = ('-m', 'adaptive_rbf_control.nodes.controller')
REFERENCE = ('-m', 'adaptive_rbf_control.nodes.reference')
SIMULATOR = ('-m', 'plant_sims.sim_node')
THEOREM2_INTERNALS = ('e', 'e_dot', 'r', 'u1', 'u2', 'f_hat', 'g_hat', 'weight_norm_f',
                      'weight_norm_g', 'projection_active')
STARTUP_S = 45.0
PERIOD_NS = 1_000_000  # the default rate_hz, 1 kHz
# How long a test waits to be sure that nothing more comes.
QUIET_S = 0.3


class Probe:
    """A node in the test process that watches the loop and calls its services."""

    def __init__(self, context) -> None:
        from rclpy.node import Node
        self.node = Node('probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.internals = []
        self.efforts = []
        self.states = []
        self.diagnostics = []
        self.internals_sub = self.node.create_subscription(JointState, 'controller/internals',
                                                           self.internals.append, qos)
        self.node.create_subscription(JointState, 'effort', self.efforts.append, qos)
        self.node.create_subscription(JointState, 'state', self.states.append, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.diagnostics.append, 10)

    def spin_until(self, condition, what: str, timeout_s: float = STARTUP_S) -> None:
        """Spin until ``condition()`` holds; fail after ``timeout_s``."""
        spin_until(self.executor, condition, what, timeout_s)

    def spin_for(self, seconds: float) -> None:
        """Process messages for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, service_type, name: str, request):
        """Call a service once it is there and return the response."""
        client = self.node.create_client(service_type, name)
        self.spin_until(client.service_is_ready, 'service %s' % name)
        future = client.call_async(request)
        self.spin_until(future.done, 'the answer of %s' % name, 10.0)
        self.node.destroy_client(client)
        return future.result()

    def set_parameters(self, *parameters: Parameter):
        """Set parameters one by one (``ros2 param set``); return the results."""
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in parameters])
        return self.call(SetParameters, '/controller/set_parameters', request).results

    def set_atomically(self, *parameters: Parameter):
        """Set parameters all or none; return the result."""
        request = SetParametersAtomically.Request(
            parameters=[p.to_parameter_msg() for p in parameters])
        return self.call(SetParametersAtomically, '/controller/set_parameters_atomically',
                         request).result

    def get(self, name: str):
        """Return a controller parameter's value, read with its get_parameters service."""
        response = self.call(GetParameters, '/controller/get_parameters',
                             GetParameters.Request(names=[name]))
        return parameter_value_to_python(response.values[0])

    def latest(self, name: str) -> float:
        """Return an internal's value in the newest internals message."""
        message = self.internals[-1]
        return message.position[list(message.name).index(name)]

    def controller_status(self):
        """Return the newest diagnostics status of the controller, or None."""
        for message in reversed(self.diagnostics):
            for status in message.status:
                if status.name.startswith('controller'):
                    return status
        return None


@pytest.fixture
def probe(rclpy_context):
    """Yield a Probe in the test's domain."""
    watcher = Probe(rclpy_context)
    yield watcher
    watcher.node.destroy_node()


def _start_loop(node_processes, *extra: str):
    return [node_processes('controller', *CONTROLLER, *extra),
            node_processes('reference', *REFERENCE, *extra),
            node_processes('siso_sim', *SIMULATOR, 'siso_sim', *extra)]


def _assert_clean_exit(process, status: int) -> None:
    assert status == 0, '%s exited with %d:\n%s' % (process.name, status, process.stderr())
    assert 'Traceback' not in process.stderr(), process.stderr()


def _filtered_error_holds(probe: Probe, lambda_1: float, message=None) -> bool:
    """Tell whether internals (the newest) satisfy r = e' + lambda_1 e, (2) with n = 2."""
    message = probe.internals[-1] if message is None else message
    e, e_dot, r = (message.position[list(message.name).index(name)]
                   for name in ('e', 'e_dot', 'r'))
    return math.isclose(r, e_dot + lambda_1 * e, rel_tol=1e-9, abs_tol=1e-12)


def _status_value(status, key: str) -> str:
    return next(kv.value for kv in status.values if kv.key == key)


def test_defaults_loop_runs_and_stops_cleanly(node_processes, probe):
    """With no arguments the three nodes find each other and run Example 1 (Theorem 2)."""
    controller, reference, simulator = _start_loop(node_processes)
    probe.spin_until(lambda: len(probe.internals) >= 500 and probe.efforts and probe.states,
                     '500 ticks of the loop')
    names = tuple(probe.internals[-1].name)
    assert names == THEOREM2_INTERNALS + LOOP_INTERNALS + ('effort_u',)
    assert all(math.isfinite(v) for v in probe.internals[-1].position)
    # The tick's timing: the publish is a part of the compute time, and takes some.
    timing = [dict(zip(names, msg.position)) for msg in probe.internals[-100:]]
    assert all(0.0 < t['publish_time'] < t['compute_time'] for t in timing)
    assert all(t['compute_cpu_time'] > 0.0 for t in timing)
    # On failure, what the loop did (seen once in a fresh-clone suite run: e = -1.7 after 500
    # ticks, never alone): e over the ticks, and the nodes' logs.
    assert abs(probe.latest('e')) < 0.5, (
        'the default loop does not track y_d = sin(2 pi t): e every 50 ticks %s\n--- controller:'
        '\n%s\n--- siso_sim:\n%s\n--- reference:\n%s' % (
            ['%.3g' % dict(zip(names, m.position))['e'] for m in probe.internals[::50]],
            controller.stderr()[-2000:], simulator.stderr()[-2000:],
            reference.stderr()[-1000:]))
    assert probe.efforts[-1].name == ['u'] and len(probe.efforts[-1].effort) == 1
    assert probe.states[-1].name == ['x']
    # The diagnostics go out once a second: the first can be the one of start-up, sent before
    # the first state came ('waiting for state', rate 0); the running loop's follows it.
    probe.spin_until(lambda: probe.controller_status() is not None
                     and float(_status_value(probe.controller_status(), 'rate_hz')) > 0.0,
                     "the running loop's diagnostics (its achieved rate)", 5.0)
    status = probe.controller_status()
    assert _status_value(status, 'law') == 'theorem2'
    assert _status_value(status, 'trigger') == 'timer'

    _assert_clean_exit(controller, controller.stop(signal.SIGINT))
    probe.spin_until(lambda: list(probe.efforts[-1].effort) == [0.0],
                     'the final safe effort', 5.0)
    _assert_clean_exit(simulator, simulator.stop(signal.SIGTERM))
    _assert_clean_exit(reference, reference.stop(signal.SIGINT))


def test_live_retuning_checks_and_reset(node_processes, probe):
    """Gains change on a running loop; bad values are refused with a reason; reset works."""
    _start_loop(node_processes)
    probe.spin_until(lambda: len(probe.internals) >= 200, 'the loop')
    assert _filtered_error_holds(probe, 15.0)

    results = probe.set_parameters(Parameter('kv', value=40.0),
                                   Parameter('lambda', value=[20.0]))
    assert all(result.successful for result in results), [r.reason for r in results]
    # The probe may still hold a backlog of ticks computed before the change (its queue is
    # 1000 deep): wait for the first tick with the new lambda, not for a count of ticks.
    probe.spin_until(lambda: _filtered_error_holds(probe, 20.0),
                     'a tick with lambda = 20 (r = e_dot + 20 e)', 10.0)
    assert probe.get('kv') == 40.0
    probe.spin_until(lambda: probe.controller_status() is not None
                     and _status_value(probe.controller_status(), 'kv') == '40.0',
                     'kv = 40.0 in the diagnostics', 5.0)

    refused = {
        'kv': ('fast', 'type'),
        'lambda': ([-1.0], 'lambda must be a list of finite numbers > 0'),
        'g_l': (0.0, 'g_l must be a finite number > 0'),
        'effort_min': ([2.0e6], 'effort_min must be < effort_max'),
        'law': ('pid', 'read-only'),
        'rate_hz': (500.0, 'read-only'),
    }
    for name, (value, reason) in refused.items():
        result, = probe.set_parameters(Parameter(name, value=value))
        assert not result.successful, '%s = %r was accepted' % (name, value)
        assert reason in result.reason, (name, result.reason)
    result, = probe.set_parameters(Parameter('kv', value=0.0))
    assert not result.successful and 'kv must be a finite number > 0' in result.reason
    result, = probe.set_parameters(Parameter('lambda', value=[15.0, 10.0]))
    assert not result.successful and 'lambda must have 1 value' in result.reason, result.reason
    result = probe.set_atomically(Parameter('kv', value=50.0), Parameter('g_l', value=-1.0))
    assert not result.successful
    assert probe.get('kv') == 40.0, 'a refused set changed kv'

    refused_ns = time.time_ns()  # ticks of states stamped later come after the refusals
    probe.spin_until(lambda: len(stamped_after(probe.internals, refused_ns)) > 50,
                     'the loop after refusals')
    assert all(_filtered_error_holds(probe, 20.0, m)
               for m in stamped_after(probe.internals, refused_ns))
    assert probe.latest('late_ticks') >= 0.0

    probe.spin_until(lambda: probe.latest('weight_norm_f') > 0.01, 'the weights to adapt')
    before = probe.latest('weight_norm_f')
    seen = len(probe.internals)
    response = probe.call(Trigger, '/controller/reset_adaptation', Trigger.Request())
    assert response.success, response.message
    answered_ns = time.time_ns()

    def since_the_reset():
        # The reset is at a tick after the last one seen before the call, and at or before the
        # first of a state stamped after the answer (published after it). The probe's queue
        # can be behind at either end, so neither a count from the answer nor the ticks stamped
        # after it are a window that holds the reset: these ticks are, up to the 100th stamped
        # after the answer.
        later = [i for i in range(seen, len(probe.internals))
                 if stamp_ns(probe.internals[i]) > answered_ns]
        return probe.internals[seen:later[99] + 1] if len(later) >= 100 else []

    probe.spin_until(since_the_reset, '100 ticks stamped after the reset')
    after = min(m.position[list(m.name).index('weight_norm_f')] for m in since_the_reset())
    assert after < 0.1 * before, (before, after)


def test_simulators_start_without_arguments(node_processes, probe):
    """mems_sim and two_link_sim start on their defaults, publish, and stop on SIGINT."""
    mems = node_processes('mems_sim', *SIMULATOR, 'mems_sim')
    arm = node_processes('two_link_sim', *SIMULATOR, 'two_link_sim')
    wanted = {tuple(make_plant('mems').joint_names), tuple(make_plant('two_link').joint_names)}
    probe.spin_until(lambda: wanted <= {tuple(m.name) for m in probe.states[-50:]},
                     'states of both simulators')
    _assert_clean_exit(mems, mems.stop())
    _assert_clean_exit(arm, arm.stop())


def test_scenario_runner_starts_without_arguments(node_processes, probe):
    """``scenario`` alone runs Example 1 in lockstep; SIGINT stops it and its nodes cleanly."""
    runner = node_processes('scenario', '-m', 'adaptive_rbf_control.scenario')
    probe.spin_until(lambda: len(probe.internals) >= 100, 'the lockstep loop')
    assert probe.internals[0].header.stamp.sec == 0
    _assert_clean_exit(runner, runner.stop(timeout=30.0))
    assert 'scenario example1_f_g_unknown: theorem2, lockstep' in runner.stdout()
    probe.spin_until(lambda: 'controller' not in probe.node.get_node_names(),
                     'the controller to go', 10.0)


def test_bad_configuration_is_one_line(node_processes, tmp_path):
    """A bad value stops a node with ``<exe>: <file>: <key>: <reason>``, status 1."""
    integer = tmp_path / 'integer.yaml'
    integer.write_text('controller:\n  ros__parameters:\n    kv: 20\n')
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('controller:\n  ros__parameters:\n    kvv: 20.0\n')
    cases = {
        'negative': ((*CONTROLLER, '--ros-args', '-p', 'kv:=-1.0'),
                     'controller: command line: kv: must be a finite number > 0 and <= 1e+06 '
                     '(got -1.0)'),
        'integer': ((*CONTROLLER, '--ros-args', '--params-file', str(integer)),
                    'controller: %s: kv: must be a finite number > 0' % integer),
        'unknown': ((*CONTROLLER, '--ros-args', '--params-file', str(unknown)),
                    'controller: %s: kvv: unknown parameter of controller; known: F' % unknown),
        'plant': ((*CONTROLLER, '--ros-args', '-p', 'law:=theorem3'),
                  'controller: command line: law theorem3 does not fit plant benchmark'),
        'state': ((*SIMULATOR, 'siso_sim', '--ros-args', '-p', 'initial_state:=[1.0]'),
                  'siso_sim: command line: initial_state must have 2 values'),
        'look_ahead': ((*REFERENCE, '--ros-args', '-p', 'look_ahead_s:=0.005'),
                       'reference: command line: look_ahead_s: in wall time the samples of a '
                       'message must last until the next: at least 1/publish_rate_hz = 0.01 s '
                       '(got 0.005 s, 5 periods of rate_hz)'),
    }
    processes = {name: node_processes(name, *args) for name, (args, _) in cases.items()}
    for name, (_, expected) in cases.items():
        process = processes[name]
        assert process.wait() == 1, process.stderr()
        lines = process.stderr().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(expected), lines


def _stamped(msg, t_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, timebase.NS_PER_S)
    return msg


def _clock(t_ns: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, timebase.NS_PER_S)
    return msg


def _points(msg):
    """Return [(instant ns, [positions, velocities, accelerations])] of a reference message."""
    return [(stamp_ns(msg) + ros_common.to_ns(point.time_from_start),
             [list(point.positions), list(point.velocities), list(point.accelerations)])
            for point in msg.points]


def test_reference_publishes_ahead_of_clock(node_processes, probe):
    """
    With sim time the reference answers ``/clock`` t with the samples up to t + look-ahead.

    Each message holds the samples not published yet, a period apart (header.stamp = the first
    one's instant, time_from_start relative to it). A ``/clock`` it did not foresee (the first,
    a jump, a restart from t = 0, the same one again) gets the samples from its own on; a step
    of another period turns the look-ahead off, with an error. The values are the reference's
    samples at their instants, exactly.
    """
    period = PERIOD_NS
    look_ahead = 4  # periods
    reference_node = node_processes('reference', *REFERENCE, '--ros-args', '-p',
                                    'use_sim_time:=true', '-p',
                                    'look_ahead_s:=%r' % (look_ahead * period / 1e9))
    received = []
    subscription = probe.node.create_subscription(
        JointTrajectory, 'reference', received.append,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    clock = probe.node.create_publisher(Clock, '/clock', ros_common.CLOCK_QOS)
    # Two subscriptions of /clock: the node's own and rclpy's time source.
    probe.spin_until(lambda: clock.get_subscription_count() >= 2
                     and subscription.get_publisher_count() > 0, 'the reference node')
    values = parameters.validate(parameters.REFERENCE, {})
    reference = factory.make_reference(values, make_plant(values['plant']))

    def steps(first, last):
        return list(range(first * period, (last + 1) * period, period))

    expected = [(0, steps(0, 4)),  # the first /clock: its own sample, up to the look-ahead
                (2 * period, steps(5, 6)),  # foreseen: what is new only
                (4 * period, steps(7, 8)),
                (5 * period, steps(9, 9)),
                (20 * period, steps(20, 24)),  # a jump beyond what was published
                (0, steps(0, 4)),  # a simulator restarted from t = 0
                (0, steps(0, 4)),  # the pending step sent again
                (period, steps(5, 5)),
                (5 * period // 2, [5 * period // 2]),  # 1.5 periods: another rate
                (4 * period, [4 * period])]
    for t_ns, instants in expected:
        count = len(received)
        clock.publish(_clock(t_ns))
        probe.spin_until(lambda: len(received) > count, 'the answer to /clock %d ns' % t_ns,
                         10.0)
        probe.spin_for(QUIET_S)
        answer = received[count:]
        assert len(answer) == 1, [_points(msg) for msg in answer]
        points = _points(answer[0])
        assert [instant for instant, _ in points] == instants, t_ns
        for instant, fields in points:
            assert fields == reference.sample(timebase.seconds(instant)).T.tolist(), instant
    log = reference_node.stderr()
    assert 'came after the samples published ahead' in log
    assert 'not a whole number of periods' in log
    _assert_clean_exit(reference_node, reference_node.stop())


def _sine_t_ns(point) -> int:
    """Return t (ns, in [0, 1 s)) of the default y_d = sin(2 pi t) from a point's y_d, y_d'."""
    turns = math.atan2(point.positions[0], point.velocities[0] / (2.0 * math.pi)) / (2 * math.pi)
    return round((turns % 1.0) * timebase.NS_PER_S)


def _subscribes(probe: Probe, topic: str, node_name: str) -> bool:
    return any(info.node_name == node_name
               for info in probe.node.get_subscriptions_info_by_topic(topic))


def test_wall_time_reference_starts_when_the_loop_closes(node_processes, probe):
    """
    In wall time the reference holds y_d(0) until the loop's first tick, then t counts from it.

    The test is the controller: a subscriber of ``reference`` long before it publishes its
    first ``controller/internals`` (a tick; published whatever its effort_output). A message
    is the samples of 21 steps, from its stamp to look_ahead_s (20 ms) ahead, a period (1 ms)
    apart, 100 a second. Every sample of a message stamped before the tick came is y_d(0)
    exactly; in every later one the sample of instant s is y_d(s - t_0), with one t_0 between
    the tick's publication and its arrival (a DDS hop), and the stamps are t_0 + whole periods,
    about 10 ms apart. The subscription goes once the trajectory runs. With
    ``start_with_loop: false`` the trajectory starts at the first subscriber, without any tick.
    """
    reference_node = node_processes('reference', *REFERENCE)
    received = []
    subscription = probe.node.create_subscription(
        JointTrajectory, 'reference', received.append,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    tick = probe.node.create_publisher(JointState, 'controller/internals',
                                       ros_common.PUBLISHER_QOS)
    probe.spin_until(lambda: len(received) >= 30, '30 messages before any tick')
    period = timebase.NS_PER_S // 1000
    for msg in received:
        assert [ros_common.to_ns(point.time_from_start) for point in msg.points] == [
            k * period for k in range(21)]
        assert {(tuple(point.positions), tuple(point.velocities)) for point in msg.points} == {
            ((0.0,), (2.0 * math.pi,))}, 'y_d moved before the loop closed'
    probe.spin_until(lambda: _subscribes(probe, '/controller/internals', 'reference'),
                     'its reader of the ticks')

    sent_ns = time.time_ns()
    tick.publish(JointState(name=['e'], position=[0.0]))

    def moving():
        # Messages stamped after the tick, y_d moved: the next ones the probe takes from its
        # queue could still be messages held from before.
        return [m for m in stamped_after(received, sent_ns) if m.points[0].positions[0] != 0.0]

    probe.spin_until(lambda: len(moving()) >= 50, '50 messages of y_d moving after the tick')
    # Read within the first second, where t maps to y_d one to one.
    first = moving()[:50]
    starts = {stamp_ns(m) + ros_common.to_ns(point.time_from_start) - _sine_t_ns(point)
              for m in first for point in m.points}
    assert max(starts) - min(starts) <= 1000, sorted(starts)
    start_ns = min(starts)
    assert sent_ns <= start_ns <= sent_ns + 0.5 * timebase.NS_PER_S, (start_ns - sent_ns)
    # On the grid of periods from t = 0 (start_ns is read off the samples, to a microsecond).
    assert all(abs((stamp_ns(m) - start_ns + period // 2) % period - period // 2) <= 1000
               for m in first)
    steps = sorted(round((stamp_ns(b) - stamp_ns(a)) / period) for a, b in zip(first, first[1:]))
    assert steps[len(steps) // 2] == 10, steps
    assert all(m.points[0].positions[0] == 0.0 for m in received if stamp_ns(m) < start_ns)
    probe.spin_until(lambda: not _subscribes(probe, '/controller/internals', 'reference'),
                     'the subscription to go', 10.0)
    _assert_clean_exit(reference_node, reference_node.stop())

    probe.spin_until(lambda: subscription.get_publisher_count() == 0, 'the node to go', 10.0)
    started_ns = time.time_ns()
    free = node_processes('reference_free', *REFERENCE, '--ros-args', '-p',
                          'start_with_loop:=false')
    probe.spin_until(lambda: any(m.points[0].positions[0] != 0.0 for m in received
                                 if stamp_ns(m) > started_ns), 'y_d to move without a tick')
    assert not _subscribes(probe, '/controller/internals', 'reference')
    _assert_clean_exit(free, free.stop())


def test_controller_pairs_each_state_with_the_reference_of_its_stamp(node_processes, probe):
    """
    Sim time, trigger state: the state of t_k is computed with the reference of t_k.

    The test is the simulator and the reference node. The references come ahead, before the
    state of the step before, some several in one message (each point at the stamp + its
    time_from_start; the first two so); once the state comes first. y_d of each reference is
    its state's x (and y_d' its x'), so e = e' = 0 exactly with the right reference only. The
    controller's clock (no /clock at first, then one a step late) is two periods behind the
    newest reference, with ``stamp_tolerance_s`` one period: nothing may be refused. Steps
    sent again (points held or passed) are not refused.
    """
    controller = node_processes('controller', *CONTROLLER, '--ros-args', '-p',
                                'use_sim_time:=true', '-p', 'trigger:=state', '-p',
                                'stamp_tolerance_s:=0.001', '-p', 'state_timeout_s:=60.0')
    state_pub = probe.node.create_publisher(JointState, 'state', ros_common.PUBLISHER_QOS)
    reference_pub = probe.node.create_publisher(JointTrajectory, 'reference',
                                                ros_common.PUBLISHER_QOS)
    clock = probe.node.create_publisher(Clock, '/clock', ros_common.CLOCK_QOS)
    probe.spin_until(lambda: state_pub.get_subscription_count() > 0
                     and reference_pub.get_subscription_count() > 0
                     and clock.get_subscription_count() > 0
                     and probe.internals_sub.get_publisher_count() > 0, 'the controller')

    def x(k):
        return [0.5 + 0.1 * k], [-0.2 * k]

    def reference(*steps):
        points = []
        for k in steps:
            position, velocity = x(k)
            point = JointTrajectoryPoint(positions=position, velocities=velocity,
                                         accelerations=[0.0])
            point.time_from_start.nanosec = (k - steps[0]) * PERIOD_NS
            points.append(point)
        reference_pub.publish(_stamped(JointTrajectory(joint_names=['x'], points=points),
                                       steps[0] * PERIOD_NS))

    def state(k):
        position, velocity = x(k)
        state_pub.publish(_stamped(JointState(name=['x'], position=position,
                                              velocity=velocity), k * PERIOD_NS))

    def ticks(k):
        return [m for m in probe.internals if stamp_ns(m) == k * PERIOD_NS]

    def ticked(k):
        probe.spin_until(lambda: ticks(k), 'the tick of step %d' % k, 10.0)

    reference(0, 1)
    state(0)
    ticked(0)
    for k in (1, 2):
        if k > 1:
            clock.publish(_clock((k - 1) * PERIOD_NS))
        reference(k + 1)
        probe.spin_for(QUIET_S)  # in before the state of step k
        state(k)
        ticked(k)
    clock.publish(_clock(2 * PERIOD_NS))
    state(3)
    ticked(3)
    # The state first: it waits for the reference of its stamp.
    clock.publish(_clock(3 * PERIOD_NS))
    state(4)
    probe.spin_for(QUIET_S)
    assert not ticks(4), 'computed without the reference of its stamp'
    reference(4, 5)
    ticked(4)
    # Step 4 sent again, as a lockstep simulator and the reference node do after 0.5 s.
    reference(4, 5)
    state(4)
    probe.spin_until(lambda: sum(stamp_ns(m) == 4 * PERIOD_NS for m in probe.efforts) == 2,
                     'the effort of step 4 sent again', 10.0)
    clock.publish(_clock(4 * PERIOD_NS))
    state(5)
    ticked(5)
    probe.spin_for(QUIET_S)
    assert [stamp_ns(m) for m in probe.internals] == [k * PERIOD_NS for k in range(6)]
    for message in probe.internals:
        values = dict(zip(message.name, message.position))
        assert values['e'] == 0.0 and values['e_dot'] == 0.0, (stamp_ns(message), values)
        assert values['dt'] == 0.001 and values['rejected_messages'] == 0.0, values
        assert [values['effort_u']] == list(next(
            m.effort for m in probe.efforts if stamp_ns(m) == stamp_ns(message)))
    _assert_clean_exit(controller, controller.stop())


def _restarted(messages: list) -> list:
    """
    Return the messages from the first one not stamped after the one before it: a restart.

    The probe's queue may still hold ticks of the first run after the kill, so a count of
    messages from then on is no window of the new run; its stamps starting again are.
    """
    stamps = [stamp_ns(message) for message in messages]
    start = next((i for i in range(1, len(stamps)) if stamps[i] <= stamps[i - 1]), len(stamps))
    return messages[start:]


def test_lockstep_follows_a_simulator_restarted_from_zero(node_processes, probe):
    """
    Lockstep: a simulator killed and started again from t = 0 is followed from its step 0.

    The controller's watchdogs trip while there is no simulator, which forgets the stamps and
    the held references; the reference node sees a ``/clock`` it did not foresee.
    """
    sim_time = ('--ros-args', '-p', 'use_sim_time:=true')
    controller = node_processes('controller', *CONTROLLER, *sim_time, '-p', 'trigger:=state')
    reference = node_processes('reference', *REFERENCE, *sim_time)
    lockstep = ('siso_sim', '--ros-args', '-p', 'lockstep:=true')
    simulator = node_processes('siso_sim', *SIMULATOR, *lockstep)
    probe.spin_until(lambda: len(probe.internals) >= 300, '300 steps')
    simulator.popen.kill()
    simulator.popen.wait()
    probe.spin_until(lambda: 'no valid state' in getattr(probe.controller_status(), 'message',
                                                         ''), 'the watchdog to trip', 10.0)
    node_processes('siso_sim_2', *SIMULATOR, *lockstep)
    probe.spin_until(lambda: len(_restarted(probe.internals)) >= 300, '300 steps again')
    again = _restarted(probe.internals)
    stamps = [stamp_ns(m) for m in again]
    # The probe may lose ticks (a reliable keep-last writer overwrites what a lagging reader
    # has not taken): every tick it has must be a step of the new run from 0, and each tick's
    # own dt of one period says the controller computed every step in turn.
    assert stamps[0] == 0, stamps[:5]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), stamps
    assert all(t % PERIOD_NS == 0 for t in stamps), stamps
    for message in again:
        values = dict(zip(message.name, message.position))
        assert values['dt'] == 0.001 and values['rejected_messages'] == 0.0, values
    _assert_clean_exit(controller, controller.stop())
    _assert_clean_exit(reference, reference.stop())


@pytest.mark.parametrize('kind, executor', [
    ('events', 'EventsExecutor'), ('single', 'SingleThreadedExecutor'),
    ('multi', 'MultiThreadedExecutor')])
def test_executor_is_chosen_by_the_environment(monkeypatch, rclpy_context, kind, executor):
    monkeypatch.setenv(ros_common.EXECUTOR_VARIABLE, kind)
    assert type(ros_common.make_executor(rclpy_context)).__name__ == executor


def test_unknown_executor_is_refused_with_what_is_allowed(monkeypatch, rclpy_context):
    monkeypatch.setenv(ros_common.EXECUTOR_VARIABLE, 'fast')
    allowed = r"ADAPTIVE_RBF_EXECUTOR must be one of events, single, multi \(got 'fast'\)"
    with pytest.raises(ValueError, match=allowed):
        ros_common.make_executor(rclpy_context)
