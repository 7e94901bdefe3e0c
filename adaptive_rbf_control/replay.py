"""
``replay``: look at recordings of the control loop, offline, and play them back.

Sub-commands::

    replay info FILE                       topics, types, counts, duration, the parameters
                                           in force at the start and every change
    replay analyze FILE [--window A B] [--band B] [--json]
                                           error, settling, effort, chattering and timing
    replay plot FILE --out DIR             PNG figures (tracking, error, effort, internals)
    replay compare A B ... --out DIR [--window A B]
                                           the same metrics side by side, overlaid figures
    replay play FILE [--rate R] [--topics T ...] [--clock [HZ]] [--wait-for-subscribers]
                                           republish the recorded bytes with their timing

Everything but ``play`` is ROS-free: messages are decoded from the schemas stored in the file
(``mcap_ros2``). ``play`` publishes the recorded serialized bytes unchanged through rclpy
publishers of the recorded types, as ``ros2 bag play`` does.

What the analysis reads (topic names are matched by their ending, so a namespace is fine):

- ``controller/internals`` (sensor_msgs/JointState, ``name`` = internal names, ``position`` =
  values): the ticks and their times (``header.stamp``), the error ``e`` or ``e_1``, ``e_2``,
  ..., the adaptive internals, and ``dt``, ``compute_time`` (s), ``missed_ticks`` (a running
  count) and ``late_ticks``;
- ``state`` (JointState position/velocity), ``effort`` (JointState effort) and ``reference``
  (trajectory_msgs/JointTrajectory: each point at header.stamp + its time_from_start, so a
  message of several samples, as the reference node sends in lockstep, gives one row each),
  each matched to the tick of the same stamp (the latest one at or before it);
- the ``parameters`` metadata records (every node's parameters at the start) and
  ``/parameter_events`` (every change, with its time); the simulator's ``disturbance_*``
  parameters give the disturbance times.

Time is the ticks' ``header.stamp`` (simulated time in lockstep); stamps that look like wall
time (later than 1e8 s) are taken relative to the first tick. Windows are half-open [A, B).
The arrival rate counts ticks per second of the recorder's clock (wall time, or
simulated time when the recorder ran with ``use_sim_time``).
A disturbance's settling time is counted from its end (a step's time, a sine's start plus its
duration) until every output's error stays within the band: ``--band`` (output units), by
default 2 % of the disturbance's magnitude.
"""

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import struct
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

from adaptive_rbf_control import metrics
from adaptive_rbf_control.recording import (
    PARAMETERS_METADATA_NAME, parse_parameters_record, qos_profiles_from_yaml, RecordingReader,
    summarise)
from mcap.exceptions import McapError
from mcap_ros2.decoder import DecoderFactory
import numpy as np

WALL_TIME_S = 1e8
SETTLING_BAND_FRACTION = 0.02
COMPUTE_PERCENTILES = (50.0, 90.0, 99.0)
ROLES = {
    'internals': ('controller/internals', 'sensor_msgs/msg/JointState'),
    'state': ('state', 'sensor_msgs/msg/JointState'),
    'effort': ('effort', 'sensor_msgs/msg/JointState'),
    'reference': ('reference', 'trajectory_msgs/msg/JointTrajectory'),
}
PARAMETER_EVENTS = '/parameter_events'
ACK_TIMEOUT_S = 2.0

# rcl_interfaces/msg/ParameterValue: type -> field.
_VALUE_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                 5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                 8: 'double_array_value', 9: 'string_array_value'}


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
        index = np.searchsorted(self.t, ticks + 1e-9, side='right') - 1
        return np.clip(index, 0, len(self.t) - 1)


@dataclass
class LoadedRun:
    """What a recording holds of one run of the loop."""

    path: Path
    summary: object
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


def _value(parameter_value) -> object:
    name = _VALUE_FIELDS.get(int(parameter_value.type))
    if name is None:
        return None
    value = getattr(parameter_value, name)
    return list(value) if isinstance(value, (list, tuple, bytes)) else value


def _role(topic: str, type_name: str) -> Optional[str]:
    for role, (suffix, expected) in ROLES.items():
        if type_name == expected and (topic == '/' + suffix or topic.endswith('/' + suffix)):
            if role == 'state' and topic.endswith('controller/internals'):
                continue
            return role
    return None


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


_EMPTY = np.zeros(0)
_TRAJECTORY_FIELDS = ('positions', 'velocities', 'accelerations', 'effort')
_UINT32 = struct.Struct('<I').unpack_from
_TIME = struct.Struct('<iI').unpack_from


