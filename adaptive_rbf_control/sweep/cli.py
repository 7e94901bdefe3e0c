"""
``sweep``: try many gains of a scenario offline, in batches, and keep the best as a file.

::

    sweep CONFIG.yaml --set NAME=VALUES [--set ...] [--random N --seed S] [--duration S]
          [--objective rms_after] [--max-effort U] [--executor local|dask://HOST:PORT]
          [--workers N] [--batch B] [--out DIR]

Writes into DIR (default ``runs/sweep/<scenario>``): ``sweep.csv`` (every point), ``best.yaml``
(the scenario file with the best point's values: ``--params-file`` or ``ros2 param load
/controller DIR/best.yaml``), ``objective.png`` (the objective over the two parameters of
largest effect) and ``pareto.png`` (objective against peak effort). Prints the best point.
"""

import argparse
from pathlib import Path
import sys
import time
from typing import List, Optional

from adaptive_rbf_control import figures
from adaptive_rbf_control.config import ConfigError, load_scenario
from adaptive_rbf_control.offline import disturbance_events
from adaptive_rbf_control.sweep import execute, points, table

#: Where the results go without ``--out``: ``runs/sweep/<scenario name>``.
OUT_ROOT = Path('runs') / 'sweep'


def build_parser() -> argparse.ArgumentParser:
    """Return the command line's parser."""
    parser = argparse.ArgumentParser(
        prog='sweep', description='Run a scenario offline over a grid or random draw of '
        'controller parameters, in batches; write the table, the best point as a scenario '
        'file and figures.')
    parser.add_argument('config', type=Path, help='a scenario file (config/*.yaml)')
    parser.add_argument('--set', dest='axes', action='append', default=[], metavar='NAME=VALUES',
                        help='a swept parameter: kv=5:50:10 (start:stop:count), '
                        'lambda=5,10,20 (a list), lambda[1]=5,10 (one element), '
                        'width=[0.5,1];[1,2] (whole vectors); several make a grid')
    parser.add_argument('--random', type=int, default=None, metavar='N',
                        help='N random points in the ranges of --set instead of the grid '
                        '(log-uniform where a range spans two decades or more)')
    parser.add_argument('--seed', type=int, default=0, help='seed of --random (default 0)')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="simulated seconds of each run (default: the scenario's)")
    parser.add_argument('--objective', default='rms_after', choices=table.OBJECTIVES,
                        help='what the best point minimises, its worst output (default '
                        'rms_after: RMS e after rms_after_s)')
    parser.add_argument('--max-effort', type=float, default=None, metavar='U',
                        help='the best point has peak |u| <= U on every input')
    parser.add_argument('--executor', default='local', metavar='local|dask://HOST:PORT',
                        help='where the batches run (default local: one process per CPU)')
    parser.add_argument('--workers', type=int, default=None, metavar='N',
                        help='local processes (default: one per CPU; 1: in this process)')
    parser.add_argument('--batch', type=int, default=execute.BATCH, metavar='B',
                        help='the most loops stepped together (default %d)' % execute.BATCH)
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='where to write (default runs/sweep/<scenario>)')
    return parser


def _points(args, scenario) -> tuple:
    law = scenario.controller['law']
    if not args.axes:
        raise ValueError('give at least one --set NAME=VALUES; law %s can sweep: %s' % (
            law, ', '.join(sorted(points.sweepable(law)))))
    axes = [points.parse_axis(text, law) for text in args.axes]
    labels = [axis.label for axis in axes]
    if len(set(labels)) != len(labels):
        raise ValueError('each parameter may be --set once (got %s)' % ', '.join(labels))
    chosen = points.draw(axes, args.random, args.seed) if args.random is not None \
        else points.grid(axes)
    return axes, chosen


def _check_objective(args, scenario) -> None:
    """Refuse an objective no point of the sweep can have, saying what would."""
    duration = scenario.scenario['duration_s'] if args.duration is None else args.duration
    after = scenario.scenario['rms_after_s']
    if args.objective == 'rms_after' and duration <= after:
        raise ValueError('--objective rms_after needs runs longer than rms_after_s = %g s '
                         '(the runs are %g s): give a longer --duration, or --objective rms'
                         % (after, duration))
    if args.objective == 'settling_s':
        times = [time for time, _ in disturbance_events(scenario)]
        if not times:
            raise ValueError('--objective settling_s needs output disturbances, and %s has '
                             'none' % scenario.path.name)
        if min(times) > duration:
            raise ValueError('--objective settling_s: the first disturbance is at %g s, after '
                             'the runs end (%g s): give a longer --duration' % (
                                 min(times), duration))


def sweep(args) -> dict:
    """Run the sweep ``args`` describe; return what it wrote and found."""
    scenario = load_scenario(args.config)
    axes, chosen = _points(args, scenario)
    _check_objective(args, scenario)
    if args.batch < 1:
        raise ValueError('--batch must be >= 1 (got %d)' % args.batch)
    out = args.out if args.out is not None else OUT_ROOT / scenario.name
    started = time.monotonic()
    if args.executor == 'local' and args.workers == 1:
        outcomes = execute.run_points(scenario, chosen, args.duration, batch=args.batch)
    else:
        with execute.executor_of(args.executor, args.workers) as pool:
            outcomes = execute.run_points(scenario, chosen, args.duration, executor=pool,
                                          workers=args.workers, batch=args.batch)
    elapsed = time.monotonic() - started
    rows = table.make_rows(chosen, outcomes, table.Names.of(scenario), args.objective)
    table.write_csv(rows, out / 'sweep.csv')
    best = table.best_row(rows, args.max_effort)
    labels = [axis.label for axis in axes]
    found = {'out': out, 'rows': rows, 'best': best, 'elapsed_s': elapsed, 'labels': labels}
    best_point = None if best is None else best['point']
    if best is not None:
        note = ('sweep of %s: best of %d points by %s = %.6g (peak |u| %.4g): %s' % (
            scenario.path.name, len(rows), args.objective, best['objective'],
            best['peak_effort_max'], ', '.join('%s=%s' % (label, best[label])
                                               for label in labels)))
        table.write_best(scenario, chosen[best_point], out / 'best.yaml', note)
    ranked = table.effects(rows, labels)
    if len(ranked) >= 2:
        figures.plot_objective_map(rows, ranked[0], ranked[1], args.objective,
                                   out / 'objective.png', best=best_point)
    figures.plot_pareto(rows, table.pareto(rows), args.objective, out / 'pareto.png',
                        best=best_point, max_effort=args.max_effort)
    return found


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command line; return the exit status (0, or 2 for a refused argument)."""
    args = build_parser().parse_args(argv)
    try:
        found = sweep(args)
    except (ConfigError, ValueError) as error:
        print('sweep: %s' % error, file=sys.stderr)
        return 2
    rows = found['rows']
    failed = sum(1 for row in rows if row['failed'])
    print('%d points in %.1f s (%d failed): %s' % (
        len(rows), found['elapsed_s'], failed, found['out'] / 'sweep.csv'))
    best = found['best']
    if best is None:
        print('no point ran to the end within the limits: no best.yaml')
        return 1
    values = ', '.join('%s=%s' % (label, best[label]) for label in found['labels'])
    print('best: %s; %s = %.6g, peak |u| = %.4g' % (values, args.objective, best['objective'],
                                                    best['peak_effort_max']))
    print('wrote %s; on a running loop: ros2 param load /controller %s' % (
        found['out'] / 'best.yaml', found['out'] / 'best.yaml'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
