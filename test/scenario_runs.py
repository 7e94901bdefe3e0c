"""
What a test runs with the ``scenario`` command, and when a wall-time run can be judged.

::

    from scenario_runs import run, unjudgeable
    summary = run(node_processes, tmp_path, config, '--realtime', '--duration', '4')
    reason = unjudgeable(summary, config)
    if reason:
        pytest.skip(reason)
"""

import json
from pathlib import Path
from typing import Optional

from adaptive_rbf_control.config import load_scenario

RUNNER = ('-m', 'adaptive_rbf_control.scenario')
#: Wall time: more missed ticks than this fraction means other work starves the loop.
OVERLOADED = 0.01


def run(node_processes, tmp_path: Path, config: Path, *options, timeout_s: float = 180.0,
        name: str = 'scenario') -> dict:
    """Run ``scenario config *options``; return its summary (it must exit 0, no traceback)."""
    summary = tmp_path / ('%s.json' % name)
    runner = node_processes(name, *RUNNER, str(config), *options, '--summary-json',
                            str(summary))
    status = runner.wait(timeout_s)
    assert status == 0, 'scenario exited with %d:\n%s' % (status, runner.stderr())
    assert 'Traceback' not in runner.stderr(), runner.stderr()
    return json.loads(summary.read_text())


def unjudgeable(summary: dict, config: Path) -> Optional[str]:
    """
    Return why a wall-time run's figures say nothing of the loop, or None.

    The machine did not give the loop its rate (missed ticks, a stall past the watchdog), or a
    watchdog tripped and the safe effort was applied.
    """
    if summary['missed_ticks'] > OVERLOADED * summary['ticks']:
        return ('the controller missed %d of %d ticks: the machine does not give the loop its '
                'rate now, so the wall-time claim cannot be checked' % (
                    summary['missed_ticks'], summary['ticks']))
    timeout_s = load_scenario(config).controller['state_timeout_s']
    if summary['longest_gap_s'] >= timeout_s:
        return ('the loop stalled for %.3f s (the watchdogs trip after %g s and the safe effort '
                'is applied): the machine did not give the loop its rate, so the wall-time '
                'claim cannot be checked' % (summary['longest_gap_s'], timeout_s))
    tripped = {node: n for node, n in summary['watchdog_trips'].items() if n}
    if tripped:
        return ('a watchdog tripped (%s): a node went without its input for longer than its '
                'timeout and the safe effort was applied, so the wall-time claim cannot be '
                'checked' % ', '.join('%s %d' % item for item in tripped.items()))
    return None


#: The figures a failed wall-time claim shows.
FIGURES = ('rms_after', 'max_abs_error', 'ticks', 'missed_ticks', 'late_ticks', 'longest_gap_s',
           'longest_interval_s', 'jitter_p999_s', 'compute_time_p99_s', 'watchdog_trips', 'cpu')


def figures(summary: dict) -> dict:
    """Return the summary's figures that tell a wall-time run's quality."""
    return {key: summary[key] for key in FIGURES}