def _seconds(t_ns: int) -> float:
    """Return integer nanoseconds as the seconds a stamp (sec, nanosec) reads as."""
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    return sec + nanosec * 1e-9


class _Cdr:
    """
    Little-endian CDR (what Fast DDS writes) of the field kinds the loop's topics use.

    Alignment counts from the end of the 4-byte encapsulation header, and an array of
    float64 is aligned only when it has elements (as mcap_ros2 reads it). About ten times
    faster than decoding from the schema, which matters at 1 kHz.
    """

    __slots__ = ('data', 'offset')

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[1] != 1:
            raise ValueError('not little-endian CDR')
        self.data = data
        self.offset = 4

    def uint32(self) -> int:
        self.offset += -self.offset % 4
        value = _UINT32(self.data, self.offset)[0]
        self.offset += 4
        return value

    def time(self) -> float:
        return _seconds(self.time_ns())

    def time_ns(self) -> int:
        """Read a builtin_interfaces Time or Duration as integer nanoseconds."""
        self.offset += -self.offset % 4
        sec, nanosec = _TIME(self.data, self.offset)
        self.offset += 8
        return sec * 1_000_000_000 + nanosec

    def string(self) -> str:
        length = self.uint32()
        value = self.data[self.offset:self.offset + max(length - 1, 0)].decode()
        self.offset += length
        return value

    def strings(self, cache: dict) -> Tuple[str, ...]:
        """Read a string[]; ``cache`` remembers the last one's bytes (names rarely change)."""
        start = self.offset + -self.offset % 4
        known = cache.get('bytes')
        if known is not None and self.data.startswith(known, start):
            self.offset = start + len(known)
            return cache['names']
        names = tuple(self.string() for _ in range(self.uint32()))
        cache['bytes'], cache['names'] = self.data[start:self.offset], names
        return names

    def float64s(self) -> np.ndarray:
        count = self.uint32()
        if count == 0:
            return _EMPTY
        # The encapsulation header is 4 bytes: 8-byte alignment from its end.
        self.offset += -(self.offset - 4) % 8
        values = np.frombuffer(self.data, '<f8', count, self.offset)
        self.offset += 8 * count
        return values


def _read_joint_state(data: bytes, cache: dict):
    """Return (stamp, names, {position, velocity, effort}) of a sensor_msgs/JointState."""
    cdr = _Cdr(data)
    stamp = cdr.time()
    cdr.string()
    names = cdr.strings(cache)
    return stamp, names, {name: cdr.float64s() for name in ('position', 'velocity', 'effort')}


def _read_joint_trajectory(data: bytes, cache: dict):
    """
    Return [(instant, joint names, arrays)] of a JointTrajectory, one per point.

    A point's instant is the stamp + its time_from_start; a message without points gives one
    row at its stamp, with empty arrays.
    """
    cdr = _Cdr(data)
    stamp_ns = cdr.time_ns()
    cdr.string()
    names = cdr.strings(cache)
    count = cdr.uint32()
    if count == 0:
        return [(_seconds(stamp_ns), names, {name: _EMPTY for name in _TRAJECTORY_FIELDS})]
    rows = []
    for _ in range(count):
        arrays = {name: cdr.float64s() for name in _TRAJECTORY_FIELDS}
        rows.append((_seconds(stamp_ns + cdr.time_ns()), names, arrays))
    return rows


