"""
``scenario``: run one scenario's nodes as separate processes and summarise the run.

::

    scenario [CONFIG.yaml] [--duration S] [--realtime] [--record FILE] [--summary-json FILE]
             [--thread-priority N] [--cpu-affinity CPUS] [--lock-memory]

Starts the simulator, the controller and the reference of the scenario file (default: Example 1
with Theorem 2) as ROS 2 processes on the current ``ROS_DOMAIN_ID``, each as
``python -m <module> --ros-args --params-file CONFIG -p ...``, runs them for the duration (the
file's ``duration_s`` unless ``--duration``), stops them with SIGINT (then SIGTERM and SIGKILL
after bounded waits) and prints the run's summary: RMS error per output over the whole run and
after ``rms_after_s``, peak |u|, the achieved rate, missed and late ticks, the longest gap
between two ticks' stamps (wall time: a stall of the loop, during which a watchdog may have
tripped and the safe effort been applied), wall time and steps per second. The figures come
from what this process received: the controller's internals (the tracking errors e or e_i,
and the effort it published, ``effort_<input>``), through :mod:`adaptive_rbf_control.metrics`,
the nodes' last ``/diagnostics`` (their watchdogs' trips) and their CPU time. The real-time
options given (:mod:`adaptive_rbf_control.realtime`) go to the loop's three nodes.
This process does not subscribe ``effort``: every reader of it costs the controller's publish
and the loop's step.

The design notes are in ``docs/DESIGN.md``.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence

from adaptive_rbf_control import cdr, metrics, parameters, realtime, ros_common, timebase
from adaptive_rbf_control.config import ConfigError, load_scenario, Scenario
from adaptive_rbf_control.loop import EFFORT_INTERNAL
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from plant_sims import make_plant
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

DEFAULT_CONFIG = 'example1_f_g_unknown.yaml'
NODE_MODULES = {'controller': 'adaptive_rbf_control.nodes.controller',
                'reference': 'adaptive_rbf_control.nodes.reference',
                'recorder': 'adaptive_rbf_control.nodes.recorder'}
#: Longest wait for the processes to find each other and for the first tick.
STARTUP_TIMEOUT_S = 60.0
#: Longest time without a new tick before the run is declared stalled.
STALL_TIMEOUT_S = 15.0
#: The runner (its watcher) runs this far below the loop's SCHED_FIFO priority.
WATCH_PRIORITY_BELOW = 10
#: Lockstep's thread_priority unless one is given: simulated time needs no real-time
#: scheduling, and loop nodes at SCHED_FIFO running flat out starve a recorder at normal
#: priority, which then loses the oldest messages of its queues.
LOCKSTEP_PRIORITY = 0
#: Waits after SIGINT, then after SIGTERM, before the next signal.
STOP_WAITS_S = (10.0, 3.0)
# Deep enough that nothing is lost while this process is briefly descheduled.
_WATCH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
_RECORDED_TOPICS = {'state': JointState, 'effort': JointState, 'reference': JointTrajectory,
                    'controller/internals': JointState, '/clock': Clock}


class RunError(RuntimeError):
    """The run could not be carried out (a node failed, the loop stalled)."""


class Interrupted(RunError):
    """SIGINT or SIGTERM stopped the runner before the run had a tick: a clean stop."""


def default_config() -> Path:
    """Return Example 1's scenario file: the installed one, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('adaptive_rbf_control')) / 'config'
    except (ImportError, LookupError, ValueError):
        share = None
    if share is not None and (share / DEFAULT_CONFIG).is_file():
        return share / DEFAULT_CONFIG
    return Path(__file__).resolve().parents[1] / 'config' / DEFAULT_CONFIG


def node_command(module: str, config: Path, overrides: Dict[str, str],
                 before: Sequence[str] = ()) -> List[str]:
    """Return the command line of one node process: the same interpreter, ``-m module``."""
    command = [sys.executable, '-m', module, *before, '--ros-args']
    if config is not None:
        command += ['--params-file', str(config)]
    for name, value in overrides.items():
        command += ['-p', '%s:=%s' % (name, value)]
    return command


