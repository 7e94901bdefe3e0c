"""
Faults and bad input: the loop stays safe and nothing is lost.

The core part feeds the laws non-finite and malformed input (hypothesis) and runs Example 1
under a persistent disturbance. The ROS part injects each fault into real processes over DDS,
each test in a ROS domain of its own, waiting by bounded polling: a simulator killed and
restarted, a controller killed, crafted messages, bad parameters through the parameter
services, bad parameters files for every executable, SIGINT and SIGTERM, and a link between two
network namespaces cut for a second.
"""

import bisect
import dataclasses
import json
import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

from adaptive_rbf_control import factory, guards, parameters
from adaptive_rbf_control.config import check_parameter_files, ConfigError, load_scenario
from adaptive_rbf_control.laws.common import NonFiniteInput
from adaptive_rbf_control.offline import run_offline
from adaptive_rbf_control.recording import reader as recording_reader, writer as recording_writer
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from plant_sims import make_plant, make_simulator
import pytest
from waiting import complete_lines, complete_text, spin_until, stamp_ns, stamped_after

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
CONTROLLER = ('-m', 'adaptive_rbf_control.nodes.controller')
REFERENCE = ('-m', 'adaptive_rbf_control.nodes.reference')
SIMULATOR = ('-m', 'plant_sims.sim_node')
RECORDER = ('-m', 'adaptive_rbf_control.nodes.recorder')
RUNNER = ('-m', 'adaptive_rbf_control.scenario')
#: The wall-time fault tests run the loop at normal scheduling: their probe (this process, at
#: normal priority) must see every message at 1 kHz, and at SCHED_FIFO the loop's three nodes
#: leave it too little of two cores (README, "Real time"). The faults do not depend on it.
NORMAL_SCHEDULING = ('-p', 'thread_priority:=0')
STARTUP_S = 45.0
NON_FINITE = (math.nan, math.inf, -math.inf)
# One scenario per law: the paper's setups (the MEMS with Theorem 1 has order 3).
LAW_SCENARIOS = ('example1_f_unknown', 'example1_f_g_unknown', 'mems_adaptive', 'two_link',
                 'example1_pid', 'mems_lqr')


# --------------------------------------------------------------------------- the core

def _loop_objects(name: str):
    """Return (controller, controller_input, good state, good reference) of a scenario."""
    scenario = load_scenario(CONFIG / ('%s.yaml' % name))
    plant = make_plant(scenario.plant)
    controller = factory.make_controller(scenario.controller, plant)
    as_input = factory.controller_input(scenario.controller, plant)
    state = as_input(make_simulator(scenario.simulator, plant).state)
    reference = factory.make_reference(scenario.reference, plant).sample(0.01).copy()
    return controller, as_input, state, reference


def _memory(controller) -> list:
    """Return copies of everything a step may change: weights, or the PID's integral."""
    if hasattr(controller, 'weights'):
        weights = controller.weights
        return [np.copy(w) for w in (weights if isinstance(weights, tuple) else (weights,))]
    return [np.copy(controller.integral)] if hasattr(controller, 'integral') else []


@st.composite
def _bad_step(draw, state_size: int, shape: tuple, columns: int):
    """Draw a (state, reference, dt) corruption: what to break, where, and with what."""
    target = draw(st.sampled_from(['state', 'reference', 'dt', 'size']))
    if target == 'state':
        return target, draw(st.integers(0, state_size - 1)), draw(st.sampled_from(NON_FINITE))
    if target == 'reference':
        where = (draw(st.integers(0, shape[0] - 1)), draw(st.integers(0, columns - 1)))
        return target, where, draw(st.sampled_from(NON_FINITE))
    if target == 'dt':
        return target, None, draw(st.one_of(st.sampled_from((0.0, -0.0) + NON_FINITE),
                                            st.floats(max_value=-1e-12, allow_nan=False)))
    return target, -draw(st.integers(1, state_size)), None  # (the PID ignores extra ones)


@pytest.mark.parametrize('name', LAW_SCENARIOS)
def test_bad_input_never_changes_a_law(name):
    """NaN/Inf in x or y_d, a bad dt, a wrong size: refused, and the law is as before."""
    controller, as_input, state, reference = _loop_objects(name)
    columns = getattr(controller, 'order', 1) + 1

    @settings(max_examples=60, deadline=None, database=None)
    @given(_bad_step(state.size, reference.shape, columns))
    def check(corruption):
        live, _, _, _ = _loop_objects(name)
        twin, _, _, _ = _loop_objects(name)
        for law in (live, twin):
            law.step(0.0, 0.001, state, reference)  # the weights leave their initial values
        before = _memory(live)
        target, where, value = corruption
        bad_state, bad_reference, dt = state.copy(), reference.copy(), 0.001
        if target == 'state':
            bad_state[where] = value
        elif target == 'reference':
            bad_reference[where] = value
        elif target == 'dt':
            dt = value
        else:
            bad_state = np.resize(state, state.size + where)
        with pytest.raises(ValueError) as caught:
            live.step(0.001, dt, bad_state, bad_reference)
        assert target == 'size' or isinstance(caught.value, NonFiniteInput)
        for old, new in zip(before, _memory(live)):
            np.testing.assert_array_equal(old, new)
        # The refused step left nothing behind: the next good step is the twin's, bit for bit.
        got = live.step(0.002, 0.001, state, reference)
        expected = twin.step(0.002, 0.001, state, reference)
        np.testing.assert_array_equal(got.effort, expected.effort)
        np.testing.assert_array_equal(got.internals, expected.internals)
        assert np.all(np.isfinite(got.effort))

    check()


def _drift_run(robust_modification: str, duration_s: float):
    """Run Example 1, Theorem 1, under a sine output disturbance for the whole run."""
    scenario = load_scenario(CONFIG / 'example1_f_unknown.yaml')
    controller = dict(scenario.controller, robust_modification=robust_modification,
                      sigma=0.5 if robust_modification == 'sigma' else 0.0)
    simulator = dict(scenario.simulator, disturbance_kinds=['sine'],
                     disturbance_times_s=[0.0], disturbance_magnitudes=[0.3],
                     disturbance_durations_s=[duration_s], disturbance_frequencies_hz=[5.0])
    result = run_offline(dataclasses.replace(scenario, controller=controller,
                                             simulator=simulator), duration_s)
    norms = result.internals[:, list(result.internal_names).index('weight_norm_f')]
    return result, norms


@pytest.mark.slow
def test_sigma_modification_keeps_the_weights_bounded_under_a_persistent_disturbance():
    """
    Example 1 with a 0.3, 5 Hz output disturbance throughout: the paper's (12) drifts.

    The disturbance keeps r from settling, so W' = -F phi r integrates for ever and |W| grows
    about linearly (measured: 3.1, 5.9, 8.7, 11.2 at 7.5, 15, 22.5, 30 s); sigma-modification
    (sigma = 0.5) holds it near 0.8. The effort never leaves its limits in either run.
    """
    duration_s = 20.0
    plain, plain_norms = _drift_run('none', duration_s)
    robust, robust_norms = _drift_run('sigma', duration_s)
    quarter = plain_norms.size // 4
    # The plain law: still growing at the end, by about as much in each half.
    assert plain_norms[-1] > 1.6 * plain_norms[2 * quarter]
    assert plain_norms[-1] - plain_norms[2 * quarter] > 0.7 * (
        plain_norms[2 * quarter] - plain_norms[0])
    # sigma-modification: no higher in the second half than in the first.
    assert robust_norms[2 * quarter:].max() <= 1.05 * robust_norms[:2 * quarter].max()
    assert robust_norms[-1] < 0.2 * plain_norms[-1]
    for result in (plain, robust):
        assert np.all(np.isfinite(result.state))
        limits = load_scenario(CONFIG / 'example1_f_unknown.yaml').controller
        assert result.effort.min() >= limits['effort_min'][0]
        assert result.effort.max() <= limits['effort_max'][0]


@pytest.mark.parametrize('names, position, velocity', [
    (('q1', 'q2'), (1.0, 2.0), (3.0, 4.0)),
    (('q2', 'q1'), (2.0, 1.0), (4.0, 3.0)),
    (('gripper', 'q2', 'wrist', 'q1'), (math.nan, 2.0, 9.0, 1.0), (math.nan, 4.0, 9.0, 3.0)),
], ids=['in-order', 'shuffled', 'among-others-with-nan'])
def test_state_joints_are_taken_by_name(names, position, velocity):
    """The plant's joints in any order among others: the same positions and velocities."""
    check = guards.JointStateCheck(('q1', 'q2'))
    for _ in range(2):  # the second time, from the remembered order
        problem, taken_position, taken_velocity = check.take(names, position, velocity)
        assert problem is None
        assert list(taken_position) == [1.0, 2.0] and list(taken_velocity) == [3.0, 4.0]