def _from_decoded(role: str, message):
    """Return what the CDR readers return, from a message decoded with its schema."""
    if role == 'reference':
        stamp = message.header.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        names = tuple(message.joint_names)
        if not message.points:
            return [(_seconds(stamp_ns), names, {name: _EMPTY for name in _TRAJECTORY_FIELDS})]
        return [(_seconds(stamp_ns + point.time_from_start.sec * 1_000_000_000
                          + point.time_from_start.nanosec), names,
                 {name: np.asarray(getattr(point, name), dtype=float)
                  for name in _TRAJECTORY_FIELDS}) for point in message.points]
    return _stamp(message.header), tuple(message.name), {
        name: np.asarray(getattr(message, name), dtype=float)
        for name in ('position', 'velocity', 'effort')}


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
    caches: Dict[str, dict] = {role: {} for role in ROLES}
    for message in reader.messages(list(roles) + [PARAMETER_EVENTS]):
        role = roles.get(message.topic)
        if role is not None:
            try:
                if role == 'reference':
                    rows[role].extend((message.log_time_ns, point) for point in
                                      _read_joint_trajectory(message.data, caches[role]))
                else:
                    rows[role].append((message.log_time_ns,
                                       _read_joint_state(message.data, caches[role])))
                continue
            except (ValueError, IndexError):
                pass  # not little-endian CDR: decode it from its schema below
        decoder = decoders.get(message.channel_id)
        if decoder is None:
            channel = reader.channels[message.channel_id]
            decoder = factory.decoder_for('cdr', reader.schemas[channel.schema_id])
            decoders[message.channel_id] = decoder
        decoded = decoder(message.data)
        if role is None:
            events.append((message.log_time_ns, decoded))
        elif role == 'reference':
            rows[role].extend((message.log_time_ns, point)
                              for point in _from_decoded(role, decoded))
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
            value = _value(parameter.value)
            changes.append(ParameterChange(log_time, event.node, parameter.name, value,
                                           values.get(parameter.name)))
            values[parameter.name] = value
    return changes


def _series(topic: str, messages) -> Series:
    """Stack (log time, (stamp, names, arrays)) rows; rows of another width become NaN."""
    names = messages[0][1][1]
    logs = np.array([log for log, _ in messages], dtype=np.int64)
    stamps = np.array([row[0] for _, row in messages])
    values = {}
    for name, first in messages[0][1][2].items():
        width = len(first)
        if width == 0:
            continue
        column = np.full((len(messages), width), np.nan)
        for i, (_, row) in enumerate(messages):
            array = row[2][name]
            if len(array) == width:
                column[i] = array
        values[name] = column
    return Series(topic=topic, names=tuple(names), t=stamps, log_time_ns=logs, values=values)


def _set_times(run: LoadedRun) -> None:
    """Put every series on the ticks' time base (see the module notes)."""
    ticks = run.ticks
    if ticks is None:
        return
    stamped = bool(np.any(ticks.t != 0.0))
    if not stamped:
        ticks.t = (ticks.log_time_ns - ticks.log_time_ns[0]) * 1e-9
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


def _error_columns(run: LoadedRun) -> Tuple[List[str], Optional[np.ndarray]]:
    internals = run.series.get('internals')
    if internals is not None and 'position' in internals.values:
        names = list(internals.names)
        if 'e' in names:
            picks = ['e']
        else:
            picks = sorted((n for n in names if n.startswith('e_') and n[2:].isdigit()),
                           key=lambda n: int(n[2:]))
        if picks:
            values = internals.values['position']
            return picks, np.column_stack([values[:, names.index(p)] for p in picks])
    return [], None


def to_run_result(run: LoadedRun):
    """
    Return the recording as an :class:`~adaptive_rbf_control.offline.RunResult`.

    One row per tick; outputs are the state positions of the joints named like the
    reference's joints (the first ones when the names differ).

    Raises
    ------
    ValueError
        If the recording has no ``controller/internals``, ``effort`` or ``state`` messages.

    """
    from adaptive_rbf_control.offline import RunResult
    ticks = run.ticks
    if ticks is None:
        raise ValueError('%s has no controller/internals, effort or state messages' % run.path)
    t = ticks.t
    k = len(t)
    reference = run.series.get('reference')
    state = run.series.get('state')
    error_names, error = _error_columns(run)
    output_names = list(reference.names) if reference is not None else [
        n[2:] if n.startswith('e_') else 'y' for n in error_names]
    m = max(len(output_names), error.shape[1] if error is not None else 0, 1)
    desired = np.full((k, m), np.nan)
    if reference is not None and 'positions' in reference.values:
        desired[:, :reference.values['positions'].shape[1]] = \
            reference.values['positions'][reference.at(t)][:, :m]
    output = np.full((k, m), np.nan)
    physical = np.zeros((k, 0))
    state_names: Tuple[str, ...] = ()
    if state is not None and 'position' in state.values:
        rows = state.at(t)
        positions = state.values['position'][rows]
        columns = [state.names.index(n) if n in state.names else j
                   for j, n in enumerate(output_names[:m])]
        columns = [c for c in columns if c < positions.shape[1]]
        output[:, :len(columns)] = positions[:, columns]
        physical, state_names = _physical_state(run, state, rows)
    if error is not None:
        # Where the loop reported e, y_d - e is what the controller saw (exact in lockstep).
        known = ~np.isnan(desired[:, :error.shape[1]])
        output[:, :error.shape[1]] = np.where(known, desired[:, :error.shape[1]] - error,
                                              output[:, :error.shape[1]])
    effort = np.zeros((k, 0))
    if 'effort' in run.series and 'effort' in run.series['effort'].values:
        series = run.series['effort']
        effort = series.values['effort'][series.at(t)]
    internals = run.series.get('internals')
    values, names = np.zeros((k, 0)), ()
    if internals is not None and 'position' in internals.values:
        values, names = internals.values['position'][internals.at(t)], internals.names
    return RunResult(scenario=run.path.stem, law=str(run.parameter('law', '?')), t=t,
                     output=output, reference=desired, effort=effort, internals=values,
                     internal_names=tuple(names), state=physical,
                     output_names=tuple(output_names[:m]), state_names=state_names)


