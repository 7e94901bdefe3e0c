"""
:mod:`adaptive_rbf_control.realtime`: the real-time options and the collector, without DDS.

The options are applied in child processes (this one must not run at SCHED_FIFO), with and
without the privileges they need: ``setpriv`` drops CAP_SYS_NICE and CAP_IPC_LOCK the way an
ordinary user lacks them.
"""

import gc
import json
import os
import resource
import shutil
import subprocess
import sys

from adaptive_rbf_control import parameters, realtime
from privileges import NEEDS_FIFO
import pytest

_APPLY = """
import json, os, sys
from adaptive_rbf_control import realtime
options = realtime.Options(*json.loads(sys.argv[1]))
allowed = realtime.fifo_allowed(50)
outcome = realtime.apply(options)
policies = sorted({os.sched_getscheduler(t) for t in realtime.threads()})
priorities = sorted({os.sched_getparam(t).sched_priority for t in realtime.threads()})
affinity = sorted(os.sched_getaffinity(0))
print(json.dumps({'applied': outcome.applied, 'refused': outcome.refused,
                  'warning': outcome.warning(), 'policies': policies,
                  'priorities': priorities, 'affinity': affinity, 'allowed': allowed}))
"""
_UNPRIVILEGED = ('setpriv', '--bounding-set=-sys_nice,-ipc_lock',
                 '--inh-caps=-sys_nice,-ipc_lock', '--')


def _apply_in_child(options: realtime.Options, prefix=(), memlock_kib=None) -> dict:
    """Apply ``options`` in a child process (a few threads of its own); return what it saw."""
    command = [*prefix, sys.executable, '-c', _APPLY, json.dumps(list(options))]

    def limit():
        if memlock_kib is not None:
            resource.setrlimit(resource.RLIMIT_MEMLOCK, (memlock_kib * 1024,) * 2)
            resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    done = subprocess.run(command, capture_output=True, text=True, timeout=60,
                          preexec_fn=limit, env={**os.environ, 'PYTHONPATH': os.pathsep.join(
                              sys.path)})
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_the_options_are_controller_managers_names_and_defaults():
    """thread_priority 50 (controller_manager's default), any CPU, memory not locked."""
    specs = {spec.name: spec for spec in parameters.REALTIME}
    assert list(specs) == ['thread_priority', 'cpu_affinity', 'lock_memory']
    assert realtime.Options.of(parameters.defaults(parameters.REALTIME)) == realtime.Options(
        50, (), False)
    for table in (parameters.CONTROLLER, parameters.SIMULATOR, parameters.REFERENCE):
        assert set(specs) <= {spec.name for spec in table}
        assert all(spec.read_only for spec in table if spec.name in specs)
    recorder = parameters.defaults(parameters.RECORDER)
    assert realtime.Options.of(recorder) == realtime.Options(0, (), False)


@pytest.mark.parametrize('value, ok', [
    ([], True), ([0, 1], True), ([0.5], False), ([-1], False), ('0', False)])
def test_cpu_affinity_may_be_empty_and_takes_cpu_numbers(value, ok):
    spec = next(s for s in parameters.REALTIME if s.name == 'cpu_affinity')
    assert spec.kind == 'int_array'
    if ok:
        assert spec.check(value) == value
    else:
        with pytest.raises(ValueError, match='cpu_affinity must be'):
            spec.check(value)


def test_other_arrays_still_refuse_empty():
    spec = next(s for s in parameters.CONTROLLER if s.name == 'lambda')
    with pytest.raises(ValueError, match='must not be empty'):
        spec.check([])


@NEEDS_FIFO
def test_fifo_affinity_and_locked_memory_on_every_thread():
    """Allowed, every thread of the process is at SCHED_FIFO 50 and on the CPU given."""
    cpu = sorted(os.sched_getaffinity(0))[-1]
    seen = _apply_in_child(realtime.Options(50, (cpu,), True))
    assert seen['refused'] == [] and seen['warning'] is None and seen['allowed'] is True
    assert seen['policies'] == [os.SCHED_FIFO] and seen['priorities'] == [50]
    assert seen['affinity'] == [cpu]
    assert 'memory locked' in seen['applied']
    assert realtime.budget() is None or realtime.budget() in seen['applied']


@pytest.mark.skipif(shutil.which('setpriv') is None, reason='needs setpriv (util-linux)')
def test_refused_options_give_one_warning_and_the_process_runs_on():
    """Without the privileges: one line says what was refused, why, and how to allow it."""
    seen = _apply_in_child(realtime.Options(50, (), True), prefix=_UNPRIVILEGED,
                           memlock_kib=64)
    assert seen['applied'] == []
    assert [item.split()[0] for item in seen['refused']] == ['lock_memory', 'thread_priority']
    assert 'EPERM' in seen['refused'][1]
    warning = seen['warning']
    assert '\n' not in warning
    for needed in ('thread_priority 50', 'lock_memory', 'rtprio', 'limits.conf',
                   'realtime', 'the loop runs on'):
        assert needed in warning, needed
    assert seen['policies'] == [os.SCHED_OTHER] and seen['allowed'] is False


