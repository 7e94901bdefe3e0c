"""
A sweep's results: one row per point, the objective, the best point and its parameter file.

::

    rows = make_rows(points, outcomes, names)       # names: Names.of(scenario)
    write_csv(rows, out / 'sweep.csv')
    best = best_row(rows, 'rms_after', max_effort=50.0)
    write_best(scenario, points[best['point']], out / 'best.yaml', note)

A row holds the point's values, every figure of `adaptive_rbf_control.batch.loop.FIGURES` (one
column per output, input or disturbance: ``rms``, ``rms.q2``, ``settling_s.1``), ``objective``,
``peak_effort_max``, ``failed`` and ``why``.
"""

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from adaptive_rbf_control.batch.loop import FIGURES, Outcome
from adaptive_rbf_control.config import read_yaml, Scenario
from adaptive_rbf_control.offline import disturbance_events
from adaptive_rbf_control.sweep.points import controller_values, Point
from plant_sims import make_plant
import yaml

#: Objectives: a figure of `FIGURES`, its largest entry (the worst output, input or event).
OBJECTIVES = ('rms', 'rms_after', 'peak_error', 'settling_s', 'rms_effort', 'tv_effort')
#: The figures an entry of which is per output, per input, per disturbance.
_PER = {'rms': 'outputs', 'rms_after': 'outputs', 'peak_error': 'outputs',
        'peak_effort': 'inputs', 'rms_effort': 'inputs', 'tv_effort': 'inputs',
        'settling_s': 'events'}


@dataclass(frozen=True)
class Names:
    """The names of a scenario's outputs, inputs and disturbances, for the columns."""

    outputs: tuple
    inputs: tuple
    events: tuple

    @classmethod
    def of(cls, scenario: Scenario) -> 'Names':
        """Return the names of ``scenario``'s plant and disturbances."""
        plant = make_plant(scenario.plant)
        events = tuple(str(i + 1) for i in range(len(disturbance_events(scenario))))
        return cls(tuple(plant.output_names), tuple(plant.input_names), events)

    def columns(self, figure: str) -> List[str]:
        """Return the column names of ``figure``: its name alone where it has one entry."""
        names = getattr(self, _PER[figure])
        if len(names) == 1:
            return [figure]
        return ['%s.%s' % (figure, name) for name in names]


def _worst(values: Optional[Sequence[Optional[float]]]) -> float:
    if not values or any(v is None for v in values):
        return math.nan
    return max(float(v) for v in values)


def make_rows(points: Sequence[Point], outcomes: Sequence[Outcome], names: Names,
              objective: str = 'rms_after') -> List[Dict[str, object]]:
    """Return one row per point, in order (see the module's description)."""
    if objective not in OBJECTIVES:
        raise ValueError('objective must be one of %s (got %r)' % (
            ', '.join(OBJECTIVES), objective))
    rows = []
    for index, (point, outcome) in enumerate(zip(points, outcomes)):
        row: Dict[str, object] = {'point': index}
        row.update(point)
        for figure in FIGURES:
            values = outcome.figures.get(figure)
            for position, column in enumerate(names.columns(figure)):
                row[column] = (math.nan if values is None or position >= len(values)
                               or values[position] is None else float(values[position]))
        row['objective'] = math.nan if outcome.failed else _worst(outcome.figures.get(objective))
        row['peak_effort_max'] = (math.nan if outcome.failed
                                  else _worst(outcome.figures.get('peak_effort')))
        row['failed'] = outcome.failed
        row['why'] = outcome.why
        rows.append(row)
    return rows


def _cell(value: object) -> object:
    if isinstance(value, tuple):
        return '[%s]' % ', '.join('%r' % v for v in value)
    if isinstance(value, float):
        return repr(value)
    return value


