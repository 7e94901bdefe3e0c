"""
``make paper``: run every scenario of the paper, print the table, write JSON and figures.

Usage::

    paper [--out runs/paper] [--only NAME ...] [--duration S] [--source dds|offline]

For each scenario file in ``config/`` it runs the scenario over ROS 2 with the ``scenario``
runner (lockstep simulated time), records it to ``<out>/<scenario>.mcap`` and reads the numbers
and figures back from the recording (``--source offline``: the offline runner, the same
controller object and arithmetic without ROS). It prints one row per scenario — law, RMS
error per output over the whole run and after adaptation, peak |u|, the paper's figure — and
writes ``results.json`` (a list of objects with ``scenario``, ``law``, ``rms``, ``rms_after``,
``paper_rms``, ...) and PNG figures like the paper's Figs. 3-9 into ``--out``.
"""

import argparse
import dataclasses
import json
from pathlib import Path
import subprocess
import sys
from typing import List, Optional, Sequence

from adaptive_rbf_control import figures, metrics, timebase
from adaptive_rbf_control.config import ConfigError, load_scenario, scenario_files
from adaptive_rbf_control.offline import (
    disturbance_events, run_offline, RunResult, summarise)
from adaptive_rbf_control.replay.analyze import to_run_result
from adaptive_rbf_control.replay.load import load as load_recording


def format_table(rows: Sequence[dict]) -> str:
    """Return the results as a Markdown table (one line per scenario)."""
    def numbers(values):
        return ', '.join('-' if v is None else '%.2g' % v for v in values) if any(values) \
            else '-'

    lines = ['| scenario | law | RMS e (whole run) | RMS e (t >= after) | after (s) | '
             'peak abs(u) | settling after disturbances (s) | paper RMS | figure |',
             '|---|---|---|---|---|---|---|---|---|']
    for row in rows:
        settling = ', '.join('%.2f' % v for v in row['settling_s']) or '-'
        lines.append('| %s | %s | %s | %s | %g | %s | %s | %s | %s |' % (
            row['scenario'], row['law'], numbers(row['rms']), numbers(row['rms_after']),
            row['rms_after_s'], numbers(row['peak_effort']), settling,
            numbers(row['paper_rms']), row['figure'] or '-'))
    return '\n'.join(lines)


class Progress:
    """Print how far in simulated time a scenario is, on stderr."""

    def __init__(self, label: str, duration_s: float) -> None:
        self.label = label
        self.duration_s = duration_s
        self.tty = sys.stderr.isatty()
        self.next_line = 0.25

    def __call__(self, t: float) -> None:
        """Report simulated time ``t``."""
        if self.tty:
            print('\r%s: t = %.1f / %.1f s' % (self.label, t, self.duration_s), end='',
                  file=sys.stderr, flush=True)
        elif t >= self.next_line * self.duration_s:
            print('%s: t = %.1f / %.1f s' % (self.label, t, self.duration_s), file=sys.stderr,
                  flush=True)
            self.next_line += 0.25

    def done(self) -> None:
        """End the progress line."""
        if self.tty:
            print(file=sys.stderr)