def test_an_unknown_cpu_is_refused_with_the_cpus_allowed():
    usable = sorted(os.sched_getaffinity(0))
    seen = _apply_in_child(realtime.Options(0, (usable[-1] + 1,), False))
    assert seen['affinity'] == usable
    assert 'not available' in seen['refused'][0] and str(usable) in seen['refused'][0]


@pytest.mark.parametrize('runtime, period, said', [
    ('950000', '1000000', 'at most 950 ms of every 1000 ms per CPU, then stops them for 50 ms'),
    ('-1', '1000000', None),
    ('oops', '1000000', None),
])
def test_the_kernels_rt_budget_is_said(tmp_path, runtime, period, said):
    """The RT throttling budget is said (the stall it makes is its period - runtime)."""
    files = (tmp_path / 'runtime', tmp_path / 'period')
    for name, value in zip(files, (runtime, period)):
        name.write_text(value + '\n')
    text = realtime.budget(files)
    assert text is None if said is None else said in text
    assert realtime.budget((tmp_path / 'missing', files[1])) is None


def test_priority_zero_leaves_the_scheduling_alone():
    seen = _apply_in_child(realtime.Options(0, (), False))
    assert seen == {**seen, 'applied': [], 'refused': [], 'warning': None}


@pytest.fixture
def collector_state():
    """Restore the collector of this process after a test of `Pauses`."""
    enabled = gc.isenabled()
    yield
    gc.unfreeze()
    if enabled:
        gc.enable()


def test_slack_mode_freezes_start_up_and_collects_only_when_called(collector_state):
    pauses = realtime.Pauses('slack')
    pauses.start()
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    low = gc.get_threshold()[0]
    garbage = []
    for _ in range(low + 10):
        cycle = []
        cycle.append(cycle)
        garbage.append(cycle)
    del garbage
    assert gc.get_count()[0] > low  # nothing collected them: the collector is off
    pauses.slack()
    assert pauses.collections == 1 and gc.get_count()[0] < low
    pauses.slack()
    assert pauses.collections == 1  # nothing was due
    pauses.stop()
    assert gc.isenabled()


@pytest.mark.parametrize('mode, enabled, frozen', [('freeze', True, True),
                                                   ('python', True, False)])
def test_the_other_modes(collector_state, mode, enabled, frozen):
    gc.unfreeze()
    pauses = realtime.Pauses(mode)
    pauses.start()
    pauses.slack()
    assert gc.isenabled() == enabled and (gc.get_freeze_count() > 0) == frozen
    assert pauses.collections == 0


def test_an_unknown_mode_is_refused(monkeypatch):
    monkeypatch.setenv(realtime.GC_VARIABLE, 'never')
    with pytest.raises(ValueError, match='ADAPTIVE_RBF_GC must be one of slack, freeze'):
        realtime.Pauses()


class _Silent:
    """A node that publishes nothing: the loop's outputs, for counting what a tick leaves."""

    def publish_effort(self) -> None:
        pass

    def publish_internals(self) -> None:
        pass

    def log(self, severity: str, text: str) -> None:
        pass

    def report(self) -> None:
        pass


@pytest.mark.parametrize('law', ['theorem1', 'theorem2', 'pid'])
def test_a_tick_leaves_no_cyclic_garbage(collector_state, law):
    """What the collector would have to find after 1000 ticks: nothing (refcounts free it)."""
    from adaptive_rbf_control import cdr
    from adaptive_rbf_control.loop import ControllerLoop
    values = {**parameters.defaults(parameters.law_table(law)), 'law': law}
    loop = ControllerLoop(values, False, _Silent(), now_ns=0)
    period = 1_000_000

    def tick(k: int) -> None:
        t_ns = k * period
        sec, nanosec = divmod(t_ns, 10 ** 9)
        loop.on_state(cdr.JointStateSample(sec, nanosec, ['x'], [0.1 + 1e-4 * k], [0.0], []),
                      t_ns, t_ns)
        loop.on_reference(cdr.TrajectorySample(sec, nanosec, ['x'], [([0.2], [0.0], [0.0], [])],
                                               [0]), t_ns, t_ns)
        loop.on_timer(t_ns, t_ns)
    for k in range(1, 100):
        tick(k)
    gc.collect()
    gc.disable()
    for k in range(100, 1100):
        tick(k)
    assert loop.clock.ticks == 1099 and gc.collect() == 0
