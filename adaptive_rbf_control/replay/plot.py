"""
Figures of loaded runs: one run's tracking, error, effort, internals and timing; several overlaid.

::

    paths = plot(load('run.mcap'), Path('figures'))
    reports, figure = compare([load(a), load(b)], Path('figures'), window=(2.0, 10.0))
"""

import math
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from adaptive_rbf_control.replay.analyze import analyze, internal, to_run_result, US_PER_S
from adaptive_rbf_control.replay.load import LoadedRun

MS_PER_S = 1e3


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
    compute, dt = internal(result, 'compute_time'), internal(result, 'dt')
    if compute is not None or dt is not None:
        fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.0), sharex=True)
        for ax, values, label, scale in ((axes[0], compute, 'compute time (us)', US_PER_S),
                                         (axes[1], dt, 'measured dt (ms)', MS_PER_S)):
            if values is not None:
                ax.plot(result.t, values * scale, linewidth=0.6)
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
