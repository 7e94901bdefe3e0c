"""
The codec against rclpy's serialization: readers, writers, exact sizes, and a real recording.

rclpy's ``serialize_message`` gives the exact CDR followed by bytes of its size estimate, and
leaves its alignment padding as its buffer held it; so a writer's bytes are compared with
rclpy's outside the padding (:func:`cdr.padding_spans`), up to the exact length, and the rest of
rclpy's bytes is checked to carry nothing of the message.
"""

import array
import math
from pathlib import Path
import struct
import subprocess
import sys

from adaptive_rbf_control import cdr
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, settings, strategies as st
from mcap.reader import make_reader
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ROOT = Path(__file__).resolve().parents[1]
NS_PER_S = 1_000_000_000

# A string of a message stops at a NUL in C, so the strings written hold none.
text = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=12)
names = st.lists(text, max_size=4)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
doubles = st.lists(floats, max_size=5)
stamps = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))
# Integer nanoseconds whose seconds fit a stamp's int32: negative, zero and the largest.
stamp_ns = st.one_of(st.integers(-2 ** 31 * NS_PER_S, 2 ** 31 * NS_PER_S - 1),
                     st.sampled_from([0, -1, -2 ** 31 * NS_PER_S, 2 ** 31 * NS_PER_S - 1]))


def same(a, b):
    """Equal sequences of floats, NaN equal to NaN."""
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                    for x, y in zip(a, b))


def plain(value):
    """Return a message as nested tuples, floats as their bytes (NaN equals NaN)."""
    if hasattr(value, 'get_fields_and_field_types'):
        return tuple(plain(getattr(value, field)) for field in value.get_fields_and_field_types())
    if isinstance(value, (array.array, np.ndarray)):
        return value.tobytes()
    if isinstance(value, (list, tuple)):
        return tuple(plain(item) for item in value)
    if isinstance(value, float):
        return struct.pack('<d', value)
    return value


def type_name(message) -> str:
    """Return ``pkg/msg/Type`` of a message object."""
    module = type(message).__module__.split('.')
    return '%s/msg/%s' % (module[0], type(message).__name__)


def assert_exact(written: bytes, message) -> None:
    """``written`` is ``message``'s exact CDR: rclpy's bytes up to its length, bar padding."""
    kind = type(message)
    name = type_name(message)
    reference = serialize_message(message)
    size = len(written)
    assert size % 4 == 0  # no payload padding needed after it
    assert cdr.serialized_size(name, written) == size
    assert cdr.serialized_size(name, reference) == size
    assert len(reference) >= size
    # The message part: byte for byte, outside the padding rclpy leaves as its buffer held it.
    mask = np.ones(size, dtype=bool)
    for start, end in cdr.padding_spans(name, reference):
        mask[start:end] = False
        assert not any(written[start:end]), 'padding not zeroed'
    assert cdr.padding_spans(name, written) == cdr.padding_spans(name, reference)
    ours = np.frombuffer(written, dtype=np.uint8)
    theirs = np.frombuffer(reference, dtype=np.uint8, count=size)
    assert np.array_equal(ours[mask], theirs[mask])
    # The rest of rclpy's bytes carries nothing: our bytes alone are the whole message, and
    # nothing shorter is.
    assert plain(deserialize_message(written, kind)) == plain(deserialize_message(reference, kind))
    assert plain(deserialize_message(written, kind)) == plain(message)
    with pytest.raises(Exception):
        deserialize_message(written[:-1], kind)


# ------------------------------------------------------------------------------------- readers
@settings(max_examples=300, deadline=None)
@given(stamp=stamps, frame_id=st.text(max_size=9), name=names, position=doubles,
       velocity=doubles, effort=doubles)
def test_joint_state_fields_round_trip(stamp, frame_id, name, position, velocity, effort):
    message = JointState(name=name, position=position, velocity=velocity, effort=effort)
    message.header.stamp.sec, message.header.stamp.nanosec = stamp
    message.header.frame_id = frame_id
    data = serialize_message(message)
    sample = cdr.joint_state(data)
    expected = deserialize_message(data, JointState)  # a string stops at a NUL, in C
    assert (sample.sec, sample.nanosec) == stamp
    assert sample.name == tuple(expected.name)
    for got, sent in zip(sample[3:], (position, velocity, effort)):
        assert same(got, sent)


@settings(max_examples=100, deadline=None)
@given(sequences=st.lists(names, min_size=1, max_size=12), frame_ids=st.lists(
    st.text(max_size=5), min_size=1, max_size=3))
