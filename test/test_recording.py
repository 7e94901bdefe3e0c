"""
The MCAP writer (rosbag2 ``ros2`` profile) and the recorder node.

Unit tests write files with :class:`RecordingWriter` and check them against the rosbag2 storage
rules with mcap's own reader; the ROS tests start a real recorder process, publish to it, stop
it with SIGINT/SIGTERM or SIGKILL, and read what it wrote.
"""

import errno
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from adaptive_rbf_control.recording import durable, metadata, qos
from adaptive_rbf_control.recording.definitions import (
    DEFINITION_SEPARATOR, MessageDefinitions, msg_dependencies)
from adaptive_rbf_control.recording.qos import QosProfile
from adaptive_rbf_control.recording.reader import RecordingReader
from adaptive_rbf_control.recording.writer import RecordingError, RecordingWriter
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}
BAG_KEYS = {'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
            'topics_with_message_count', 'compression_format', 'compression_mode',
            'relative_file_paths', 'files', 'custom_data', 'ros_distro'}
SHARE = Path(sys.prefix) / 'share'


def joint_state(i: int, names=('x',)) -> bytes:
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(i, 1000)
    message.name = list(names)
    message.position = [float(i) + k for k in range(len(names))]
    message.velocity = [0.5 * i] * len(names)
    return serialize_message(message)


def trajectory(i: int) -> bytes:
    message = JointTrajectory()
    message.joint_names = ['x']
    point = JointTrajectoryPoint()
    point.positions, point.velocities, point.accelerations = [0.1 * i], [0.2], [0.3]
    message.points = [point]
    return serialize_message(message)


def msg_text(type_name: str) -> str:
    package, name = type_name.split('/')
    return (SHARE / package / 'msg' / (name + '.msg')).read_text()


def write_sample(path: Path, n: int = 300, **options) -> dict:
    """Write n messages on three topics; return {topic: [bytes, ...]} in order."""
    sent = {'/state': [], '/reference': [], '/clock': []}
    with RecordingWriter(path, **options) as writer:
        writer.add_topic('/state', 'sensor_msgs/msg/JointState', [QosProfile()])
        writer.add_topic('/reference', 'trajectory_msgs/msg/JointTrajectory',
                         [QosProfile(history='unknown', depth=0), QosProfile()])
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [])
        for i in range(n):
            for topic, data in (('/state', joint_state(i)), ('/reference', trajectory(i))):
                writer.write(topic, data, log_time_ns=1_000_000_000 + i * 1_000_000)
                sent[topic].append(data)
            clock = Clock()
            clock.clock.nanosec = i
            data = serialize_message(clock)
            writer.write('/clock', data, log_time_ns=1_000_000_000 + i * 1_000_000 + 1)
            sent['/clock'].append(data)
    return sent


