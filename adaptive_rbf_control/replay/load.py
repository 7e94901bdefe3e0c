"""
Load a recording of the loop into arrays, parameters and parameter changes (ROS-free).

::

    run = load('runs/demo/demo.mcap')
    run.series['internals'].values['position']      # one row per tick
    run.parameter('law'), run.changes, run.disturbances

The loop's topics are read with :mod:`adaptive_rbf_control.cdr`; other topics
(``/parameter_events``), and bytes the codec refuses, with mcap_ros2's decoder from the
schema in the file. What is read and how it is timed: ``docs/DESIGN.md``, "Recording and
replay".
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from adaptive_rbf_control import cdr
from adaptive_rbf_control.recording.metadata import (
    parameter_value, PARAMETERS_METADATA_NAME, parse_parameters_record)
from adaptive_rbf_control.recording.reader import RecordingReader, RecordingSummary, summarise
from adaptive_rbf_control.timebase import NS_PER_S, seconds
from mcap_ros2.decoder import DecoderFactory
import numpy as np

# Stamps later than this (s) are wall time: taken relative to the first tick.
WALL_TIME_S = 1e8
# A stamp matches the latest message at or before it, within this (s).
MATCH_TOLERANCE_S = 1e-9
ROLES = {
    'internals': ('controller/internals', 'sensor_msgs/msg/JointState'),
    'state': ('state', 'sensor_msgs/msg/JointState'),
    'effort': ('effort', 'sensor_msgs/msg/JointState'),
    'reference': ('reference', 'trajectory_msgs/msg/JointTrajectory'),
}
PARAMETER_EVENTS = '/parameter_events'
JOINT_STATE_FIELDS = ('position', 'velocity', 'effort')
TRAJECTORY_FIELDS = ('positions', 'velocities', 'accelerations', 'effort')


@dataclass
class ParameterChange:
    """One parameter set during the run (from ``/parameter_events``)."""

    log_time_ns: int
    node: str
    name: str
    value: object
    previous: object = None
    t: float = float('nan')


@dataclass
class Disturbance:
    """An output disturbance of the simulator, from its recorded parameters."""

    kind: str
    start_s: float
    magnitude: float
    duration_s: float = 0.0
    frequency_hz: float = 0.0

    @property
    def end_s(self) -> float:
        """Return when the disturbance is over: a step's time, a sine's start + duration."""
        return self.start_s + (self.duration_s if self.kind == 'sine' else 0.0)


@dataclass
class Series:
    """One recorded JointState/JointTrajectory topic as arrays, one row per message."""

    topic: str
    names: Tuple[str, ...]
    t: np.ndarray
    log_time_ns: np.ndarray
    values: Dict[str, np.ndarray] = field(default_factory=dict)

    def at(self, ticks: np.ndarray) -> np.ndarray:
        """Index of the latest message at or before each tick (the first one before it)."""
        index = np.searchsorted(self.t, ticks + MATCH_TOLERANCE_S, side='right') - 1
        return np.clip(index, 0, len(self.t) - 1)


@dataclass
class LoadedRun:
    """What a recording holds of one run of the loop."""

    path: Path
    summary: RecordingSummary
    parameters: Dict[str, Dict[str, object]]
    parameters_read_ns: Dict[str, int]
    changes: List[ParameterChange]
    series: Dict[str, Series]
    disturbances: List[Disturbance]
    t0: float = 0.0

    def parameter(self, name: str, default=None):
        """Return the start value of ``name`` on the first node that has it."""
        for values in self.parameters.values():
            if name in values:
                return values[name]
        return default

    @property
    def ticks(self) -> Optional[Series]:
        """Return the series whose messages are the controller's ticks."""
        for role in ('internals', 'effort', 'state'):
            if role in self.series and len(self.series[role].t):
                return self.series[role]
        return None


def _role(topic: str, type_name: str) -> Optional[str]:
    for role, (suffix, expected) in ROLES.items():
        if type_name == expected and (topic == '/' + suffix or topic.endswith('/' + suffix)):
            if role == 'state' and topic.endswith('controller/internals'):
                continue
            return role
    return None


