"""
The loop's messages as CDR bytes: read, written and measured, offsets from the layout (ROS-free).

Readers take the bytes a ``raw=True`` subscription (or a recording) gives and return the fields::

    sample = cdr.joint_state(data)          # JointStateSample(sec, nanosec, name, position, ...)
    sample = cdr.joint_trajectory(data)     # TrajectorySample(..., points, times_from_start)
    sec, nanosec = cdr.clock(data)
    values = cdr.float64_multi_array(data)  # a ros2_control command's data

Writers keep one message's exact bytes, with writable float64 views of its arrays::

    out = cdr.JointStateWriter(['u'], effort=1)
    out.effort[:] = u
    out.set_stamp(t_ns)
    publisher.publish(out.data())

:class:`JointTrajectoryWriter`, :class:`Float64MultiArrayWriter` and :class:`ClockWriter` do
the same for the reference, a ros2_control command and ``/clock``. :func:`serialized_size`
gives the exact length of a message from its bytes (the end of its last field) for the types
in :data:`LAYOUTS`; :func:`padding_spans` where its alignment padding lies. Bytes that do
not parse raise :class:`CdrError`, a ValueError.
"""

import struct
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from adaptive_rbf_control.timebase import NS_PER_S
import numpy as np

#: The encapsulation header of what the writers write: XCDR1 (plain CDR), little endian.
ENCAPSULATION = b'\x00\x01\x00\x00'

_ORDERS = {b'\x00\x01': '<', b'\x00\x00': '>'}
_UINT32 = {order: struct.Struct(order + 'I') for order in '<>'}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}
_HEADER_SIZE = 4

#: The float64[] fields of a ``trajectory_msgs/JointTrajectoryPoint``, in the message's order.
TRAJECTORY_FIELDS = ('positions', 'velocities', 'accelerations', 'effort')

# The size (and alignment) of each primitive type of the message definitions.
_PRIMITIVES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2,
               'uint16': 2, 'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8,
               'float64': 8}

#: The layouts :func:`serialized_size` knows: per type, its fields as (name, type), where a type
#: is a primitive, ``string``, another type of this table, or ``(type,)`` for a sequence of it.
LAYOUTS: Dict[str, Tuple[Tuple[str, object], ...]] = {
    'builtin_interfaces/msg/Time': (('sec', 'int32'), ('nanosec', 'uint32')),
    'builtin_interfaces/msg/Duration': (('sec', 'int32'), ('nanosec', 'uint32')),
    'std_msgs/msg/Header': (('stamp', 'builtin_interfaces/msg/Time'), ('frame_id', 'string')),
    'rosgraph_msgs/msg/Clock': (('clock', 'builtin_interfaces/msg/Time'),),
    'sensor_msgs/msg/JointState': (
        ('header', 'std_msgs/msg/Header'), ('name', ('string',)), ('position', ('float64',)),
        ('velocity', ('float64',)), ('effort', ('float64',))),
    'trajectory_msgs/msg/JointTrajectoryPoint': tuple(
        (field, ('float64',)) for field in TRAJECTORY_FIELDS) + (
        ('time_from_start', 'builtin_interfaces/msg/Duration'),),
    'trajectory_msgs/msg/JointTrajectory': (
        ('header', 'std_msgs/msg/Header'), ('joint_names', ('string',)),
        ('points', ('trajectory_msgs/msg/JointTrajectoryPoint',))),
    'std_msgs/msg/MultiArrayDimension': (
        ('label', 'string'), ('size', 'uint32'), ('stride', 'uint32')),
    'std_msgs/msg/MultiArrayLayout': (
        ('dim', ('std_msgs/msg/MultiArrayDimension',)), ('data_offset', 'uint32')),
    'std_msgs/msg/Float64MultiArray': (
        ('layout', 'std_msgs/msg/MultiArrayLayout'), ('data', ('float64',))),
    'diagnostic_msgs/msg/KeyValue': (('key', 'string'), ('value', 'string')),
    'diagnostic_msgs/msg/DiagnosticStatus': (
        ('level', 'byte'), ('name', 'string'), ('message', 'string'),
        ('hardware_id', 'string'), ('values', ('diagnostic_msgs/msg/KeyValue',))),
    'diagnostic_msgs/msg/DiagnosticArray': (
        ('header', 'std_msgs/msg/Header'),
        ('status', ('diagnostic_msgs/msg/DiagnosticStatus',))),
    'rcl_interfaces/msg/ParameterValue': (
        ('type', 'uint8'), ('bool_value', 'bool'), ('integer_value', 'int64'),
        ('double_value', 'float64'), ('string_value', 'string'),
        ('byte_array_value', ('byte',)), ('bool_array_value', ('bool',)),
        ('integer_array_value', ('int64',)), ('double_array_value', ('float64',)),
        ('string_array_value', ('string',))),
    'rcl_interfaces/msg/Parameter': (
        ('name', 'string'), ('value', 'rcl_interfaces/msg/ParameterValue')),
    'rcl_interfaces/msg/ParameterEvent': (
        ('stamp', 'builtin_interfaces/msg/Time'), ('node', 'string'),
        ('new_parameters', ('rcl_interfaces/msg/Parameter',)),
        ('changed_parameters', ('rcl_interfaces/msg/Parameter',)),
        ('deleted_parameters', ('rcl_interfaces/msg/Parameter',))),
}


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