def test_guards_say_what_is_wrong():
    """Each check names the fault and what is expected; a valid message gives None."""
    state = guards.JointStateCheck(('x',))
    assert state.take(['x'], [0.5], [0.0]) == (None, [0.5], [0.0])
    assert "no joint 'x'" in state.take(['y'], [0.5], [0.0])[0]
    assert 'a position and a velocity for each' in state.take(['x'], [], [0.0])[0]
    assert 'exports a velocity state interface' in state.take(['x'], [0.5], [])[0]
    assert 'NaN or Inf' in state.take(['x'], [math.nan], [0.0])[0]
    effort = guards.EffortCheck(('u',))
    assert effort.problem(['u'], [1.0]) is None
    assert 'not the inputs' in effort.problem(['v'], [1.0])
    assert 'NaN or Inf' in effort.problem(['u'], [math.inf])
    trajectory = guards.TrajectoryCheck(('x',), 3, 3)
    point = ((0.5,), (0.0,), (0.0,), ())
    assert trajectory.problem(['x'], [point], [0]) is None
    assert trajectory.problem(['x'], [point] * 3, [0, 10, 20]) is None
    assert 'not the outputs' in trajectory.problem(['y'], [point], [0])
    assert '1 to 3 points' in trajectory.problem(['x'], [], [])
    assert '1 to 3 points' in trajectory.problem(['x'], [point] * 4, [0, 1, 2, 3])
    assert 'strictly increasing' in trajectory.problem(['x'], [point] * 2, [0, 0])
    assert 'strictly increasing' in trajectory.problem(['x'], [point], [-1])
    assert 'first 2 derivatives' in trajectory.problem(['x'], [((0.5,), (0.0,), (), ())], [0])
    # Every point is checked, not only the first.
    assert 'point 1 has NaN or Inf' in trajectory.problem(
        ['x'], [point, ((0.5,), (math.nan,), (0.0,), ())], [0, 10])
    assert 'point 2 has field lengths' in trajectory.problem(
        ['x'], [point, point, ((0.5,), (0.0,), (0.0,), (0.0,))], [0, 10, 20])
    stamps = guards.StampCheck(100)
    assert 'ahead of the clock' in stamps.problem(1101, 1000)
    assert stamps.problem(1100, 1000) is None
    stamps.accept(1100)
    assert 'must not go back' in stamps.problem(1099, 2000)
    assert stamps.problem(1100, 2000) is None  # a lockstep step published again
    stamps.restart()
    assert stamps.problem(0, 2000) is None
    watchdog = guards.Watchdog(10)
    assert not watchdog.check(10 ** 9)  # not armed before the first valid input
    watchdog.feed(0)
    assert not watchdog.check(10) and watchdog.check(11) and not watchdog.check(12)
    assert watchdog.tripped and watchdog.episodes == 1 and watchdog.tripped_ns == 10
    assert watchdog.feed(30) == 20 and not watchdog.tripped and watchdog.feed(31) is None
    watchdog.excuse(5)  # time the watcher was not running is not silence
    assert not watchdog.check(46) and watchdog.check(47) and watchdog.tripped_ns == 46
    watchdog.excuse(100)  # tripped: the episode has begun
    assert watchdog.feed(50) == 4 and watchdog.excused_ns == 0 and watchdog.check(61)


def test_recorder_table_defaults_are_the_writer_defaults():
    """parameters.RECORDER repeats the writer's defaults; they must not drift apart."""
    values = parameters.defaults(parameters.RECORDER)
    assert values['chunk_size'] == recording_writer.DEFAULT_CHUNK_SIZE
    assert values['chunk_duration_s'] == recording_writer.DEFAULT_CHUNK_DURATION_S
    spec = next(s for s in parameters.RECORDER if s.name == 'chunk_size')
    assert spec.low == recording_writer.MIN_CHUNK_SIZE


@pytest.mark.parametrize('text, message', [
    ('controller:\n  ros__parameters:\n    kv: [1\n', 'not valid YAML at line 4, column 1'),
    ('- 1\n- 2\n', 'expected sections'),
    ('controller:\n  kv: 20.0\n', 'kv = 20.0 is outside "ros__parameters:"'),
    ('controller:\n  ros__parameters: 3\n', 'ros__parameters must be a mapping'),
    ('controller:\n  ros__parameters:\n    lambda: [1, 2.0]\n',
     'lambda: a list must hold values of one type'),
])
def test_parameter_files_rcl_refuses_are_one_line(tmp_path, text, message):
    """What rcl's parser refuses with a traceback is refused first, naming file and key."""
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        check_parameter_files(['x', '--ros-args', '--params-file', str(path)])
    assert str(caught.value).startswith(str(path)) and message in str(caught.value)
    assert '\n' not in str(caught.value)
    (tmp_path / 'good.yaml').write_text('ns:\n  controller:\n    ros__parameters: {a: [1, 2]}\n')
    check_parameter_files(['--params-file', str(tmp_path / 'good.yaml')])


# --------------------------------------------------------------------------- ROS processes

