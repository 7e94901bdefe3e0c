"""
The wall-time loop under load, with and without the real-time options.

Each case is one ``scenario --realtime`` run (:mod:`adaptive_rbf_control.scenario`: its
summary has the missed ticks, the longest tick interval, the p99.9 jitter, the watchdogs'
trips, the errors and each node's CPU) under a `Load`: ``quiet``; ``cpu``, a CPU-bound process
on every core; ``cpu+ros``, the same and, every 2 s, a fresh process that sets a gain of the
running controller to the value it has and asks for a parameter's description, as ``ros2 param
set`` and ``ros2 service call`` would (their answer times are kept).

``python -m benchmarks.realtime command NODE NAME VALUE`` is that process.

`run_floor` is the machine's floor under the same loads: ``python -m benchmarks.realtime floor
S``, a thread with no ROS and no work at the loop's priority (SCHED_FIFO 50) that sleeps to
each deadline of a 1 kHz grid, its tick intervals counted as the loop's.
"""

import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time
from typing import Dict, List, Optional

import numpy as np

#: The loads, in the order they are run.
LOADS = ('quiet', 'cpu', 'cpu+ros')
#: Seconds between two ROS commands of the ``cpu+ros`` load.
COMMAND_PERIOD_S = 2.0
#: Longest a command waits for the controller's services (its start-up under load).
SERVICE_WAIT_S = 30.0
#: Longest a case may take beyond its duration (start-up under load, stop).
CASE_SLACK_S = 240.0


class Load:
    """
    A load on the machine while a case runs: CPU-bound processes, ROS commands.

    Parameters
    ----------
    kind : str
        One of :data:`LOADS`.
    command : list of str, optional
        ``cpu+ros``: the arguments of ``python -m benchmarks.realtime command``.
    env : dict, optional
        The environment of the command processes.

    """

    def __init__(self, kind: str, command: Optional[List[str]] = None,
                 env: Optional[Dict[str, str]] = None) -> None:
        if kind not in LOADS:
            raise ValueError('load must be one of %s (got %r)' % (', '.join(LOADS), kind))
        self.kind = kind
        self._command = command
        self._env = env
        self._hogs: List[subprocess.Popen] = []
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        #: ``cpu+ros``: the commands' answer times (s), and how many failed.
        self.answers: List[float] = []
        self.failed = 0

    def __enter__(self) -> 'Load':
        if self.kind != 'quiet':
            self._hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                          for _ in range(os.cpu_count() or 1)]
        if self.kind == 'cpu+ros':
            self._thread = threading.Thread(target=self._commands, daemon=True)
            self._thread.start()
        return self

    def _commands(self) -> None:
        while not self._stop.wait(COMMAND_PERIOD_S):
            try:
                done = subprocess.run([sys.executable, '-m', 'benchmarks.realtime', 'command',
                                       *self._command], capture_output=True, text=True,
                                      env=self._env, timeout=2 * SERVICE_WAIT_S)
                self.answers.extend(json.loads(done.stdout)['answers_s'])
            except (ValueError, KeyError, subprocess.TimeoutExpired):
                self.failed += 1

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(90)
        for hog in self._hogs:
            hog.kill()
            hog.wait()


def run_case(config: Path, load: str, duration_s: float, directory: Path,
             options: Dict[str, str], gc_mode: Optional[str] = None,
             gain: Optional[List[str]] = None) -> dict:
    """
    Run one case; return the scenario's summary with the load's ``command_answers_s``.

    ``options`` are ``scenario`` flags (``{'--thread-priority': '0'}``); ``gc_mode`` sets
    ``ADAPTIVE_RBF_GC`` for the nodes; ``gain`` is ``[node, name, value]`` for ``cpu+ros``.
    """
    out = directory / ('case_%d.json' % time.monotonic_ns())
    command = [sys.executable, '-m', 'adaptive_rbf_control.scenario', str(config),
               '--realtime', '--duration', str(duration_s), '--summary-json', str(out)]
    for flag, value in options.items():
        command += [flag] if value is None else [flag, value]
    env = dict(os.environ)
    if gc_mode is not None:
        env['ADAPTIVE_RBF_GC'] = gc_mode
    with Load(load, gain, env) as running:
        done = subprocess.run(command, capture_output=True, text=True, env=env,
                              timeout=duration_s + CASE_SLACK_S)
    if done.returncode != 0 or not out.is_file():
        raise RuntimeError('scenario failed (%d): %s' % (done.returncode, done.stderr[-2000:]))
    summary = json.loads(out.read_text())
    summary['command_answers_s'] = running.answers
    summary['command_failures'] = running.failed
    return summary