def test_names_read_again_and_interleaved_are_the_messages_own(sequences, frame_ids):
    """The reader keeps the name sequences it read last; a message always gets its own."""
    for index, name in enumerate(sequences * 2):
        message = JointState(name=name)
        message.header.frame_id = frame_ids[index % len(frame_ids)]
        data = serialize_message(message)
        assert cdr.joint_state(data).name == tuple(deserialize_message(data, JointState).name)


point = st.tuples(doubles, doubles, doubles, doubles, stamps)


@settings(max_examples=200, deadline=None)
@given(stamp=stamps, frame_id=st.text(max_size=9), joint_names=names,
       points=st.lists(point, max_size=3))
def test_joint_trajectory_fields_round_trip(stamp, frame_id, joint_names, points):
    message = JointTrajectory(joint_names=joint_names)
    message.header.stamp.sec, message.header.stamp.nanosec = stamp
    message.header.frame_id = frame_id
    for positions, velocities, accelerations, effort, (sec, nanosec) in points:
        item = JointTrajectoryPoint(positions=positions, velocities=velocities,
                                    accelerations=accelerations, effort=effort)
        item.time_from_start.sec, item.time_from_start.nanosec = sec, nanosec
        message.points.append(item)
    data = serialize_message(message)
    sample = cdr.joint_trajectory(data)
    assert (sample.sec, sample.nanosec) == stamp
    assert sample.joint_names == tuple(deserialize_message(data, JointTrajectory).joint_names)
    assert len(sample.points) == len(points)
    for got, sent in zip(sample.points, points):
        assert all(same(a, b) for a, b in zip(got, sent[:4]))
    assert sample.times_from_start == tuple(sec * 1_000_000_000 + nanosec
                                            for *_, (sec, nanosec) in points)


@given(stamp=stamps)
def test_clock_round_trip(stamp):
    message = Clock()
    message.clock.sec, message.clock.nanosec = stamp
    assert cdr.clock(serialize_message(message)) == stamp


def _state_bytes():
    return serialize_message(JointState(name=['x', 'y'], position=[1.0, 2.0],
                                        velocity=[3.0, 4.0], effort=[5.0]))


@pytest.mark.parametrize('cut', [0, 3, 7, 12, 20, 30, 45, 60])
def test_truncated_bytes_are_refused(cut):
    data = _state_bytes()
    with pytest.raises(cdr.CdrError):
        cdr.joint_state(data[:len(data) - cut - 1])
    with pytest.raises(cdr.CdrError):
        cdr.serialized_size('sensor_msgs/msg/JointState', data[:len(data) - cut - 1])


@pytest.mark.parametrize('reader', [cdr.joint_state, cdr.joint_trajectory, cdr.clock])
def test_another_encoding_is_refused_with_its_header(reader):
    data = bytearray(_state_bytes())
    data[1] = 0x07  # not XCDR1
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        reader(bytes(data))


def test_a_count_beyond_the_end_is_refused_without_allocating():
    data = bytearray(_state_bytes())
    data[20:24] = (2 ** 31).to_bytes(4, 'little')  # the count of names
    with pytest.raises(cdr.CdrError, match='past the end'):
        cdr.joint_state(bytes(data))
    with pytest.raises(cdr.CdrError, match='past the end'):
        cdr.serialized_size('sensor_msgs/msg/JointState', bytes(data))
    assert isinstance(cdr.CdrError('x'), ValueError)


def test_a_type_without_a_layout_is_refused():
    with pytest.raises(cdr.CdrError, match='no layout'):
        cdr.serialized_size('std_msgs/msg/String', _state_bytes())
    assert cdr.serialized_size('sensor_msgs/JointState', _state_bytes()) == 100


