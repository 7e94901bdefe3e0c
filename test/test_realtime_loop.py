"""
The wall-time loop with its real-time options, over DDS: FIFO threads that block, and load.

Three checks: the nodes' threads run at SCHED_FIFO and none of them spins (each sleeps most
of the time between ticks); without the privilege each node says so in one warning and the
loop runs on; and with a CPU-bound process on every core the loop at its defaults trips no
watchdog and tracks as it does on a quiet machine.
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

from privileges import NEEDS_FIFO
import pytest
from waiting import complete_text

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'example1_f_g_unknown.yaml'
RUNNER = ('-m', 'adaptive_rbf_control.scenario')
_UNPRIVILEGED = ('setpriv', '--bounding-set=-sys_nice,-ipc_lock',
                 '--inh-caps=-sys_nice,-ipc_lock', '--')
_NODES = {'controller': ('-m', 'adaptive_rbf_control.nodes.controller'),
          'reference': ('-m', 'adaptive_rbf_control.nodes.reference'),
          'siso_sim': ('-m', 'plant_sims.sim_node', 'siso_sim')}
#: A thread busy more than this share of a core over the window spins (it should block).
BUSY_SHARE = 0.8
#: Steal time (the host running something else on this VM's CPUs) that excuses a trip: the
#: watchdogs' 20 ms.
STEAL_LIMIT_S = 0.02


def _steal_s() -> float:
    """Return the machine's steal time so far (s, /proc/stat; 0 where it is not counted)."""
    try:
        fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
        return int(fields[8]) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return 0.0


def _threads(pid: int) -> dict:
    """Return ``{tid: (name, policy, priority, cpu ticks)}`` of a process's threads."""
    threads = {}
    for task in Path('/proc/%d/task' % pid).iterdir():
        try:
            name = (task / 'comm').read_text().strip()
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue  # the thread ended
        # After the name: utime and stime are fields 12-13, rt_priority and policy 38-39.
        threads[int(task.name)] = (name, int(fields[38]), int(fields[37]),
                                   int(fields[11]) + int(fields[12]))
    return threads


def _wait_for(condition, what: str, timeout_s: float, processes=()) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        for process in processes:
            assert process.popen.poll() is None, '%s exited: %s' % (process.name,
                                                                    process.stderr())
        assert time.monotonic() < deadline, 'timed out waiting for %s' % what
        time.sleep(0.1)


@pytest.mark.ros
@NEEDS_FIFO
def test_every_thread_runs_at_fifo_and_blocks_between_ticks(node_processes):
    """Every thread of the three nodes at SCHED_FIFO 50; none busy a core (no busy-wait)."""
    wall = ('--ros-args', '--params-file', str(CONFIG))
    processes = {name: node_processes(name, *args, *wall, *(
        ('-p', 'lockstep:=false') if name == 'siso_sim' else ()))
        for name, args in _NODES.items()}
    for name, process in processes.items():
        _wait_for(lambda: 'real time: SCHED_FIFO priority 50' in process.stderr(),
                  '%s at FIFO' % name, 60.0, processes.values())
    before = {name: _threads(p.popen.pid) for name, p in processes.items()}
    window_s = 3.0
    time.sleep(window_s)
    after = {name: _threads(p.popen.pid) for name, p in processes.items()}
    ticks_per_s = os.sysconf('SC_CLK_TCK')
    for name in processes:
        for tid, (thread, policy, priority, cpu) in after[name].items():
            assert (policy, priority) == (os.SCHED_FIFO, 50), (name, thread)
            if tid in before[name]:
                share = (cpu - before[name][tid][3]) / ticks_per_s / window_s
                assert share < BUSY_SHARE, '%s thread %s busy %.0f %%' % (
                    name, thread, 100 * share)
    assert 'refused' not in ''.join(p.stderr() for p in processes.values())


@pytest.mark.ros
@pytest.mark.skipif(shutil.which('setpriv') is None, reason='needs setpriv (util-linux)')
def test_without_the_privilege_each_node_warns_once_and_the_loop_runs(node_processes,
                                                                      tmp_path):
    """No CAP_SYS_NICE: one warning per node, naming how to allow it; the run completes."""
    summary = tmp_path / 'summary.json'
    runner = node_processes('scenario', *RUNNER, str(CONFIG), '--realtime', '--duration', '2',
                            '--summary-json', str(summary), prefix=_UNPRIVILEGED)
    assert runner.wait(120.0) == 0, runner.stderr()
    warnings = [line for line in runner.stderr().splitlines()
                if 'real time: refused: thread_priority 50' in line]
    assert sorted(line.split('[')[3].split(']')[0] for line in warnings) == [
        'controller', 'reference', 'siso_sim']
    assert all('limits.conf' in line and 'the loop runs on' in line for line in warnings)
    result = json.loads(summary.read_text())
    assert result['ticks'] > 0 and result['duration_s'] > 1.9, result


@pytest.mark.ros
@NEEDS_FIFO
def test_under_load_the_loop_at_its_defaults_trips_no_watchdog(node_processes, tmp_path):
    """
    A CPU-bound process on every core: no watchdog trip, small error, commands answered.

    Bounds: the RMS error after adaptation within 1 % of the reference's amplitude (1), the
    largest error within 10 % of it. The issue measured this load without the options at
    RMS 0.076 and max 3.1 (ten watchdog warnings); a quiet run gives RMS 6e-4, max 6e-3.
    A parameter set from a normal process, as ``ros2 param set`` is, gets its answer.
    """
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(os.cpu_count() or 1)]
    stolen = _steal_s()
    try:
        summary = tmp_path / 'summary.json'
        runner = node_processes('scenario', *RUNNER, str(CONFIG), '--realtime',
                                '--duration', '8', '--summary-json', str(summary))
        command = node_processes('command', '-m', 'benchmarks.realtime', 'command',
                                 '/controller', 'kv', '20.0')
        assert command.wait(120.0) == 0, command.stderr()
        assert runner.wait(180.0) == 0, runner.stderr()
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    stolen = _steal_s() - stolen
    result = json.loads(summary.read_text())
    if any(result['watchdog_trips'].values()) and stolen >= STEAL_LIMIT_S:
        pytest.skip('the host took %.2f s of CPU from this virtual machine during the run '
                    '(steal time); no priority inside it holds against that' % stolen)
    assert result['watchdog_trips'] == {'controller': 0, 'siso_sim': 0}, complete_text(
        Path(runner.stderr_path))
    assert result['rms_after'][0] < 0.01, result
    assert result['max_abs_error'][0] < 0.1, result
    assert len(json.loads(command.stdout())['answers_s']) == 2


@pytest.mark.ros
@NEEDS_FIFO
@pytest.mark.parametrize('executor', ['single', 'multi'])
def test_a_polling_executor_takes_no_fifo_priority(node_processes, ros_env, executor):
    """The Python executors of rclpy keep a core busy: at FIFO they would starve the rest."""
    ros_env['ADAPTIVE_RBF_EXECUTOR'] = executor  # the environment node_processes starts with
    controller = node_processes('controller', *_NODES['controller'])
    _wait_for(lambda: 'not taken with ADAPTIVE_RBF_EXECUTOR=%s' % executor
              in controller.stderr(), 'the warning', 60.0, [controller])
    policies = {policy for _, policy, _, _ in _threads(controller.popen.pid).values()}
    assert policies == {os.SCHED_OTHER}