def cpu_seconds(pid: int) -> float:
    """Return the CPU time (user + system, s) a process has used, from /proc/<pid>/stat."""
    text = Path('/proc/%d/stat' % pid).read_text()
    fields = text[text.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class NodeProcess:
    """One node in a child process, stopped by SIGINT, then SIGTERM, then SIGKILL."""

    def __init__(self, name: str, command: List[str]) -> None:
        self.name = name
        self.command = command
        self.process = subprocess.Popen(command, stdin=subprocess.DEVNULL)

    def exited(self) -> Optional[int]:
        """Return the exit status, or None while it runs."""
        return self.process.poll()

    def cpu_s(self) -> float:
        """Return the CPU time (user and system, s) the process has used so far (Linux)."""
        try:
            return cpu_seconds(self.process.pid)
        except OSError:
            return float('nan')

    def signal(self, signum: int) -> None:
        """Send ``signum`` if the process still runs."""
        if self.process.poll() is None:
            self.process.send_signal(signum)

    def wait(self, timeout: float) -> Optional[int]:
        """Wait up to ``timeout`` seconds; return the status or None."""
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None


def stop_processes(processes: Sequence[NodeProcess]) -> Dict[str, int]:
    """Stop ``processes`` together: SIGINT, then SIGTERM, then SIGKILL; return the statuses."""
    for process in processes:
        process.signal(signal.SIGINT)
    for signum, wait_s in ((signal.SIGTERM, STOP_WAITS_S[0]), (signal.SIGKILL, STOP_WAITS_S[1])):
        deadline = time.monotonic() + wait_s
        for process in processes:
            if process.wait(max(0.0, deadline - time.monotonic())) is None:
                process.signal(signum)
    return {process.name: process.wait(STOP_WAITS_S[1]) for process in processes}


class Watcher(Node):
    """
    Collect the controller's internals of one run.

    Parameters
    ----------
    context : Context
        The rclpy context of this process.
    steps : int
        Lockstep: the number of ticks of the run (indexed by stamp / period).
    period_ns : int
        The controller period.
    realtime : bool
        Wall time: ticks are appended as they come, until their dt add up to the duration.
    duration_s : float
        The duration (realtime).

    """

    def __init__(self, context: Context, steps: int, period_ns: int, realtime: bool,
                 duration_s: float) -> None:
        super().__init__('scenario_runner', context=context)
        self.steps = steps
        self.period_ns = period_ns
        self.realtime = realtime
        self.duration_s = duration_s
        self.names: Optional[List[str]] = None
        self.dt_index = 0
        self.internals: Optional[np.ndarray] = None
        self.have = np.zeros(steps, dtype=bool)
        self.rows: List[np.ndarray] = []
        self.stamps: List[int] = []  # realtime: the stamps of the ticks (ns)
        self.elapsed_s = 0.0
        self.first_wall: Optional[float] = None
        self.last_wall: Optional[float] = None
        self.done = False
        # Raw: this process shares the cores with the loop, and a message object per tick of
        # each topic would cost it more CPU than everything else it does (see cdr).
        self.internals_sub = self.create_subscription(
            JointState, 'controller/internals', self._on_internals, _WATCH_QOS, raw=True)
        #: The latest diagnostics of each node, ``{status name: {key: value}}``.
        self.diagnostics: Dict[str, Dict[str, str]] = {}
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        self._placeholders = []

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def count(self, node_name: str, key: str) -> int:
        """Return the count ``key`` of the latest diagnostics of ``node_name`` (0 if none)."""
        for name, values in self.diagnostics.items():
            if name.startswith(node_name + ':') and key in values:
                return int(values[key])
        return 0

    def offer_topics(self) -> None:
        """Offer a silent publisher on each recorded topic (see the module notes)."""
        for topic, kind in _RECORDED_TOPICS.items():
            qos = ros_common.CLOCK_QOS if topic == '/clock' else ros_common.PUBLISHER_QOS
            self._placeholders.append(self.create_publisher(kind, topic, qos))

    def _index(self, msg: cdr.JointStateSample) -> int:
        return (msg.sec * timebase.NS_PER_S + msg.nanosec + self.period_ns // 2) // self.period_ns

    def _on_internals(self, data: bytes) -> None:
        now = time.monotonic()
        try:
            msg = cdr.joint_state(data)
        except cdr.CdrError:
            return  # not from the controller: nothing to summarise
        if self.names is None:
            self.names = list(msg.name)
            self.dt_index = self.names.index('dt')
            self.internals = np.full((self.steps, len(self.names)), np.nan)
            self.first_wall = now
        row = np.array(msg.position)
        if row.size != len(self.names):
            return
        self.last_wall = now
        if self.realtime:
            if not self.done:
                self.rows.append(row)
                self.stamps.append(msg.sec * timebase.NS_PER_S + msg.nanosec)
                self.elapsed_s += row[self.dt_index]
                self.done = self.elapsed_s >= self.duration_s
            return
        k = self._index(msg)
        if k >= self.steps:
            self.done = True
        elif k >= 0:
            self.internals[k] = row
            self.have[k] = True
            self.done = k == self.steps - 1

    @property
    def ticks(self) -> int:
        """Return the number of ticks received."""
        return len(self.rows) if self.realtime else int(self.have.sum())

    def subscribed(self, topic: str, node_name: str) -> bool:
        """Tell whether the graph shows ``node_name`` subscribed to ``topic``."""
        full = self.resolve_topic_name(topic)
        return any(info.node_name == node_name
                   for info in self.get_subscriptions_info_by_topic(full))


def summarise(watcher: Watcher, scenario: Scenario, period_ns: int, realtime: bool,
              cpu: Optional[Dict[str, float]] = None) -> dict:
    """
    Return the run's figures from what ``watcher`` received (see the module docstring).

    ``cpu`` is each node's share of a core over the run (CPU time over wall time).
    """
    plant = make_plant(scenario.plant)
    outputs = list(plant.output_names)
    names = watcher.names or []
    if realtime:
        internals = np.array(watcher.rows).reshape(-1, len(names))
        dt = internals[:, names.index('dt')] if len(internals) else np.empty(0)
        t = np.cumsum(dt) - (dt[0] if len(dt) else 0.0)
        stamps = np.array(watcher.stamps, dtype=np.int64)
        gap_s = float(np.diff(stamps).max()) / timebase.NS_PER_S if len(stamps) > 1 else 0.0
    else:
        internals = watcher.internals[watcher.have]
        t = np.nonzero(watcher.have)[0] * (period_ns / timebase.NS_PER_S)
        dt = internals[:, names.index('dt')]
        gap_s = period_ns / timebase.NS_PER_S
    if len(internals) == 0:
        raise RunError('no tick was received')
    columns = ['e'] if 'e' in names else ['e_%d' % (j + 1) for j in range(len(outputs))]
    error = internals[:, [names.index(c) for c in columns]]
    after_s = scenario.scenario['rms_after_s']
    after = t >= after_s
    wall_s = (watcher.last_wall - watcher.first_wall) if watcher.first_wall else 0.0
    compute = internals[:, names.index('compute_time')]
    effort = internals[:, [names.index(EFFORT_INTERNAL % name) for name in plant.input_names]]
    finite_effort = effort[np.all(np.isfinite(effort), axis=1)]
    jitter = np.abs(dt[1:] - period_ns / timebase.NS_PER_S)
    simulator = scenario.simulator_name
    return {
        'scenario': scenario.name,
        'law': scenario.controller['law'],
        'mode': 'realtime' if realtime else 'lockstep',
        'outputs': outputs,
        'inputs': list(plant.input_names),
        'rms': [float(metrics.rms(error[:, j])) for j in range(error.shape[1])],
        'rms_after': [float(metrics.rms(error[after, j])) if after.any() else float('nan')
                      for j in range(error.shape[1])],
        'rms_after_s': after_s,
        'max_abs_error': [float(metrics.peak(error[:, j])) for j in range(error.shape[1])],
        'peak_effort': [float(metrics.peak(finite_effort[:, i])) if len(finite_effort)
                        else float('nan') for i in range(plant.n_inputs)],
        'ticks': int(len(internals)),
        'lost_ticks': 0 if realtime else int(watcher.steps - len(internals)),
        'duration_s': float(t[-1] - t[0]) if len(t) else 0.0,
        'rate_hz': float(len(dt) / dt.sum()) if dt.sum() > 0 else float('nan'),
        'nominal_rate_hz': timebase.NS_PER_S / period_ns,
        'missed_ticks': int(internals[-1, names.index('missed_ticks')]),
        'late_ticks': int(internals[-1, names.index('late_ticks')]),
        'longest_gap_s': gap_s,
        'longest_interval_s': float(dt[1:].max()) if len(dt) > 1 else 0.0,
        'jitter_p999_s': float(np.percentile(jitter, 99.9)) if len(jitter) else 0.0,
        'watchdog_trips': {
            'controller': watcher.count('controller', 'state_timeouts')
            + watcher.count('controller', 'reference_timeouts'),
            simulator: watcher.count(simulator, 'effort_timeouts')},
        'cpu': dict(cpu or {}),
        'compute_time_mean_s': float(np.mean(compute)),
        'compute_time_p99_s': float(np.percentile(compute, 99)),
        'wall_time_s': wall_s,
        'steps_per_s': float(len(internals) / wall_s) if wall_s > 0 else float('nan'),
    }


def format_summary(summary: dict) -> str:
    """Return the summary as the lines the command prints."""
    def per(names, values, fmt):
        return ', '.join(('%s ' + fmt) % (n, v) for n, v in zip(names, values))
    return '\n'.join([
        'scenario %s: %s, %s, %.3f s' % (summary['scenario'], summary['law'], summary['mode'],
                                         summary['duration_s']),
        '  rms error        %s' % per(summary['outputs'], summary['rms'], '%.6g'),
        '  rms after %-6g %s' % (summary['rms_after_s'],
                                 per(summary['outputs'], summary['rms_after'], '%.6g')),
        '  peak |u|         %s' % per(summary['inputs'], summary['peak_effort'], '%.6g'),
        '  ticks            %d (lost %d), rate %.1f Hz of %g, missed %d, late %d, longest '
        'gap %.1f ms' % (
            summary['ticks'], summary['lost_ticks'], summary['rate_hz'],
            summary['nominal_rate_hz'], summary['missed_ticks'], summary['late_ticks'],
            summary['longest_gap_s'] * 1e3),
        '  max |e|          %s' % per(summary['outputs'], summary['max_abs_error'], '%.6g'),
        '  tick intervals   longest %.2f ms, jitter p99.9 %.3f ms' % (
            summary['longest_interval_s'] * 1e3, summary['jitter_p999_s'] * 1e3),
        '  watchdog trips   %s' % ', '.join(
            '%s %d' % item for item in summary['watchdog_trips'].items()),
        '  compute time     mean %.1f us, p99 %.1f us' % (
            summary['compute_time_mean_s'] * 1e6, summary['compute_time_p99_s'] * 1e6),
        '  CPU of a core    %s' % (', '.join(
            '%s %.0f %%' % (name, 100 * share) for name, share in summary['cpu'].items())
            or 'not measured'),
        '  wall time        %.2f s, %.0f steps/s' % (
            summary['wall_time_s'], summary['steps_per_s']),
    ])


class ScenarioRun:
    """The processes and the watcher of one run (see :func:`run`)."""

    def __init__(self, scenario: Scenario, config: Path, duration_s: float, realtime: bool,
                 record: Optional[str], options: Optional[Dict[str, str]] = None) -> None:
        self.scenario = scenario
        options = dict(options or {})
        if not realtime:
            options.setdefault('thread_priority', LOCKSTEP_PRIORITY)
        self.options = {name: json.dumps(value) for name, value in options.items()}
        loop_priority = options.get('thread_priority', scenario.controller['thread_priority'])
        #: This process: SCHED_FIFO below the loop (a measuring instrument that must not
        #: lose messages under load, nor delay a tick).
        self.watch_priority = max(0, loop_priority - WATCH_PRIORITY_BELOW)
        self.config = config
        self.realtime = realtime
        self.record = record
        self.period_ns = timebase.period_ns(scenario.controller['rate_hz'])
        if timebase.period_ns(scenario.simulator['rate_hz']) != self.period_ns:
            raise ConfigError('%s: controller rate_hz (%g) and %s rate_hz (%g) must be equal' % (
                config, scenario.controller['rate_hz'], scenario.simulator_name,
                scenario.simulator['rate_hz']))
        self.steps = int(round(duration_s * timebase.NS_PER_S / self.period_ns))
        self.duration_s = duration_s
        self.processes: List[NodeProcess] = []
        self.recorder: Optional[NodeProcess] = None
        self.stop = ros_common.StopRequest()
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.watcher = Watcher(self.context, self.steps, self.period_ns, realtime, duration_s)
        self.executor = ros_common.make_executor(self.context)
        self.executor.add_node(self.watcher)
        warning = apply_priority(self.watch_priority)
        if warning is not None:
            print('scenario: real time: %s' % warning, file=sys.stderr)

    def _commands(self) -> Dict[str, List[str]]:
        sim_time = 'false' if self.realtime else 'true'
        simulator = self.scenario.simulator_name
        options = self.options
        return {
            'controller': node_command(NODE_MODULES['controller'], self.config, {
                'use_sim_time': sim_time, 'trigger': 'timer' if self.realtime else 'state',
                **options}),
            'reference': node_command(NODE_MODULES['reference'], self.config,
                                      {'use_sim_time': sim_time, **options}),
            simulator: node_command('plant_sims.sim_node', self.config, {
                'lockstep': 'false' if self.realtime else 'true',
                'start_subscribers': '2' if self.record else '1', **options},
                before=[simulator]),
        }

    def _start(self, name: str, command: List[str]) -> None:
        self.processes.append(NodeProcess(name, command))

    def _check_processes(self, what: str) -> None:
        """Raise RunError if a node has exited or the runner was interrupted."""
        if self.stop.requested:
            raise Interrupted('stopped by a signal while waiting for %s' % what)
        for process in self.processes + ([self.recorder] if self.recorder else []):
            status = process.exited()
            if status is not None:
                raise RunError('%s exited with status %d while waiting for %s' % (
                    process.name, status, what))

    def _spin_until(self, condition, what: str, timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        """Spin until ``condition()``; raise RunError after ``timeout_s`` or a node's exit."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            self._check_processes(what)
            if time.monotonic() > deadline:
                raise RunError('timed out after %.0f s waiting for %s' % (timeout_s, what))
            self.executor.spin_once(timeout_sec=0.05)

    def execute(self) -> dict:
        """Start the nodes, run, stop them and return the summary."""
        commands = self._commands()
        simulator = self.scenario.simulator_name
        watcher = self.watcher
        if self.record:
            watcher.offer_topics()
            # Log times are the recorder's wall clock, as ros2 bag record's by default; the
            # stamps inside the messages carry the simulated time.
            overrides = {'output': self.record, 'overwrite': 'true'}
            self.recorder = NodeProcess('recorder', node_command(NODE_MODULES['recorder'], None,
                                                                 overrides))
            self._spin_until(lambda: all(watcher.subscribed(topic, 'recorder')
                                         for topic in _RECORDED_TOPICS),
                             'the recorder to subscribe')

        def controller_ready() -> bool:
            return watcher.internals_sub.get_publisher_count() > 0

        if self.realtime:
            # The reference comes last; it holds y_d(0) until the first tick closes the loop.
            self._start('controller', commands['controller'])
            self._start(simulator, commands[simulator])
            self._spin_until(lambda: controller_ready() and watcher.subscribed(
                'reference', 'controller'), 'the controller')
            self._start('reference', commands['reference'])
        else:
            # The simulator comes last: it starts the loop once the controller listens.
            self._start('controller', commands['controller'])
            self._start('reference', commands['reference'])
            self._spin_until(lambda: controller_ready() and watcher.subscribed(
                '/clock', 'reference'), 'the controller and the reference')
            self._start(simulator, commands[simulator])
        self._spin_until(lambda: watcher.names is not None, 'the first tick')
        last_ticks, last_progress = -1, time.monotonic()
        started, cpu_started = time.monotonic(), {p.name: p.cpu_s() for p in self.processes}
        while not watcher.done and not self.stop.requested:
            ticks = watcher.ticks
            if ticks != last_ticks:
                last_ticks, last_progress = ticks, time.monotonic()
            self._check_processes('the end of the run')
            if time.monotonic() - last_progress > STALL_TIMEOUT_S:
                raise RunError('the loop stalled at tick %d of %d (see the messages of the '
                               'nodes above)' % (ticks, self.steps))
            self.executor.spin_once(timeout_sec=0.05)
        elapsed = time.monotonic() - started
        cpu = {p.name: (p.cpu_s() - cpu_started[p.name]) / elapsed for p in self.processes}
        return summarise(watcher, self.scenario, self.period_ns, self.realtime, cpu)

    def close(self) -> Dict[str, int]:
        """Stop the loop's nodes, then the recorder (so it keeps the last messages)."""
        statuses = stop_processes(self.processes)
        if self.recorder is not None:
            statuses.update(stop_processes([self.recorder]))
        self.watcher.destroy_node()
        rclpy.try_shutdown(context=self.context)
        return statuses


def _json_safe(value):
    """Return ``value`` with NaN and infinities as None (JSON has no NaN)."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``scenario``."""
    parser = argparse.ArgumentParser(
        prog='scenario', description='Run the nodes of a scenario as separate ROS 2 processes '
        '(lockstep simulated time unless --realtime) and print the summary of the run.')
    parser.add_argument('config', nargs='?', type=Path, default=None,
                        help='scenario file (default: Example 1, Theorem 2)')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='simulated (or, with --realtime, controller) time to run, in s '
                        '(default: duration_s of the file)')
    parser.add_argument('--realtime', action='store_true',
                        help='wall time: simulator lockstep:=false, controller trigger:=timer')
    parser.add_argument('--record', metavar='FILE', default=None,
                        help='record the run to this MCAP file (recorder node)')
    parser.add_argument('--summary-json', metavar='FILE', type=Path, default=None,
                        help='also write the summary to this JSON file')
    parser.add_argument('--thread-priority', type=int, default=None, metavar='N',
                        help="the nodes' thread_priority: SCHED_FIFO 1-99, 0 normal "
                        "(default: the files' or 50)")
    parser.add_argument('--cpu-affinity', default=None, metavar='CPUS',
                        help="the nodes' cpu_affinity, e.g. 1 or 0,1 (default: any)")
    parser.add_argument('--lock-memory', action='store_true', default=None,
                        help="the nodes' lock_memory: true (mlockall)")
    return parser


def apply_priority(priority: int) -> Optional[str]:
    """Run this process at SCHED_FIFO ``priority`` (0: as it is); return the refusal, or None."""
    return realtime.apply(realtime.Options(priority)).warning()


def realtime_options(args: argparse.Namespace) -> Dict[str, object]:
    """
    Return the real-time options of the command line: ``{parameter: value}`` for the nodes.

    Raises
    ------
    ConfigError
        For a value the parameters refuse (what is allowed, as the nodes say it).

    """
    specs = {spec.name: spec for spec in parameters.REALTIME}
    given = {}
    try:
        if args.thread_priority is not None:
            given['thread_priority'] = specs['thread_priority'].check(args.thread_priority)
        if args.cpu_affinity is not None:
            try:
                cpus = [int(cpu) for cpu in args.cpu_affinity.split(',') if cpu.strip()]
            except ValueError:
                raise ValueError('cpu_affinity must be CPU numbers separated by commas (got '
                                 '%r)' % args.cpu_affinity) from None
            given['cpu_affinity'] = specs['cpu_affinity'].check(cpus)
        if args.lock_memory:
            given['lock_memory'] = True
    except ValueError as error:
        raise ConfigError('--%s' % str(error).replace('_', '-', 1)) from None
    return given


def main(argv: Optional[List[str]] = None) -> int:
    """Run the scenario of the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    config = args.config if args.config is not None else default_config()
    try:
        scenario = load_scenario(config)
        duration = scenario.scenario['duration_s'] if args.duration is None else args.duration
        if not duration > 0:
            raise ConfigError('--duration must be > 0 s (got %g)' % duration)
        if not args.realtime and 'float64_multi_array' in (
                scenario.controller.get('effort_output'),
                scenario.simulator.get('command_interface')):
            raise ConfigError('%s runs in wall time only: its effort is a Float64MultiArray, '
                              'which has no stamp to step a lockstep loop by; add --realtime'
                              % config)
        run = ScenarioRun(scenario, config, duration, args.realtime, args.record,
                          realtime_options(args))
    except ConfigError as error:
        print('scenario: %s' % error, file=sys.stderr)
        return 1
    status = 0
    summary = None
    try:
        summary = run.execute()
    except Interrupted as error:
        print('scenario: %s; no summary' % error, file=sys.stderr)
    except RunError as error:
        print('scenario: %s' % error, file=sys.stderr)
        status = 1
    finally:
        statuses = run.close()
    failed = {name: code for name, code in statuses.items() if code not in (0, None)}
    if failed and status == 0:
        print('scenario: nodes exited with errors: %s' % ', '.join(
            '%s %s' % item for item in failed.items()), file=sys.stderr)
        status = 1
    if summary is not None:
        print(format_summary(summary))
        if args.summary_json is not None:
            args.summary_json.write_text(json.dumps(_json_safe(summary), indent=2) + '\n')
    return status


if __name__ == '__main__':
    sys.exit(main())