def _physical_state(run: LoadedRun, state: Series, rows: np.ndarray):
    """Return the plant's physical state per tick, through the plant model when it is known."""
    positions = state.values['position'][rows]
    velocities = state.values.get('velocity')
    if velocities is None or velocities.shape[1] != positions.shape[1]:
        return positions, tuple(state.names)
    velocities = velocities[rows]
    plant_name = run.parameter('plant')
    if plant_name:
        try:
            from plant_sims import make_plant
            plant = make_plant(str(plant_name))
            if tuple(plant.joint_names) == tuple(state.names):
                values = np.array([plant.from_joint_state(p, v)
                                   for p, v in zip(positions, velocities)])
                return values, tuple(plant.state_names)
        except (ImportError, ValueError):
            pass
    names = tuple(state.names) + tuple('%s_rate' % n for n in state.names)
    return np.hstack([positions, velocities]), names


def _finite(value) -> Optional[float]:
    value = float(value)
    return value if math.isfinite(value) else None


def _window_mask(t: np.ndarray, window: Optional[Tuple[float, float]]) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0]) & (t < window[1])


def analyze(run: LoadedRun, window: Optional[Tuple[float, float]] = None,
            band: Optional[float] = None) -> dict:
    """
    Compute the run's metrics (see the module notes); JSON-ready.

    Parameters
    ----------
    run : LoadedRun
        From :func:`load`.
    window : (float, float), optional
        A window [A, B) (s) for a second set of error metrics.
    band : float, optional
        Settling band (output units); 2 % of each disturbance's magnitude by default.

    Raises
    ------
    ValueError
        If the window holds no tick, or the recording has no ticks.

    """
    result = to_run_result(run)
    t = result.t
    error = result.error
    outputs = list(result.output_names)
    report = {
        'file': str(run.path),
        'complete': bool(run.summary.complete),
        'law': result.law,
        'ticks': int(len(t)),
        'duration_s': float(t[-1] - t[0]) if len(t) > 1 else 0.0,
        'outputs': outputs,
        'error': {
            'rms': [_finite(metrics.rms(error[:, j])) for j in range(len(outputs))],
            'peak': [_finite(metrics.peak(error[:, j])) for j in range(len(outputs))],
        },
    }
    if window is not None:
        keep = _window_mask(t, window)
        if not np.any(keep):
            raise ValueError('the window [%g, %g) s holds no tick; the run spans %g to %g s'
                             % (window[0], window[1], t[0], t[-1]))
        report['error']['window_s'] = [float(window[0]), float(window[1])]
        report['error']['rms_window'] = [_finite(metrics.rms(error[keep, j]))
                                         for j in range(len(outputs))]
        report['error']['peak_window'] = [_finite(metrics.peak(error[keep, j]))
                                          for j in range(len(outputs))]
    report['disturbances'] = [_settling(d, t, error, band) for d in run.disturbances]
    report['effort'] = _effort_metrics(run, result)
    report['timing'] = _timing(run, result)
    report['parameter_changes'] = [
        {'t': _finite(c.t), 'node': c.node, 'name': c.name, 'value': c.value,
         'previous': c.previous} for c in run.changes]
    return report


def _settling(disturbance: Disturbance, t: np.ndarray, error: np.ndarray,
              band: Optional[float]) -> dict:
    width = band if band is not None else SETTLING_BAND_FRACTION * abs(disturbance.magnitude)
    item = {'kind': disturbance.kind, 'start_s': disturbance.start_s,
            'end_s': disturbance.end_s, 'magnitude': disturbance.magnitude, 'band': width,
            'settling_time_s': None}
    if width > 0 and t[0] <= disturbance.end_s <= t[-1]:
        times = [metrics.settling_time(t, error[:, j], 0.0, disturbance.end_s, width)
                 for j in range(error.shape[1])]
        item['settling_time_s'] = _finite(max(times))
    return item


