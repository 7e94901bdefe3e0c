"""
PNG figures of runs, of the kind the paper shows (Figs. 3-9), with matplotlib's Agg backend.

Both the paper runner and ``replay plot`` draw from a :class:`~adaptive_rbf_control.offline.
RunResult`, whether it came from an offline run or was read back from a recording.
"""

from pathlib import Path
from typing import Optional, Sequence, Tuple

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

from adaptive_rbf_control.offline import RunResult  # noqa: E402,I100

#: Internals worth a panel when the law has them, in this order.
ADAPTIVE_INTERNALS = ('f_hat', 'g_hat', 'u2', 'weight_norm_f', 'weight_norm_g')


def _mark(axes, events: Sequence[Tuple[float, str]]) -> None:
    for time, label in events:
        axes.axvline(time, color='0.5', linestyle=':', linewidth=1.0)
        axes.annotate(label, (time, 1.0), xycoords=('data', 'axes fraction'), fontsize=7,
                      rotation=90, va='top', ha='right', color='0.3')


def plot_run(result: RunResult, path: Path, title: str = '',
             events: Sequence[Tuple[float, str]] = ()) -> Path:
    """
    Draw tracking, error, effort and the adaptive internals of one run into ``path``.

    ``events`` are (time, label) pairs marked on every panel: disturbances, parameter changes.
    """
    internals = [n for n in ADAPTIVE_INTERNALS if n in result.internal_names]
    fig, axes = plt.subplots(4, 1, figsize=(8.0, 10.0), sharex=True)
    for j, name in enumerate(result.output_names or range(result.output.shape[1])):
        axes[0].plot(result.t, result.reference[:, j], '--', linewidth=1.0,
                     label='%s desired' % name)
        axes[0].plot(result.t, result.output[:, j], linewidth=1.0, label='%s' % name)
        axes[1].plot(result.t, result.error[:, j], linewidth=1.0, label='e %s' % name)
    for i in range(result.effort.shape[1]):
        axes[2].plot(result.t, result.effort[:, i], linewidth=0.8, label='u%d' % (i + 1))
    for name in internals:
        axes[3].plot(result.t, result.internals[:, result.internal_names.index(name)],
                     linewidth=0.8, label=name)
    for ax, ylabel in zip(axes, ('output', 'error e = y_d - y', 'effort u', 'internals')):
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.3)
        if ax.lines:
            ax.legend(fontsize=7, loc='upper right')
        _mark(ax, events)
    axes[-1].set_xlabel('t (s)')
    fig.suptitle(title or '%s (%s)' % (result.scenario, result.law))
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_compare(results: Sequence[RunResult], path: Path, title: str = '',
                 window: Optional[Tuple[float, float]] = None,
                 events: Sequence[Tuple[float, str]] = (),
                 state: Optional[str] = None) -> Path:
    """Overlay several runs' outputs (and a chosen physical ``state``) and efforts."""
    rows = 3 if state else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.8 * rows + 1.0), sharex=True)
    for result in results:
        label = '%s (%s)' % (result.scenario, result.law)
        keep = slice(None)
        if window is not None:
            keep = (result.t >= window[0]) & (result.t <= window[1])
        for j in range(result.output.shape[1]):
            axes[0].plot(result.t[keep], result.output[keep, j], linewidth=1.0, label=label)
        axes[1].plot(result.t[keep], result.effort[keep, 0], linewidth=0.8, label=label)
        if state:
            axes[2].plot(result.t[keep], result.state[keep, result.state_names.index(state)],
                         linewidth=1.0, label=label)
    first = results[0]
    keep = slice(None) if window is None else (first.t >= window[0]) & (first.t <= window[1])
    axes[0].plot(first.t[keep], first.reference[keep, 0], 'k--', linewidth=0.8,
                 label='desired')
    for ax, ylabel in zip(axes, ('output', 'effort u', state or '')):
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.3)
        ax.legend(fontsize=7, loc='upper right')
        _mark(ax, [e for e in events if window is None or window[0] <= e[0] <= window[1]])
    axes[-1].set_xlabel('t (s)')
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
