"""
The ``replay`` command line: ``info``, ``analyze``, ``plot``, ``compare`` and ``play``.

Run as ``replay ...`` (the console script) or ``python -m adaptive_rbf_control.replay ...``::

    replay info FILE                       topics, types, counts, duration, the parameters
                                           in force at the start and every change
    replay analyze FILE [--window A B] [--band B] [--json]
                                           error, settling, effort, chattering and timing
    replay plot FILE --out DIR             PNG figures (tracking, error, effort, internals)
    replay compare A B ... --out DIR [--window A B]
                                           the same metrics side by side, overlaid figures
    replay play FILE [--rate R] [--topics T ...] [--clock [HZ]] [--wait-for-subscribers]
                                           republish the recorded bytes with their timing
"""

import argparse
import json
import math
from pathlib import Path
import sys
from typing import List, Optional, Sequence, Tuple

from adaptive_rbf_control.replay.analyze import analyze, describe, format_table, info_json
from adaptive_rbf_control.replay.load import load
from adaptive_rbf_control.replay.play import play
from adaptive_rbf_control.replay.plot import compare, plot
from mcap.exceptions import McapError

DESCRIPTION = '``replay``: look at recordings of the control loop, offline, and play them back.'


def _window(values: Optional[Sequence[float]]) -> Optional[Tuple[float, float]]:
    if values is None:
        return None
    a, b = float(values[0]), float(values[1])
    if not (math.isfinite(a) and math.isfinite(b) and b > a):
        raise ValueError('--window needs two times A < B (got %g %g)' % (a, b))
    return a, b


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='replay', description=DESCRIPTION)
    commands = parser.add_subparsers(dest='command', required=True)
    info = commands.add_parser('info', help='topics, counts, duration, parameters and changes')
    info.add_argument('file', type=Path)
    info.add_argument('--json', action='store_true', help='print JSON instead of text')
    for name, helptext in (('analyze', 'error, settling, effort and timing metrics'),
                           ('compare', 'the metrics of several runs side by side')):
        sub = commands.add_parser(name, help=helptext)
        if name == 'analyze':
            sub.add_argument('file', type=Path)
        else:
            sub.add_argument('files', type=Path, nargs='+')
            sub.add_argument('--out', type=Path, required=True, help='figure directory')
        sub.add_argument('--window', type=float, nargs=2, metavar=('A', 'B'),
                         help='also the error metrics over [A, B) (s)')
        sub.add_argument('--band', type=float, help='settling band (output units); default '
                         "2%% of each disturbance's magnitude")
        sub.add_argument('--json', action='store_true', help='print JSON instead of a table')
    plotter = commands.add_parser('plot', help='PNG figures of a run')
    plotter.add_argument('file', type=Path)
    plotter.add_argument('--out', type=Path, required=True, help='figure directory')
    player = commands.add_parser('play', help='republish the recorded messages')
    player.add_argument('file', type=Path)
    player.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    player.add_argument('--topics', nargs='+', help='only these topics')
    player.add_argument('--clock', type=float, nargs='?', const=40.0, default=None,
                        metavar='HZ', help='publish /clock at HZ (default 40) instead of a '
                        'recorded /clock')
    player.add_argument('--wait-for-subscribers', action='store_true',
                        help='wait (up to --wait-timeout) until every topic has a subscriber')
    player.add_argument('--wait-timeout', type=float, default=10.0, help='seconds (10)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``replay`` command line; return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: List[str] = []
    if '--ros-args' in argv:
        ros_args = argv[argv.index('--ros-args') + 1:]
        argv = argv[:argv.index('--ros-args')]
    args = _parser().parse_args(argv)
    try:
        if args.command == 'play':
            return play(args.file, args.rate, args.topics, args.clock,
                        args.wait_for_subscribers, args.wait_timeout, ros_args)
        if args.command == 'compare':
            runs = [load(path) for path in args.files]
            reports, figure = compare(runs, args.out, _window(args.window), args.band)
            if args.json:
                print(json.dumps({'runs': reports, 'figure': str(figure)}, indent=2))
            else:
                print(format_table(reports, [path.name for path in args.files]))
                print('figure: %s' % figure)
            return 0
        run = load(args.file)
        if args.command == 'info':
            print(json.dumps(info_json(run), indent=2) if args.json else describe(run))
        elif args.command == 'analyze':
            report = analyze(run, _window(args.window), args.band)
            print(json.dumps(report, indent=2) if args.json
                  else format_table([report], [args.file.name]))
        else:
            for path in plot(run, args.out):
                print(path)
        return 0
    except (OSError, ValueError, McapError) as error:
        print('replay: %s' % error, file=sys.stderr)
        return 1