def test_file_follows_the_rosbag2_ros2_profile(tmp_path):
    path = tmp_path / 'run.mcap'
    sent = write_sample(path)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {'sensor_msgs/msg/JointState',
                                'trajectory_msgs/msg/JointTrajectory', 'rosgraph_msgs/msg/Clock'}
        assert {s.encoding for s in schemas.values()} == {'ros2msg'}
        separator = '\n' + '=' * 80 + '\nMSG: '
        assert schemas['sensor_msgs/msg/JointState'].data.decode() == (
            msg_text('sensor_msgs/JointState') + separator + 'std_msgs/Header\n'
            + msg_text('std_msgs/Header') + separator + 'builtin_interfaces/Time\n'
            + msg_text('builtin_interfaces/Time'))
        trajectory_text = schemas['trajectory_msgs/msg/JointTrajectory'].data.decode()
        assert re.findall(r'^MSG: (.*)$', trajectory_text, re.M) == [
            'std_msgs/Header', 'builtin_interfaces/Time', 'trajectory_msgs/JointTrajectoryPoint',
            'builtin_interfaces/Duration']
        assert trajectory_text.startswith(msg_text('trajectory_msgs/JointTrajectory'))

        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(sent)
        for topic, channel in channels.items():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', channel.metadata['topic_type_hash'])
            type_name = summary.schemas[channel.schema_id].name
            description = SHARE / (type_name + '.json')
            assert channel.metadata['topic_type_hash'] in description.read_text()
            profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert isinstance(profiles, list)
            for profile in profiles:
                assert set(profile) == QOS_KEYS
                for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
                    assert set(profile[key]) == {'sec', 'nsec'}
                    assert profile[key] == {'sec': 9223372036, 'nsec': 854775807}
        assert len(yaml.safe_load(channels['/reference'].metadata['offered_qos_profiles'])) == 2
        assert yaml.safe_load(channels['/clock'].metadata['offered_qos_profiles']) == []
        assert yaml.safe_load(channels['/state'].metadata['offered_qos_profiles'])[0][
            'history'] == 'keep_last'

        n = sum(len(v) for v in sent.values())
        assert summary.statistics.message_count == n
        assert summary.statistics.channel_message_counts == {
            c.id: len(sent[c.topic]) for c in summary.channels.values()}
        assert summary.chunk_indexes and all(
            i.compression == 'zstd' and i.message_index_length > 0
            for i in summary.chunk_indexes)

        received = {topic: [] for topic in sent}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            received[channel.topic].append(message.data)
            if channel.topic == '/reference':
                assert decoded.points[0].accelerations == [0.3]
        assert received == sent

        metadata = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert len(metadata) == 1 and set(metadata[0].metadata) == {'serialized_metadata'}
        bag = yaml.safe_load(metadata[0].metadata['serialized_metadata'])
        assert set(bag) == BAG_KEYS
        assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
        assert bag['message_count'] == n and bag['ros_distro']
        assert bag['starting_time'] == {'nanoseconds_since_epoch': 1_000_000_000}
        assert bag['duration'] == {'nanoseconds': 299 * 1_000_000 + 1}
        assert bag['relative_file_paths'] == ['run.mcap']
        counts = {t['topic_metadata']['name']: t['message_count']
                  for t in bag['topics_with_message_count']}
        assert counts == {topic: len(v) for topic, v in sent.items()}
        for topic in bag['topics_with_message_count']:
            meta = topic['topic_metadata']
            assert set(meta) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                                 'type_description_hash'}
            assert meta['serialization_format'] == 'cdr'
            assert all(set(p) == QOS_KEYS for p in meta['offered_qos_profiles'])


def test_chunks_are_bounded_and_time_closed(tmp_path):
    now = [0.0]
    path = tmp_path / 'chunks.mcap'
    writer = RecordingWriter(path, chunk_size=4096, chunk_duration_s=0.5,
                             clock=lambda: now[0])
    writer.add_topic('/state', 'sensor_msgs/msg/JointState')
    data = joint_state(1)
    for i in range(200):
        writer.write('/state', data, log_time_ns=i)
    size = path.stat().st_size
    writer.write('/state', data, log_time_ns=200)
    assert path.stat().st_size == size and not writer.poll()
    now[0] = 0.6
    assert writer.poll() and path.stat().st_size > size
    writer.close()
    with open(path, 'rb') as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    biggest_record = len(data) + 31
    # The schema and channel records travel in the first chunk.
    first_extra = len(MessageDefinitions().full_text('sensor_msgs/msg/JointState')) + 600
    assert indexes[0].uncompressed_size <= 4096 + biggest_record + first_extra
    assert all(i.uncompressed_size <= 4096 + biggest_record for i in indexes[1:])


def test_a_file_cut_short_gives_back_every_finished_chunk(tmp_path):
    path = tmp_path / 'cut.mcap'
    writer = RecordingWriter(path, chunk_size=2048)
    writer.add_topic('/state', 'sensor_msgs/msg/JointState')
    sent = [joint_state(i) for i in range(500)]
    for i, data in enumerate(sent):
        writer.write('/state', data, log_time_ns=i)
    # The writer is never closed: this is the file a SIGKILL leaves (open chunk not written).
    whole = path.read_bytes()
    per_chunk = 2048 // (len(sent[0]) + 31) + 1
    got = [m.data for m in RecordingReader(path).messages()]
    assert got == sent[:len(got)] and len(sent) - len(got) <= per_chunk
    with pytest.raises(Exception):
        with open(path, 'rb') as stream:
            list(make_reader(stream).iter_messages())
    # Cut anywhere: what is read is always a prefix, lacking at most the chunk cut through.
    for cut in range(9, len(whole), 677):
        (tmp_path / 'part.mcap').write_bytes(whole[:cut])
        reader = RecordingReader(tmp_path / 'part.mcap')
        got = [m.data for m in reader.messages()]
        assert not reader.complete and got == sent[:len(got)]
        assert len(got) * (len(sent[0]) + 31) >= cut - 2 * 2048 - 2000
    writer.close()