class Probe:
    """A node in the test process: watches the loop, times arrivals, publishes crafted input."""

    def __init__(self, context) -> None:
        from adaptive_rbf_control import ros_common
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        self.node = Node('fault_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.seen = {'internals': [], 'effort': [], 'state': [], 'diagnostics': []}
        for key, kind, topic in (('internals', JointState, 'controller/internals'),
                                 ('effort', JointState, 'effort'),
                                 ('state', JointState, 'state'),
                                 ('diagnostics', DiagnosticArray, '/diagnostics')):
            self.node.create_subscription(kind, topic, self._keeper(key), qos)
        self.state_pub = self.node.create_publisher(JointState, 'state', ros_common.PUBLISHER_QOS)
        self.reference_pub = self.node.create_publisher(JointTrajectory, 'reference',
                                                        ros_common.PUBLISHER_QOS)
        self.effort_pub = self.node.create_publisher(JointState, 'effort',
                                                     ros_common.PUBLISHER_QOS)

    def _keeper(self, key: str):
        def keep(msg) -> None:
            self.seen[key].append((time.monotonic(), msg))
        return keep

    def messages(self, key: str, after: float = -math.inf) -> list:
        """Return the messages of ``key`` that arrived after the monotonic time ``after``."""
        return [msg for at, msg in self.seen[key] if at > after]

    def first(self, key: str, condition, after: float = -math.inf):
        """Return (arrival, message) of the first message of ``key`` after ``after`` that fits."""
        return next(((at, msg) for at, msg in self.seen[key] if at > after and condition(msg)),
                    None)

    def first_at(self, key: str, condition, after: float = -math.inf):
        """Return the arrival time of the first message of ``key`` after ``after`` that fits."""
        found = self.first(key, condition, after)
        return None if found is None else found[0]

    def stamped(self, key: str, after_ns: int) -> list:
        """Return the messages of ``key`` stamped after ``after_ns``, in arrival order."""
        return stamped_after((msg for _, msg in self.seen[key]), after_ns)

    def spin_until(self, condition, what: str, timeout_s: float = STARTUP_S) -> None:
        """Spin until ``condition()`` holds; fail after ``timeout_s``."""
        spin_until(self.executor, condition, what, timeout_s)

    def internal(self, msg, name: str) -> float:
        """Return one internal of an internals message."""
        return msg.position[list(msg.name).index(name)]

    def tracking(self, count: int = 200, band: float = 0.05, after_ns: int = -1) -> bool:
        """Tell whether the last ``count`` ticks stamped after ``after_ns`` kept |e| < ``band``."""
        rows = self.stamped('internals', after_ns)[-count:]
        return len(rows) == count and all(abs(self.internal(m, 'e')) < band for m in rows)

    def trip_report(self, prefix: str):
        """Return (diagnostics, status) of the first ERROR status of ``prefix``, or None."""
        return next(((msg, status) for _, msg in self.seen['diagnostics']
                     for status in msg.status
                     if status.name.startswith(prefix) and _level(status) == 'ERROR'), None)

    def status(self, prefix: str, after: float = -math.inf):
        """Return the newest diagnostics status whose name starts with ``prefix``, or None."""
        for msg in reversed(self.messages('diagnostics', after)):
            for status in msg.status:
                if status.name.startswith(prefix):
                    return status
        return None


def _value(status, key: str) -> str:
    return next(kv.value for kv in status.values if kv.key == key)


def _level(status) -> str:
    """Return a status's level as OK, WARN, ERROR or STALE ('' for no status)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    if status is None:
        return ''
    return next(name for name in ('OK', 'WARN', 'ERROR', 'STALE')
                if getattr(DiagnosticStatus, name) == status.level)


@pytest.fixture
def probe(rclpy_context):
    """Yield a Probe in the test's domain."""
    watcher = Probe(rclpy_context)
    yield watcher
    watcher.node.destroy_node()


def _clean_exit(process, status: int) -> None:
    assert status == 0, '%s exited with %d:\n%s' % (process.name, status, process.stderr())
    assert 'Traceback' not in process.stderr(), process.stderr()


def _wall_loop(node_processes, config: Path, suffix: str = ''):
    """Start controller, simulator and reference in wall time on ``config``, normal scheduling."""
    files = ('--ros-args', '--params-file', str(config), *NORMAL_SCHEDULING)
    return (node_processes('controller' + suffix, *CONTROLLER, *files),
            node_processes('siso_sim' + suffix, *SIMULATOR, 'siso_sim', *files,
                           '-p', 'lockstep:=false'),
            node_processes('reference' + suffix, *REFERENCE, *files))


def _effort_is(value: float):
    return lambda msg: list(msg.effort) == [value]


# --------------------------------------------------------------------------- bad configuration

_SECTIONS = {'controller': ('controller', 'kv', '"fast"'),
             'reference': ('reference', 'order', '2.0'),
             'siso_sim': ('siso_sim', 'substeps', '1.5'),
             'mems_sim': ('mems_sim', 'effort_timeout_s', '1'),
             'two_link_sim': ('two_link_sim', 'initial_state', '"up"'),
             'recorder': ('recorder', 'chunk_size', '"big"'),
             'scenario': ('controller', 'kv', '"fast"')}
_COMMANDS = {'controller': CONTROLLER, 'reference': REFERENCE,
             'siso_sim': SIMULATOR + ('siso_sim',), 'mems_sim': SIMULATOR + ('mems_sim',),
             'two_link_sim': SIMULATOR + ('two_link_sim',), 'recorder': RECORDER,
             'scenario': RUNNER}


@pytest.mark.ros
@pytest.mark.parametrize('executable', list(_COMMANDS))
def test_a_bad_parameters_file_stops_every_executable_with_one_line(
        executable, node_processes, tmp_path):
    """Missing, unparsable, an unknown key, a wrong type: status 1, one line, key and file."""
    section, key, wrong = _SECTIONS[executable]
    files = {
        'missing': (tmp_path / 'missing.yaml', None, 'cannot read the file'),
        'unparsable': (tmp_path / 'unparsable.yaml', '%s:\n  ros__parameters:\n    %s: [1\n'
                       % (section, key), 'not valid YAML'),
        'unknown': (tmp_path / 'unknown.yaml', '%s:\n  ros__parameters:\n    %s_typo: 1.0\n'
                    % (section, key), '%s_typo' % key),
        'type': (tmp_path / 'type.yaml', '%s:\n  ros__parameters:\n    %s: %s\n'
                 % (section, key, wrong), '%s' % key),
    }
    processes = {}
    for fault, (path, text, _) in files.items():
        if text is not None:
            path.write_text(text)
        arguments = (str(path),) if executable == 'scenario' else (
            '--ros-args', '--params-file', str(path))
        processes[fault] = node_processes('%s_%s' % (executable, fault),
                                          *_COMMANDS[executable], *arguments)
    for fault, (path, _, expected) in files.items():
        process = processes[fault]
        assert process.wait() == 1, (fault, process.stderr())
        lines = process.stderr().strip().splitlines()
        assert len(lines) == 1, (fault, lines)
        assert lines[0].startswith('%s: %s' % (executable, path)), (fault, lines)
        assert expected in lines[0], (fault, lines)
        if fault == 'unknown':
            assert 'unknown parameter' in lines[0], lines
        if fault == 'type':
            assert 'must be' in lines[0], lines


# --------------------------------------------------------------------------- bad parameters

_WRONG_TYPE = {'double': 'fast', 'double_array': ['fast'], 'string': 1.0, 'bool': 'yes',
               'int': 'many', 'int_array': [0.5], 'string_array': [1.0]}


def _out_of_range(spec) -> list:
    """Return values just outside ``spec``'s bounds, and non-finite ones for numbers."""
    values = []
    if spec.low is not None:
        values.append(spec.low if spec.low_open else spec.low - 1.0)
    if spec.high is not None:
        values.append(spec.high * 2.0 + 1.0)
    if spec.kind.startswith('double'):
        values += [math.nan, math.inf]
    return [[v] if spec.kind.endswith('_array') else v for v in values]


def _parameter_cases() -> list:
    """Every way a single ``ros2 param set`` on the default controller must fail, and why."""
    cases = []
    for spec in parameters.law_table(parameters.defaults(parameters.CONTROLLER)['law']):
        if spec.read_only:
            cases.append((spec.name, spec.default or [0], 'read-only'))
            continue
        cases.append((spec.name, _WRONG_TYPE[spec.kind], 'Wrong parameter type'))
        for value in _out_of_range(spec):
            cases.append((spec.name, value, 'out of range|' + re.escape(spec.allowed())))
        if spec.choices is not None:
            cases.append((spec.name, 'bogus', re.escape(spec.allowed())))
    cases += [
        ('lambda', [-15.0], re.escape('a list of finite numbers > 0')),  # s - 15: not Hurwitz
        ('lambda', [0.0], re.escape('a list of finite numbers > 0')),  # s: not Hurwitz
        ('g_l', -1.0, 'g_l out of range Min: 0.0'),
        ('effort_min', [1.0e6], 'effort_min must be < effort_max'),  # min == max
        ('effort_max', [-1.0e6], 'effort_min must be < effort_max'),
        ('effort_min', [-1.0, -2.0], 'effort_min must have 1 or 1 values'),
    ]
    return cases


def _case_id(case) -> str:
    name, value, _ = case
    return '%s=%s' % (name, value)


@pytest.mark.ros
class TestParametersThroughTheServices:
    """One controller for all the cases; each is a real ``set_parameters`` service call."""

    @pytest.fixture(scope='class')
    @staticmethod
    def target(module_ros_env, tmp_path_factory):
        """Yield a probe connected to a running default controller."""
        import rclpy
        from rclpy.context import Context
        log = tmp_path_factory.mktemp('parameters') / 'controller.err'
        with open(log, 'w') as err:
            process = subprocess.Popen([sys.executable, *CONTROLLER], env=module_ros_env,
                                       stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT)
        context = Context()
        rclpy.init(context=context, domain_id=int(module_ros_env['ROS_DOMAIN_ID']))
        watcher = Probe(context)
        try:
            yield watcher
        finally:
            watcher.node.destroy_node()
            rclpy.try_shutdown(context=context)
            process.send_signal(signal.SIGINT)
            assert process.wait(20) == 0, log.read_text()

    @staticmethod
    def _call(probe, service_type, name: str, request):
        client = probe.node.create_client(service_type, name)
        probe.spin_until(client.service_is_ready, 'service %s' % name)
        future = client.call_async(request)
        probe.spin_until(future.done, 'the answer of %s' % name, 10.0)
        probe.node.destroy_client(client)
        return future.result()

    def _get(self, probe, name: str):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self._call(probe, GetParameters, '/controller/get_parameters',
                              GetParameters.Request(names=[name]))
        return parameter_value_to_python(response.values[0])

    @pytest.mark.parametrize('case', _parameter_cases(), ids=_case_id)
    def test_a_bad_value_is_refused_with_what_is_allowed(self, target, case):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        name, value, reason = case
        before = self._get(target, name)
        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        result, = self._call(target, SetParameters, '/controller/set_parameters',
                             request).results
        assert not result.successful, '%s = %r was accepted' % (name, value)
        assert re.search(reason, result.reason), (name, value, result.reason)
        assert self._get(target, name) == before

    @pytest.mark.parametrize('changes, reason', [
        ((('kv', 30.0), ('F', 0.0)), 'F must be a finite number > 0'),
        ((('effort_min', [5.0]), ('effort_max', [1.0])), 'effort_min must be < effort_max'),
        ((('lambda', [20.0]), ('G', 'fast')), 'Wrong parameter type'),
        ((('sliding_switch', 'tanh'), ('boundary_layer', 0.0)),
         'needs a boundary layer width > 0'),
        ((('sigma', 0.5), ('robust_modification', 'sigma'), ('law', 'pid')), 'read-only'),
    ], ids=lambda value: '+'.join(n for n, _ in value) if isinstance(value, tuple) else '')
    def test_a_set_with_one_bad_value_applies_nothing(self, target, changes, reason):
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter
        before = {name: self._get(target, name) for name, _ in changes}
        request = SetParametersAtomically.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()
                        for name, value in changes])
        result = self._call(target, SetParametersAtomically,
                            '/controller/set_parameters_atomically', request).result
        assert not result.successful and re.search(reason, result.reason), result.reason
        assert {name: self._get(target, name) for name, _ in changes} == before