def _effort_metrics(run: LoadedRun, result) -> dict:
    effort = result.effort
    names = list(run.series['effort'].names) if 'effort' in run.series else []
    if len(names) != effort.shape[1]:
        names = ['u%d' % (i + 1) for i in range(effort.shape[1])]
    report = {'names': names, 'rms': [], 'peak': [], 'chattering_per_s': []}
    for i in range(effort.shape[1]):
        report['rms'].append(_finite(metrics.rms(effort[:, i])))
        report['peak'].append(_finite(metrics.peak(effort[:, i])))
        report['chattering_per_s'].append(
            _finite(metrics.total_variation_rate(effort[:, i], result.t))
            if len(result.t) > 1 and result.t[-1] > result.t[0] else None)
    return report


def _internal(result, name: str) -> Optional[np.ndarray]:
    if name in result.internal_names:
        return result.internals[:, result.internal_names.index(name)]
    return None


def _timing(run: LoadedRun, result) -> dict:
    ticks = run.ticks
    report: dict = {'configured_rate_hz': run.parameter('rate_hz')}
    if len(result.t) > 1 and result.t[-1] > result.t[0]:
        report['achieved_rate_hz'] = metrics.achieved_rate(result.t)
    logs = ticks.log_time_ns * 1e-9
    if len(logs) > 1 and logs[-1] > logs[0]:
        report['arrival_rate_hz'] = metrics.achieved_rate(logs)
    for name in ('missed_ticks', 'late_ticks'):
        counter = _internal(result, name)
        if counter is not None:
            report[name] = int(np.nanmax(counter))
    rate = report['configured_rate_hz']
    if isinstance(rate, (int, float)) and rate > 0 and len(result.t) > 1:
        report['stamp_gaps'] = metrics.missed_ticks(result.t, 1.0 / float(rate))
    compute = _internal(result, 'compute_time')
    if compute is not None and np.any(np.isfinite(compute)):
        finite = compute[np.isfinite(compute)] * 1e6
        levels = metrics.percentiles(finite, COMPUTE_PERCENTILES)
        report['compute_time_us'] = {'p%g' % q: v for q, v in levels.items()}
        report['compute_time_us']['max'] = float(np.max(finite))
    return report


def _rows(report: dict) -> List[Tuple[str, str]]:
    """Flatten an analysis into (metric, value) rows for a table."""
    def show(value, digits=6) -> str:
        if value is None:
            return 'n/a'
        if isinstance(value, float):
            return '%.*g' % (digits, value)
        return str(value)
    rows = [('ticks', show(report['ticks'])), ('duration (s)', show(report['duration_s']))]
    for j, name in enumerate(report['outputs']):
        rows.append(('rms e[%s]' % name, show(report['error']['rms'][j])))
        rows.append(('peak e[%s]' % name, show(report['error']['peak'][j])))
        if 'window_s' in report['error']:
            a, b = report['error']['window_s']
            rows.append(('rms e[%s] in [%g, %g)' % (name, a, b),
                         show(report['error']['rms_window'][j])))
            rows.append(('peak e[%s] in [%g, %g)' % (name, a, b),
                         show(report['error']['peak_window'][j])))
    for item in report['disturbances']:
        settling = item['settling_time_s']
        rows.append(('settling after %s %g at %g s (band %g)' % (
            item['kind'], item['magnitude'], item['start_s'], item['band']),
            'not settled' if settling is None else show(settling) + ' s'))
    effort = report['effort']
    for i, name in enumerate(effort['names']):
        rows.append(('effort rms %s' % name, show(effort['rms'][i])))
        rows.append(('effort peak %s' % name, show(effort['peak'][i])))
        rows.append(('chattering %s (TV/s)' % name, show(effort['chattering_per_s'][i])))
    timing = report['timing']
    for key, label in (('configured_rate_hz', 'configured rate (Hz)'),
                       ('achieved_rate_hz', 'achieved rate (Hz)'),
                       ('arrival_rate_hz', 'arrival rate (Hz, recorder clock)'),
                       ('missed_ticks', 'missed ticks'), ('late_ticks', 'late ticks'),
                       ('stamp_gaps', 'gaps in tick stamps')):
        if key in timing:
            rows.append((label, show(timing[key])))
    for key, value in timing.get('compute_time_us', {}).items():
        rows.append(('compute time %s (us)' % key, show(value, 4)))
    rows.append(('parameter changes', show(len(report['parameter_changes']))))
    return rows