# ------------------------------------------------------------------------------------ reading
def _align(offset: int, size: int) -> int:
    """Return ``offset`` moved on to a multiple of ``size`` counted from the header's end."""
    return offset + -(offset - _HEADER_SIZE) % size


def _order(data: bytes) -> str:
    order = _ORDERS.get(bytes(data[:2]))
    if order is None:
        raise CdrError('not XCDR1 bytes (encapsulation %r)' % bytes(data[:4]))
    return order


def _count(data: bytes, offset: int, order: str) -> Tuple[int, int]:
    """Read a uint32 at ``offset`` aligned to 4; return it and the offset after it."""
    offset = _align(offset, 4)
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


#: The string sequences read last, as (byte order, their bytes, the strings), newest last.
_RECENT_STRINGS: List[Tuple[str, bytes, Tuple[str, ...]]] = []
_RECENT_STRINGS_KEPT = 8


def _strings(data: bytes, offset: int, order: str) -> Tuple[Tuple[str, ...], int]:
    offset = _align(offset, 4)
    for kept_order, raw, values in reversed(_RECENT_STRINGS):
        end = offset + len(raw)
        if kept_order == order and data[offset:end] == raw:
            return values, end
    start = offset
    count, offset = _count(data, offset, order)
    if count > len(data) - offset:
        raise CdrError('a sequence of %d strings runs past the end of the message' % count)
    values = []
    for _ in range(count):
        value, offset = _string(data, offset, order)
        values.append(value)
    values = tuple(values)
    _RECENT_STRINGS.append((order, bytes(data[start:offset]), values))
    del _RECENT_STRINGS[:-_RECENT_STRINGS_KEPT]
    return values, offset


def _doubles(data: bytes, offset: int, order: str) -> Tuple[Tuple[float, ...], int]:
    count, offset = _count(data, offset, order)
    if not count:
        return (), offset  # an empty sequence is not aligned for its elements
    offset = _align(offset, 8)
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
            for _ in TRAJECTORY_FIELDS:
                values, offset = _doubles(data, offset, order)
                fields.append(values)
            offset = _align(offset, 4)
            seconds, nanoseconds = stamp.unpack_from(data, offset)  # time_from_start
            offset += 8
            points.append(tuple(fields))
            times.append(seconds * NS_PER_S + nanoseconds)
    except struct.error:
        raise CdrError('the message ends before its last field') from None
    return TrajectorySample(sec, nanosec, joint_names, tuple(points), tuple(times))