def floor(duration_s: float, rate_hz: float = 1000.0) -> dict:
    """
    Tick a bare thread on a ``rate_hz`` grid for ``duration_s``; return its timing.

    It takes the loop's default real-time options where the system allows them
    (``priority_taken`` says whether it got none refused), sleeps to each deadline and keeps
    the time it woke: ``missed_ticks`` by the loop's rule (an interval of about k periods, or
    more than 1.5, misses k - 1), ``longest_interval_s`` and ``jitter_p999_s`` (|interval -
    period|), as the scenario's summary has them.
    """
    from adaptive_rbf_control import metrics, parameters, realtime
    outcome = realtime.apply(realtime.Options.of(parameters.defaults(parameters.REALTIME)))
    taken = not outcome.refused
    period_ns = round(1e9 / rate_hz)
    ticks = max(2, int(duration_s * rate_hz))
    woke = np.zeros(ticks, dtype=np.int64)
    deadline_ns = time.monotonic_ns()
    for k in range(ticks):
        deadline_ns += period_ns
        wait_ns = deadline_ns - time.monotonic_ns()
        if wait_ns > 0:
            time.sleep(wait_ns / 1e9)
        woke[k] = time.monotonic_ns()
    intervals = np.diff(woke) / 1e9
    period = period_ns / 1e9
    return {'priority_taken': taken, 'ticks': ticks,
            'missed_ticks': metrics.missed_ticks(woke / 1e9, period),
            'longest_interval_s': float(intervals.max()),
            'jitter_p999_s': float(np.percentile(np.abs(intervals - period), 99.9))}


def run_floor(load: str, duration_s: float) -> dict:
    """Run `floor` in its own process under ``load``; return its timing."""
    with Load(load):
        done = subprocess.run([sys.executable, '-m', 'benchmarks.realtime', 'floor',
                               repr(float(duration_s))], capture_output=True, text=True,
                              timeout=duration_s + CASE_SLACK_S)
    if done.returncode != 0:
        raise RuntimeError('floor failed (%d): %s' % (done.returncode, done.stderr[-2000:]))
    return json.loads(done.stdout)


def command(node: str, name: str, value: str) -> dict:
    """Set ``node``'s parameter ``name`` to the double ``value`` and describe it; time both."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    rclpy.init()
    try:
        client = rclpy.create_node('benchmark_command_%d' % os.getpid())
        answers = []
        for kind, service, request in (
                (SetParameters, 'set_parameters', SetParameters.Request(parameters=[Parameter(
                    name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                    double_value=float(value)))])),
                (DescribeParameters, 'describe_parameters',
                 DescribeParameters.Request(names=[name]))):
            proxy = client.create_client(kind, '%s/%s' % (node, service))
            if not proxy.wait_for_service(timeout_sec=SERVICE_WAIT_S):
                raise RuntimeError('%s/%s not found' % (node, service))
            started = time.monotonic()
            future = proxy.call_async(request)
            rclpy.spin_until_future_complete(client, future, timeout_sec=10.0)
            if future.result() is None:
                raise RuntimeError('%s/%s did not answer' % (node, service))
            answers.append(time.monotonic() - started)
        return {'answers_s': answers}
    finally:
        rclpy.try_shutdown()


def main(argv: Optional[List[str]] = None) -> int:
    """``command NODE NAME VALUE`` or ``floor S``: print what it measured as JSON."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) == 4 and args[0] == 'command':
        print(json.dumps(command(*args[1:])))
        return 0
    if len(args) == 2 and args[0] == 'floor':
        print(json.dumps(floor(float(args[1]))))
        return 0
    print('usage: python -m benchmarks.realtime command NODE NAME VALUE | floor S',
          file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