def format_table(reports: Sequence[dict], labels: Sequence[str]) -> str:
    """Return the reports' metrics as an aligned text table, one column per report."""
    columns = [dict(_rows(report)) for report in reports]
    keys: List[str] = []
    for report in reports:
        keys += [key for key, _ in _rows(report) if key not in keys]
    header = ['metric'] + list(labels)
    body = [[key] + [column.get(key, '') for column in columns] for key in keys]
    widths = [max(len(row[i]) for row in [header] + body) for i in range(len(header))]
    lines = ['  '.join(cell.ljust(widths[i]) for i, cell in enumerate(row)).rstrip()
             for row in [header] + body]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def _events(run: LoadedRun) -> List[Tuple[float, str]]:
    marks = [(d.start_s, '%s %g' % (d.kind, d.magnitude)) for d in run.disturbances]
    marks += [(c.t, '%s=%s' % (c.name, _short(c.value))) for c in run.changes
              if math.isfinite(c.t)]
    return sorted(marks)


def _short(value) -> str:
    text = ('%g' % value) if isinstance(value, float) else str(value)
    return text if len(text) <= 16 else text[:15] + '~'


def plot(run: LoadedRun, out: Path) -> List[Path]:
    """
    Write the run's figures into ``out``; return their paths.

    ``<stem>_run.png``: tracking, error, effort and the adaptive internals;
    ``<stem>_timing.png``: compute time and measured dt per tick. Disturbances and parameter
    changes are marked on every panel.
    """
    from adaptive_rbf_control import figures
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    result = to_run_result(run)
    events = _events(run)
    paths = [figures.plot_run(result, out / ('%s_run.png' % run.path.stem),
                              title='%s (%s)' % (run.path.name, result.law), events=events)]
    compute, dt = _internal(result, 'compute_time'), _internal(result, 'dt')
    if compute is not None or dt is not None:
        fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.0), sharex=True)
        for ax, values, label in ((axes[0], compute, 'compute time (us)'),
                                  (axes[1], dt, 'measured dt (ms)')):
            if values is not None:
                ax.plot(result.t, values * (1e6 if ax is axes[0] else 1e3), linewidth=0.6)
            ax.set_ylabel(label)
            ax.grid(True, linewidth=0.3)
            for at, _ in events:
                ax.axvline(at, color='0.5', linestyle=':', linewidth=1.0)
        axes[-1].set_xlabel('t (s)')
        fig.suptitle('%s: timing' % run.path.name)
        fig.tight_layout()
        paths.append(out / ('%s_timing.png' % run.path.stem))
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def compare(runs: Sequence[LoadedRun], out: Path,
            window: Optional[Tuple[float, float]] = None,
            band: Optional[float] = None) -> Tuple[List[dict], Path]:
    """Analyse several runs and overlay them in ``out/compare.png``; return reports, figure."""
    from adaptive_rbf_control import figures
    out.mkdir(parents=True, exist_ok=True)
    reports = [analyze(run, window, band) for run in runs]
    results = [to_run_result(run) for run in runs]
    for run, result in zip(runs, results):
        result.scenario = run.path.stem
    figure = figures.plot_compare(results, out / 'compare.png', title='compare',
                                  window=window, events=_events(runs[0]))
    return reports, figure


