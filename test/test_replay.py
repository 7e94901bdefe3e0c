"""
``replay``: metrics of synthetic runs with known answers, figures, and ``play`` over DDS.

The synthetic run is written with the recorder's writer, as the loop's topics would be:
1 kHz ticks for 8 s; error e = 0.1 sin(2 pi t) before a step disturbance of 0.2 at t = 4 s and
e = 0.2 exp(-(t - 4) / 0.5) after it; effort u = 2 sin(2 pi t). So over [0, 4) the RMS error is
0.1 / sqrt(2), the settling time into the 2 % band (0.004) is 0.5 ln 50 s, the effort RMS is
2 / sqrt(2), its peak 2 and its total variation 4 * 2 * 1 Hz = 8 per second.
"""

import json
import math
from pathlib import Path
import subprocess
import sys
import time

from adaptive_rbf_control import cdr
from adaptive_rbf_control.recording.metadata import parameters_record
from adaptive_rbf_control.recording.qos import QosProfile
from adaptive_rbf_control.recording.writer import RecordingWriter
from adaptive_rbf_control.replay import cli as replay, load as replay_load
from adaptive_rbf_control.replay.analyze import analyze
from adaptive_rbf_control.replay.load import load
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

RATE_HZ = 1000
DURATION_S = 8.0
STEP_AT_S, STEP, DECAY_S = 4.0, 0.2, 0.5
WALL0 = 1_700_000_000_000_000_000
INTERNALS = ('e', 'r', 'u1', 'u2', 'f_hat', 'g_hat', 'weight_norm_f', 'weight_norm_g', 'dt',
             'compute_time', 'missed_ticks')


def error_at(t: float, scale: float) -> float:
    if t < STEP_AT_S:
        return scale * 0.1 * math.sin(2 * math.pi * t)
    return scale * STEP * math.exp(-(t - STEP_AT_S) / DECAY_S)


def stamped(message, k: int):
    stamp = message.header.stamp
    stamp.sec, stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    return message


def reference_point(k: int) -> JointTrajectoryPoint:
    """Return y_d = sin(2 pi t) and its derivatives at tick k, time_from_start 0."""
    t = k / RATE_HZ
    point = JointTrajectoryPoint()
    point.positions = [math.sin(2 * math.pi * t)]
    point.velocities = [2 * math.pi * math.cos(2 * math.pi * t)]
    point.accelerations = [0.0]
    return point


def write_run(path, scale: float = 1.0, chunk: int = 1, ahead: int = 0) -> None:
    """
    Write the synthetic run (see the module notes) with the error scaled by ``scale``.

    ``chunk`` > 1 sends the reference as the reference node does in lockstep: every ``chunk``
    ticks one message of the samples of the next ``chunk`` ticks, each point at the stamp +
    its time_from_start; ``ahead`` more samples in each, as in wall time (the next message
    replaces them).
    """
    with RecordingWriter(path, chunk_size=1 << 20) as writer:
        for topic, type_name in (('/state', 'sensor_msgs/msg/JointState'),
                                 ('/effort', 'sensor_msgs/msg/JointState'),
                                 ('/controller/internals', 'sensor_msgs/msg/JointState'),
                                 ('/reference', 'trajectory_msgs/msg/JointTrajectory'),
                                 ('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')):
            writer.add_topic(topic, type_name, [QosProfile()])
        writer.add_metadata('parameters', parameters_record('/controller', {
            'law': 'theorem1', 'plant': 'benchmark', 'rate_hz': float(RATE_HZ), 'kv': 20.0},
            WALL0 - 1))
        writer.add_metadata('parameters', parameters_record('/siso_sim', {
            'rate_hz': float(RATE_HZ), 'disturbance_kinds': ['step'],
            'disturbance_times_s': [STEP_AT_S], 'disturbance_magnitudes': [STEP],
            'disturbance_durations_s': [0.0], 'disturbance_frequencies_hz': [0.0]}, WALL0 - 1))
        for k in range(int(DURATION_S * RATE_HZ)):
            t = k / RATE_HZ
            log = WALL0 + k * 1_000_000
            desired, e = math.sin(2 * math.pi * t), error_at(t, scale)
            reference = None
            if k % chunk == 0:
                reference = stamped(JointTrajectory(), k)
                reference.joint_names = ['x']
                for j in range(chunk + ahead):
                    point = reference_point(k + j)
                    point.time_from_start.nanosec = j * 1_000_000
                    reference.points.append(point)
            state = stamped(JointState(), k)
            state.name, state.position, state.velocity = ['x'], [desired - e], [0.0]
            effort = stamped(JointState(), k)
            effort.name, effort.effort = ['u'], [2.0 * math.sin(2 * math.pi * t)]
            internals = stamped(JointState(), k)
            internals.name = list(INTERNALS)
            internals.position = [e, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1e-3,
                                  (10 + k % 100) * 1e-6, 3.0 if t >= 5.0 else 0.0]
            for topic, message, offset in (('/reference', reference, 0), ('/state', state, 1),
                                           ('/controller/internals', internals, 2),
                                           ('/effort', effort, 3)):
                if message is not None:
                    writer.write(topic, serialize_message(message), log + offset * 1000)
            if k == 6 * RATE_HZ:
                event = ParameterEvent(node='/controller')
                change = Parameter(name='kv')
                change.value.type = ParameterType.PARAMETER_DOUBLE
                change.value.double_value = 25.0
                event.changed_parameters = [change]
                writer.write('/parameter_events', serialize_message(event), log + 5000)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp('runs')
    paths = (folder / 'nominal.mcap', folder / 'doubled.mcap')
    write_run(paths[0])
    write_run(paths[1], scale=2.0)
    return paths


