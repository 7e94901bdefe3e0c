"""
The loop over DDS: rate and jitter, latency, CPU, lockstep speed, and their rclpy floors.

Every run starts the package's own nodes as processes (the commands of
:mod:`adaptive_rbf_control.scenario`), on the current ``ROS_DOMAIN_ID`` with DDS on loopback,
and a probe node in this process that records what they publish. The floors run the same way:
:mod:`benchmarks.bare` (a timer with an empty callback, an echo) with the same executor.

Notes
-----
Period jitter is |interval - period| between successive ticks; for the controller the
interval is the ``dt`` of its ``controller/internals`` (measured by the node itself at the
start of each tick), for the bare timer the difference of its callback times. A tick whose
interval is about k periods counts k - 1 missed ticks (the controller's own rule); missed
ticks are given in percent of the periods of the window. The first ``warmup_s`` of every run
(discovery, first allocations) are left out.

Latency is measured at the probe: the time from receiving a ``state`` to receiving the first
``effort`` with the same stamp (the controller stamps its effort with the state's stamp). It is
one DDS hop longer than the controller's own reaction, against the bare echo's two hops.

"""

from contextlib import contextmanager
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Dict, Iterator, List, Optional

from adaptive_rbf_control import ros_common, timebase
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.offline import run_offline
from adaptive_rbf_control.scenario import (cpu_seconds, node_command, NODE_MODULES, NodeProcess,
                                           stop_processes)
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
import yaml

#: Longest wait for the processes to start and find each other.
START_TIMEOUT_S = 60.0
# Deep enough that the probe loses nothing while this process is briefly descheduled.
_PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


class BenchmarkError(RuntimeError):
    """A benchmark run failed (a node exited, nothing arrived in time)."""


@contextmanager
def executor_variable(kind: str) -> Iterator[None]:
    """Select the nodes' executor (``ADAPTIVE_RBF_EXECUTOR``) for the processes started inside."""
    before = os.environ.get(ros_common.EXECUTOR_VARIABLE)
    os.environ[ros_common.EXECUTOR_VARIABLE] = kind
    try:
        yield
    finally:
        if before is None:
            del os.environ[ros_common.EXECUTOR_VARIABLE]
        else:
            os.environ[ros_common.EXECUTOR_VARIABLE] = before


def rate_config(source: Path, rate_hz: float, directory: Path) -> Path:
    """Write a copy of a scenario file with every node at ``rate_hz``; return its path."""
    simulator = load_scenario(source).simulator_name
    sections = yaml.safe_load(source.read_text())
    for name in ('controller', 'reference', simulator):
        sections[name]['ros__parameters']['rate_hz'] = float(rate_hz)
    path = directory / ('%s_%g.yaml' % (source.stem, rate_hz))
    path.write_text(yaml.safe_dump(sections))
    return path


def period_stats(intervals_ns: np.ndarray, period_ns: int) -> dict:
    """
    Return rate, jitter and missed ticks of a series of tick intervals.

    Returns
    -------
    dict
        ``rate_hz`` (ticks over their total time), ``jitter_p50``, ``jitter_p99``,
        ``jitter_max`` (s, of |interval - period|) and ``missed_pct`` (missed ticks in percent
        of the periods covered).

    """
    intervals = np.asarray(intervals_ns, dtype=float)
    if intervals.size == 0:
        raise BenchmarkError('no tick interval was recorded')
    jitter = np.abs(intervals - period_ns) * 1e-9
    periods = np.maximum(np.rint(intervals / period_ns), 1.0)
    missed = float((periods - 1.0).sum())
    return {'rate_hz': intervals.size / (intervals.sum() * 1e-9),
            'jitter_p50': float(np.percentile(jitter, 50)),
            'jitter_p99': float(np.percentile(jitter, 99)),
            'jitter_max': float(jitter.max()),
            'missed_pct': 100.0 * missed / float(periods.sum()),
            'ticks': int(intervals.size)}