def float64_multi_array(data: bytes) -> Tuple[float, ...]:
    """
    Return the ``data`` of a serialized ``std_msgs/Float64MultiArray`` (its layout skipped).

    Raises
    ------
    CdrError
        If the bytes are not the XCDR1 encoding of one.

    """
    try:
        order = _order(data)
        offset = _skip(('std_msgs/msg/MultiArrayDimension',), data, _HEADER_SIZE, order, None)
        offset = _align(offset, 4) + 4  # layout.data_offset
        values, _ = _doubles(data, offset, order)
    except struct.error:
        raise CdrError('the message ends before its last field') from None
    return values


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


# ------------------------------------------------------------------------------------- sizes
def _layout(type_name: str) -> Tuple[Tuple[str, object], ...]:
    package, _, name = type_name.rpartition('/')
    if not package.endswith('/msg'):
        type_name = '%s/msg/%s' % (package, name)
    try:
        return LAYOUTS[type_name]
    except KeyError:
        raise CdrError('no layout for the type %r' % type_name) from None


def _skip(kind, data: bytes, offset: int, order: str, padding: Optional[list]) -> int:
    """Return the offset after one value of ``kind`` at ``offset``; note padding skipped."""
    if isinstance(kind, tuple):  # a sequence
        count, offset = _skip_count(data, offset, order, padding)
        element = kind[0]
        size = _PRIMITIVES.get(element)
        if size is None:
            if count > len(data) - offset:  # every element takes at least a byte
                raise CdrError('a sequence of %d runs past the end of the message' % count)
            for _ in range(count):
                offset = _skip(element, data, offset, order, padding)
            return offset
        if count:
            offset = _pad(offset, size, padding)
        offset += size * count
    elif kind == 'string':
        length, offset = _skip_count(data, offset, order, padding)
        if length == 0:
            raise CdrError('a string lacks its NUL')
        offset += length
    elif kind in _PRIMITIVES:
        size = _PRIMITIVES[kind]
        offset = _pad(offset, size, padding) + size
    else:
        for _, field in _layout(kind):
            offset = _skip(field, data, offset, order, padding)
    if offset > len(data):
        raise CdrError('the message ends before its last field')
    return offset


def _pad(offset: int, size: int, padding: Optional[list]) -> int:
    aligned = _align(offset, size)
    if padding is not None and aligned > offset:
        padding.append((offset, aligned))
    return aligned


def _skip_count(data: bytes, offset: int, order: str,
                padding: Optional[list]) -> Tuple[int, int]:
    offset = _pad(offset, 4, padding)
    try:
        return _UINT32[order].unpack_from(data, offset)[0], offset + 4
    except struct.error:
        raise CdrError('the message ends before its last field') from None


def _walk(type_name: str, data: bytes, padding: Optional[list]) -> int:
    return _skip(type_name, data, _HEADER_SIZE, _order(data), padding)


def serialized_size(type_name: str, data: bytes) -> int:
    """
    Return the exact length of the serialized message in ``data``: the end of its last field.

    Parameters
    ----------
    type_name : str
        One of :data:`LAYOUTS` (``pkg/msg/Type``; ``pkg/Type`` is read as the same).
    data : bytes
        The message's bytes, encapsulation header first; what follows its last field (a
        writer's padding or buffer) is not read.

    Raises
    ------
    CdrError
        If the bytes end before the message does, or the type is not in :data:`LAYOUTS`.

    """
    return _walk(type_name, data, None)


def padding_spans(type_name: str, data: bytes) -> List[Tuple[int, int]]:
    """
    Return the alignment padding inside the message in ``data``, as (start, end) byte spans.

    Writers of other origins (rclpy, Fast DDS) leave whatever their buffer held there; the
    writers of this module write zeros.

    Raises
    ------
    CdrError
        As :func:`serialized_size`.

    """
    spans: List[Tuple[int, int]] = []
    _walk(type_name, data, spans)
    return spans