def test_unwritable_paths_fail_at_start_naming_the_path(tmp_path):
    afile = tmp_path / 'afile'
    afile.write_text('x')
    for path in (afile / 'run.mcap', tmp_path):
        with pytest.raises(RecordingError) as caught:
            RecordingWriter(path)
        assert str(path) in str(caught.value) and 'cannot create' in str(caught.value)
    with pytest.raises(RecordingError, match='exists'):
        RecordingWriter(afile)
    RecordingWriter(afile, overwrite=True).close()
    if os.path.exists('/dev/full'):
        with pytest.raises(RecordingError) as caught:
            RecordingWriter('/dev/full')
        assert caught.value.errno == errno.ENOSPC and '/dev/full' in str(caught.value)


def test_a_full_disk_while_recording_is_a_clear_error(tmp_path, monkeypatch):
    path = tmp_path / 'full.mcap'
    writer = RecordingWriter(path, chunk_size=1024)
    writer.add_topic('/state', 'sensor_msgs/msg/JointState')

    def no_space(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(durable.os, 'write', no_space)
    with pytest.raises(RecordingError) as caught:
        for i in range(100):
            writer.write('/state', joint_state(i), log_time_ns=i)
    assert caught.value.errno == errno.ENOSPC
    assert str(path) in str(caught.value) and 'No space' in str(caught.value)


def test_options_are_checked():
    with pytest.raises(ValueError, match='chunk_size must be'):
        RecordingWriter('/tmp/never.mcap', chunk_size=10)
    with pytest.raises(ValueError, match='chunk_duration_s must be'):
        RecordingWriter('/tmp/never.mcap', chunk_duration_s=0.0)
    with pytest.raises(ValueError, match='compression must be one of'):
        RecordingWriter('/tmp/never.mcap', compression='gzip')
    with pytest.raises(ValueError, match='reliability must be one of'):
        QosProfile(reliability='sure')
    assert not os.path.exists('/tmp/never.mcap')


def test_qos_yaml_and_dependencies():
    profiles = [QosProfile(), QosProfile(history='keep_all', depth=0, durability='transient_local',
                                         deadline_ns=1_500_000_000)]
    text = qos.qos_profiles_to_yaml(profiles)
    assert qos.qos_profiles_from_yaml(text) == profiles
    assert yaml.safe_load(text)[1]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    deps = msg_dependencies(
        '# a comment Foo bar\nHeader h\nstd_msgs/String[] s\nuint8 K=1\nstring<=5 n\n'
        'Point[<=3] p\n', 'geometry_msgs')
    assert deps == ['geometry_msgs/Header', 'geometry_msgs/Point', 'std_msgs/String']
    text = MessageDefinitions().full_text('rcl_interfaces/msg/ParameterEvent')
    assert text.count(DEFINITION_SEPARATOR) == 3
    assert re.findall('^MSG: (.*)$', text, re.M) == [
        'builtin_interfaces/Time', 'rcl_interfaces/Parameter', 'rcl_interfaces/ParameterValue']


def test_parameter_records_round_trip():
    values = {'kv': 20.0, 'rbf.neurons': 30, 'lambda': [15.0, 2.0], 'law': 'theorem2',
              'rbf.normalised': False}
    data = metadata.parameters_record('/controller', values, 42)
    assert set(data) == {'node', 'log_time_ns', 'params_file'}
    assert yaml.safe_load(data['params_file'])['/controller']['ros__parameters']['rbf'] == {
        'neurons': 30, 'normalised': False}
    assert metadata.parse_parameters_record(data) == ('/controller', 42, values)


@pytest.mark.parametrize('offers, reliability, durability', [
    ([], 'best_effort', 'volatile'),
    ([QosProfile()], 'reliable', 'volatile'),
    ([QosProfile(), QosProfile(reliability='best_effort')], 'best_effort', 'volatile'),
    ([QosProfile(durability='transient_local')] * 2, 'reliable', 'transient_local'),
    ([QosProfile(durability='transient_local'), QosProfile()], 'reliable', 'volatile'),
])
def test_the_recorder_asks_for_what_every_publisher_offers(offers, reliability, durability):
    """rosbag2's adapt_request_to_offers, and the rclpy profile the node subscribes with."""
    request = qos.adapted_request(offers, depth=7)
    assert (request.history, request.depth) == ('keep_last', 7)
    assert (request.reliability, request.durability) == (reliability, durability)
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    profile = qos.to_rclpy(request)
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == 7
    assert profile.reliability == ReliabilityPolicy[reliability.upper()]
    assert profile.durability == DurabilityPolicy[durability.upper()]
    back = qos.QosProfile.from_rclpy(profile)
    assert (back.history, back.depth, back.reliability, back.durability) == (
        'keep_last', 7, reliability, durability)
    played = qos.playback_profile(offers)
    every_best_effort = bool(offers) and all(o.reliability == 'best_effort' for o in offers)
    assert played.reliability == ('best_effort' if every_best_effort else 'reliable')
    assert (played.durability, played.depth) == (durability, 1000)


@pytest.mark.parametrize('kind, field, value, expected', [
    (1, 'bool_value', True, True), (2, 'integer_value', 3, 3), (3, 'double_value', 2.5, 2.5),
    (4, 'string_value', 'tanh', 'tanh'), (5, 'byte_array_value', [b'\x01', b'\x02'], [1, 2]),
    (6, 'bool_array_value', [True, False], [True, False]),
    (7, 'integer_array_value', [1, 2], [1, 2]), (8, 'double_array_value', [1.5], [1.5]),
    (9, 'string_array_value', ['a', 'b'], ['a', 'b']), (0, 'bool_value', False, None),
])
def test_parameter_values_of_the_services_and_of_parameter_events(kind, field, value, expected):
    """The recorder (rclpy messages) and replay (mcap_ros2's decoded ones) read them alike."""
    from rcl_interfaces.msg import ParameterValue
    message = ParameterValue(type=kind)
    setattr(message, field, value)
    assert metadata.parameter_value(message) == expected
    decoded = DecoderFactory().decoder_for('cdr', schema_of('rcl_interfaces/msg/ParameterValue'))
    assert metadata.parameter_value(decoded(serialize_message(message))) == expected


def schema_of(type_name: str):
    """Return an mcap Schema of ``type_name`` as the writer stores it."""
    from mcap.records import Schema
    return Schema(id=1, name=type_name, encoding='ros2msg',
                  data=MessageDefinitions().full_text(type_name).encode())


# ---------------------------------------------------------------------------------------------
# A real recorder process.

def start_recorder(env: dict, output: Path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, '-m', 'adaptive_rbf_control.nodes.recorder', '--ros-args',
               '-p', 'output:=%s' % output, '-p', 'discovery_timeout_s:=3.0']
    for item in extra:
        command += ['-p', item]
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


class Loop:
    """A stand-in for the control loop: publishes the loop's topics and has parameters."""

    def __init__(self, context) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.node = Node('loop', context=context)
        self.node.declare_parameter('kv', 20.0)
        self.node.declare_parameter('rbf.neurons', 30)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.publishers = {
            'state': self.node.create_publisher(JointState, 'state', 100),
            'effort': self.node.create_publisher(JointState, 'effort', 100),
            'controller/internals': self.node.create_publisher(
                JointState, 'controller/internals', 100),
            'reference': self.node.create_publisher(JointTrajectory, 'reference', 100),
        }
        self.sent = {'/' + name: [] for name in self.publishers}
        self.sent_at = {'/' + name: [] for name in self.publishers}

    def wait_for(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, 'timed out waiting for ' + what
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_recorder(self, process: subprocess.Popen) -> None:
        self.wait_for(lambda: process.poll() is not None or all(
            p.get_subscription_count() > 0 for p in self.publishers.values()), 20.0,
            'the recorder to subscribe')
        assert process.poll() is None, process.stdout.read()

    def publish(self, count: int, period_s: float = 0.002) -> None:
        for i in range(count):
            for name, publisher in self.publishers.items():
                data = trajectory(i) if name == 'reference' else joint_state(
                    i, ('e', 'r', 'u1') if name == 'controller/internals' else ('x',))
                publisher.publish(data)
                self.sent['/' + name].append(data)
                self.sent_at['/' + name].append(time.monotonic())
            self.executor.spin_once(timeout_sec=period_s)

    def wait_acked(self) -> None:
        from rclpy.duration import Duration
        for publisher in self.publishers.values():
            assert publisher.wait_for_all_acked(Duration(seconds=5.0))


class _Backlog:
    """An executor whose ``spin_once`` delivers one queued message per call, on a fake clock."""

    def __init__(self, recorder, messages: int, step_s: float, publishing: bool = False):
        self.recorder, self.left, self.step_s, self.publishing = recorder, messages, step_s, \
            publishing
        self.now = 100.0
        self.taken = 0

    def spin_once(self, timeout_sec: float) -> None:
        if self.left > 0 or self.publishing:
            self.now += self.step_s
            self.left -= 1
            self.taken += 1
            self.recorder.last_message = self.now
        else:
            self.now += timeout_sec


@pytest.mark.parametrize('messages, publishing, taken', [
    (0, False, 0), (5000, False, 5000), (10 ** 6, True, None)],
    ids=['nothing-left', 'a-backlog-longer-than-the-quiet-time', 'a-publisher-that-goes-on'])
def test_recorder_drains_its_backlog_after_a_stop(messages, publishing, taken):
    """After a stop the recorder takes what is queued until DDS is quiet, bounded in time."""
    from adaptive_rbf_control.nodes import recorder as recorder_node

    class Recorder:
        failure = None
        last_message = 0.0

    recorder = Recorder()
    executor = _Backlog(recorder, messages, 1e-4, publishing)
    started = executor.now
    recorder_node.drain(executor, recorder, clock=lambda: executor.now)
    if taken is not None:
        assert executor.taken == taken
        assert executor.now - started <= messages * 1e-4 + 3 * recorder_node.DRAIN_QUIET_S
    else:
        assert executor.now - started <= recorder_node.DRAIN_MAX_S + 1e-3


@pytest.mark.ros
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_finishes_the_file_on_a_signal(tmp_path, ros_env, rclpy_context, signum):
    from rclpy.parameter import Parameter
    output = tmp_path / 'run.mcap'
    process = start_recorder(ros_env, output, 'chunk_size:=8192')
    try:
        loop = Loop(rclpy_context)
        loop.wait_for_recorder(process)
        loop.publish(100)
        loop.node.set_parameters([Parameter('kv', value=25.0)])
        loop.publish(100)
        loop.wait_acked()
        process.send_signal(signum)
        log, _ = process.communicate(timeout=15)
    finally:
        process.kill()
    assert process.returncode == 0, log
    with open(output, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        received = {topic: [] for topic in loop.sent}
        events = []
        for _, channel, message in reader.iter_messages():
            if channel.topic in received:
                received[channel.topic].append(message.data)
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=['/parameter_events']):
            events += [(decoded.node, p.name, p.value.double_value)
                       for p in decoded.changed_parameters]
        assert received == loop.sent
        assert ('/loop', 'kv', 25.0) in events
        parameters = [metadata.parse_parameters_record(m.metadata)
                      for m in reader.iter_metadata() if m.name == 'parameters']
        by_node = {node: values for node, _, values in parameters}
        assert by_node['/loop']['kv'] == 20.0 and by_node['/loop']['rbf.neurons'] == 30
        assert by_node['/recorder']['output'] == str(output)
        assert [m.name for m in reader.iter_metadata()].count('rosbag2') == 1


@pytest.mark.ros
def test_recorder_killed_loses_at_most_the_open_chunk(tmp_path, ros_env, rclpy_context):
    chunk_size, chunk_duration_s = 8192, 0.5
    output = tmp_path / 'killed.mcap'
    process = start_recorder(ros_env, output, 'chunk_size:=%d' % chunk_size,
                             'chunk_duration_s:=%.1f' % chunk_duration_s)
    try:
        loop = Loop(rclpy_context)
        loop.wait_for_recorder(process)
        loop.publish(600)
        loop.wait_acked()
        killed_at = time.monotonic()
        process.kill()
        process.communicate(timeout=10)
    finally:
        process.kill()
    assert process.returncode == -signal.SIGKILL
    reader = RecordingReader(output)
    received = {topic: [] for topic in loop.sent}
    for message in reader.messages():
        if message.topic in received:
            received[message.topic].append(message.data)
    assert not reader.complete
    lost_bytes = 0
    # The stated bound: the open chunk, at most chunk_size bytes (plus the message that closed
    # it) and at most chunk_duration_s + the 0.1 s polling period of messages.
    age_bound = chunk_duration_s + 0.1 + 0.3  # + delivery latency on a loaded machine
    for topic, sent in loop.sent.items():
        got = received[topic]
        assert got == sent[:len(got)], topic
        lost_bytes += sum(len(d) + 31 for d in sent[len(got):])
        for data, at in zip(sent[len(got):], loop.sent_at[topic][len(got):]):
            assert killed_at - at < age_bound, '%s lost a message %.2f s old' % (
                topic, killed_at - at)
    biggest = max(len(d) + 31 for sent in loop.sent.values() for d in sent)
    assert lost_bytes <= chunk_size + biggest
    assert sum(len(v) for v in received.values()) > 0


@pytest.mark.ros
def test_recorder_refuses_an_unwritable_output_at_start(tmp_path, ros_env):
    blocker = tmp_path / 'not_a_directory'
    blocker.write_text('')
    output = blocker / 'run.mcap'
    process = start_recorder(ros_env, output)
    log, _ = process.communicate(timeout=20)
    assert process.returncode == 1
    assert 'cannot create the recording %s' % output in log
