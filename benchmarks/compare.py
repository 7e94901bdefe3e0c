"""
Before and after: the same benchmark sections of two checkouts, run in turns on one machine.

::

    python -m benchmarks.compare BASE_DIR [--sections core,callback,lockstep] [--quick]
                                 [--rounds 2] [--write BENCHMARKS.md]

``BASE_DIR`` is another checkout of the project, built (``make build``), e.g. a
``git worktree`` of the revision before a change. Each round runs ``benchmarks.run`` on the
chosen sections in both trees, one after the other (the order alternates between rounds, so a
drift of the machine's load falls on both), reads the figures from their reports and prints
the medians side by side with the ratio after / before. ``--write`` puts that section into
the file, in place of an earlier one (``make bench`` keeps it).
"""

import argparse
import datetime
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[1]
TITLE = '## Before and after'
#: The figures compared: (section, table title, key columns, value column, better, limit).
#: ``better`` is ``lower`` or ``higher``; ``limit`` is the worst ratio after / before allowed.
FIGURES = (
    ('core', 'Tick cost in the core', ('law',), 'tick p50', 'lower', 1.0),
    ('callback', 'Tick cost inside the controller callback', ('law',), 'work p50', 'lower',
     1.1),
    ('lockstep', 'Lockstep and offline speed', ('run', 'executor'), 'steps/s', 'higher', 0.9),
)


def tables(report: str) -> Dict[str, List[Dict[str, str]]]:
    """Return the markdown tables of a ``benchmarks.run`` report by their section titles."""
    found: Dict[str, List[Dict[str, str]]] = {}
    title = None
    header: Optional[List[str]] = None
    for line in report.splitlines():
        if line.startswith('## '):
            title, header = line[3:].strip(), None
        elif title and line.startswith('|'):
            cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
            if header is None:
                header = cells
            elif not all(set(cell) <= set('-: ') for cell in cells):
                found.setdefault(title, []).append(dict(zip(header, cells)))
    return found


def figures(report: str, sections: Sequence[str]) -> Dict[Tuple[str, str], float]:
    """Return ``{(figure, row key): value}`` of the compared figures in a report."""
    found = {}
    by_title = tables(report)
    for section, title, keys, column, _, _ in FIGURES:
        if section not in sections:
            continue
        for row in by_title.get(title, []):
            try:
                value = float(row[column])
            except (KeyError, ValueError):
                continue
            found[('%s %s' % (section, column), ' '.join(row[k] for k in keys if row[k]))] = value
    return found


def run_tree(tree: Path, sections: Sequence[str], quick: bool) -> str:
    """Run ``benchmarks.run`` in ``tree`` (its own code and install) and return its report."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(tree)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join((str(tree / 'install' / 'adaptive_rbf_control'),
                                                sys.prefix))
    with tempfile.TemporaryDirectory(prefix='arc_compare_') as directory:
        report = Path(directory) / 'report.md'
        command = [sys.executable, '-m', 'benchmarks.run', '--sections', ','.join(sections),
                   '--write', str(report)] + (['--quick'] if quick else [])
        subprocess.run(command, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
        return report.read_text()


def _spread(values: List[float]) -> float:
    """Return the rounds' spread of one tree: (max - min) / median."""
    middle = statistics.median(values)
    return (max(values) - min(values)) / middle if middle else 0.0


def compare(before: List[Dict], after: List[Dict]) -> List[Tuple]:
    """
    Return rows (figure, key, before, after, ratio, spread, limit, better, verdict).

    Each tree's figure is its best round (each round's figure is a median of its run): what
    the machine's noise adds falls on one side only, slower. A ratio past its limit by less
    than the rounds' spread (the larger of the two trees') is ``within noise``: the rounds of
    one tree differ by as much.
    """
    rows = []
    spec = {'%s %s' % (section, column): (better, limit)
            for section, _, _, column, better, limit in FIGURES}
    for name in sorted(set().union(*before) & set().union(*after)):
        old_values = [r[name] for r in before if name in r]
        new_values = [r[name] for r in after if name in r]
        better, limit = spec[name[0]]
        best = min if better == 'lower' else max
        old, new = best(old_values), best(new_values)
        ratio = new / old if old else float('nan')
        spread = max(_spread(old_values), _spread(new_values))
        excess = ratio - limit if better == 'lower' else limit - ratio
        verdict = 'met' if excess <= 0 else 'within noise' if excess <= spread else 'missed'
        rows.append((name[0], name[1], old, new, ratio, spread, limit, better, verdict))
    return rows


def render(rows: List[Tuple], base: str, command: str, rounds: int, started: str) -> str:
    """Return the section: the command, then one row per figure."""
    lines = [TITLE, '',
             'Measured by `%s` on %s: the same sections in the checkout of %s (before) and in '
             'this one (after), %d rounds in turns on this machine; each figure a median of '
             'its run, the best round of each tree shown (noise only slows). '
             'Limit: the worst ratio after / before allowed; spread: (max - min) / median of '
             "one tree's rounds, the larger of the two." % (command, started, base, rounds),
             '', '| figure | row | before | after | after / before | spread of rounds | limit '
             '| verdict |', '|---|---|---|---|---|---|---|---|']
    for name, key, old, new, ratio, spread, limit, better, verdict in rows:
        bound = '<= %.2fx' % limit if better == 'lower' else '>= %.2fx' % limit
        lines.append('| %s | %s | %.1f | %.1f | %.2fx | %.0f %% | %s | %s |' % (
            name, key, old, new, ratio, 100.0 * spread, bound, verdict))
    return '\n'.join(lines) + '\n'


def replace_section(text: str, section: str) -> str:
    """Return ``text`` with its before-and-after section replaced by ``section`` (or added)."""
    head, _, tail = text.partition('\n' + TITLE + '\n')
    if tail:
        rest = tail.split('\n## ', 1)
        head = head + ('\n## ' + rest[1] if len(rest) > 1 else '')
    return head.rstrip('\n') + '\n\n' + section


def main(argv: Optional[List[str]] = None) -> int:
    """Compare the chosen sections of BASE_DIR and this checkout; return the exit status."""
    parser = argparse.ArgumentParser(prog='benchmarks.compare',
                                     description=__doc__.split('\n')[1])
    parser.add_argument('base', type=Path, help='the other checkout (built)')
    parser.add_argument('--sections', default='core,callback,lockstep')
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--write', type=Path, default=None, metavar='FILE')
    args = parser.parse_args(argv)
    sections = [s.strip() for s in args.sections.split(',') if s.strip()]
    base = args.base.resolve()
    revision = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=base, text=True,
                              capture_output=True).stdout.strip() or str(base)
    started = datetime.datetime.now().strftime('%Y-%m-%d %H:%M')
    before, after = [], []
    for round_index in range(args.rounds):
        order = [(base, before), (ROOT, after)]
        for tree, results in (order if round_index % 2 == 0 else order[::-1]):
            print('benchmarks.compare: round %d, %s ...' % (round_index + 1, tree),
                  file=sys.stderr, flush=True)
            results.append(figures(run_tree(tree, sections, args.quick), sections))
    words = [('<checkout of %s>' % revision if Path(w).resolve() == base else w)
             for w in (sys.argv[1:] if argv is None else argv)]
    command = 'python -m benchmarks.compare ' + ' '.join(words)
    section = render(compare(before, after), revision, command.strip(), args.rounds, started)
    print(section, end='')
    if args.write is not None:
        text = args.write.read_text() if args.write.exists() else ''
        args.write.write_text(replace_section(text, section))
    return 0


if __name__ == '__main__':
    sys.exit(main())