# ------------------------------------------------------------------------------------ writing
class _Encoder:
    """Appends fields to XCDR1 little-endian bytes, aligned, and says where each went."""

    def __init__(self) -> None:
        self.buffer = bytearray(ENCAPSULATION)

    def align(self, size: int) -> int:
        self.buffer += bytes(-(len(self.buffer) - _HEADER_SIZE) % size)
        return len(self.buffer)

    def pack(self, fmt: str, size: int, *values) -> int:
        offset = self.align(size)
        self.buffer += struct.pack('<' + fmt, *values)
        return offset

    def string(self, text: str) -> None:
        encoded = text.encode('utf-8')
        if b'\x00' in encoded:
            raise ValueError('a string of a message cannot hold a NUL (got %r)' % text)
        self.pack('I', 4, len(encoded) + 1)
        self.buffer += encoded + b'\x00'

    def strings(self, texts: Sequence[str]) -> None:
        self.pack('I', 4, len(texts))
        for text in texts:
            self.string(text)

    def float64s(self, count: int) -> int:
        """Append a float64[] of ``count`` zeros; return the offset of its first element."""
        if count < 0:
            raise ValueError('an array cannot have %d elements' % count)
        self.pack('I', 4, count)
        if count:
            self.align(8)
        offset = len(self.buffer)
        self.buffer += bytes(8 * count)
        return offset

    def time(self, t_ns: int) -> int:
        return self.pack('iI', 4, *_sec_nanosec(t_ns))


def _sec_nanosec(t_ns: int) -> Tuple[int, int]:
    sec, nanosec = divmod(t_ns, NS_PER_S)
    if not -2 ** 31 <= sec < 2 ** 31:
        raise ValueError('%d ns is beyond the int32 seconds of a stamp' % t_ns)
    return sec, nanosec


def _view(buffer: bytearray, offset: int, count: int) -> np.ndarray:
    return np.frombuffer(buffer, dtype='<f8', count=count, offset=offset)


class _Writer:
    """What the writers share: the bytes, the stamp (the first field) and ``data()``."""

    _pack_stamp = struct.Struct('<iI').pack_into

    def __init__(self, encoder: _Encoder) -> None:
        #: The message's exact bytes: nothing after its last field.
        self.buffer = encoder.buffer

    def set_stamp(self, t_ns: int) -> None:
        """
        Write the stamp (sec, nanosec) of the integer nanoseconds ``t_ns``.

        Raises
        ------
        ValueError
            If its seconds are beyond an int32.

        """
        try:
            self._pack_stamp(self.buffer, _HEADER_SIZE, *divmod(t_ns, NS_PER_S))
        except struct.error:
            raise ValueError('%d ns is beyond the int32 seconds of a stamp' % t_ns) from None

    def data(self) -> bytes:
        """Return the message's bytes, the exact bytes to publish."""
        return bytes(self.buffer)


class JointStateWriter(_Writer):
    """
    A ``sensor_msgs/JointState`` kept as its exact CDR: names fixed, stamp and values written.

    Parameters
    ----------
    names : sequence of str
        The joint names.
    position, velocity, effort : int
        The sizes of the three arrays (zeros until written).
    frame_id : str
        The header's frame_id.

    Attributes
    ----------
    buffer : bytearray
        The message's bytes.
    position, velocity, effort : numpy.ndarray
        Writable float64 views of the arrays in ``buffer``.
    views : tuple of numpy.ndarray
        ``(position, velocity, effort)``.
    offsets : tuple of int
        Where ``position[0]``, ``velocity[0]`` and ``effort[0]`` are in ``buffer`` (for
        ``struct.pack_into``; for an empty array, where it would start).

    """

    def __init__(self, names: Sequence[str], position: int = 0, velocity: int = 0,
                 effort: int = 0, frame_id: str = '') -> None:
        encoder = _Encoder()
        encoder.time(0)
        encoder.string(frame_id)
        encoder.strings(list(names))
        sizes = (position, velocity, effort)
        self.offsets = tuple(encoder.float64s(size) for size in sizes)
        super().__init__(encoder)
        self.views = tuple(_view(self.buffer, offset, size)
                           for offset, size in zip(self.offsets, sizes))
        self.position, self.velocity, self.effort = self.views


