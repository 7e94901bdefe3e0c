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
import numpy as np  # noqa: E402,I100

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


def _numeric(value: object) -> float:
    return float(value[0]) if isinstance(value, tuple) else float(value)


def plot_objective_map(rows: Sequence[dict], x: str, y: str, objective: str,
                       path: Path, best: Optional[int] = None) -> Path:
    """
    Draw a sweep's objective over two swept parameters (log colour scale) into ``path``.

    A grid of the two becomes a heatmap of the median over the other parameters; random
    points a scatter coloured the same way. Failed points are crosses, points whose objective
    is not finite (an output that never settles) circles; ``best`` is ringed.
    """
    ran = [row for row in rows if not row['failed'] and row['objective'] > 0.0
           and np.isfinite(row['objective'])]
    failed = [row for row in rows if row['failed']]
    unbounded = [row for row in rows if not row['failed'] and not np.isfinite(row['objective'])]
    fig, axes = plt.subplots(figsize=(6.5, 5.0))
    xs = sorted({_numeric(row[x]) for row in rows})
    ys = sorted({_numeric(row[y]) for row in rows})
    if ran and len(xs) * len(ys) <= len(rows) and len(xs) > 1 and len(ys) > 1:
        cells = np.full((len(ys), len(xs)), np.nan)
        for j, yv in enumerate(ys):
            for i, xv in enumerate(xs):
                values = sorted(row['objective'] for row in ran
                                if _numeric(row[x]) == xv and _numeric(row[y]) == yv)
                if values:
                    cells[j, i] = np.log10(values[len(values) // 2])
        image = axes.imshow(cells, origin='lower', aspect='auto', cmap='viridis_r')
        axes.set_xticks(range(len(xs)), ['%.3g' % v for v in xs], rotation=45)
        axes.set_yticks(range(len(ys)), ['%.3g' % v for v in ys])
        where = {'x': lambda row: xs.index(_numeric(row[x])),
                 'y': lambda row: ys.index(_numeric(row[y]))}
    else:
        image = axes.scatter([_numeric(row[x]) for row in ran],
                             [_numeric(row[y]) for row in ran],
                             c=[np.log10(row['objective']) for row in ran], cmap='viridis_r',
                             s=18)
        where = {'x': lambda row: _numeric(row[x]), 'y': lambda row: _numeric(row[y])}
    for marked, marker, colour, label in ((failed, 'x', 'tab:red', 'failed'),
                                          (unbounded, 'o', '0.4', '%s not finite' % objective)):
        if marked:
            axes.scatter([where['x'](row) for row in marked],
                         [where['y'](row) for row in marked], marker=marker, color=colour,
                         facecolors='none' if marker == 'o' else None, label=label)
    if failed or unbounded:
        axes.legend(loc='upper right', fontsize=8)
    for row in rows:
        if row['point'] == best:
            axes.scatter([where['x'](row)], [where['y'](row)], s=160, facecolors='none',
                         edgecolors='tab:red', linewidths=2.0)
    fig.colorbar(image, ax=axes, label='log10 %s' % objective)
    axes.set_xlabel(x)
    axes.set_ylabel(y)
    axes.set_title('%s over %s and %s' % (objective, x, y))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_pareto(rows: Sequence[dict], front: Sequence[int], objective: str, path: Path,
                best: Optional[int] = None, max_effort: Optional[float] = None) -> Path:
    """
    Draw a sweep's objective against peak effort, the points none beats on both marked.

    ``front`` are those points (`sweep.table.pareto`), ``best`` the chosen one, ``max_effort``
    the effort allowed (a vertical line).
    """
    ran = [row for row in rows if not row['failed'] and np.isfinite(row['objective'])
           and np.isfinite(row['peak_effort_max'])]
    on_front = sorted((row for row in ran if row['point'] in front),
                      key=lambda row: row['peak_effort_max'])
    fig, axes = plt.subplots(figsize=(6.5, 4.5))
    axes.scatter([row['peak_effort_max'] for row in ran], [row['objective'] for row in ran],
                 s=12, color='0.6', label='points')
    axes.plot([row['peak_effort_max'] for row in on_front],
              [row['objective'] for row in on_front], 'o-', color='tab:blue', markersize=5,
              label='not beaten on both')
    for row in ran:
        if row['point'] == best:
            axes.scatter([row['peak_effort_max']], [row['objective']], s=160,
                         facecolors='none', edgecolors='tab:red', linewidths=2.0,
                         label='best')
    if max_effort is not None:
        axes.axvline(max_effort, color='tab:red', linestyle=':', label='max effort')
    if ran and min(row['objective'] for row in ran) > 0.0:
        axes.set_yscale('log')
    axes.set_xlabel('peak |u| (largest input)')
    axes.set_ylabel(objective)
    axes.legend(fontsize=8)
    axes.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
