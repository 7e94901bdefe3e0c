"""
The closed loop over DDS against the offline runner, for every scenario in config/.

In lockstep (the simulator steps on each effort, every node on ``/clock``) the loop makes the
same calls on the same doubles as :func:`adaptive_rbf_control.offline.run_offline`, so the RMS
errors agree; the issue asks for 1 %, the loop in fact gives them bit for bit. Runs are short
(2 s simulated) to keep the suite fast. In wall time Example 1 stays within twice the offline
RMS after adaptation (checked when the machine gives the loop its rate: on a machine busy
with other work, or when a watchdog tripped, the check is skipped, saying so). ``--record``
has the recorder subscribed before the first tick.
"""

from pathlib import Path
import struct

from adaptive_rbf_control import metrics
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.offline import run_offline
import pytest
from scenario_runs import figures, run, unjudgeable

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / 'config').glob('*.yaml'))
DURATION_S = 2.0

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _offline_rms(config, duration_s, after_s=None):
    result = run_offline(load_scenario(config), duration_s)
    error = result.error
    return result, [metrics.rms(error[:, j], result.t, after_s) for j in range(error.shape[1])]


@pytest.mark.parametrize('config', CONFIGS, ids=[path.stem for path in CONFIGS])
def test_lockstep_matches_offline(config, node_processes, tmp_path):
    """The lockstep loop over DDS gives the offline RMS error (within 1 %; in fact equal)."""
    summary = run(node_processes, tmp_path, config, '--duration', str(DURATION_S))
    result, expected = _offline_rms(config, DURATION_S)
    assert summary['mode'] == 'lockstep'
    assert summary['ticks'] == len(result.t) and summary['lost_ticks'] == 0
    assert summary['missed_ticks'] == 0 and summary['late_ticks'] == 0
    for got, want in zip(summary['rms'], expected):
        assert got == pytest.approx(want, rel=0.01), (summary['rms'], expected)
    peaks = [metrics.peak(result.effort[:, i]) for i in range(result.effort.shape[1])]
    assert summary['peak_effort'] == pytest.approx(peaks, rel=0.01)


def test_realtime_example1_within_twice_offline(node_processes, tmp_path):
    """In wall time at 1 kHz, Example 1's RMS after adaptation is within 2x of offline."""
    config = ROOT / 'config' / 'example1_f_unknown.yaml'
    duration_s = 5.0
    summary = run(node_processes, tmp_path, config, '--realtime', '--duration',
                  str(duration_s))
    assert summary['mode'] == 'realtime' and summary['ticks'] > 0.5 * duration_s * 1000
    reason = unjudgeable(summary, config)
    if reason:
        pytest.skip(reason)
    after_s = summary['rms_after_s']
    _, expected = _offline_rms(config, duration_s, after_s)
    assert summary['rms_after'][0] <= 2.0 * expected[0], (figures(summary), 'offline',
                                                          expected)


def test_record_starts_before_the_loop_and_keeps_every_tick(node_processes, tmp_path):
    """
    With --record, the recording starts with the first tick (t = 0) and runs to the end.

    It holds every tick of a run shorter than the recorder's queues (1000 messages): lockstep
    runs as fast as the loop can, and a recorder further behind loses the oldest messages of its
    queues (seen with the loop at SCHED_FIFO, which lockstep therefore does not use; and, on a
    loaded machine, 2.2 s of a 5 s run at normal scheduling: an open defect, lockstep is not
    paced by its recorder).
    """
    from mcap.reader import make_reader
    config = ROOT / 'config' / 'example1_f_unknown.yaml'
    recording = tmp_path / 'run.mcap'
    summary = run(node_processes, tmp_path, config, '--duration', '1.0', '--record',
                  str(recording))
    stamps = {}
    with open(recording, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(
                topics=['/controller/internals', '/state', '/clock']):
            # CDR: 4-byte encapsulation header, then the stamp (int32 sec, uint32 nanosec).
            sec, nanosec = struct.unpack_from('<iI', message.data, 4)
            stamps.setdefault(channel.topic, []).append(sec * 1_000_000_000 + nanosec)
    for topic in ('/controller/internals', '/state', '/clock'):
        assert stamps.get(topic), 'nothing recorded on %s' % topic
        assert min(stamps[topic]) == 0, '%s misses the first step' % topic
    assert max(stamps['/controller/internals']) >= (summary['ticks'] - 1) * 1_000_000
    ticks = sorted(set(stamps['/controller/internals']))
    assert len(ticks) >= summary['ticks'], 'the recording lost %d of %d ticks' % (
        summary['ticks'] - len(ticks), summary['ticks'])