def describe(run: LoadedRun) -> str:
    """Return the ``info`` text: file, topics, and the parameters in force with changes."""
    summary = run.summary
    lines = ['file: %s (%s)' % (run.path, 'complete' if summary.complete else
                                'cut short: read up to the last whole record'),
             'profile: %s, written by %s' % (summary.profile, summary.library),
             'messages: %d over %.3f s' % (summary.message_count, summary.duration_s),
             'topics:']
    width = max([len(t) for t in summary.types] + [5])
    type_width = max([len(t) for t in summary.types.values()] + [4])
    for topic in sorted(summary.types):
        count = summary.counts.get(topic, 0)
        rate = count / summary.duration_s if summary.duration_s > 0 else 0.0
        lines.append('  %s  %s  %7d msgs  %9.1f Hz' % (
            topic.ljust(width), summary.types[topic].ljust(type_width), count, rate))
    # Times are shown from the first message (or the first record when there is none).
    start = summary.first_log_time_ns or min(run.parameters_read_ns.values(), default=0)
    lines.append('parameters at start:')
    for node in sorted(run.parameters):
        read = run.parameters_read_ns.get(node, start)
        lines.append('  %s (read at %+.3f s):' % (node, (read - start) * 1e-9))
        for name in sorted(run.parameters[node]):
            lines.append('    %s = %s' % (name, run.parameters[node][name]))
    if not run.parameters:
        lines.append('  (none recorded)')
    lines.append('parameter changes:')
    for change in run.changes:
        at = ' (t = %.4f s)' % change.t if math.isfinite(change.t) else ''
        lines.append('  %+.3f s%s  %s  %s: %s -> %s' % (
            (change.log_time_ns - start) * 1e-9, at, change.node, change.name,
            change.previous, change.value))
    if not run.changes:
        lines.append('  (none)')
    if run.disturbances:
        lines.append('disturbances:')
        for d in run.disturbances:
            lines.append('  %s of %g at %g s%s' % (d.kind, d.magnitude, d.start_s, (
                ' for %g s at %g Hz' % (d.duration_s, d.frequency_hz)) if d.kind == 'sine'
                else ''))
    return '\n'.join(lines)


def info_json(run: LoadedRun) -> dict:
    """Return the ``info`` content as JSON-ready data."""
    summary = run.summary
    return {
        'file': str(run.path), 'complete': summary.complete, 'profile': summary.profile,
        'message_count': summary.message_count, 'duration_s': summary.duration_s,
        'topics': {t: {'type': summary.types[t], 'count': summary.counts.get(t, 0)}
                   for t in sorted(summary.types)},
        'parameters': run.parameters,
        'parameter_changes': [{'log_time_ns': c.log_time_ns, 't': _finite(c.t),
                               'node': c.node, 'name': c.name, 'value': c.value,
                               'previous': c.previous} for c in run.changes],
        'disturbances': [d.__dict__ for d in run.disturbances],
    }


def play(path: Path, rate: float = 1.0, topics: Optional[Sequence[str]] = None,
         clock_hz: Optional[float] = None, wait_for_subscribers: bool = False,
         wait_timeout_s: float = 10.0, ros_args: Sequence[str] = ()) -> int:
    """
    Republish a recording's serialized messages with their recorded timing.

    Messages go out in file order (the order they were received), each at its recorded log
    time relative to the first, divided by ``rate``. The bytes are the recorded ones
    (``Publisher.publish`` takes serialized bytes). With ``clock_hz``, ``/clock`` is published
    at that rate with the recording's time, and a recorded ``/clock`` is not played.

    Returns
    -------
    int
        The exit status (0, or 1 when nothing could be played).

    """
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError('rate must be a finite number > 0 (got %r)' % rate)
    reader = RecordingReader(path)
    reader.scan()
    types = reader.topic_types()
    if topics is not None:
        topics = [t if t.startswith('/') else '/' + t for t in topics]
    selected = [t for t in types if topics is None or t in topics]
    if clock_hz:
        selected = [t for t in selected if t != '/clock']
    missing = sorted(set(topics or ()) - set(types))
    if missing:
        print('replay: not in %s: %s' % (path, ', '.join(missing)), file=sys.stderr)
    if not selected:
        print('replay: nothing to play', file=sys.stderr)
        return 1
    rclpy.init(args=['--ros-args', *ros_args] if ros_args else None)
    node = Node('replay_player')
    try:
        publishers = {}
        qos_of = {c.topic: c.metadata.get('offered_qos_profiles', '')
                  for c in reader.channels.values()}
        for topic in selected:
            offers = qos_profiles_from_yaml(qos_of.get(topic, ''))
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000)
            if offers and all(o.reliability == offers[0].reliability for o in offers) \
                    and offers[0].reliability == 'best_effort':
                qos.reliability = ReliabilityPolicy.BEST_EFFORT
            if offers and all(o.durability == 'transient_local' for o in offers):
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            package, kind, name = types[topic].split('/')
            message_type = getattr(__import__('%s.%s' % (package, kind), fromlist=[name]), name)
            publishers[topic] = node.create_publisher(message_type, topic, qos)
        clock = None
        if clock_hz:
            from rosgraph_msgs.msg import Clock
            clock = (node.create_publisher(Clock, '/clock', 10), Clock())
        if wait_for_subscribers:
            deadline = time.monotonic() + wait_timeout_s
            while time.monotonic() < deadline and not all(
                    p.get_subscription_count() > 0 for p in publishers.values()):
                time.sleep(0.02)
        _play_loop(reader, publishers, rate, clock, clock_hz)
        # Reliable subscribers get the last messages before the publishers go away (Fast DDS
        # acknowledges on its heartbeat, so this can take a while; it is bounded).
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(nanoseconds=int(
                max(0.0, deadline - time.monotonic()) * 1e9)))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _play_loop(reader, publishers, rate: float, clock, clock_hz) -> None:
    start = time.monotonic()
    first = None
    next_clock = start
    for message in reader.messages(list(publishers)):
        if first is None:
            first = message.log_time_ns
        due = start + (message.log_time_ns - first) * 1e-9 / rate
        while True:
            now = time.monotonic()
            if clock is not None and now >= next_clock:
                stamp = first + int((now - start) * rate * 1e9)
                clock[1].clock.sec, clock[1].clock.nanosec = divmod(stamp, 1_000_000_000)
                clock[0].publish(clock[1])
                next_clock += 1.0 / clock_hz
            wake = min(due, next_clock) if clock is not None else due
            if now >= due:
                break
            time.sleep(max(0.0, min(wake - now, 0.05)))
        publishers[message.topic].publish(message.data)