# ------------------------------------------------------------------------------------- writers
@settings(max_examples=300, deadline=None)
@given(t_ns=stamp_ns, frame_id=text, name=names, data=st.data())
def test_joint_state_writer_is_exact(t_ns, frame_id, name, data):
    position, velocity, effort = (data.draw(doubles) for _ in range(3))
    writer = cdr.JointStateWriter(name, len(position), len(velocity), len(effort), frame_id)
    writer.position[:] = position
    writer.velocity[:] = velocity
    writer.effort[:] = effort
    writer.set_stamp(t_ns)
    message = JointState(name=name, position=position, velocity=velocity, effort=effort)
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
    message.header.frame_id = frame_id
    assert_exact(writer.data(), message)
    assert writer.data() == bytes(writer.buffer)
    assert writer.views == (writer.position, writer.velocity, writer.effort)
    for view, offset, values in zip(writer.views, writer.offsets, (position, velocity, effort)):
        assert np.shares_memory(view, np.frombuffer(writer.buffer, dtype=np.uint8)) or not values
        assert writer.buffer[offset:offset + 8 * len(values)] == np.array(
            values, dtype='<f8').tobytes()
    sample = cdr.joint_state(writer.data())
    assert sample.name == tuple(name) and divmod(t_ns, NS_PER_S) == sample[:2]
    assert all(same(a, b) for a, b in zip(sample[3:], (position, velocity, effort)))


@settings(max_examples=200, deadline=None)
@given(t_ns=stamp_ns, frame_id=text, joint_names=names,
       fields=st.lists(st.sampled_from(cdr.TRAJECTORY_FIELDS), unique=True, max_size=4),
       times_from_start=st.lists(stamp_ns, max_size=4), data=st.data())
def test_joint_trajectory_writer_is_exact(t_ns, frame_id, joint_names, fields, times_from_start,
                                          data):
    shape = (len(times_from_start), len(joint_names), len(fields))
    samples = np.array(data.draw(st.lists(floats, min_size=int(np.prod(shape)),
                                          max_size=int(np.prod(shape)))),
                       dtype=float).reshape(shape)
    writer = cdr.JointTrajectoryWriter(joint_names, fields, times_from_start, frame_id)
    writer.set_points(samples)
    writer.set_stamp(t_ns)
    message = JointTrajectory(joint_names=joint_names)
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
    message.header.frame_id = frame_id
    for k, offset_ns in enumerate(times_from_start):
        sec, nanosec = divmod(offset_ns, NS_PER_S)
        item = JointTrajectoryPoint(time_from_start=Duration(sec=sec, nanosec=nanosec))
        for j, field in enumerate(fields):
            setattr(item, field, samples[k, :, j].tolist())
        message.points.append(item)
    assert_exact(writer.data(), message)
    for k in range(len(times_from_start)):
        for j in range(len(fields)):
            assert writer.views[k][j].tobytes() == samples[k, :, j].tobytes()
    # Point by point gives the same bytes.
    one_by_one = cdr.JointTrajectoryWriter(joint_names, fields, times_from_start, frame_id)
    for k in range(len(times_from_start)):
        one_by_one.set_point(k, samples[k])
    one_by_one.set_stamp(t_ns)
    assert one_by_one.data() == writer.data()
    sample = cdr.joint_trajectory(writer.data())
    assert sample.times_from_start == tuple(times_from_start)


@given(t_ns=stamp_ns)
def test_clock_writer_is_exact(t_ns):
    writer = cdr.ClockWriter()
    writer.set_stamp(t_ns)
    message = Clock()
    message.clock.sec, message.clock.nanosec = divmod(t_ns, NS_PER_S)
    assert_exact(writer.data(), message)
    assert cdr.clock(writer.data()) == divmod(t_ns, NS_PER_S)


@given(data=doubles)
def test_float64_multi_array_writer_is_exact(data):
    """A ros2_control command: the writer's bytes are rclpy's, and read back by the reader."""
    from std_msgs.msg import Float64MultiArray
    writer = cdr.Float64MultiArrayWriter(len(data))
    writer.effort[:] = data
    writer.set_stamp(123)  # no stamp: nothing changes
    assert_exact(writer.data(), Float64MultiArray(data=data))
    assert same(cdr.float64_multi_array(writer.data()), data)