def run_recorded(path: Path, out: Path, duration_s: float, label: str) -> RunResult:
    """
    Run ``path`` over DDS (the ``scenario`` runner, lockstep), record it, read it back.

    The figures and the table then come from the recording, as ``replay`` would read it, up
    to the run's duration: the ticks of the offline run, the ones the loop made while it was
    being stopped left out.
    """
    recording = out / (path.stem + '.mcap')
    print('%s: running over DDS, recording %s (%.1f s simulated)'
          % (label, recording, duration_s), file=sys.stderr, flush=True)
    done = subprocess.run([sys.executable, '-m', 'adaptive_rbf_control.scenario', str(path),
                           '--duration', repr(duration_s), '--record', str(recording)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        raise ValueError('%s: the scenario run failed (exit %d):\n%s' % (
            path, done.returncode, done.stdout[-2000:]))
    steps = int(round(duration_s * timebase.NS_PER_S / timebase.period_ns(
        load_scenario(path).controller['rate_hz'])))
    return to_run_result(load_recording(recording)).first(steps)


def run_all(paths: Sequence[Path], out: Path, duration_s: Optional[float] = None,
            source: str = 'dds') -> List[dict]:
    """
    Run the scenarios, write results.json and the figures into ``out``; return the rows.

    ``source`` is ``dds`` (each scenario run over ROS and recorded; the numbers come from the
    recording) or ``offline`` (the offline runner, no ROS).
    """
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    results = {}
    for index, path in enumerate(paths, start=1):
        scenario = load_scenario(path)
        duration = scenario.scenario['duration_s'] if duration_s is None else duration_s
        label = '[%d/%d] %s' % (index, len(paths), scenario.name)
        if source == 'dds':
            result = run_recorded(path, out, duration, label)
        else:
            progress = Progress(label, duration)
            result = run_offline(scenario, duration_s=duration, progress=progress)
            progress.done()
        result.scenario = scenario.name
        row = summarise(result, scenario.scenario['rms_after_s'],
                        events=[time for time, _ in disturbance_events(scenario)],
                        band=scenario.scenario['settling_band'])
        row.update(paper_rms=scenario.scenario['paper_rms'], figure=scenario.scenario['figure'],
                   description=scenario.scenario['description'])
        rows.append(row)
        results[scenario.name] = (scenario, result)
        figures.plot_run(result, out / ('%s.png' % scenario.name),
                         title=scenario.scenario['description'],
                         events=disturbance_events(scenario))
    _comparisons(results, out)
    (out / 'results.json').write_text(json.dumps(rows, indent=2) + '\n')
    return rows


def _comparisons(results: dict, out: Path) -> None:
    """Draw the paper's adaptive-versus-LQR figures when both MEMS runs are there."""
    pair = [results[name] for name in ('mems_adaptive', 'mems_lqr') if name in results]
    if len(pair) != 2:
        return
    runs: List[RunResult] = [result for _, result in pair]
    events = disturbance_events(pair[0][0])
    figures.plot_compare(runs, out / 'fig5_mems_adaptive_vs_lqr.png', state='charge',
                         title='MEMS actuator: gap and charge, step output disturbance (Fig. 5)',
                         events=events)
    sine = [time for time, label in events if label.startswith('sine')]
    if sine:
        figures.plot_compare(runs, out / 'fig7_mems_sine_disturbance.png',
                             window=(sine[0] - 0.5, sine[0] + 4.5), events=events,
                             title='MEMS actuator: sine output disturbance (Fig. 7)')


#: Example 1 with Theorem 2 under the settings discrete time makes matter: the projection's
#: form, the normalisation of the g network, the switch of the sliding term.
VARIANTS = (
    {},
    {'projection': 'paper'},
    {'rbf.normalised_g': False},
    {'rbf.normalised_g': False, 'projection': 'paper'},
    {'sliding_switch': 'sign'},
    {'sliding_switch': 'tanh', 'boundary_layer': 0.05},
)


def run_variants(path: Path, duration_s: Optional[float] = None) -> List[dict]:
    """Run ``path`` once per entry of :data:`VARIANTS`; return RMS, g_hat range, chattering."""
    base = load_scenario(path)
    rows = []
    for index, overrides in enumerate(VARIANTS, start=1):
        controller = dict(base.controller)
        controller.update(overrides)
        scenario = dataclasses.replace(base, controller=controller)
        duration = base.scenario['duration_s'] if duration_s is None else duration_s
        progress = Progress('[variant %d/%d] %s' % (index, len(VARIANTS), base.name),
                            duration)
        result = run_offline(scenario, duration_s=duration, progress=progress)
        progress.done()
        g_hat = result.internals[:, result.internal_names.index('g_hat')]
        summary = summarise(result, base.scenario['rms_after_s'])
        rows.append({
            'scenario': base.name, 'variant': overrides, 'rms': summary['rms'],
            'rms_after': summary['rms_after'], 'peak_effort': summary['peak_effort'],
            'g_hat_min': float(g_hat.min()), 'g_hat_max': float(g_hat.max()),
            'ticks_below_g_l': int((g_hat < controller['g_l']).sum()),
            'effort_variation_per_s': float(metrics.total_variation_rate(result.effort[:, 0],
                                                                         result.t))})
    return rows


def format_variants(rows: Sequence[dict]) -> str:
    """Return the variants as a Markdown table."""
    lines = ['| %s, Theorem 2 with | RMS e | min g_hat | max g_hat | ticks g_hat < g_l | '
             'peak abs(u) | total variation of u (1/s) |' % (rows[0]['scenario'] if rows
                                                             else ''),
             '|---|---|---|---|---|---|---|']
    for row in rows:
        label = ', '.join('%s: %s' % item for item in row['variant'].items()) or 'the file'
        lines.append('| %s | %.2g | %.3g | %.3g | %d | %.3g | %.3g |' % (
            label, row['rms'][0], row['g_hat_min'], row['g_hat_max'], row['ticks_below_g_l'],
            row['peak_effort'][0], row['effort_variation_per_s']))
    return '\n'.join(lines)


#: Diagonals of the MEMS LQR's state weight Q over (Q, gap, gap'), R = 1: the paper does not
#: print its weights, and the adaptive-versus-LQR comparison turns on them.
LQR_WEIGHTS = ([1.0, 100.0, 1.0], [1.0, 10.0, 1.0], [1.0, 1000.0, 1.0], [0.1, 1000.0, 10.0])


def run_lqr_weights(path: Path, duration_s: Optional[float] = None) -> List[dict]:
    """Run the MEMS LQR scenario once per entry of :data:`LQR_WEIGHTS` (offline)."""
    base = load_scenario(path)
    events = [time for time, _ in disturbance_events(base)]
    rows = []
    for index, weights in enumerate(LQR_WEIGHTS, start=1):
        controller = dict(base.controller, lqr_q=weights)
        duration = base.scenario['duration_s'] if duration_s is None else duration_s
        progress = Progress('[LQR weights %d/%d] %s' % (index, len(LQR_WEIGHTS), base.name),
                            duration)
        result = run_offline(dataclasses.replace(base, controller=controller),
                             duration_s=duration, progress=progress)
        progress.done()
        summary = summarise(result, base.scenario['rms_after_s'], events=events,
                            band=base.scenario['settling_band'])
        rows.append({'scenario': base.name, 'lqr_q': weights, 'rms': summary['rms'],
                     'rms_after': summary['rms_after'], 'settling_s': summary['settling_s']})
    return rows


def format_lqr_weights(rows: Sequence[dict]) -> str:
    """Return the LQR weight rows as a Markdown table."""
    lines = ['| MEMS LQR, diag(Q) | RMS e | RMS e after | settling after disturbances (s) |',
             '|---|---|---|---|']
    for row in rows:
        lines.append('| %s | %.2g | %.2g | %s |' % (
            ', '.join('%g' % v for v in row['lqr_q']), row['rms'][0], row['rms_after'][0],
            ', '.join('%.2f' % v for v in row['settling_s'])))
    return '\n'.join(lines)


#: A model mismatch: the simulated plant's parameters times this (the arm's a1..a5: a payload;
#: Example 1's g), the laws' models left nominal. Beyond the paper.
PAYLOAD = 1.3
#: The scenarios run without and with the payload: a law that takes the model as known beside
#: those that estimate it or need none.
MISMATCH = ('two_link', 'two_link_wide', 'two_link_model_free', 'two_link_pid',
            'example1_f_unknown', 'example1_f_g_unknown')


def run_mismatch(paths: Sequence[Path], duration_s: Optional[float] = None) -> List[dict]:
    """Run each scenario of :data:`MISMATCH` in ``paths`` as it is and with the payload."""
    rows = []
    chosen = [path for path in paths if path.stem in MISMATCH]
    for index, path in enumerate(chosen, start=1):
        base = load_scenario(path)
        duration = base.scenario['duration_s'] if duration_s is None else duration_s
        row = {'scenario': base.name, 'law': base.controller['law'], 'payload': PAYLOAD}
        for key, scale in (('nominal', 1.0), ('with_payload', PAYLOAD)):
            progress = Progress('[mismatch %d/%d] %s x%g' % (index, len(chosen), base.name,
                                                             scale), duration)
            result = run_offline(dataclasses.replace(base, simulator=dict(
                base.simulator, plant_scale=scale)), duration_s=duration, progress=progress)
            progress.done()
            summary = summarise(result, base.scenario['rms_after_s'])
            row[key] = {'rms_after': summary['rms_after'], 'peak_effort': summary['peak_effort']}
        rows.append(row)
    return rows


def format_mismatch(rows: Sequence[dict]) -> str:
    """Return the model-mismatch rows as a Markdown table."""
    lines = ['| scenario | law | RMS e after, nominal plant | RMS e after, x%g plant | ratio | '
             'peak abs(u), x%g plant |' % (PAYLOAD, PAYLOAD), '|---|---|---|---|---|---|']
    for row in rows:
        nominal, scaled = row['nominal'], row['with_payload']
        lines.append('| %s | %s | %s | %s | %s | %s |' % (
            row['scenario'], row['law'],
            ', '.join('%.2g' % v for v in nominal['rms_after']),
            ', '.join('%.2g' % v for v in scaled['rms_after']),
            ', '.join('%.2f' % (b / a)
                      for a, b in zip(nominal['rms_after'], scaled['rms_after'])),
            ', '.join('%.3g' % v for v in scaled['peak_effort'])))
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``paper``."""
    parser = argparse.ArgumentParser(prog='paper', description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=Path('runs/paper'),
                        help='directory for results.json and the figures')
    parser.add_argument('--only', nargs='*', default=None, metavar='NAME',
                        help='scenario names (file stems) to run; all by default')
    parser.add_argument('--duration', type=float, default=None,
                        help="simulated seconds of every run (default: each scenario's own)")
    parser.add_argument('--source', choices=('dds', 'offline'), default='dds',
                        help='dds: run each scenario over ROS (lockstep) and take the numbers '
                        'and figures from its recording (default); offline: the offline '
                        'runner, no ROS')
    args = parser.parse_args(argv)
    paths = scenario_files()
    if args.only:
        unknown = sorted(set(args.only) - {p.stem for p in paths})
        if unknown:
            parser.error('unknown scenario %s; known: %s' % (
                ', '.join(unknown), ', '.join(p.stem for p in paths)))
        paths = [p for p in paths if p.stem in args.only]
    variants_of = [p for p in paths if p.stem == 'example1_f_g_unknown']
    try:
        rows = run_all(paths, args.out, args.duration, args.source)
        variants = [row for p in variants_of for row in run_variants(p, args.duration)]
        weights = [row for p in paths if p.stem == 'mems_lqr'
                   for row in run_lqr_weights(p, args.duration)]
        mismatch = run_mismatch(paths, args.duration)
    except (ConfigError, ValueError) as error:
        print('paper: %s' % error, file=sys.stderr)
        return 1
    (args.out / 'variants.json').write_text(json.dumps(variants + weights, indent=2) + '\n')
    (args.out / 'mismatch.json').write_text(json.dumps(mismatch, indent=2) + '\n')
    print(format_table(rows))
    if variants:
        print()
        print(format_variants(variants))
    if weights:
        print()
        print(format_lqr_weights(weights))
    if mismatch:
        print()
        print(format_mismatch(mismatch))
    print('\nwrote %s, %s, %s and the figures' % (
        args.out / 'results.json', args.out / 'variants.json', args.out / 'mismatch.json'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