def _stamp_s(sec: int, nanosec: int) -> float:
    return seconds(sec * NS_PER_S + nanosec)


def joint_state_row(sample: cdr.JointStateSample):
    """Return (stamp (s), names, {position, velocity, effort}) of a JointState."""
    return _stamp_s(sample.sec, sample.nanosec), sample.name, dict(
        zip(JOINT_STATE_FIELDS, sample[3:]))


def trajectory_rows(sample: cdr.TrajectorySample):
    """
    Return [(instant (s), joint names, arrays)] of a JointTrajectory, one per point.

    A point's instant is the stamp + its time_from_start; a message without points gives one
    row at its stamp, with empty arrays.
    """
    stamp_ns = sample.sec * NS_PER_S + sample.nanosec
    names = sample.joint_names
    if not sample.points:
        return [(seconds(stamp_ns), names, {name: () for name in TRAJECTORY_FIELDS})]
    return [(seconds(stamp_ns + offset_ns), names, dict(zip(TRAJECTORY_FIELDS, point)))
            for point, offset_ns in zip(sample.points, sample.times_from_start)]


class _TrajectoryRows:
    """
    The points of a trajectory topic as the controller follows them, one row per instant.

    A message whose first instant falls within the one before's points replaces them from
    there on (wall time: each carries the samples from its step on), so instants only go
    forward; one before them (a new time base) or after is added.
    """

    def __init__(self, rows: list) -> None:
        self._rows = rows
        self._previous = 0  # rows of the message before, at the end of ``rows``

    def take(self, log_time_ns: int, points: list) -> None:
        rows = self._rows
        if points and self._previous:
            first = points[0][0]
            start = len(rows) - self._previous
            if rows[start][1][0] <= first <= rows[-1][1][0]:
                while len(rows) > start and rows[-1][1][0] >= first:
                    rows.pop()
        rows.extend((log_time_ns, row) for row in points)
        self._previous = len(points)


def _from_decoded(role: str, message):
    """Return what :func:`joint_state_row` / :func:`trajectory_rows` give, from a decoded one."""
    stamp = message.header.stamp
    if role == 'reference':
        return trajectory_rows(cdr.TrajectorySample(
            stamp.sec, stamp.nanosec, tuple(message.joint_names),
            tuple(tuple(tuple(getattr(point, name)) for name in TRAJECTORY_FIELDS)
                  for point in message.points),
            tuple(p.time_from_start.sec * NS_PER_S + p.time_from_start.nanosec
                  for p in message.points)))
    return _stamp_s(stamp.sec, stamp.nanosec), tuple(message.name), {
        name: tuple(getattr(message, name)) for name in JOINT_STATE_FIELDS}


def load(path) -> LoadedRun:
    """
    Read a recording (complete or cut short) into arrays and parameters.

    Raises
    ------
    FileNotFoundError, mcap.exceptions.McapError
        If the file is missing or not an MCAP file.

    """
    path = Path(path)
    summary = summarise(path)
    reader = RecordingReader(path)
    factory = DecoderFactory()
    roles: Dict[str, str] = {}
    for topic, type_name in sorted(summary.types.items(), key=lambda item: len(item[0])):
        role = _role(topic, type_name)
        if role is not None and role not in roles.values():
            roles[topic] = role
    rows: Dict[str, list] = {role: [] for role in ROLES}
    events = []
    decoders = {}
    references = _TrajectoryRows(rows['reference'])
    for message in reader.messages(list(roles) + [PARAMETER_EVENTS]):
        role = roles.get(message.topic)
        if role is not None:
            try:
                if role == 'reference':
                    references.take(message.log_time_ns,
                                    trajectory_rows(cdr.joint_trajectory(message.data)))
                else:
                    rows[role].append((message.log_time_ns,
                                       joint_state_row(cdr.joint_state(message.data))))
                continue
            except cdr.CdrError:
                pass  # decode it from its schema below (which says what is wrong with it)
        decoder = decoders.get(message.channel_id)
        if decoder is None:
            channel = reader.channels[message.channel_id]
            decoder = factory.decoder_for('cdr', reader.schemas[channel.schema_id])
            decoders[message.channel_id] = decoder
        decoded = decoder(message.data)
        if role is None:
            events.append((message.log_time_ns, decoded))
        elif role == 'reference':
            references.take(message.log_time_ns, _from_decoded(role, decoded))
        else:
            rows[role].append((message.log_time_ns, _from_decoded(role, decoded)))
    reader.scan()

    parameters: Dict[str, Dict[str, object]] = {}
    read_at: Dict[str, int] = {}
    for data in reader.metadata_named(PARAMETERS_METADATA_NAME):
        node, log_time, values = parse_parameters_record(data)
        parameters.setdefault(node, {}).update(values)
        read_at.setdefault(node, log_time)
    changes = _changes(events, parameters, read_at)

    series = {}
    topic_of = {role: topic for topic, role in roles.items()}
    for role, messages in rows.items():
        if messages:
            series[role] = _series(topic_of[role], messages)
    run = LoadedRun(path=path, summary=summary, parameters=parameters,
                    parameters_read_ns=read_at, changes=changes, series=series,
                    disturbances=_disturbances(parameters))
    _set_times(run)
    return run