def write_csv(rows: Sequence[Dict[str, object]], path: Path) -> Path:
    """Write ``rows`` as CSV (a header of their keys, floats with every digit); return path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]) if rows else ['point'])
        writer.writeheader()
        for row in rows:
            writer.writerow({key: _cell(value) for key, value in row.items()})
    return path


def eligible(row: Dict[str, object], max_effort: Optional[float]) -> bool:
    """Tell whether a row may be the best: it ran, its objective is finite, its effort fits."""
    if row['failed'] or not math.isfinite(row['objective']):
        return False
    return max_effort is None or row['peak_effort_max'] <= max_effort


def best_row(rows: Sequence[Dict[str, object]], max_effort: Optional[float] = None
             ) -> Optional[Dict[str, object]]:
    """Return the eligible row with the smallest objective (the first of equals), or None."""
    candidates = [row for row in rows if eligible(row, max_effort)]
    return min(candidates, key=lambda row: row['objective']) if candidates else None


def pareto(rows: Sequence[Dict[str, object]]) -> List[int]:
    """
    Return the points no other point beats on both objective and peak effort.

    A point is beaten when another has an objective and a peak effort no larger, and one of
    them smaller; failed points and non-finite figures take no part.
    """
    ran = [row for row in rows if not row['failed'] and math.isfinite(row['objective'])
           and math.isfinite(row['peak_effort_max'])]
    front = []
    for row in ran:
        beaten = any(
            other['objective'] <= row['objective']
            and other['peak_effort_max'] <= row['peak_effort_max']
            and (other['objective'] < row['objective']
                 or other['peak_effort_max'] < row['peak_effort_max'])
            for other in ran)
        if not beaten:
            front.append(row['point'])
    return front


def _set(tree: dict, dotted: str, value: object) -> None:
    *groups, leaf = dotted.split('.')
    for group in groups:
        tree = tree.setdefault(group, {})
    tree[leaf] = value


def write_best(scenario: Scenario, point: Point, path: Path, note: str = '') -> Path:
    """
    Write ``scenario``'s file with the point's values in its controller section.

    The result is a scenario file (``--params-file``, ``scenario``, ``sweep``) and a parameters
    file ``ros2 param load /controller`` takes (its ``controller`` section); with
    ``rate_hz`` swept, the reference's and simulator's rates follow. ``note`` becomes the
    first comment lines.
    """
    tree = read_yaml(scenario.path)
    changed = controller_values(scenario, point)
    for name, value in changed.items():
        _set(tree['controller']['ros__parameters'], name, value)
    if 'rate_hz' in changed:
        for section in ('reference', scenario.simulator_name):
            tree.setdefault(section, {}).setdefault('ros__parameters', {})['rate_hz'] = \
                changed['rate_hz']
    text = ''.join('# %s\n' % line for line in note.splitlines())
    text += yaml.safe_dump(tree, sort_keys=False, default_flow_style=None, width=99)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def effects(rows: Sequence[Dict[str, object]], labels: Sequence[str]) -> List[str]:
    """
    Return the swept labels, the one with the largest effect on the objective first.

    The effect of a parameter is the spread (max - min) of the median log10 objective over
    its values (a grid) or over its quartiles (random points); whole vectors count by value.
    """
    ran = [row for row in rows if not row['failed'] and math.isfinite(row['objective'])
           and row['objective'] > 0.0]

    def spread(label: str) -> float:
        values = [row[label] for row in ran]
        keys = values
        distinct = sorted(set(values), key=repr)
        if len(distinct) > 8 and not isinstance(values[0], tuple):
            quartiles = sorted(values)
            edges = [quartiles[len(quartiles) * q // 4] for q in (1, 2, 3)]
            keys = [sum(value > edge for edge in edges) for value in values]
        groups: Dict[object, List[float]] = {}
        for key, row in zip(keys, ran):
            groups.setdefault(key, []).append(math.log10(row['objective']))
        medians = [sorted(v)[len(v) // 2] for v in groups.values()]
        return max(medians) - min(medians) if len(medians) > 1 else 0.0

    return sorted(labels, key=lambda label: -spread(label)) if ran else list(labels)