class Probe(Node):
    """
    Record what the loop publishes: the controller's internals, and state and effort times.

    Attributes
    ----------
    names : list of str or None
        The internals' names (from the first message).
    rows : list of (int, numpy.ndarray)
        Receive time (monotonic ns) and values of every internals message.
    state_ns, effort_ns : dict
        Stamp (ns) -> receive time (monotonic ns) of the first state / effort with it (with
        ``latency``; else empty, and the probe is the one reader of ``bare_effort``).

    """

    def __init__(self, context: Context, latency: bool = True) -> None:
        super().__init__('benchmark_probe', context=context)
        self.names: Optional[List[str]] = None
        self.rows: List[tuple] = []
        self.state_ns: Dict[int, int] = {}
        self.effort_ns: Dict[int, int] = {}
        self.internals_sub = self.create_subscription(
            JointState, 'controller/internals', self._on_internals, _PROBE_QOS)
        if latency:
            self.create_subscription(JointState, 'state', self._on_state, _PROBE_QOS)
            self.create_subscription(JointState, 'effort', self._on_effort, _PROBE_QOS)
        else:
            # The bare publish's one reader, read as the simulator reads effort; the probe
            # leaves effort alone, so the controller's publish also has one reader.
            self.create_subscription(JointState, 'bare_effort', lambda data: None,
                                     ros_common.LATEST_QOS, raw=True)

    def _on_internals(self, msg: JointState) -> None:
        now = time.monotonic_ns()
        if self.names is None:
            self.names = list(msg.name)
        self.rows.append((now, np.frombuffer(msg.position, dtype=np.float64).copy()))

    def _on_state(self, msg: JointState) -> None:
        self.state_ns.setdefault(ros_common.to_ns(msg.header.stamp), time.monotonic_ns())

    def _on_effort(self, msg: JointState) -> None:
        self.effort_ns.setdefault(ros_common.to_ns(msg.header.stamp), time.monotonic_ns())