# --------------------------------------------------------------------------- bad messages

def _stamped(msg, t_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    return msg


def _state(names=('x',), position=(0.5,), velocity=(0.0,), t_ns=None):
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity))
    return _stamped(msg, time.time_ns() if t_ns is None else t_ns)


def _reference(names=('x',), fields=((0.5,), (0.0,), (0.0,)), points=1, t_ns=None):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    point = JointTrajectoryPoint()
    for field, values in zip(('positions', 'velocities', 'accelerations', 'effort'), fields):
        setattr(point, field, list(values))
    msg = JointTrajectory(joint_names=list(names), points=[point] * points)
    return _stamped(msg, time.time_ns() if t_ns is None else t_ns)


_finite = st.floats(-1e6, 1e6)
_wrong_names = st.lists(st.text(max_size=3), max_size=3).filter(lambda names: names != ['x'])
_wrong_count = st.lists(_finite, max_size=3).filter(lambda values: len(values) != 1)
_with_bad = st.lists(st.one_of(_finite, st.sampled_from(NON_FINITE)), min_size=1,
                     max_size=1).filter(lambda values: not math.isfinite(values[0]))


_FAULTS = [(topic, fault) for topic in ('state', 'reference')
           for fault in ('names', 'count', 'non_finite', 'future', 'backwards', 'points')
           if (topic, fault) != ('state', 'points')]


@st.composite
def _bad_message(draw, good_ns: int, topic: str, fault: str):
    """Draw a crafted ``topic`` message with ``fault``, which the controller must refuse."""
    now = time.time_ns()
    t_ns = {'future': now + draw(st.integers(10 ** 9, 10 ** 15)),
            'backwards': good_ns - draw(st.integers(1, good_ns))}.get(fault)
    if topic == 'state':
        slot = draw(st.sampled_from(['position', 'velocity']))
        values = {'count': draw(_wrong_count), 'non_finite': draw(_with_bad)}.get(fault)
        fields = {'position': (0.5,), 'velocity': (0.0,)}
        if values is not None:
            fields[slot] = values
        return topic, fault, _state(draw(_wrong_names) if fault == 'names' else ('x',),
                                    fields['position'], fields['velocity'], t_ns)
    fields = [(0.5,), (0.0,), (0.0,)]
    slot = draw(st.integers(0, 2))
    if fault == 'count':
        fields[slot] = draw(_wrong_count)
    elif fault == 'non_finite':
        fields[slot] = draw(_with_bad)
    points = draw(st.sampled_from([0, 2, 3])) if fault == 'points' else 1
    return topic, fault, _reference(draw(_wrong_names) if fault == 'names' else ('x',),
                                    fields, points, t_ns)


@pytest.mark.ros
def test_crafted_messages_never_reach_the_weights_or_the_effort(node_processes, probe):
    """
    The test process is the simulator and the reference: a state on the reference (e = 0).

    Then r = 0 exactly, so the weights of (24)-(26) cannot move unless a crafted message gets
    through: after each one, the controller's weight norms are exactly as before, its efforts
    finite and within the limits, and its rejected_messages counter one higher.
    """
    controller = node_processes('controller', *CONTROLLER, '--ros-args', '-p',
                                'state_timeout_s:=60.0', '-p', 'effort_min:=[-100.0]',
                                '-p', 'effort_max:=[100.0]')
    probe.spin_until(lambda: probe.state_pub.get_subscription_count() > 0
                     and probe.reference_pub.get_subscription_count() > 0, 'the controller')
    good_ns = time.time_ns()
    probe.state_pub.publish(_state(t_ns=good_ns))
    probe.reference_pub.publish(_reference(t_ns=good_ns))
    probe.spin_until(lambda: len(probe.seen['internals']) > 10, 'ticks on the good input')

    def latest():
        return probe.seen['internals'][-1][1]

    first = latest()
    weights = [probe.internal(first, n) for n in ('weight_norm_f', 'weight_norm_g')]
    assert probe.internal(first, 'e') == 0.0 and probe.internal(first, 'r') == 0.0
    sent = {'count': 0}

    def check(crafted):
        topic, fault, msg = crafted
        (probe.state_pub if topic == 'state' else probe.reference_pub).publish(msg)
        sent['count'] += 1
        ticks = len(probe.seen['internals'])
        probe.spin_until(lambda: probe.internal(latest(), 'rejected_messages') == sent['count']
                         and len(probe.seen['internals']) > ticks + 2,
                         'the refusal of %s' % (crafted,), 10.0)
        assert [probe.internal(latest(), n)
                for n in ('weight_norm_f', 'weight_norm_g')] == weights, crafted
        assert probe.internal(latest(), 'e') == 0.0, crafted

    for topic, fault in _FAULTS:
        settings(max_examples=12, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow])(
            given(_bad_message(good_ns, topic, fault))(check))()
    efforts = [value for _, msg in probe.seen['effort'] for value in msg.effort]
    assert efforts and all(math.isfinite(v) and -100.0 <= v <= 100.0 for v in efforts)
    probe.spin_until(lambda: probe.status('controller') is not None and int(_value(
        probe.status('controller'), 'rejected_states')) + int(_value(
            probe.status('controller'), 'rejected_references')) == sent['count'],
        'the refusals in the diagnostics', 5.0)
    assert 'refused' in controller.stderr()
    _clean_exit(controller, controller.stop())


# --------------------------------------------------------------------------- watchdogs

EXAMPLE1 = CONFIG / 'example1_f_g_unknown.yaml'
# The watchdogs trip about 21 ms after a peer's SIGKILL (timeout 20 ms). Over Fast DDS's
# default shared-memory transport a publisher sometimes blocks for about 2 s after its reader
# was killed (1 of 16 kills measured; 0 of 16 over UDP only), delaying the trip as much.
TRIP_BOUND_S = 3.0


def _log_lines(log: str) -> list:
    """Return the log's lines as (the stamp rclpy gave it, epoch s; its message)."""
    return [(float(stamp), line)
            for stamp, line in re.findall(r'\[(\d+\.\d+)\] \[[^]]+\]: ([^\n]*)', log)]


def _count(log: str, pattern: str, after: float = 0.0, before: float = math.inf) -> int:
    """Count the log lines with ``pattern`` that rclpy stamped in (after, before) (epoch s)."""
    return sum(1 for stamp, line in _log_lines(log)
               if after < stamp < before and re.search(pattern, line))


def _logged_at(log: str, pattern: str, after: float) -> float:
    """Return the stamp (epoch s) of the first log line with ``pattern`` after ``after``."""
    for stamp, line in _log_lines(log):
        if stamp > after and re.search(pattern, line):
            return stamp
    raise AssertionError('no %r in the log after %f:\n%s' % (pattern, after, log))


