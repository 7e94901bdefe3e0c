"""The CDR reader of the raw subscriptions gives what rclpy's own deserialization gives."""

import math

from adaptive_rbf_control import cdr
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

names = st.lists(st.text(max_size=12), max_size=4)
doubles = st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), max_size=5)
stamps = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))


def same(a, b):
    """Equal sequences of floats, NaN equal to NaN."""
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                    for x, y in zip(a, b))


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


@pytest.mark.parametrize('reader', [cdr.joint_state, cdr.joint_trajectory, cdr.clock])
def test_another_encoding_is_refused_with_its_header(reader):
    data = bytearray(_state_bytes())
    data[1] = 0x07  # not XCDR1
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        reader(bytes(data))


def test_a_count_beyond_the_end_is_refused_without_allocating():
    data = bytearray(_state_bytes())
    data[24:28] = (2 ** 31).to_bytes(4, 'little')  # the position count
    with pytest.raises(cdr.CdrError, match='past the end'):
        cdr.joint_state(bytes(data))
    assert isinstance(cdr.CdrError('x'), ValueError)