class _Session:
    """An rclpy context in this process, with nodes spun by the executor under test."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.executor = ros_common.make_executor(self.context)
        self.processes: List[NodeProcess] = []

    def start(self, name: str, command: List[str]) -> NodeProcess:
        process = NodeProcess(name, command)
        self.processes.append(process)
        return process

    def spin_until(self, condition, what: str, timeout_s: float = START_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            for process in self.processes:
                if process.exited() is not None:
                    raise BenchmarkError('%s exited (status %d) while waiting for %s'
                                         % (process.name, process.exited(), what))
            if time.monotonic() > deadline:
                raise BenchmarkError('timed out after %.0f s waiting for %s'
                                     % (timeout_s, what))
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.spin_until(lambda: time.monotonic() >= end, 'the end of the window',
                        seconds + 5.0)

    def close(self) -> None:
        stop_processes(self.processes)
        for node in self.executor.get_nodes():
            self.executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@dataclass
class LoopRun:
    """One wall-time run of the loop (simulator, controller, reference) over DDS."""

    rate_hz: float
    executor: str
    trigger: str
    period: dict
    compute_p50: float
    compute_p99: float
    compute_cpu_p50: float
    compute_cpu_p99: float
    publish_p50: float
    work_p50: float
    work_p99: float
    cpu_pct: float
    latency: np.ndarray = field(repr=False)
    beside: Optional[dict] = None


def run_loop(config: Path, rate_hz: float, executor: str, trigger: str, duration_s: float,
             warmup_s: float, directory: Path, beside: Optional[str] = None) -> LoopRun:
    """
    Run the loop in wall time and measure it.

    Parameters
    ----------
    config : pathlib.Path
        Scenario file (its rates are replaced by ``rate_hz``).
    rate_hz : float
        Rate of every node.
    executor : {'events', 'single', 'multi'}
        The nodes' executor (and the probe's), :data:`ros_common.EXECUTORS`.
    trigger : {'timer', 'state'}
        The controller's trigger.
    duration_s, warmup_s : float
        Measured window, and the time left out before it.
    directory : pathlib.Path
        Where the rate's scenario file is written.
    beside : {None, 'timer', 'publish'}
        Also run that floor of `benchmarks.bare` at the rate, as one more process, all the
        time the loop runs: what it measures in the same window is the floor under the same
        load. With 'publish' the probe reads ``bare_effort`` and not ``effort`` (no latency):
        both publishes have one reader.

    Returns
    -------
    LoopRun
        Period statistics of the controller's ticks, its compute time (p50, p99; wall and
        thread CPU), the publish within it and the work before the publish (compute less
        publish, per tick), its CPU (percent of one core over the window), the state-to-effort
        latencies (s) and the floor beside: the bare timer's `period_stats`, or the bare
        publish's ``publish_p50`` (s), over the same window.

    """
    path = rate_config(config, rate_hz, directory)
    simulator = load_scenario(path).simulator_name
    with executor_variable(executor):
        session = _Session()
        try:
            probe = Probe(session.context, latency=beside != 'publish')
            session.executor.add_node(probe)
            controller = session.start('controller', node_command(
                NODE_MODULES['controller'], path, {'use_sim_time': 'false', 'trigger': trigger}))
            session.start(simulator, node_command('plant_sims.sim_node', path,
                                                  {'lockstep': 'false'}, before=[simulator]))
            session.start('reference', node_command(NODE_MODULES['reference'], path,
                                                    {'use_sim_time': 'false'}))
            floor_out = directory / ('beside_%s_%g.npy' % (executor, rate_hz))
            if beside:
                floor_out.unlink(missing_ok=True)
                floor = session.start('bare %s' % beside, _bare_command(
                    beside, rate_hz, START_TIMEOUT_S + warmup_s + duration_s, floor_out))
            session.spin_until(lambda: probe.names is not None, 'the first tick')
            session.spin_for(warmup_s)
            start_ns, cpu_start = time.monotonic_ns(), cpu_seconds(controller.process.pid)
            session.spin_for(duration_s)
            end_ns, cpu_end = time.monotonic_ns(), cpu_seconds(controller.process.pid)
            if beside:
                floor.signal(signal.SIGINT)  # it saves its ticks as it stops
                floor.wait(30.0)
        finally:
            session.close()
    beside_stats = None
    if beside:
        floor_times = np.load(floor_out)
        if beside == 'timer':  # tick times
            ticks = floor_times[(floor_times >= start_ns) & (floor_times <= end_ns)]
            beside_stats = period_stats(np.diff(ticks), timebase.period_ns(rate_hz))
        else:  # (tick time, publish time) rows
            ticks = floor_times[:, 0]
            publishes = floor_times[(ticks >= start_ns) & (ticks <= end_ns), 1]
            if len(publishes) == 0:
                raise BenchmarkError('the bare publish published nothing in the window')
            beside_stats = {'publish_p50': float(np.percentile(publishes, 50)) * 1e-9}
    names = probe.names
    window = np.array([row for stamp, row in probe.rows if start_ns <= stamp <= end_ns])
    if len(window) < 2:
        raise BenchmarkError('the controller published %d ticks in the window' % len(window))
    period_ns = timebase.period_ns(rate_hz)
    dt_ns = np.rint(window[:, names.index('dt')] * timebase.NS_PER_S)
    compute = window[:, names.index('compute_time')]
    # The callback's thread CPU time: wall time less the time the thread was preempted.
    compute_cpu = window[:, names.index('compute_cpu_time')]
    publish = window[:, names.index('publish_time')]
    latency = np.array([probe.effort_ns[stamp] - received
                        for stamp, received in probe.state_ns.items()
                        if start_ns <= received <= end_ns and stamp in probe.effort_ns])
    return LoopRun(rate_hz=rate_hz, executor=executor, trigger=trigger,
                   period=period_stats(dt_ns[1:], period_ns),
                   compute_p50=float(np.percentile(compute, 50)),
                   compute_p99=float(np.percentile(compute, 99)),
                   compute_cpu_p50=float(np.percentile(compute_cpu, 50)),
                   compute_cpu_p99=float(np.percentile(compute_cpu, 99)),
                   publish_p50=float(np.percentile(publish, 50)),
                   work_p50=float(np.percentile(compute - publish, 50)),
                   work_p99=float(np.percentile(compute - publish, 99)),
                   cpu_pct=100.0 * (cpu_end - cpu_start) / ((end_ns - start_ns) * 1e-9),
                   latency=latency * 1e-9, beside=beside_stats)


def _bare_command(kind: str, rate_hz: float, duration_s: float, out: Path) -> List[str]:
    return [sys.executable, '-m', 'benchmarks.bare', kind, '--rate', str(rate_hz),
            '--duration', str(duration_s), '--out', str(out)]


def run_bare_timer(rate_hz: float, executor: str, duration_s: float, warmup_s: float,
                   directory: Path) -> dict:
    """Run the bare timer (empty callback) and return its `period_stats`."""
    out = directory / ('timer_%s_%g.npy' % (executor, rate_hz))
    command = _bare_command('timer', rate_hz, warmup_s + duration_s, out)
    with executor_variable(executor):
        subprocess.run(command, check=True, timeout=warmup_s + duration_s + 60.0,
                       stdin=subprocess.DEVNULL)
    times = np.load(out)
    times = times[times >= times[0] + int(warmup_s * timebase.NS_PER_S)]
    return period_stats(np.diff(times), timebase.period_ns(rate_hz))


class _Pinger(Node):
    """Publish a state-sized JointState on ``ping`` at a rate; time each ``pong``."""

    def __init__(self, context: Context, rate_hz: float) -> None:
        super().__init__('benchmark_pinger', context=context)
        self.message = JointState(name=['x'], position=[0.0], velocity=[0.0], effort=[0.0])
        self.sent: Dict[int, int] = {}
        self.round_trips: List[tuple] = []
        self.count = 0  # the ping's number, in its stamp's nanoseconds (up to 1e9 pings)
        self.publisher = self.create_publisher(JointState, 'ping', ros_common.PUBLISHER_QOS)
        self.pong = self.create_subscription(JointState, 'pong', self._on_pong,
                                             ros_common.LATEST_QOS)
        self.create_timer(1.0 / rate_hz, self._on_timer)

    def _on_timer(self) -> None:
        if self.publisher.get_subscription_count() == 0:
            return
        self.count += 1
        self.message.header.stamp.nanosec = self.count
        self.sent[self.count] = time.monotonic_ns()
        self.publisher.publish(self.message)

    def _on_pong(self, msg: JointState) -> None:
        now = time.monotonic_ns()
        sent = self.sent.pop(ros_common.to_ns(msg.header.stamp), None)
        if sent is not None:
            self.round_trips.append((now, now - sent))


def run_echo(rate_hz: float, executor: str, duration_s: float, warmup_s: float) -> np.ndarray:
    """Return the round trips (s) of a bare echo between this process and another."""
    with executor_variable(executor):
        session = _Session()
        try:
            pinger = _Pinger(session.context, rate_hz)
            session.executor.add_node(pinger)
            session.start('echo', [sys.executable, '-m', 'benchmarks.bare', 'echo',
                                   '--timeout', str(START_TIMEOUT_S + warmup_s + duration_s)])
            session.spin_until(lambda: len(pinger.round_trips) > 0, 'the first echo')
            session.spin_for(warmup_s)
            start_ns = time.monotonic_ns()
            session.spin_for(duration_s)
        finally:
            session.close()
    return np.array([trip for received, trip in pinger.round_trips
                     if received >= start_ns]) * 1e-9


def run_lockstep(config: Path, duration_s: float, executor: str, directory: Path) -> dict:
    """Run ``scenario CONFIG --duration S`` (lockstep over DDS) and return its summary."""
    summary = directory / ('lockstep_%s_%s.json' % (config.stem, executor))
    command = [sys.executable, '-m', 'adaptive_rbf_control.scenario', str(config),
               '--duration', str(duration_s), '--summary-json', str(summary)]
    timeout_s = START_TIMEOUT_S + 30.0 * duration_s
    with executor_variable(executor):
        runner = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    try:
        status = runner.wait(timeout_s)
    except subprocess.TimeoutExpired:
        runner.send_signal(signal.SIGINT)  # the runner stops its nodes; a kill would orphan them
        runner.wait(30.0)
        raise BenchmarkError('lockstep (%s) not done after %.0f s' % (executor, timeout_s))
    if status != 0:
        raise BenchmarkError('lockstep (%s) exited with status %d' % (executor, status))
    return json.loads(summary.read_text())


def offline_steps_per_s(config: Path, duration_s: float) -> float:
    """Return the simulated steps per wall second of :func:`run_offline` on a scenario."""
    scenario = load_scenario(config)
    start = time.perf_counter()
    result = run_offline(scenario, duration_s=duration_s)
    return len(result.t) / (time.perf_counter() - start)