class JointTrajectoryWriter(_Writer):
    """
    A ``trajectory_msgs/JointTrajectory`` kept as its exact CDR: names and points fixed.

    Parameters
    ----------
    joint_names : sequence of str
        The joint names; every field written has one value per joint.
    fields : sequence of str
        The JointTrajectoryPoint fields written (of :data:`TRAJECTORY_FIELDS`), in the order of
        the columns of a sample; the others stay empty.
    times_from_start : sequence of int
        Each point's time_from_start in integer nanoseconds: one point each.
    frame_id : str
        The header's frame_id.

    Attributes
    ----------
    views : tuple of tuple of numpy.ndarray
        ``views[k][j]``: a writable float64 view of point k's field ``fields[j]``.
    offsets : tuple of tuple of int
        Where each ``views[k][j]`` starts in ``buffer``, the message's bytes (as a
        :class:`JointStateWriter`'s, with ``set_stamp`` and ``data``).

    """

    def __init__(self, joint_names: Sequence[str], fields: Sequence[str] = ('positions',),
                 times_from_start: Sequence[int] = (0,), frame_id: str = '') -> None:
        unknown = set(fields) - set(TRAJECTORY_FIELDS)
        if unknown or len(set(fields)) != len(fields):
            raise ValueError('fields must be distinct names of %s (got %s)' % (
                ', '.join(TRAJECTORY_FIELDS), ', '.join(fields)))
        n = len(joint_names)
        encoder = _Encoder()
        encoder.time(0)
        encoder.string(frame_id)
        encoder.strings(list(joint_names))
        encoder.pack('I', 4, len(times_from_start))
        offsets = []
        for t_ns in times_from_start:
            at = {field: encoder.float64s(n if field in fields else 0)
                  for field in TRAJECTORY_FIELDS}
            encoder.time(t_ns)
            offsets.append(tuple(at[field] for field in fields))
        super().__init__(encoder)
        self.offsets = tuple(offsets)
        self.views = tuple(tuple(_view(self.buffer, offset, n) for offset in point)
                           for point in self.offsets)
        # Every float64 sits at a multiple of 8 after the header: one flat view reaches all.
        self._flat = _view(self.buffer, _HEADER_SIZE, (len(self.buffer) - _HEADER_SIZE) // 8)
        self._index = ((np.array(self.offsets, dtype=np.intp).reshape(len(offsets), 1, len(fields))
                        - _HEADER_SIZE) // 8 + np.arange(n).reshape(1, n, 1))

    def set_point(self, k: int, sample: np.ndarray) -> None:
        """Write point k's fields from ``sample``, shape (joints, fields): column j is field j."""
        self._flat[self._index[k]] = sample

    def set_points(self, samples: np.ndarray) -> None:
        """Write every point's fields from ``samples``, shape (points, joints, fields)."""
        self._flat[self._index] = samples


class Float64MultiArrayWriter(_Writer):
    """
    A ``std_msgs/Float64MultiArray`` kept as its exact CDR: an empty layout and ``count`` values.

    What a ros2_control forward command controller takes (JointGroupEffortController's
    ``~/commands``): one value per joint, in its order. The message has no stamp:
    ``set_stamp`` does nothing, so a loop writes either kind of effort message alike.

    Attributes
    ----------
    effort : numpy.ndarray
        A writable float64 view of ``data`` in ``buffer``, the message's bytes.

    """

    def __init__(self, count: int) -> None:
        encoder = _Encoder()
        encoder.pack('I', 4, 0)  # layout.dim: none
        encoder.pack('I', 4, 0)  # layout.data_offset
        offset = encoder.float64s(count)
        super().__init__(encoder)
        self.effort = _view(self.buffer, offset, count)

    def set_stamp(self, t_ns: int) -> None:
        """Do nothing: a Float64MultiArray carries no stamp."""


class ClockWriter(_Writer):
    """A ``rosgraph_msgs/Clock`` kept as its exact CDR (12 bytes); ``set_stamp`` sets it."""

    def __init__(self) -> None:
        encoder = _Encoder()
        encoder.time(0)
        super().__init__(encoder)
