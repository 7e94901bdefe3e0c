"""
Read the loop's messages from their CDR bytes, as a raw subscription gives them (ROS-free).

A subscription with ``raw=True`` hands its callback the message's bytes; reading the few
fields a node uses from them here, instead of having rclpy build a message object, spares the
Python objects of the message. Measured here (a ``JointTrajectory`` of one point from another
process at 1 kHz, EventsExecutor): about 90 us of the subscriber's thread CPU per message
handled as a message object, about 65 us as bytes read by `joint_trajectory` (which itself
takes about 8 us; rclpy's deserialization about 21 us).

Notes
-----
The bytes are XCDR1, the encoding Fast DDS and Cyclone DDS give ROS 2 messages: a 4-byte
encapsulation header (``00 01`` little endian, ``00 00`` big endian; two option bytes), then
the fields in order, each primitive aligned to its size (8 for float64) counted from the end
of the header. A string is a uint32 length that counts its terminating NUL, then its bytes; a
sequence is a uint32 count, then its elements. Padding bytes are not zeroed (they are
whatever the writer's buffer held), so nothing here compares them.

Bytes that do not parse (another encoding, a message cut short, a count beyond the end)
raise `CdrError`, a ValueError; the nodes count and drop such a message as they drop any other
malformed one.

"""

import struct
from typing import NamedTuple, Tuple

_ORDERS = {b'\x00\x01': '<', b'\x00\x00': '>'}
_UINT32 = {order: struct.Struct(order + 'I') for order in '<>'}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}
_HEADER_SIZE = 4


class CdrError(ValueError):
    """Bytes that are not the XCDR1 encoding of the message type expected."""


class JointStateSample(NamedTuple):
    """The fields of a ``sensor_msgs/JointState``: stamp, names and the three arrays."""

    sec: int
    nanosec: int
    name: Tuple[str, ...]
    position: Tuple[float, ...]
    velocity: Tuple[float, ...]
    effort: Tuple[float, ...]


class TrajectorySample(NamedTuple):
    """
    The fields of a ``trajectory_msgs/JointTrajectory`` the loop uses.

    ``points`` holds, per point, its (positions, velocities, accelerations, effort);
    ``times_from_start`` each point's ``time_from_start`` in integer nanoseconds.
    """

    sec: int
    nanosec: int
    joint_names: Tuple[str, ...]
    points: Tuple[Tuple[Tuple[float, ...], ...], ...]
    times_from_start: Tuple[int, ...]


def _order(data: bytes) -> str:
    order = _ORDERS.get(bytes(data[:2]))
    if order is None:
        raise CdrError('not XCDR1 bytes (encapsulation %r)' % bytes(data[:4]))
    return order


def _count(data: bytes, offset: int, order: str) -> Tuple[int, int]:
    """Read a uint32 at ``offset`` aligned to 4; return it and the offset after it."""
    offset += -(offset - _HEADER_SIZE) % 4
    return _UINT32[order].unpack_from(data, offset)[0], offset + 4


def _string(data: bytes, offset: int, order: str) -> Tuple[str, int]:
    length, offset = _count(data, offset, order)
    end = offset + length
    if length == 0 or end > len(data) or data[end - 1] != 0:
        raise CdrError('a string runs past the end of the message or lacks its NUL')
    try:
        return bytes(data[offset:end - 1]).decode('utf-8'), end
    except UnicodeDecodeError:
        raise CdrError('a string is not UTF-8') from None


def _strings(data: bytes, offset: int, order: str) -> Tuple[Tuple[str, ...], int]:
    count, offset = _count(data, offset, order)
    if count > len(data) - offset:
        raise CdrError('a sequence of %d strings runs past the end of the message' % count)
    values = []
    for _ in range(count):
        value, offset = _string(data, offset, order)
        values.append(value)
    return tuple(values), offset


def _doubles(data: bytes, offset: int, order: str) -> Tuple[Tuple[float, ...], int]:
    count, offset = _count(data, offset, order)
    if not count:
        return (), offset
    offset += -(offset - _HEADER_SIZE) % 8
    end = offset + 8 * count
    if end > len(data):
        raise CdrError('a sequence of %d doubles runs past the end of the message' % count)
    return struct.unpack_from('%s%dd' % (order, count), data, offset), end


def _stamped(data: bytes) -> Tuple[str, int, int, int]:
    """Read the encapsulation and a std_msgs/Header; return order, sec, nanosec, offset."""
    order = _order(data)
    sec, nanosec = _STAMP[order].unpack_from(data, _HEADER_SIZE)
    _, offset = _string(data, _HEADER_SIZE + 8, order)  # frame_id
    return order, sec, nanosec, offset


def joint_state(data: bytes) -> JointStateSample:
    """
    Return the fields of a serialized ``sensor_msgs/JointState``.

    Raises
    ------
    CdrError
        If the bytes are not the XCDR1 encoding of one.

    """
    try:
        order, sec, nanosec, offset = _stamped(data)
        name, offset = _strings(data, offset, order)
        position, offset = _doubles(data, offset, order)
        velocity, offset = _doubles(data, offset, order)
        effort, offset = _doubles(data, offset, order)
    except struct.error:
        raise CdrError('the message ends before its last field') from None
    return JointStateSample(sec, nanosec, name, position, velocity, effort)


def joint_trajectory(data: bytes) -> TrajectorySample:
    """
    Return the stamp, joint names and points of a serialized ``trajectory_msgs/JointTrajectory``.

    Raises
    ------
    CdrError
        If the bytes are not the XCDR1 encoding of one.

    """
    try:
        order, sec, nanosec, offset = _stamped(data)
        joint_names, offset = _strings(data, offset, order)
        count, offset = _count(data, offset, order)
        if count > len(data) - offset:
            raise CdrError('a sequence of %d points runs past the end of the message' % count)
        points = []
        times = []
        stamp = _STAMP[order]
        for _ in range(count):
            fields = []
            for _ in range(4):  # positions, velocities, accelerations, effort
                values, offset = _doubles(data, offset, order)
                fields.append(values)
            offset += -(offset - _HEADER_SIZE) % 4
            seconds, nanoseconds = stamp.unpack_from(data, offset)  # time_from_start
            offset += 8
            points.append(tuple(fields))
            times.append(seconds * 1_000_000_000 + nanoseconds)
    except struct.error:
        raise CdrError('the message ends before its last field') from None
    return TrajectorySample(sec, nanosec, joint_names, tuple(points), tuple(times))


def clock(data: bytes) -> Tuple[int, int]:
    """
    Return (sec, nanosec) of a serialized ``rosgraph_msgs/Clock``.

    Raises
    ------
    CdrError
        If the bytes are not the XCDR1 encoding of one.

    """
    try:
        return tuple(_STAMP[_order(data)].unpack_from(data, _HEADER_SIZE))
    except struct.error:
        raise CdrError('the message ends before its last field') from None
