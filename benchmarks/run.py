"""
``python -m benchmarks.run``: measure the loop, print the table and write BENCHMARKS.md.

::

    python -m benchmarks.run [--quick] [--sections core,rates,...] [--write BENCHMARKS.md]

Sections (all by default): ``core`` (tick cost of each law against the floor of its RBF
networks), ``callback`` (the controller node's own ``compute_time`` per law, in a 1 kHz loop),
``rates`` (achieved rate, period jitter, missed ticks and CPU of the loop at 250, 500 and
1000 Hz, per executor, against a bare rclpy timer), ``latency`` (state to effort, trigger=timer
and trigger=state, against a bare echo), ``lockstep`` (simulated steps per wall second over DDS
and offline), ``realtime`` (the wall-time loop under CPU load and ROS commands, with and
without the real-time options, :mod:`benchmarks.realtime`), ``sweep`` (256 loops batched
against one offline run and a plain numpy script, :mod:`benchmarks.sweep`). ``--quick`` runs a
shorter version (under three minutes). Every figure is a median over repeats, and every ratio
is taken between runs made back to back in this run.

The ROS sections start the package's nodes as processes on the current ``ROS_DOMAIN_ID``
(loopback only: set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, as the Makefile does) and stop
them before they return.
"""

import argparse
import dataclasses
from dataclasses import dataclass
import datetime
import math
import os
from pathlib import Path
import platform
import sys
import tempfile
from typing import Callable, Dict, List, Optional, Sequence

from benchmarks import compare, core
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = ('core', 'callback', 'rates', 'latency', 'lockstep', 'realtime', 'sweep')
#: Scenario of the rate, latency and lockstep runs: Example 1 with Theorem 2.
LOOP_SCENARIO = ROOT / 'config' / 'example1_f_g_unknown.yaml'
#: Example 1 with Theorem 1, also run offline.
OFFLINE_THEOREM1_SCENARIO = ROOT / 'config' / 'example1_f_unknown.yaml'
US = 1e6

#: Retired targets of issue #5, reported as figures: only compiled code could meet them.
RETIRED = 'target %s retired: only compiled code could meet it (the team decided against it)'
CORE_RATIO_TARGET = 1.5          # Theorem 1 or 2 tick / floor
CALLBACK_SHARE_TARGET = 5.0      # percent of a 1 kHz period inside the callback
# Targets of issue #5.
MISSED_PP_TARGET = 1.0           # missed ticks, percentage points above the floor
JITTER_RATIO_TARGET = 1.5        # p99 jitter / floor's
OFFLINE_TARGET = 50.0            # offline, multiple of real time at 1 kHz (retired)
LOCKSTEP_TARGET = 2.0            # lockstep over DDS, multiple of real time at 1 kHz
# Targets of issue #12: the wall-time loop with the options, a CPU-bound process on every core.
RT_MISSED_PCT_TARGET = 0.5       # missed ticks, percent of the ticks
RT_INTERVAL_TARGET_S = 5e-3      # longest interval between two ticks
RT_RMS_RATIO_TARGET = 1.5        # RMS e after adaptation / the quiet run's
#: Scenarios of the real-time section: Example 1 (Theorem 2) and the two-link arm (Theorem 3).
REALTIME_SCENARIOS = (LOOP_SCENARIO, ROOT / 'config' / 'two_link.yaml')
#: The options compared: the nodes' defaults (SCHED_FIFO 50) and normal scheduling.
REALTIME_OPTIONS = {'off (thread_priority 0)': {'--thread-priority': '0'},
                    'on (defaults: FIFO 50)': {},
                    'on + lock_memory': {'--lock-memory': None}}


@dataclass
class Settings:
    """How long and how often each section runs."""

    ticks: int
    core_repeats: int
    loop_repeats: int
    window_s: float
    warmup_s: float
    rates: Sequence[float]
    executors: Sequence[str]
    latency_executors: Sequence[str]
    lockstep_executors: Sequence[str]
    callback_laws: Sequence[str]
    lockstep_s: float
    offline_s: float
    realtime_s: float = 20.0
    realtime_scenarios: Sequence[Path] = REALTIME_SCENARIOS
    realtime_loads: Sequence[str] = ('quiet', 'cpu', 'cpu+ros')
    realtime_gc: bool = True
    sweep_s: float = 10.0


