"""
Analyse a loaded run: tracking error, settling, effort, chattering and timing (ROS-free).

::

    run = load('run.mcap')
    report = analyze(run, window=(2.0, 10.0))    # JSON-ready dict
    print(format_table([report], ['run.mcap']))
    print(describe(run))                          # the ``replay info`` text
    result = to_run_result(run)                   # an offline.RunResult, for figures

What each metric means: ``docs/DESIGN.md``, "Recording and replay".
"""

import math
from typing import List, Optional, Sequence, Tuple

from adaptive_rbf_control import metrics
from adaptive_rbf_control.replay.load import Disturbance, LoadedRun, Series
from adaptive_rbf_control.timebase import NS_PER_S, seconds
import numpy as np

SETTLING_BAND_FRACTION = 0.02
COMPUTE_PERCENTILES = (50.0, 90.0, 99.0)
US_PER_S = 1e6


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


def internal(result, name: str) -> Optional[np.ndarray]:
    """Return the column of the internal ``name`` of a RunResult, or None."""
    if name in result.internal_names:
        return result.internals[:, result.internal_names.index(name)]
    return None


def _timing(run: LoadedRun, result) -> dict:
    ticks = run.ticks
    report: dict = {'configured_rate_hz': run.parameter('rate_hz')}
    if len(result.t) > 1 and result.t[-1] > result.t[0]:
        report['achieved_rate_hz'] = metrics.achieved_rate(result.t)
    logs = (ticks.log_time_ns - ticks.log_time_ns[0]) / NS_PER_S
    if len(logs) > 1 and logs[-1] > logs[0]:
        report['arrival_rate_hz'] = metrics.achieved_rate(logs)
    for name in ('missed_ticks', 'late_ticks'):
        counter = internal(result, name)
        if counter is not None:
            report[name] = int(np.nanmax(counter))
    rate = report['configured_rate_hz']
    if isinstance(rate, (int, float)) and rate > 0 and len(result.t) > 1:
        report['stamp_gaps'] = metrics.missed_ticks(result.t, 1.0 / float(rate))
    compute = internal(result, 'compute_time')
    if compute is not None and np.any(np.isfinite(compute)):
        finite = compute[np.isfinite(compute)] * US_PER_S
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
        lines.append('  %s (read at %+.3f s):' % (node, seconds(read - start)))
        for name in sorted(run.parameters[node]):
            lines.append('    %s = %s' % (name, run.parameters[node][name]))
    if not run.parameters:
        lines.append('  (none recorded)')
    lines.append('parameter changes:')
    for change in run.changes:
        at = ' (t = %.4f s)' % change.t if math.isfinite(change.t) else ''
        lines.append('  %+.3f s%s  %s  %s: %s -> %s' % (
            seconds(change.log_time_ns - start), at, change.node, change.name,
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