def test_metrics_of_a_run_with_known_answers(runs):
    report = analyze(load(runs[0]), window=(0.0, STEP_AT_S))
    assert report['ticks'] == DURATION_S * RATE_HZ and report['outputs'] == ['x']
    assert report['error']['rms_window'][0] == pytest.approx(0.1 / math.sqrt(2), rel=1e-9)
    assert report['error']['peak_window'][0] == pytest.approx(0.1, rel=1e-6)
    t = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    e = np.array([error_at(x, 1.0) for x in t])
    assert report['error']['rms'][0] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
    assert report['error']['peak'][0] == pytest.approx(STEP)
    (step,) = report['disturbances']
    assert step['kind'] == 'step' and step['start_s'] == STEP_AT_S
    assert step['band'] == pytest.approx(0.02 * STEP)
    # 0.2 exp(-tau / 0.5) <= 0.004 from tau = 0.5 ln 50 on; ticks are 1 ms apart.
    assert step['settling_time_s'] == pytest.approx(DECAY_S * math.log(50), abs=1e-3)
    effort = report['effort']
    assert effort['names'] == ['u']
    assert effort['rms'][0] == pytest.approx(math.sqrt(2), rel=1e-9)
    assert effort['peak'][0] == pytest.approx(2.0)
    assert effort['chattering_per_s'][0] == pytest.approx(8.0, rel=2e-3)
    timing = report['timing']
    assert timing['achieved_rate_hz'] == pytest.approx(RATE_HZ)
    assert timing['arrival_rate_hz'] == pytest.approx(RATE_HZ, rel=1e-3)
    assert timing['configured_rate_hz'] == RATE_HZ and timing['stamp_gaps'] == 0
    assert timing['missed_ticks'] == 3
    assert timing['compute_time_us']['p50'] == pytest.approx(59.5)
    assert timing['compute_time_us']['max'] == pytest.approx(109.0)
    (change,) = report['parameter_changes']
    assert change == {'t': pytest.approx(6.0, abs=1e-5), 'node': '/controller', 'name': 'kv',
                      'value': 25.0, 'previous': 20.0}
    wider = analyze(load(runs[0]), band=0.02)
    assert wider['disturbances'][0]['settling_time_s'] == pytest.approx(
        DECAY_S * math.log(STEP / 0.02), abs=1e-3)


def test_references_of_several_points_are_read_point_by_point(runs, tmp_path):
    """A message of several samples gives a row per point, at stamp + time_from_start."""
    chunked = tmp_path / 'chunked.mcap'
    write_run(chunked, chunk=10)
    one, several = (load(path).series['reference'] for path in (runs[0], chunked))
    assert len(several.t) == len(one.t) == DURATION_S * RATE_HZ
    assert np.array_equal(several.t, one.t)
    assert several.values.keys() == one.values.keys()
    for name, values in one.values.items():
        assert np.array_equal(several.values[name], values), name
    # Each with the samples of 10 ticks more, replaced by the next: a row per instant still.
    overlapping = tmp_path / 'overlapping.mcap'
    write_run(overlapping, chunk=10, ahead=10)
    ahead = load(overlapping).series['reference']
    ticks = int(DURATION_S * RATE_HZ)
    assert len(ahead.t) == ticks + 10 and np.all(np.diff(ahead.t) > 0)
    assert np.array_equal(ahead.t[:ticks], one.t)
    for name, values in one.values.items():
        assert np.array_equal(ahead.values[name][:ticks], values), name
    # Decoded from the schema (a big-endian recording), the same rows.
    message = stamped(JointTrajectory(joint_names=['x']), 5)
    for j in range(3):
        message.points.append(reference_point(5 + j))
        message.points[-1].time_from_start.nanosec = j * 1_000_000
    read = replay_load.trajectory_rows(cdr.joint_trajectory(serialize_message(message)))
    decoded = replay_load._from_decoded('reference', message)
    assert [row[0] for row in read] == [row[0] for row in decoded]
    assert [row[0] for row in read] == pytest.approx([0.005, 0.006, 0.007], abs=1e-12)
    for (_, names, arrays), (_, decoded_names, decoded_arrays) in zip(read, decoded):
        assert names == decoded_names == ('x',)
        assert all(np.array_equal(arrays[f], decoded_arrays[f]) for f in arrays)