FULL = Settings(ticks=3000, core_repeats=7, loop_repeats=3, window_s=5.0, warmup_s=1.0,
                rates=(250.0, 500.0, 1000.0), executors=('events', 'single', 'multi'),
                latency_executors=('events', 'single', 'multi'),
                # The MultiThreadedExecutor is left out of lockstep: its lockstep loop stalled
                # (seen: 3 simulated s not done in 10 minutes; its wall-time loop at 1 kHz
                # missed 68 % of the ticks).
                lockstep_executors=('events', 'single'),
                callback_laws=tuple(core.LAW_SCENARIOS),
                lockstep_s=10.0, offline_s=10.0)
QUICK = Settings(ticks=1000, core_repeats=3, loop_repeats=1, window_s=2.0, warmup_s=0.5,
                 rates=(250.0, 500.0, 1000.0), executors=('events',),
                 latency_executors=('events',), lockstep_executors=('events',),
                 callback_laws=('theorem1',), lockstep_s=3.0, offline_s=2.0,
                 realtime_s=4.0, realtime_scenarios=(LOOP_SCENARIO,),
                 realtime_loads=('quiet', 'cpu'), realtime_gc=False, sweep_s=2.0)


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """Return a markdown table."""
    lines = ['| ' + ' | '.join(headers) + ' |', '|' + '---|' * len(headers)]
    lines += ['| ' + ' | '.join(str(cell) for cell in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _us(seconds: float) -> str:
    return 'n/a' if not math.isfinite(seconds) else '%.1f' % (seconds * US)


def _x(ratio: float) -> str:
    return 'n/a' if not math.isfinite(ratio) else '%.2fx' % ratio


def _verdict(ok: bool) -> str:
    return 'met' if ok else 'missed'


def _median(values: Sequence[float]) -> float:
    values = [v for v in values if math.isfinite(v)]
    return float(np.median(values)) if values else math.nan


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass
class Section:
    """One section of the report: a title, what it measures, its table and its verdicts."""

    title: str
    text: str
    table: str
    verdicts: List[str]


def bench_core(settings: Settings, directory: Path) -> Section:
    """Measure the tick cost of each law (30 neurons) against the floor of its networks."""
    del directory
    results = core.measure(settings.ticks, settings.core_repeats)
    rows, verdicts = [], []
    for law, cost in results.items():
        target = ''
        if law in ('theorem1', 'theorem2'):
            target = 'retired'
            verdicts.append('core tick of %s: %s of its floor (%s)' % (
                law, _x(cost.ratio), RETIRED % ('%.1fx' % CORE_RATIO_TARGET)))
        shape = '%d x %d' % (cost.networks, cost.neurons) if cost.networks else '-'
        rows.append((law, cost.scenario, shape, _us(cost.tick_p50), _us(cost.tick_p99),
                     _us(cost.floor_p50), _us(cost.floor_p99), _x(cost.ratio), target))
    text = ('`controller.step` on the ticks of a real run of the scenario (replayed through a '
            'fresh controller), %d ticks x %d repeats; the floor is, per RBF network of the '
            'law, one `basis` + output `dot` + weight update `axpy` on the same states. '
            'Times in us.' % (settings.ticks, settings.core_repeats))
    return Section('Tick cost in the core', text, table(
        ('law', 'scenario', 'networks x neurons', 'tick p50', 'tick p99', 'floor p50',
         'floor p99', 'tick / floor', 'target'), rows), verdicts)


def _log(text: str) -> None:
    print('benchmarks.run:   %s' % text, file=sys.stderr, flush=True)


def _loop(settings: Settings, directory: Path, config: Path, rate_hz: float, executor: str,
          trigger: str, beside: Optional[str] = None):
    from benchmarks import ros
    run = ros.run_loop(config, rate_hz, executor, trigger, settings.window_s, settings.warmup_s,
                       directory, beside)
    _log('%s %g Hz %s trigger=%s: %.1f Hz, p99 jitter %s us, missed %.2f %%, compute p50 %s '
         'us, CPU %.0f %%, %d latencies' % (
             config.name, rate_hz, executor, trigger, run.period['rate_hz'],
             _us(run.period['jitter_p99']), run.period['missed_pct'], _us(run.compute_p50),
             run.cpu_pct, len(run.latency)))
    return run


def _repeat_loop(settings: Settings, directory: Path, config: Path, rate_hz: float,
                 executor: str, trigger: str, beside: Optional[str] = None) -> list:
    return [_loop(settings, directory, config, rate_hz, executor, trigger, beside)
            for _ in range(settings.loop_repeats)]


def bench_callback(settings: Settings, directory: Path) -> Section:
    """Measure the node's tick per law at 1 kHz: its own work, and the publish of the effort."""
    period = 1e-3
    rows, verdicts = [], []
    for law in settings.callback_laws:
        runs = _repeat_loop(settings, directory, core.CONFIG / core.LAW_SCENARIOS[law], 1000.0,
                            'events', 'timer', beside='publish')
        p50 = _median([run.compute_p50 for run in runs])
        work_p50 = _median([run.work_p50 for run in runs])
        publish_p50 = _median([run.publish_p50 for run in runs])
        bare_p50 = _median([run.beside['publish_p50'] for run in runs])
        publish_ratio = _median([run.publish_p50 / run.beside['publish_p50'] for run in runs])
        share = 100.0 * work_p50 / period
        rows.append((law, core.LAW_SCENARIOS[law], _us(p50),
                     _us(_median([run.compute_p99 for run in runs])),
                     _us(_median([run.compute_cpu_p50 for run in runs])), _us(publish_p50),
                     _us(bare_p50), _x(publish_ratio), _us(work_p50),
                     _us(_median([run.work_p99 for run in runs])), '%.1f %%' % share,
                     'retired'))
        verdicts.append(
            '%s inside the callback: its work, state in to effort ready, %.1f %% of a 1 kHz '
            'period; %.1f %% with the publish, whose p50 (%s us) is %s the bare publish beside '
            'it (%s)' % (law, share, 100.0 * p50 / period, _us(publish_p50), _x(publish_ratio),
                         RETIRED % ('< %g %%' % CALLBACK_SHARE_TARGET)))
    text = ("The controller node's own timing (its `controller/internals`) in a wall-time loop "
            'at 1 kHz (simulator `lockstep:=false`, controller `trigger:=timer`, '
            'EventsExecutor), %d x %g s: `compute_time`, from the start of the tick callback '
            'to after the effort is published, with `compute_cpu_time`, the thread CPU time '
            'of the same span (wall time less preemption: the processes share two cores '
            "here); `publish_time`, the effort's publish within it; and the work, "
            '`compute_time - publish_time` per tick: state in to effort ready, which the '
            "target is taken on. The publish's floor: `benchmarks.bare publish`, a bare "
            'node publishing the same serialized effort-sized JointState at 1 kHz beside the '
            'loop, timed the same way; each publish has one reader in another process (the '
            'simulator; the probe). Times in us.' % (settings.loop_repeats, settings.window_s))
    return Section('Tick cost inside the controller callback', text, table(
        ('law', 'scenario', 'compute p50', 'compute p99', 'thread CPU p50', 'publish p50',
         'bare publish p50', 'publish / bare', 'work p50', 'work p99', 'work p50 / 1 ms',
         'target'), rows), verdicts)


def bench_rates(settings: Settings, directory: Path) -> Section:
    """Measure rate, jitter, missed ticks and CPU of the loop against a bare rclpy timer."""
    from benchmarks import ros
    rows, verdicts = [], []
    for rate in settings.rates:
        for executor in settings.executors:
            loops, alone, jitter_ratios, missed_differences = [], [], [], []
            for _ in range(settings.loop_repeats):
                loop = _loop(settings, directory, LOOP_SCENARIO, rate, executor, 'timer',
                             beside='timer')
                floor = ros.run_bare_timer(rate, executor, settings.window_s,
                                           settings.warmup_s, directory)
                for where, stats in (('beside the loop', loop.beside), ('alone', floor)):
                    _log('bare timer %s %g Hz %s: %.1f Hz, p99 jitter %s us, missed %.2f %%'
                         % (where, rate, executor, stats['rate_hz'], _us(stats['jitter_p99']),
                            stats['missed_pct']))
                loops.append(loop)
                alone.append(floor)
                jitter_ratios.append(loop.period['jitter_p99'] / loop.beside['jitter_p99'])
                missed_differences.append(loop.period['missed_pct']
                                          - loop.beside['missed_pct'])
            for name, stats, cpu in (
                    ('loop', [run.period for run in loops], [run.cpu_pct for run in loops]),
                    ('bare timer beside the loop', [run.beside for run in loops], None),
                    ('bare timer alone', alone, None)):
                rows.append(('%g' % rate, executor, name,
                             '%.1f' % _median([s['rate_hz'] for s in stats]),
                             _us(_median([s['jitter_p50'] for s in stats])),
                             _us(_median([s['jitter_p99'] for s in stats])),
                             _us(_median([s['jitter_max'] for s in stats])),
                             '%.2f' % _median([s['missed_pct'] for s in stats]),
                             '%.0f' % _median(cpu) if cpu else '', '', ''))
            jitter_ratio = _median(jitter_ratios)
            missed_difference = _median(missed_differences)
            rows[-3] = rows[-3][:-2] + (_x(jitter_ratio), '%+.2f' % missed_difference)
            ok = jitter_ratio <= JITTER_RATIO_TARGET and missed_difference <= MISSED_PP_TARGET
            verdicts.append('%g Hz, %s: p99 jitter %s of the bare timer beside it (target <= '
                            '%.1fx), missed %+.2f pp (target <= %g pp): %s' % (
                                rate, executor, _x(jitter_ratio), JITTER_RATIO_TARGET,
                                missed_difference, MISSED_PP_TARGET, _verdict(ok)))
    text = ('Wall time: simulator `lockstep:=false` (wall timer), controller '
            "`trigger:=timer`, reference timer, all at the rate, scenario %s; the controller's "
            'tick intervals (`dt` of its internals) after %g s of warm-up, %d x %g s. The '
            'floor: `benchmarks.bare timer`, one node with an empty timer callback, same '
            'executor, spun the same way, as one more process beside the loop for the whole '
            'run (its ticks in the same window: the same machine under the same load, which '
            'the ratios are taken against), and alone, back to back with the loop. Jitter = '
            '|interval - period| in us; missed in percent of the periods; CPU of the '
            'controller process in percent of one core (/proc/<pid>/stat).' % (
                LOOP_SCENARIO.name, settings.warmup_s, settings.loop_repeats,
                settings.window_s))
    return Section('Rate, jitter, missed ticks and CPU', text, table(
        ('rate Hz', 'executor', 'run', 'achieved Hz', 'jitter p50', 'jitter p99',
         'jitter max', 'missed %', 'CPU %', 'p99 jitter / floor beside',
         'missed - floor beside (pp)'), rows), verdicts)


def bench_latency(settings: Settings, directory: Path) -> Section:
    """Measure the state-to-effort latency of each trigger against a bare echo's round trip."""
    from benchmarks import ros
    rows, verdicts = [], []
    for executor in settings.latency_executors:
        echoes = [ros.run_echo(1000.0, executor, settings.window_s, settings.warmup_s)
                  for _ in range(settings.loop_repeats)]
        echo_p50 = _median([_percentile(e, 50) for e in echoes])
        echo_p99 = _median([_percentile(e, 99) for e in echoes])
        rows.append((executor, 'bare echo (round trip)', _us(echo_p50), _us(echo_p99), '', '',
                     ''))
        for trigger in ('timer', 'state'):
            runs = _repeat_loop(settings, directory, LOOP_SCENARIO, 1000.0, executor, trigger)
            p50 = _median([_percentile(run.latency, 50) for run in runs])
            p99 = _median([_percentile(run.latency, 99) for run in runs])
            missed = _median([run.period['missed_pct'] for run in runs])
            rows.append((executor, 'trigger=%s' % trigger, _us(p50), _us(p99),
                         _x(p50 / echo_p50), _x(p99 / echo_p99), '%.2f' % missed))
            verdicts.append('latency, %s, trigger=%s: p50 %s us (%s of the echo round trip), '
                            'p99 %s us' % (executor, trigger, _us(p50), _x(p50 / echo_p50),
                                           _us(p99)))
    text = ('At 1 kHz in wall time (scenario %s): time from the probe receiving a `state` to '
            "it receiving the first `effort` stamped with that state's stamp. The floor: a "
            'state-sized JointState sent at 1 kHz from this process to `benchmarks.bare echo` '
            'and back (two hops; the latency is one hop plus the controller). %d x %g s. '
            'Times in us.' % (LOOP_SCENARIO.name, settings.loop_repeats, settings.window_s))
    return Section('Latency from state to effort', text, table(
        ('executor', 'run', 'p50', 'p99', 'p50 / echo p50', 'p99 / echo p99',
         'missed %'), rows), verdicts)


def bench_lockstep(settings: Settings, directory: Path) -> Section:
    """Measure simulated steps per wall second of a whole scenario, over DDS and offline."""
    from benchmarks import ros
    rows, verdicts = [], []
    real_time = 1000.0
    offline, offline_verdicts = {}, []
    for config in (OFFLINE_THEOREM1_SCENARIO, LOOP_SCENARIO):
        steps = offline[config] = _median([ros.offline_steps_per_s(config, settings.offline_s)
                                           for _ in range(settings.loop_repeats)])
        rows.append(('offline (run_offline), %s' % config.name, '', '%.0f' % steps,
                     _x(steps / real_time), '1.00x' if config == LOOP_SCENARIO else '', '',
                     ''))
        offline_verdicts.append('offline %s: %s real time (%s)' % (
            config.name, _x(steps / real_time), RETIRED % ('>= %gx' % OFFLINE_TARGET)))
    for executor in settings.lockstep_executors:
        summaries = [ros.run_lockstep(LOOP_SCENARIO, settings.lockstep_s, executor, directory)
                     for _ in range(settings.loop_repeats)]
        steps = _median([s['steps_per_s'] for s in summaries])
        rows.append(('lockstep over DDS', executor, '%.0f' % steps, _x(steps / real_time),
                     _x(steps / offline[LOOP_SCENARIO]),
                     _us(_median([s['compute_time_mean_s'] for s in summaries])),
                     _us(_median([s['compute_time_p99_s'] for s in summaries]))))
        verdicts.append('lockstep over DDS (%s) >= %gx real time: %s (%s)' % (
            executor, LOCKSTEP_TARGET, _verdict(steps / real_time >= LOCKSTEP_TARGET),
            _x(steps / real_time)))
    verdicts[:0] = offline_verdicts
    text = ('Scenario %s at 1 kHz: `python -m adaptive_rbf_control.scenario %s --duration %g` '
            '(simulator `lockstep:=true`, controller `trigger:=state`, all nodes on sim time; '
            'steps/s from its summary) and `adaptive_rbf_control.offline.run_offline` for '
            '%g simulated s, on it and on %s (Example 1 with Theorem 1); %d repeats. Compute '
            'times (node callback, lockstep) in us.' % (
                LOOP_SCENARIO.name, LOOP_SCENARIO.relative_to(ROOT), settings.lockstep_s,
                settings.offline_s, OFFLINE_THEOREM1_SCENARIO.name, settings.loop_repeats))
    return Section('Lockstep and offline speed', text, table(
        ('run', 'executor', 'steps/s', 'x real time', 'x offline', 'compute mean',
         'compute p99'), rows), verdicts)


def _realtime_row(label: str, summary: dict) -> tuple:
    trips = summary['watchdog_trips']
    answers = summary['command_answers_s']
    error = ', '.join('%.2e' % v for v in summary['rms_after'])
    peak = ', '.join('%.2e' % v for v in summary['max_abs_error'])
    return (label, '%.2f' % (100.0 * summary['missed_ticks'] / max(summary['ticks'], 1)),
            '%.2f' % (summary['longest_interval_s'] * 1e3),
            '%.2f' % (summary['jitter_p999_s'] * 1e3),
            ' / '.join(str(v) for v in trips.values()), error, peak,
            ' / '.join('%.0f' % (100 * v) for v in summary['cpu'].values()),
            ('%.0f / %.0f' % (1e3 * float(np.median(answers)), 1e3 * max(answers))
             if answers else ''))


def bench_realtime(settings: Settings, directory: Path) -> Section:
    """Measure the wall-time loop under load with and without the real-time options."""
    from adaptive_rbf_control.config import load_scenario
    from benchmarks import realtime
    rows, verdicts = [], []
    for config in settings.realtime_scenarios:
        gain = ['/controller', 'kv', repr(float(load_scenario(config).controller['kv']))]
        quiet_rms = None
        floors = {}
        for load in ('quiet', 'cpu'):
            _log('realtime floor, %s' % load)
            floors[load] = found = realtime.run_floor(load, settings.realtime_s)
            rows.append(('bare thread (before %s)' % config.name, load,
                         'SCHED_FIFO 50' if found['priority_taken'] else 'normal',
                         '%.2f' % (100.0 * found['missed_ticks'] / found['ticks']),
                         '%.2f' % (found['longest_interval_s'] * 1e3),
                         '%.2f' % (found['jitter_p999_s'] * 1e3)) + ('',) * 5)
        for load in settings.realtime_loads:
            for label, options in REALTIME_OPTIONS.items():
                if 'lock_memory' in label and (load != 'cpu' or not settings.realtime_gc):
                    continue
                _log('realtime %s, %s, %s' % (config.name, load, label))
                summary = realtime.run_case(config, load, settings.realtime_s, directory,
                                            options, gain=gain)
                rows.append((config.name, load) + _realtime_row(label, summary))
                rms = max(summary['rms_after'])
                if load == 'quiet' and label.startswith('on ('):
                    quiet_rms = rms
                if load == 'cpu' and label.startswith('on ('):
                    missed_pct = 100.0 * summary['missed_ticks'] / max(summary['ticks'], 1)
                    ratio = rms / quiet_rms if quiet_rms else math.nan
                    trips = sum(summary['watchdog_trips'].values())
                    bare = floors['cpu']
                    ok = (missed_pct < RT_MISSED_PCT_TARGET
                          and summary['longest_interval_s'] <= RT_INTERVAL_TARGET_S
                          and trips == 0 and ratio <= RT_RMS_RATIO_TARGET)
                    verdicts.append(
                        'real time, %s, options on, a CPU-bound process on every core: '
                        'missed %.2f %% (target < %g %%), longest interval %.2f ms (target '
                        '<= %g ms), %d watchdog trips (target 0), RMS e after %.2fx the quiet '
                        "run's (target <= %gx): %s; the bare thread under the same load: "
                        'missed %.2f %%, longest interval %.2f ms' % (
                            config.name, missed_pct, RT_MISSED_PCT_TARGET,
                            summary['longest_interval_s'] * 1e3, RT_INTERVAL_TARGET_S * 1e3,
                            trips, ratio, RT_RMS_RATIO_TARGET, _verdict(ok),
                            100.0 * bare['missed_ticks'] / bare['ticks'],
                            bare['longest_interval_s'] * 1e3))
    if settings.realtime_gc:
        for mode in ('slack', 'freeze', 'python'):
            _log('realtime gc %s' % mode)
            summary = realtime.run_case(LOOP_SCENARIO, 'cpu', settings.realtime_s, directory,
                                        {}, gc_mode=mode)
            rows.append((LOOP_SCENARIO.name, 'cpu') + _realtime_row(
                'on, ADAPTIVE_RBF_GC=%s' % mode, summary))
    text = ('Each row: `python -m adaptive_rbf_control.scenario <scenario> --realtime '
            '--duration %g [options]` (simulator `lockstep:=false`, controller '
            '`trigger:=timer`, 1 kHz; the runner and its watcher at SCHED_FIFO 10 below the '
            'nodes) under a load: quiet; cpu, `python -c "while True: pass"` on each core; '
            'cpu+ros, the same and every %g s a fresh process that sets the running '
            "controller's kv to its value and describes it (`python -m benchmarks.realtime "
            'command`; its two answer times, median / max). Options off: `--thread-priority '
            '0`; on: the defaults (SCHED_FIFO 50 on every thread of the three nodes); '
            '`--lock-memory` adds mlockall. The garbage collector rows set ADAPTIVE_RBF_GC '
            '(slack, the default: start-up frozen, collections between callbacks; freeze: '
            "start-up frozen, Python's own collections; python: untouched). Missed ticks in "
            'percent of the ticks; tick intervals from the dt of the internals; watchdog trips '
            'controller / simulator; RMS e after rms_after_s and max |e| over the run; CPU in '
            'percent of a core, controller / simulator / reference.' % (
                settings.realtime_s, realtime.COMMAND_PERIOD_S))
    text += (" The bare thread rows are the machine's floor, measured before each scenario's "
             'cases under the same loads: `python -m benchmarks.realtime floor %g`, a thread '
             'with no ROS and no work at SCHED_FIFO 50 that sleeps to each deadline of a 1 kHz '
             "grid, its intervals counted as the loop's." % settings.realtime_s)
    return Section('Real time under load', text, table(
        ('scenario', 'load', 'options', 'missed %', 'longest interval ms',
         'jitter p99.9 ms', 'watchdog trips', 'RMS e after', 'max abs e', 'CPU %',
         'command answer ms'), rows), verdicts)


def bench_sweep(settings: Settings, directory: Path) -> Section:
    """Measure a sweep's throughput: 256 loops batched against one run and a plain script."""
    from benchmarks import sweep
    found = sweep.measure(settings.sweep_s, settings.loop_repeats)
    single = found['single']
    rows = [
        ('plain numpy script (benchmarks/plain.py)', 1, '%.1f' % found['plain'],
         _x(found['plain'] / single)),
        ('offline runner, one run (run_offline)', 1, '%.1f' % single, '1.00x'),
        ('256 loops batched, this process (run_points)', 256, '%.1f' % found['batch'],
         _x(found['batch'] / single)),
        ('256 loops batched, local executor, %d processes' % found['workers'], 256,
         '%.1f' % found['local'], _x(found['local'] / single)),
    ]
    ratio = found['local'] / single
    verdicts = [
        "sweep of 256 Example 1 loops >= %gx the single run's throughput: %s (%s)" % (
            sweep.THROUGHPUT_TARGET, _verdict(ratio >= sweep.THROUGHPUT_TARGET), _x(ratio)),
        'single offline run no slower than the plain numpy script: %s (%s of its speed)' % (
            _verdict(single >= found['plain']), _x(single / found['plain'])),
    ]
    text = ('`python -m benchmarks.sweep --duration %g --repeats %d` (Example 1 with Theorem 1, '
            '%s, 1 kHz, %g simulated s a run; the 256 points a 16 x 16 grid of kv and lambda, '
            '`%s`). Throughput: runs x simulated s per wall s; the kinds run in turns, medians '
            'of %d rounds.' % (settings.sweep_s, settings.loop_repeats, sweep.SCENARIO.name,
                               settings.sweep_s, ' '.join('--set ' + g for g in sweep.GRID),
                               settings.loop_repeats))
    return Section('Sweep throughput', text, table(
        ('run', 'loops', 'throughput (x real time)', 'x one offline run'), rows), verdicts)


RUNNERS: Dict[str, Callable[[Settings, Path], Section]] = {
    'core': bench_core, 'callback': bench_callback, 'rates': bench_rates,
    'latency': bench_latency, 'lockstep': bench_lockstep, 'realtime': bench_realtime,
    'sweep': bench_sweep}


def machine() -> List[str]:
    """Return lines describing the machine, the software and the load."""
    model = 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = Path('/proc/loadavg').read_text().split()[:3]
    except OSError:
        load = ['?'] * 3
    versions = ['Python %s' % platform.python_version(), 'numpy %s' % np.__version__]
    try:
        from importlib.metadata import version
        versions.append('rclpy %s' % version('ros-jazzy-rclpy'))
    except Exception:  # noqa: B902 - the version is only informative
        pass
    return ['%s, %d cores (%s), %s' % (platform.node(), os.cpu_count() or 0, model,
                                       platform.platform()),
            ', '.join(versions) + ', RMW %s, ROS_DOMAIN_ID %s' % (
                os.environ.get('RMW_IMPLEMENTATION', '?'),
                os.environ.get('ROS_DOMAIN_ID', '0')),
            'load average at the start: %s' % ' '.join(load)]


def render(sections: Sequence[Section], command: str, machine_lines: Sequence[str],
           started: str, elapsed_s: float) -> str:
    """Return BENCHMARKS.md: machine, command, verdicts, then one table per section."""
    lines = ['# Benchmarks', '',
             'Generated by `%s` on %s (%.0f s). Regenerate with `make bench` (or '
             '`make bench QUICK=1`); numbers from another run or machine are not comparable '
             'one by one, ratios are.' % (command, started, elapsed_s), '',
             '## Machine', '']
    lines += ['- %s' % line for line in machine_lines]
    lines += ['', '## Targets', '']
    lines += ['- %s' % verdict for section in sections for verdict in section.verdicts]
    for section in sections:
        lines += ['', '## %s' % section.title, '', section.text, '', section.table]
    return '\n'.join(lines) + '\n'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(prog='benchmarks.run', description=__doc__.split('\n')[1])
    parser.add_argument('--quick', action='store_true', help='a shorter run (< 3 minutes)')
    parser.add_argument('--sections', default=','.join(SECTIONS),
                        help='comma-separated sections to run (default: all of %s)'
                        % ', '.join(SECTIONS))
    parser.add_argument('--ticks', type=int, default=None, help='core: ticks per repeat')
    parser.add_argument('--repeats', type=int, default=None, help='repeats of every run')
    parser.add_argument('--write', type=Path, default=None, metavar='FILE',
                        help='also write the report (markdown) to FILE')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Run the benchmarks of the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    chosen = [name.strip() for name in args.sections.split(',') if name.strip()]
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown:
        print('benchmarks.run: unknown sections %s; known: %s' % (
            ', '.join(unknown), ', '.join(SECTIONS)), file=sys.stderr)
        return 2
    settings = QUICK if args.quick else FULL
    if args.ticks is not None:
        settings = dataclasses.replace(settings, ticks=args.ticks)
    if args.repeats is not None:
        settings = dataclasses.replace(settings, core_repeats=args.repeats,
                                       loop_repeats=args.repeats)
    command = 'python -m benchmarks.run ' + ' '.join(sys.argv[1:] if argv is None else argv)
    started = datetime.datetime.now().strftime('%Y-%m-%d %H:%M')
    machine_lines = machine()
    clock = datetime.datetime.now()
    sections = []
    with tempfile.TemporaryDirectory(prefix='arc_bench_') as directory:
        for name in SECTIONS:
            if name in chosen:
                print('benchmarks.run: %s ...' % name, file=sys.stderr, flush=True)
                sections.append(RUNNERS[name](settings, Path(directory)))
    elapsed = (datetime.datetime.now() - clock).total_seconds()
    report = render(sections, command.strip(), machine_lines, started, elapsed)
    print(report, end='')
    if args.write is not None:
        kept = ''
        if args.write.exists():
            _, found, tail = args.write.read_text().partition('\n' + compare.TITLE + '\n')
            kept = found.lstrip('\n') + tail.split('\n## ', 1)[0] if found else ''
        args.write.write_text(report + ('\n' + kept.rstrip('\n') + '\n' if kept else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