@pytest.mark.ros
@pytest.mark.slow
def test_simulator_killed_and_restarted_the_controller_recovers(
        node_processes, probe, record_property):
    """
    Wall time: SIGKILL the simulator mid-run, start a new one; the controller stays up.

    Within the timeout the controller publishes the zero effort, computes nothing (no
    internals: the weights are frozen), logs once and reports ERROR; with the new simulator's
    first state it computes again, the first tick with the nominal dt, and tracks again.
    """
    controller, simulator, _ = _wall_loop(node_processes, EXAMPLE1)
    probe.spin_until(probe.tracking, 'Example 1 to track (|e| < 0.05 for 200 ticks)')
    simulator.popen.kill()
    killed, killed_epoch = time.monotonic(), time.time()

    def safe_effort():
        # The efforts of the outage carry the stamp of the last state the controller had (the
        # newest: stamps never go back), first those computed from it, then the safe effort.
        # Arrival after the kill does not tell: a backlog can hold efforts from before it, a
        # safe one too if the watchdog tripped on a stall of the loaded machine.
        newest = stamp_ns(probe.seen['effort'][-1][1])
        return probe.first('effort', lambda m: stamp_ns(m) == newest and _effort_is(0.0)(m))

    probe.spin_until(safe_effort, 'the safe effort', 5.0)
    probe.spin_until(lambda: _level(probe.status('controller', killed)) == 'ERROR',
                     'ERROR on /diagnostics', 5.0)
    status = probe.status('controller', killed)
    assert 'no valid state' in status.message and int(_value(status, 'state_timeouts')) >= 1
    # Frozen: once what was computed before the trip has come in, no internals come at all.
    probe.spin_until(lambda: time.monotonic() - probe.seen['internals'][-1][0] > 0.5,
                     'the internals to stop (nothing computed while stale)', 5.0)
    safe_at, safe = safe_effort()
    last_state_epoch = stamp_ns(safe) / 1e9  # the last state the controller had
    after = [(stamp_ns(m), list(m.effort)) for m in probe.messages('effort', safe_at)]
    assert all(effort == [0.0] for _, effort in after), [a for a in after if a[1] != [0.0]][:5]

    restarted, restarted_ns = time.monotonic(), time.time_ns()
    restarted_epoch = restarted_ns / 1e9
    node_processes('siso_sim_2', *SIMULATOR, 'siso_sim', '--ros-args', '--params-file',
                   str(EXAMPLE1), '-p', 'lockstep:=false', *NORMAL_SCHEDULING)
    # The new simulator's states, and so the ticks computed from them, are stamped after now.
    probe.spin_until(lambda: probe.stamped('internals', restarted_ns), 'ticks again')
    resumed = probe.stamped('internals', restarted_ns)[0]
    assert probe.internal(resumed, 'dt') == 0.001, 'the first tick after the outage'
    ticking = probe.first_at('internals', lambda msg: stamp_ns(msg) > restarted_ns) - restarted
    probe.spin_until(lambda: probe.tracking(after_ns=restarted_ns), 'tracking again')
    tracking = time.monotonic() - restarted
    assert controller.popen.poll() is None, 'the controller restarted'
    log = controller.stderr()
    # Logged once for the outage, which began with the last state the controller had: just
    # before the kill, or earlier if the loaded machine stalled the simulator. (A process
    # starting on 2 loaded cores can stall the loop past 20 ms, and the watchdog then trips
    # for that too: seen as the new simulator starts.)
    assert _count(log, 'no valid state for 0.02 s', last_state_epoch,
                  restarted_epoch) == 1, log
    assert _count(log, 'valid state again after', killed_epoch) >= 1, log
    # The controller's own time of the trip, from the kill (< 0 after such a stall).
    tripped = _logged_at(log, 'no valid state', last_state_epoch) - killed_epoch
    assert tripped < TRIP_BOUND_S, tripped
    record_property('controller_trip_after_kill_s', round(tripped, 4))
    print('simulator killed: the controller tripped after %.1f ms, the probe had the safe '
          'effort after %.1f ms; a new simulator: ticks after %.2f s, tracking after %.2f s'
          % (1e3 * tripped, 1e3 * (safe_at - killed), ticking, tracking))


#: How long the reference stays dead (s): the user's report had 4 s.
REFERENCE_OUTAGE_S = 2.5
#: When in the period of y_d = sin(2 pi t) the reference is killed: 70 ms after it crosses 0
#: upwards, y_d about 0.43, y_d' 5.7. From there (or 0.1 s later) the safe effort lets the
#: open-loop unstable plant drift 7 to 14 away within REFERENCE_OUTAGE_S (offline RK4); near
#: y_d = -1 it would stay (x = +-1 are equilibria of the unforced plant), as the old behaviour
#: then would.
KILL_PHASE_NS = 70_000_000
#: The bound on |x - the held point| while the reference is dead. The blend from where the
#: plant is (hold_blend_s 0.5) carries Example 1's plant at most 0.77 past the held point (the
#: worst phase of y_d = sin 2 pi t at the loss, the 20 ms before the trip included: stopping
#: y' = 2 pi takes 0.2 y' T), and the loop follows the blend within 0.05: 1.0 leaves a margin.
HOLD_BOUND = 1.0
#: Once the blend is over, |x - the held point| within the tracking band of `Probe.tracking`;
#: so is |x - y_d| on the new reference.
HELD_BAND = 0.05


def _next_phase_ns(msg, phase_ns: int, after_ns: int) -> int:
    """
    Return the first instant after ``after_ns`` at ``phase_ns`` into a period of y_d = sin 2 pi t.

    ``msg`` is a reference message: its stamp less the phase of (y_d, y_d' / 2 pi) is an
    instant y_d crossed 0 upwards (the reference's own clock: probe lag does not enter).
    """
    point = msg.points[0]
    crossed_ns = stamp_ns(msg) - round(math.atan2(
        point.positions[0], point.velocities[0] / (2 * math.pi)) / (2 * math.pi) * 1e9)
    periods = math.ceil((after_ns - crossed_ns - phase_ns) / 1e9)
    return crossed_ns + phase_ns + 1_000_000_000 * periods


def _errors_to(references: list, states: list) -> list:
    """Return |x - y_d| of each state, y_d the newest of ``references`` moved to its stamp."""
    stamps = [stamp_ns(m) for m in references]
    errors = []
    for state in states:
        index = bisect.bisect_right(stamps, stamp_ns(state)) - 1
        if index < 0 or stamp_ns(state) - stamps[index] > 50_000_000:
            errors.append(math.inf)  # not in yet
            continue
        point, s = references[index].points[0], (stamp_ns(state) - stamps[index]) / 1e9
        y_d = point.positions[0] + (point.velocities[0] + point.accelerations[0] * s / 2) * s
        errors.append(abs(state.position[0] - y_d))
    return errors