def test_command_line(runs, tmp_path, capsys):
    assert replay.main(['analyze', str(runs[0]), '--window', '0', '4', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['error']['rms_window'][0] == pytest.approx(0.1 / math.sqrt(2))
    assert replay.main(['analyze', str(runs[0])]) == 0
    table = capsys.readouterr().out
    assert 'rms e[x]' in table and 'settling after step 0.2 at 4 s' in table

    assert replay.main(['info', str(runs[0])]) == 0
    text = capsys.readouterr().out
    for expected in ('/controller/internals', 'sensor_msgs/msg/JointState', '8000 msgs',
                     'kv = 20.0', '/controller  kv: 20.0 -> 25.0', 'step of 0.2 at 4 s'):
        assert expected in text

    assert replay.main(['plot', str(runs[0]), '--out', str(tmp_path / 'fig')]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2
    figures = sorted(p.name for p in (tmp_path / 'fig').iterdir())
    assert figures == ['nominal_run.png', 'nominal_timing.png']
    assert all((tmp_path / 'fig' / name).stat().st_size > 10_000 for name in figures)

    assert replay.main(['compare', str(runs[0]), str(runs[1]), '--out', str(tmp_path / 'cmp'),
                        '--window', '0', '4', '--json']) == 0
    compared = json.loads(capsys.readouterr().out)
    first, second = (r['error']['rms_window'][0] for r in compared['runs'])
    assert second == pytest.approx(2 * first)
    assert (tmp_path / 'cmp' / 'compare.png').stat().st_size > 10_000
    assert replay.main(['compare', str(runs[0]), str(runs[1]), '--out',
                        str(tmp_path / 'cmp')]) == 0
    header = capsys.readouterr().out.splitlines()[0].split()
    assert header == ['metric', 'nominal.mcap', 'doubled.mcap']

    assert replay.main(['analyze', str(tmp_path / 'missing.mcap')]) == 1
    assert 'missing.mcap' in capsys.readouterr().err
    assert replay.main(['analyze', str(runs[0]), '--window', '20', '30']) == 1
    assert 'holds no tick' in capsys.readouterr().err


@pytest.mark.ros
def test_play_reproduces_order_and_timing(tmp_path, ros_env, rclpy_context):
    """
    Played messages arrive in the recorded order of each topic and with the recorded timing.

    DDS orders messages within a topic only: a ``/state`` and an ``/effort`` published a few
    ms apart may be taken by the listener in either order, so the order across topics is
    judged by the timing. Tolerance: each within 25 ms of its recorded time, median 3 ms,
    after removing the one constant offset of the run (the first message's own delivery delay
    is not play's timing).
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    path = tmp_path / 'play.mcap'
    rng = np.random.default_rng(7)
    recorded = []
    with RecordingWriter(path) as writer:
        writer.add_topic('/state', 'sensor_msgs/msg/JointState', [QosProfile()])
        writer.add_topic('/effort', 'sensor_msgs/msg/JointState', [QosProfile()])
        log = WALL0
        for i in range(60):
            log += int(rng.uniform(5e6, 30e6))
            topic = '/state' if rng.random() < 0.6 else '/effort'
            message = stamped(JointState(), i)
            message.name, message.position = ['x'], [float(i)]
            data = serialize_message(message)
            writer.write(topic, data, log)
            recorded.append((topic, data, log))
    node = Node('listener', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    received = []
    for topic in ('/state', '/effort'):
        node.create_subscription(JointState, topic, lambda data, topic=topic: received.append(
            (topic, data, time.monotonic())), 1000, raw=True)
    process = subprocess.Popen([sys.executable, '-m', 'adaptive_rbf_control.replay', 'play',
                                str(path), '--wait-for-subscribers'], env=ros_env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30.0
        while len(received) < len(recorded) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        log_text, _ = process.communicate(timeout=15)
    finally:
        process.kill()
    assert process.returncode == 0, log_text
    for topic in ('/state', '/effort'):
        assert [d for t, d, _ in received if t == topic] == [
            d for t, d, _ in recorded if t == topic], topic
    arrival = {bytes(d): at for _, d, at in received}
    played = np.array([arrival[bytes(d)] for _, d, _ in recorded])
    played -= played[0]
    wanted = np.array([(log - recorded[0][2]) * 1e-9 for _, _, log in recorded])
    offset = played - wanted
    deviation = np.abs(offset - np.median(offset))
    assert np.median(deviation) < 0.003 and deviation.max() < 0.025, deviation


def test_foxglove_layout_plots_recorded_topics():
    from adaptive_rbf_control.nodes.recorder import DEFAULT_TOPICS
    layout = json.loads((Path(__file__).resolve().parents[1] / 'config' /
                         'foxglove_layout.json').read_text())
    recorded = {'/' + t.lstrip('/') for t in DEFAULT_TOPICS}
    assert set(layout['configById']) == {'Plot!tracking', 'Plot!error', 'Plot!effort',
                                         'Plot!internals'}
    for config in layout['configById'].values():
        assert config['paths'] and config['xAxisVal'] == 'timestamp'
        for item in config['paths']:
            topic = item['value'].split('.')[0]
            assert topic in recorded, item['value']

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(
            node['second'])
    assert sorted(leaves(layout['layout'])) == sorted(layout['configById'])