@given(labels=st.lists(text, max_size=3), data=doubles)
def test_float64_multi_array_read_with_a_layout(labels, data):
    """Whatever layout a sender gives (a script's ``ros2 topic pub``), the data is read."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=len(data),
                                                       stride=len(data)) for label in labels],
                              data_offset=len(labels))
    message = Float64MultiArray(layout=layout, data=data)
    assert same(cdr.float64_multi_array(serialize_message(message)), data)


@pytest.mark.parametrize('t_ns', [-2 ** 31 * NS_PER_S - 1, 2 ** 31 * NS_PER_S])
@pytest.mark.parametrize('writer', [cdr.ClockWriter(), cdr.JointStateWriter(['x'], 1)])
def test_a_stamp_beyond_int32_seconds_is_refused(writer, t_ns):
    before = bytes(writer.buffer)
    with pytest.raises(ValueError, match='int32 seconds'):
        writer.set_stamp(t_ns)
    assert bytes(writer.buffer) == before


@pytest.mark.parametrize('make', [
    lambda: cdr.JointStateWriter(['a\x00b']),
    lambda: cdr.JointStateWriter(['a'], frame_id='\x00'),
    lambda: cdr.JointTrajectoryWriter(['a'], ('positions', 'jerk')),
    lambda: cdr.JointTrajectoryWriter(['a'], ('positions', 'positions')),
    lambda: cdr.JointTrajectoryWriter(['a'], times_from_start=[2 ** 31 * NS_PER_S]),
    lambda: cdr.JointStateWriter(['a'], effort=-1),
])
def test_writers_refuse_what_a_message_cannot_hold(make):
    with pytest.raises(ValueError):
        make()


# -------------------------------------------------------------- sizes of what rclpy publishes
key_values = st.lists(st.builds(KeyValue, key=text, value=text), max_size=3)
statuses = st.lists(st.builds(DiagnosticStatus, level=st.sampled_from([b'\x00', b'\x02']),
                              name=text, message=text, hardware_id=text, values=key_values),
                    max_size=3)
parameter_values = st.builds(
    ParameterValue, type=st.integers(0, 9), bool_value=st.booleans(),
    integer_value=st.integers(-2 ** 63, 2 ** 63 - 1), double_value=floats, string_value=text,
    byte_array_value=st.lists(st.binary(min_size=1, max_size=1), max_size=3),
    bool_array_value=st.lists(st.booleans(), max_size=3),
    integer_array_value=st.lists(st.integers(-2 ** 63, 2 ** 63 - 1), max_size=3),
    double_array_value=doubles, string_array_value=names)
parameter_lists = st.lists(st.builds(Parameter, name=text, value=parameter_values), max_size=2)


@settings(max_examples=150, deadline=None)
@given(message=st.one_of(st.builds(DiagnosticArray, status=statuses),
                         st.builds(ParameterEvent, node=text, new_parameters=parameter_lists,
                                   changed_parameters=parameter_lists,
                                   deleted_parameters=parameter_lists)),
       stamp=stamps)
def test_exact_size_of_messages_rclpy_publishes(message, stamp):
    """The diagnostics and parameter events: the shortest prefix that is the whole message."""
    holder = message.header.stamp if hasattr(message, 'header') else message.stamp
    holder.sec, holder.nanosec = stamp
    data = serialize_message(message)
    size = cdr.serialized_size(type_name(message), data)
    kind = type(message)
    assert plain(deserialize_message(data[:size], kind)) == plain(message)
    with pytest.raises(Exception):
        deserialize_message(data[:size - 1], kind)


# ---------------------------------------------------------------------------- a real recording
LOOP_TOPICS = {'/state', '/effort', '/reference', '/controller/internals', '/clock',
               '/diagnostics'}
READERS = {'sensor_msgs/msg/JointState': cdr.joint_state,
           'trajectory_msgs/msg/JointTrajectory': cdr.joint_trajectory,
           'rosgraph_msgs/msg/Clock': cdr.clock}


@pytest.mark.ros
@pytest.mark.parametrize('scenario', [
    'example1_f_g_unknown',  # lockstep: references of many points, /clock
    'two_link',  # two joints, three reference fields (an odd count: uneven strides)
])
def test_every_recorded_message_is_exactly_its_cdr(scenario, ros_env, tmp_path):
    """Nothing after a message's last field but its alignment (at most 3 bytes)."""
    output = tmp_path / 'run.mcap'
    subprocess.run([sys.executable, '-m', 'adaptive_rbf_control.scenario',
                    str(ROOT / 'config' / ('%s.yaml' % scenario)), '--duration', '1',
                    '--record', str(output)], env=ros_env, cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, timeout=180)
    counts = {}
    beyond = []
    with open(output, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            data = message.data
            size = cdr.serialized_size(schema.name, data)
            reader = READERS.get(schema.name)
            if reader is not None:
                reader(data[:size])  # the fields read back from the exact bytes alone
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if not 0 <= len(data) - size <= 3:
                beyond.append((channel.topic, len(data) - size))
    assert LOOP_TOPICS <= set(counts), counts
    assert not beyond, '%d of %d messages carry more than their alignment, e.g. %s' % (
        len(beyond), sum(counts.values()), beyond[:5])