@pytest.mark.ros
@pytest.mark.slow
def test_reference_killed_the_controller_holds_its_last_point(
        node_processes, probe, record_property):
    """
    Wall time: SIGKILL the reference mid-run, start a new one REFERENCE_OUTAGE_S later.

    The state stays valid, so the controller holds the reference's last point: it keeps
    computing (ticks all along, not the safe effort), reports WARN with the point, and the
    plant stays within HOLD_BOUND of it, within HELD_BAND once the blend is over. The new
    reference is followed again, blended from the held point over hold_blend_s.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory
    references = []
    probe.node.create_subscription(JointTrajectory, 'reference', references.append,
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    controller, _, reference = _wall_loop(node_processes, EXAMPLE1)
    blend_ns = round(parameters.defaults(parameters.CONTROLLER)['hold_blend_s'] * 1e9)
    probe.spin_until(probe.tracking, 'Example 1 to track (|e| < 0.05 for 200 ticks)')
    tracking_ns = time.time_ns()
    probe.spin_until(lambda: references and stamp_ns(references[-1]) > tracking_ns,
                     'a reference of the trajectory under way')
    kill_ns = _next_phase_ns(references[-1], KILL_PHASE_NS, time.time_ns() + 50_000_000)
    probe.spin_until(lambda: time.time_ns() >= kill_ns, 'the phase to kill at', 2.0)
    reference.popen.kill()
    killed, killed_ns = time.monotonic(), time.time_ns()
    probe.spin_until(lambda: 'no valid reference' in getattr(
        probe.status('controller', killed), 'message', ''), 'the trip on /diagnostics', 5.0)
    status = probe.status('controller', killed)
    # The point held is one the reference published within the second before the kill: the
    # controller's last, which can lag the probe's by the controller's own stall (a SIGKILL
    # takes what its DDS threads had not read yet with it).
    said = re.search(r'y_d = \[([^\]]*)\]', status.message).group(1)

    def published() -> list:
        return ['%g' % m.points[-1].positions[0]
                for m in stamped_after(references, killed_ns - 1_000_000_000)]

    probe.spin_until(lambda: said in published(), 'the held point in %r among the last second '
                     "of the reference's points" % status.message, 5.0)
    held = float(said)
    probe.spin_until(lambda: time.monotonic() - killed > REFERENCE_OUTAGE_S,
                     'the outage', REFERENCE_OUTAGE_S + 1.0)  # the fault itself
    restarted, restarted_ns = time.monotonic(), time.time_ns()
    restarted_epoch = restarted_ns / 1e9
    node_processes('reference_2', *REFERENCE, '--ros-args', '--params-file', str(EXAMPLE1),
                   *NORMAL_SCHEDULING)
    # Every state and tick of the outage is in once some stamped after it are.
    probe.spin_until(lambda: probe.stamped('state', restarted_ns)
                     and probe.stamped('internals', restarted_ns), 'ticks after the outage')
    during = [m for m in probe.stamped('state', killed_ns) if stamp_ns(m) < restarted_ns]
    deviation = max(abs(m.position[0] - held) for m in during)
    record_property('reference_outage_max_deviation', round(deviation, 4))
    assert deviation < HOLD_BOUND, 'the plant left the held point %g by %g' % (held, deviation)
    assert _level(status) == 'WARN' and 'holding its last point' in status.message, \
        status.message
    # Computing all along: ticks of the whole outage, the effort not the safe one.
    internals = [m for m in probe.stamped('internals', killed_ns) if stamp_ns(m) < restarted_ns]
    assert len(internals) > 0.3 * REFERENCE_OUTAGE_S * 1000, len(internals)
    assert stamp_ns(internals[-1]) > restarted_ns - 100_000_000, 'the ticks stopped'
    assert any(list(m.effort) != [0.0] for m in probe.stamped('effort', killed_ns + blend_ns))
    # Over the last 0.5 s of the outage, long after the blend, at the held point. (A
    # simulator stalled on the loaded machine pauses the plant while its stamps go on.)
    settled = [abs(m.position[0] - held) for m in during
               if stamp_ns(m) > restarted_ns - 500_000_000]
    assert settled and max(settled) < HELD_BAND, max(settled)
    # The new reference: the controller says it follows it; once the blend from the held point
    # is over, the plant is on it (its samples moved to each state's stamp).
    probe.spin_until(lambda: _count(controller.stderr(), 'valid reference again after',
                                    restarted_epoch), 'the controller to resume')
    resumed_ns = round(1e9 * _logged_at(controller.stderr(), 'valid reference again after',
                                        restarted_epoch))

    def last_errors(count: int = 200) -> list:
        states = probe.stamped('state', resumed_ns + blend_ns)[-count:]
        fresh = [m for m in references if stamp_ns(m) > restarted_ns]
        return _errors_to(fresh, states) if len(states) == count else [math.inf]

    probe.spin_until(lambda: max(last_errors()) < HELD_BAND,
                     'the plant on the new reference', 20.0)
    tracking = max(last_errors())
    record_property('reference_resumed_tracking_error', round(tracking, 4))
    resumed = max(abs(probe.internal(m, 'e')) for m in probe.stamped('internals', resumed_ns))

    def following() -> bool:
        latest = probe.status('controller', restarted)
        return latest is not None and not latest.message.startswith('no valid reference') \
            and float(_value(latest, 'since_reference_s')) < 0.1

    probe.spin_until(following, 'the resumption on /diagnostics', 5.0)
    log = controller.stderr()
    killed_epoch = killed_ns / 1e9
    # Once for the outage: one hold, begun after the last resumption before the kill (the
    # outage can begin before the kill if the loaded machine stalled the reference), and no
    # resumption until the new reference. (On 2 loaded cores a process can stall past 20 ms,
    # and the watchdog trips for that too: seen at start-up and as the new reference starts.)
    before = max((stamp for stamp, line in _log_lines(log)
                  if stamp < killed_epoch and 'valid reference again' in line), default=0.0)
    assert _count(log, 'no valid reference for 0.02 s: holding its last point', before,
                  restarted_epoch) == 1, log
    assert _count(log, 'valid reference again', killed_epoch, restarted_epoch) == 0, log
    assert controller.popen.poll() is None and 'Traceback' not in log, log
    print('reference killed for %.1f s: the plant within %.3f of the held point %.3f; the new '
          "reference: the law's |e| <= %.3f from the resumption, |x - y_d| <= %.3f over the "
          'last 200 states' % (REFERENCE_OUTAGE_S, deviation, held, resumed, tracking))


@pytest.mark.ros
@pytest.mark.slow
def test_controller_killed_the_simulator_applies_zero(node_processes, probe, record_property):
    """Wall time: SIGKILL the controller; the simulator integrates zero, says so, resumes."""
    controller, simulator, _ = _wall_loop(node_processes, EXAMPLE1)
    probe.spin_until(probe.tracking, 'Example 1 to track (|e| < 0.05 for 200 ticks)')
    probe.spin_until(lambda: probe.seen['state'] and list(probe.seen['state'][-1][1].effort)
                     != [0.0], 'states under control', 10.0)
    controller.popen.kill()
    killed, killed_ns = time.monotonic(), time.time_ns()
    killed_epoch = killed_ns / 1e9

    def zero_effort(msg) -> bool:
        # Of a period after the kill: arrival does not tell (a backlog can hold states from
        # before it, with zero effort too if the watchdog tripped on a stall of the machine).
        return stamp_ns(msg) > killed_ns and _effort_is(0.0)(msg)

    probe.spin_until(lambda: probe.first('state', zero_effort),
                     'a state integrated with zero effort', 5.0)
    zero_at, zero = probe.first('state', zero_effort)
    # The outage began with the last effort applied: just before the kill, or earlier if the
    # loaded machine stalled the controller.
    last_effort_epoch = stamp_ns(next(
        m for _, m in reversed(probe.seen['state'])
        if stamp_ns(m) < stamp_ns(zero) and list(m.effort) != [0.0])) / 1e9
    probe.spin_until(lambda: _level(probe.status('siso_sim', killed)) == 'ERROR',
                     'ERROR on /diagnostics', 5.0)
    status = probe.status('siso_sim', killed)
    assert 'no effort' in status.message and int(_value(status, 'effort_timeouts')) >= 1
    # 0.3 s of the plant integrated since: up to the state stamped 0.3 s after that one.
    probe.spin_until(lambda: stamp_ns(probe.seen['state'][-1][1]) >= stamp_ns(zero) + 300_000_000,
                     '0.3 s of states after the first with zero effort', 5.0)
    assert all(list(m.effort) == [0.0] for m in probe.stamped('state', stamp_ns(zero))), \
        'a stale command was integrated'
    restarted, restarted_ns = time.monotonic(), time.time_ns()
    restarted_epoch = restarted_ns / 1e9
    controller_2 = node_processes('controller_2', *CONTROLLER, '--ros-args', '--params-file',
                                  str(EXAMPLE1), *NORMAL_SCHEDULING)
    try:
        probe.spin_until(lambda: probe.first_at('state', lambda m: list(m.effort) != [0.0],
                                                restarted) is not None, 'efforts again')
    except AssertionError as error:  # what the two nodes said, for the next one to look at
        raise AssertionError('%s\n--- siso_sim:\n%s\n--- controller_2:\n%s' % (
            error, simulator.stderr()[-3000:], controller_2.stderr()[-2000:])) from None
    controlled = probe.first_at('state', lambda m: list(m.effort) != [0.0], restarted)
    # The new controller's ticks are of states published after it started, so after now.
    probe.spin_until(lambda: probe.tracking(after_ns=restarted_ns), 'tracking again')
    tracking = time.monotonic() - restarted
    log = simulator.stderr()
    assert _count(log, 'no effort for 0.02 s: integrating zero effort', last_effort_epoch,
                  restarted_epoch) == 1, log
    assert _count(log, 'effort again after', killed_epoch) >= 1, log
    tripped = _logged_at(log, 'no effort for', last_effort_epoch) - killed_epoch
    assert tripped < TRIP_BOUND_S, tripped
    record_property('simulator_trip_after_kill_s', round(tripped, 4))
    print('controller killed: the simulator tripped after %.1f ms, the probe had a state '
          'integrated with zero after %.1f ms; a new controller: efforts after %.2f s, '
          'tracking after %.2f s' % (1e3 * tripped, 1e3 * (zero_at - killed),
                                     controlled - restarted, tracking))


@pytest.mark.ros
def test_a_stopped_simulator_is_not_a_missing_controller(node_processes, probe,
                                                         record_property):
    """
    Wall time: SIGSTOP the simulator for 2 s, twice its effort timeout, while efforts answer it.

    A process descheduled, scaled up: the probe answers each state with an effort of 0.5
    stamped as the state, as a controller would (its own lateness on a loaded machine stays
    far below the 1 s timeout). On waking, the simulator counts the stall as its own
    (``own_stalls``), its watchdog does not trip, and the periods due are integrated with the
    effort it held.
    """
    from sensor_msgs.msg import JointState
    simulator = node_processes('siso_sim', *SIMULATOR, 'siso_sim', '--ros-args',
                               '-p', 'lockstep:=false', '-p', 'effort_timeout_s:=1.0')

    def answer(msg) -> None:
        probe.effort_pub.publish(JointState(header=msg.header, name=['u'], effort=[0.5]))

    probe.node.create_subscription(JointState, 'state', answer, 10)
    probe.spin_until(lambda: probe.first('state', _effort_is(0.5)), 'states under control')
    controlled_ns = stamp_ns(probe.first('state', _effort_is(0.5))[1])
    probe.spin_until(lambda: probe.status('siso_sim') is not None, 'diagnostics', 5.0)
    stalls = int(_value(probe.status('siso_sim'), 'own_stalls'))
    simulator.popen.send_signal(signal.SIGSTOP)
    time.sleep(2.0)
    simulator.popen.send_signal(signal.SIGCONT)
    resumed = time.monotonic()

    def reported() -> bool:  # the diagnostics timer may fire before the tick after the stall
        status = probe.status('siso_sim', resumed)
        return status is not None and float(_value(status, 'max_tick_interval_s')) >= 1.9

    probe.spin_until(reported, 'the own stall on /diagnostics', 10.0)
    status = probe.status('siso_sim', resumed)
    assert int(_value(status, 'own_stalls')) > stalls, status
    assert (_level(status), _value(status, 'effort_timeouts')) == ('OK', '0'), status
    assert 'no effort for' not in simulator.stderr(), simulator.stderr()
    assert all(list(m.effort) == [0.5] for m in probe.stamped('state', controlled_ns)), \
        'a period was integrated with another effort than the one held'
    record_property('simulator_own_stall_s', float(_value(status, 'max_tick_interval_s')))
    _clean_exit(simulator, simulator.stop())
    assert re.search(r'0 effort_timeouts .*[1-9]\d* own_stalls', simulator.stderr()), \
        simulator.stderr()


@pytest.mark.ros
def test_lockstep_waits_for_the_effort_and_reports_the_stall(node_processes, probe):
    """Lockstep without a controller: nothing is integrated, the stall is reported, once."""
    simulator = node_processes('siso_sim', *SIMULATOR, 'siso_sim', '--ros-args', '-p',
                               'lockstep:=true')
    probe.spin_until(lambda: _level(probe.status('siso_sim')) == 'WARN'
                     and 'no effort' in probe.status('siso_sim').message, 'the stall report')
    assert _value(probe.status('siso_sim'), 'steps') == '0'
    probe.spin_until(lambda: len(probe.messages('state')) >= 3,
                     'step 0 and two republications of it', 5.0)
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in probe.messages('state')}
    assert stamps == {(0, 0)} and len(probe.messages('state')) >= 2
    from sensor_msgs.msg import JointState
    probe.effort_pub.publish(JointState(name=['u'], effort=[0.0]))
    probe.spin_until(lambda: any(m.header.stamp.nanosec == 1_000_000
                                 for m in probe.messages('state')), 'step 1', 10.0)
    log = simulator.stderr()
    # Step 1 has no controller either: its own stall, 20 ms on, may be logged by now too.
    assert _count(log, r'no effort for step 0 \(') == 1 and 'effort again' in log, log
    _clean_exit(simulator, simulator.stop())


@pytest.mark.ros
def test_safe_effort_hold_keeps_the_last_effort(node_processes, probe):
    """
    Check safe_effort: hold, in the controller and in the simulator.

    Once their inputs stop, the controller keeps publishing its last effort and the simulator
    keeps integrating the last effort it received; both report it.
    """
    from adaptive_rbf_control import ros_common
    from sensor_msgs.msg import JointState
    node_processes('controller', *CONTROLLER, '--ros-args', '-p', 'safe_effort:=hold',
                   '-p', 'state_timeout_s:=0.05')
    node_processes('siso_sim', *SIMULATOR, 'siso_sim', '--ros-args', '-r', '__ns:=/plant',
                   '-p', 'lockstep:=false', '-p', 'safe_effort:=hold',
                   '-p', 'effort_timeout_s:=0.05')
    states = []
    probe.node.create_subscription(JointState, '/plant/state', states.append, 1000)
    effort_pub = probe.node.create_publisher(JointState, '/plant/effort',
                                             ros_common.PUBLISHER_QOS)
    probe.spin_until(lambda: probe.state_pub.get_subscription_count() > 0
                     and probe.reference_pub.get_subscription_count() > 0
                     and effort_pub.get_subscription_count() > 0, 'both nodes')
    probe.state_pub.publish(_state(position=(0.0,)))  # e = 0.5: a nonzero effort
    probe.reference_pub.publish(_reference())
    effort_pub.publish(JointState(name=['u'], effort=[3.0]))
    for name in ('controller', 'siso_sim'):
        probe.spin_until(lambda: probe.trip_report(name), '%s to trip' % name)
    # The controller's efforts are one per tick it computed (its trip report counts them),
    # then what it holds; the simulator's states stamped after its trip report were
    # integrated after the trip. Wait for 100 of each after the trip, however far behind the
    # probe's queues are.
    computed = int(_value(probe.trip_report('controller')[1], 'ticks'))
    tripped_ns = stamp_ns(probe.trip_report('siso_sim')[0])
    probe.spin_until(lambda: len(probe.seen['effort']) >= computed + 100
                     and len(stamped_after(states, tripped_ns)) >= 100,
                     '100 efforts and 100 states after the trips', 10.0)
    efforts = [list(m.effort) for m in probe.messages('effort')]
    held = efforts[computed:]
    assert all(e == held[0] for e in held) and held[0] != [0.0], held[:3]
    assert held[0] == efforts[computed - 1], 'not the last effort computed'
    assert len({e[0] for e in efforts}) > 1, 'the controller never computed'
    assert 'safe effort (hold)' in probe.status('controller').message
    assert all(list(m.effort) == [3.0] for m in stamped_after(states, tripped_ns))
    assert 'safe effort (hold)' in probe.status('siso_sim').message


# --------------------------------------------------------------------------- two hosts

class _Namespaces:
    """Two network namespaces joined by a veth pair: ``ip netns`` made and removed here."""

    def __init__(self) -> None:
        tag = os.getpid() % 100000
        self.names = ('arc_ctl_%d' % tag, 'arc_sim_%d' % tag)
        self.devices = ('arcc%d' % tag, 'arcs%d' % tag)
        subnet = '10.200.%d' % (os.getpid() % 250 + 1)
        self.addresses = (subnet + '.1', subnet + '.2')
        self.made: list = []

    @staticmethod
    def ip(*args: str) -> str:
        return subprocess.run(['ip', *args], check=True, capture_output=True, text=True,
                              timeout=10).stdout

    def create(self) -> None:
        for name in self.names:
            self.ip('netns', 'add', name)
            self.made.append(name)
        self.ip('link', 'add', self.devices[0], 'netns', self.names[0], 'type', 'veth',
                'peer', 'name', self.devices[1], 'netns', self.names[1])
        for name, device, address in zip(self.names, self.devices, self.addresses):
            self.ip('-n', name, 'addr', 'add', address + '/24', 'dev', device)
            self.ip('-n', name, 'link', 'set', 'lo', 'up')
            self.ip('-n', name, 'link', 'set', device, 'up')
        self.multicast_routes()

    def multicast_routes(self) -> None:
        """Route DDS discovery's multicast over the veth (a link going down drops the route)."""
        for name, device in zip(self.names, self.devices):
            self.ip('-n', name, 'route', 'replace', '224.0.0.0/4', 'dev', device)

    def link(self, up: bool) -> None:
        self.ip('-n', self.names[0], 'link', 'set', self.devices[0], 'up' if up else 'down')
        if up:
            self.multicast_routes()

    def bytes_through(self) -> int:
        """Return the bytes received and sent on the controller's end of the veth."""
        stats = json.loads(self.ip('-n', self.names[0], '-s', '-j', 'link', 'show',
                                   self.devices[0]))[0]['stats64']
        return stats['rx']['bytes'] + stats['tx']['bytes']

    def remove(self) -> None:
        for name in self.made:  # removing a namespace removes its end of the veth, and so both
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True, timeout=10)