def _window(values: Optional[Sequence[float]]) -> Optional[Tuple[float, float]]:
    if values is None:
        return None
    a, b = float(values[0]), float(values[1])
    if not (math.isfinite(a) and math.isfinite(b) and b > a):
        raise ValueError('--window needs two times A < B (got %g %g)' % (a, b))
    return a, b


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    info = commands.add_parser('info', help='topics, counts, duration, parameters and changes')
    info.add_argument('file', type=Path)
    info.add_argument('--json', action='store_true', help='print JSON instead of text')
    for name, helptext in (('analyze', 'error, settling, effort and timing metrics'),
                           ('compare', 'the metrics of several runs side by side')):
        sub = commands.add_parser(name, help=helptext)
        if name == 'analyze':
            sub.add_argument('file', type=Path)
        else:
            sub.add_argument('files', type=Path, nargs='+')
            sub.add_argument('--out', type=Path, required=True, help='figure directory')
        sub.add_argument('--window', type=float, nargs=2, metavar=('A', 'B'),
                         help='also the error metrics over [A, B) (s)')
        sub.add_argument('--band', type=float, help='settling band (output units); default '
                         "2%% of each disturbance's magnitude")
        sub.add_argument('--json', action='store_true', help='print JSON instead of a table')
    plotter = commands.add_parser('plot', help='PNG figures of a run')
    plotter.add_argument('file', type=Path)
    plotter.add_argument('--out', type=Path, required=True, help='figure directory')
    player = commands.add_parser('play', help='republish the recorded messages')
    player.add_argument('file', type=Path)
    player.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    player.add_argument('--topics', nargs='+', help='only these topics')
    player.add_argument('--clock', type=float, nargs='?', const=40.0, default=None,
                        metavar='HZ', help='publish /clock at HZ (default 40) instead of a '
                        'recorded /clock')
    player.add_argument('--wait-for-subscribers', action='store_true',
                        help='wait (up to --wait-timeout) until every topic has a subscriber')
    player.add_argument('--wait-timeout', type=float, default=10.0, help='seconds (10)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``replay`` command line; return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: List[str] = []
    if '--ros-args' in argv:
        ros_args = argv[argv.index('--ros-args') + 1:]
        argv = argv[:argv.index('--ros-args')]
    args = _parser().parse_args(argv)
    try:
        if args.command == 'play':
            return play(args.file, args.rate, args.topics, args.clock,
                        args.wait_for_subscribers, args.wait_timeout, ros_args)
        if args.command == 'compare':
            runs = [load(path) for path in args.files]
            reports, figure = compare(runs, args.out, _window(args.window), args.band)
            if args.json:
                print(json.dumps({'runs': reports, 'figure': str(figure)}, indent=2))
            else:
                print(format_table(reports, [path.name for path in args.files]))
                print('figure: %s' % figure)
            return 0
        run = load(args.file)
        if args.command == 'info':
            print(json.dumps(info_json(run), indent=2) if args.json else describe(run))
        elif args.command == 'analyze':
            report = analyze(run, _window(args.window), args.band)
            print(json.dumps(report, indent=2) if args.json
                  else format_table([report], [args.file.name]))
        else:
            for path in plot(run, args.out):
                print(path)
        return 0
    except (OSError, ValueError, McapError) as error:
        print('replay: %s' % error, file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