def _changes(events, parameters, read_at) -> List[ParameterChange]:
    current = {node: dict(values) for node, values in parameters.items()}
    changes = []
    for log_time, event in events:
        if log_time <= read_at.get(event.node, -1):
            continue  # already in the node's snapshot
        for parameter in event.changed_parameters:
            values = current.setdefault(event.node, {})
            value = parameter_value(parameter.value)
            changes.append(ParameterChange(log_time, event.node, parameter.name, value,
                                           values.get(parameter.name)))
            values[parameter.name] = value
    return changes


def _column(arrays: list, width: int) -> np.ndarray:
    """Stack rows of ``width`` values; a row of another width becomes NaN."""
    if all(len(array) == width for array in arrays):
        return np.array(arrays, dtype=float).reshape(len(arrays), width)
    column = np.full((len(arrays), width), np.nan)
    for i, array in enumerate(arrays):
        if len(array) == width:
            column[i] = array
    return column


def _series(topic: str, messages) -> Series:
    """Stack (log time, (stamp, names, arrays)) rows; rows of another width become NaN."""
    names = messages[0][1][1]
    logs = np.array([log for log, _ in messages], dtype=np.int64)
    stamps = np.array([row[0] for _, row in messages])
    values = {}
    for name, first in messages[0][1][2].items():
        if len(first):
            values[name] = _column([row[2][name] for _, row in messages], len(first))
    return Series(topic=topic, names=tuple(names), t=stamps, log_time_ns=logs, values=values)


def _set_times(run: LoadedRun) -> None:
    """Put every series on the ticks' time base (see ``docs/DESIGN.md``)."""
    ticks = run.ticks
    if ticks is None:
        return
    stamped = bool(np.any(ticks.t != 0.0))
    if not stamped:
        ticks.t = (ticks.log_time_ns - ticks.log_time_ns[0]) / NS_PER_S
    elif ticks.t[0] > WALL_TIME_S:
        run.t0 = float(ticks.t[0])
    for item in run.series.values():
        if item is not ticks and not np.any(item.t != 0.0):
            # No stamps: place the messages by their arrival, on the ticks' clock.
            item.t = np.interp(item.log_time_ns, ticks.log_time_ns, ticks.t)
        if run.t0:
            item.t = item.t - run.t0
    for change in run.changes:
        change.t = float(np.interp(change.log_time_ns, ticks.log_time_ns, ticks.t))


def _disturbances(parameters) -> List[Disturbance]:
    found = []
    for values in parameters.values():
        kinds = values.get('disturbance_kinds')
        if not kinds:
            continue
        columns = [values.get(name, []) for name in (
            'disturbance_times_s', 'disturbance_magnitudes', 'disturbance_durations_s',
            'disturbance_frequencies_hz')]
        for i, kind in enumerate(kinds):
            if kind == 'none':
                continue
            item = [c[i] if i < len(c) else 0.0 for c in columns]
            found.append(Disturbance(kind, float(item[0]), float(item[1]), float(item[2]),
                                     float(item[3])))
    return sorted(found, key=lambda d: d.start_s)