def _in_namespace(namespace: str, name: str, args, env: dict, directory: Path):
    out = open(directory / ('%s.out' % name), 'w')
    err = open(directory / ('%s.err' % name), 'w')
    with out, err:
        return subprocess.Popen(['ip', 'netns', 'exec', namespace, sys.executable, *args],
                                env=env, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                cwd=ROOT)


def _last_report(path: Path) -> dict:
    """Return the newest complete report of loop_watch.py's output (it may be mid-line)."""
    lines = complete_lines(path)
    return json.loads(lines[-1]) if lines else {}


@pytest.mark.ros
@pytest.mark.slow
def test_across_two_hosts_the_loop_survives_a_cut_link(ros_env, tmp_path, record_property):
    """
    Simulator and controller in two network namespaces, DDS over a veth pair, not loopback.

    The loop closes and tracks as on one host; the link down for 1 s trips both watchdogs
    (the controller's seen at once, the simulator's reported once the link is back), and the
    loop recovers without a restart when it comes back.
    """
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed: apt-get install -y iproute2')
    hosts = _Namespaces()
    processes = []
    try:
        try:
            hosts.create()
        except subprocess.CalledProcessError as error:
            if re.search('Operation not permitted|Permission denied', error.stderr or ''):
                pytest.skip('this machine refuses network namespaces (%s): the two-host test '
                            'needs CAP_SYS_ADMIN' % error.stderr.strip())
            raise
        env = dict(ros_env, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                   # UDP only: shared memory would join the processes past the veth.
                   FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
        control, plant = hosts.names
        files = ('--ros-args', '--params-file', str(EXAMPLE1))
        processes += [
            _in_namespace(control, 'controller', (*CONTROLLER, *files), env, tmp_path),
            _in_namespace(control, 'reference', (*REFERENCE, *files), env, tmp_path),
            _in_namespace(plant, 'siso_sim', (*SIMULATOR, 'siso_sim', *files, '-p',
                                              'lockstep:=false'), env, tmp_path),
            _in_namespace(control, 'watch', (str(ROOT / 'test' / 'loop_watch.py'),), env,
                          tmp_path)]
        report = tmp_path / 'watch.out'

        def wait_for(condition, what: str, timeout_s: float = STARTUP_S) -> dict:
            deadline = time.monotonic() + timeout_s
            while True:
                for process in processes:
                    assert process.poll() is None, '%s exited:\n%s' % (
                        process.args, (tmp_path / 'controller.err').read_text())
                latest = _last_report(report)
                if latest and condition(latest):
                    return latest
                assert time.monotonic() < deadline, 'timed out waiting for %s: %s' % (
                    what, latest)
                time.sleep(0.05)

        before = hosts.bytes_through()
        wait_for(lambda r: r['ticks'] > 1000 and r['max_abs_e'] < 0.05,
                 'the loop to track across the link')
        assert hosts.bytes_through() - before > 100_000, 'DDS does not use the veth'
        latest = _last_report(report)
        ticks = latest['ticks']
        trips = latest['controller'].get('state_timeouts', 0)
        sim_trips = latest['simulator'].get('effort_timeouts', 0)
        hosts.link(up=False)
        cut, cut_epoch = time.monotonic(), time.time()
        time.sleep(1.0)  # the fault itself: the link is down for a second
        stale_ticks = _last_report(report)['ticks']
        hosts.link(up=True)
        restored, restored_epoch = time.monotonic(), time.time()
        tripped = wait_for(lambda r: r['controller'].get('state_timeouts', 0) > trips,
                           'the controller to trip', 5.0)['controller']['trip_t']
        wait_for(lambda r: r['simulator'].get('effort_timeouts', 0) > sim_trips,
                 "the simulator's watchdog report", 15.0)
        # Tracking again: the window of errors all of ticks stamped after the link came back.
        wait_for(lambda r: r['ticks'] > ticks + 1000 and r['window_from'] > restored_epoch
                 and r['max_abs_e'] < 0.05, 'the loop to track again', 30.0)
        lines = [json.loads(line) for line in complete_lines(report)]
        resumed = next(line['t'] for line in lines
                       if line['t'] > restored and line['ticks'] > stale_ticks)
        sim_log = complete_text(tmp_path / 'siso_sim.err')
        sim_tripped = _logged_at(sim_log, 'no effort for', cut_epoch) - cut_epoch
        controller_log = complete_text(tmp_path / 'controller.err')
        assert _count(controller_log, 'no valid state for', cut_epoch,
                      cut_epoch + 1.0) == 1, controller_log
        assert 'valid state again' in controller_log and 'effort again' in sim_log
        record_property('controller_trip_after_cut_s', round(tripped - cut, 4))
        record_property('simulator_trip_after_cut_s', round(sim_tripped, 4))
        print('link cut: controller tripped after %.1f ms, simulator after %.1f ms; ticks '
              'again %.0f ms after the link came back' % (
                  1e3 * (tripped - cut), 1e3 * sim_tripped, 1e3 * (resumed - restored)))
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        hosts.remove()


# --------------------------------------------------------------------------- shutdown

@pytest.mark.ros
@pytest.mark.slow
def test_sigterm_stops_the_scenario_runner_with_everything_closed(
        node_processes, probe, tmp_path):
    """
    SIGTERM to ``scenario --realtime --record`` mid-run: status 0, no traceback.

    Its nodes get SIGINT: the recording is complete (closed) and ends with the controller's
    final safe effort, which the test process also receives.
    """
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    output = tmp_path / 'run.mcap'
    runner = node_processes('scenario', *RUNNER, str(CONFIG / 'example1_f_unknown.yaml'),
                            '--realtime', '--duration', '120', '--record', str(output))
    probe.spin_until(lambda: len(probe.seen['internals']) > 500, 'the run')
    stopped = time.monotonic()
    _clean_exit(runner, runner.stop(signal.SIGTERM, timeout=40.0))
    assert 'scenario example1_f_unknown: theorem1, realtime' in runner.stdout()
    probe.spin_until(lambda: probe.messages('effort', stopped)
                     and list(probe.messages('effort', stopped)[-1].effort) == [0.0],
                     'the final safe effort', 5.0)
    reader = recording_reader.RecordingReader(output)
    efforts = [m for m in reader.messages() if m.topic == '/effort']
    assert reader.complete, 'the recording was not closed'
    assert list(deserialize_message(efforts[-1].data, JointState).effort) == [0.0]


@pytest.mark.ros
def test_each_node_stops_cleanly_on_the_signal_test_nodes_does_not_send(node_processes, probe):
    """SIGTERM: controller (final safe effort), reference, mems_sim, two_link_sim; SIGINT: siso."""
    controller, simulator, reference = _wall_loop(node_processes, EXAMPLE1)
    elsewhere = ('-r', '__ns:=/elsewhere')  # their own state and effort topics
    others = [node_processes(name, *SIMULATOR, name, '--ros-args', *elsewhere)
              for name in ('mems_sim', 'two_link_sim')]
    probe.spin_until(lambda: len(probe.seen['internals']) > 200
                     and probe.status('mems_sim') and probe.status('two_link_sim'),
                     'the loop and both other simulators')
    stopped = time.monotonic()
    _clean_exit(controller, controller.stop(signal.SIGTERM))
    probe.spin_until(lambda: probe.messages('effort', stopped)
                     and list(probe.messages('effort', stopped)[-1].effort) == [0.0],
                     'the final safe effort', 5.0)
    for process, signum in ((reference, signal.SIGTERM), (simulator, signal.SIGINT),
                            *((other, signal.SIGTERM) for other in others)):
        _clean_exit(process, process.stop(signum))


# --------------------------------------------------------------------------- recording

@pytest.mark.ros
def test_a_disk_filling_up_stops_the_recorder_with_what_it_wrote_readable(
        probe, ros_env, tmp_path):
    """
    A real recorder on a 64 KiB tmpfs (in a mount namespace of its own) runs out of space.

    test_recording.py makes write() fail in-process; here the kernel does: the recorder
    stops by itself with status 1 and one error naming the file and ENOSPC, no traceback,
    and what it wrote before is readable.
    """
    if shutil.which('unshare') is None:
        pytest.skip('unshare (util-linux) is not installed')
    small, kept = tmp_path / 'small', tmp_path / 'kept.mcap'
    small.mkdir()
    script = ('mount -t tmpfs -o size=64k tmpfs "$0" || exit 77; "$@"; status=$?; '
              'cp "$0/run.mcap" %s; exit $status' % kept)
    command = ['unshare', '--mount', 'sh', '-c', script, str(small), sys.executable, *RECORDER,
               '--ros-args', '-p', 'output:=%s' % (small / 'run.mcap'), '-p',
               'compression:=none', '-p', 'chunk_size:=4096', '-p', 'topics:=[state]']
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    # A writer that keeps all it may send (the loop's keeps 100, overwritten while the recorder
    # is busy starting up): DDS then loses nothing, so a gap in the file is the recorder's.
    lossless = probe.node.create_publisher(JointState, 'state', QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE))
    process = subprocess.Popen(command, env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        probe.spin_until(lambda: process.poll() is not None
                         or lossless.get_subscription_count() > 0, 'the recorder')
        if process.poll() == 77:
            pytest.skip('this machine refuses a tmpfs mount in a mount namespace: %s'
                        % process.stdout.read().strip())
        sent = []
        while process.poll() is None and len(sent) < 20000:
            message = _state(position=(float(len(sent)),), t_ns=len(sent))
            lossless.publish(message)
            sent.append(message.position[0])
            probe.executor.spin_once(timeout_sec=0.0005)
        log, _ = process.communicate(timeout=20)
    finally:
        process.kill()
    assert process.returncode == 1, log
    assert 'Traceback' not in log, log
    errors = [line for line in log.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and 'No space left on device' in errors[0], log
    assert str(small / 'run.mcap') in errors[0], errors
    from rclpy.serialization import deserialize_message
    reader = recording_reader.RecordingReader(kept)
    got = [deserialize_message(m.data, JointState).position[0] for m in reader.messages()
           if m.topic == '/state']
    # What DDS delivered before the disk filled, in order (the first few may precede the
    # recorder's subscription), then nothing: the open chunk was lost, no record is torn.
    first = sent.index(got[0]) if got else 0
    assert got and got == sent[first:first + len(got)] and not reader.complete
