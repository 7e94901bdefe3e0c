"""
The points of a sweep: ``--set NAME=VALUES`` axes, their grid or random draws, their scenarios.

::

    axes = [parse_axis('kv=5:50:10'), parse_axis('lambda=5,10,20')]
    points = grid(axes)                        # or draw(axes, 100, seed=1)
    scenario_of(load_scenario(path), points[0])  # the scenario with the point's values

A value is one of: ``start:stop:count`` (``count`` values evenly spaced from ``start`` to
``stop``, both included), a list
``a,b,c``, or whole vectors ``[a,b];[c,d]``. For a vector parameter a number sets every element
(``lambda=5:20:4``) and ``NAME[i]`` one element (``lambda[1]=5,10``). The names are the
controller's parameters (``kv``, ``lambda``, ``rbf.width``; ``width`` for ``rbf.width`` where it
is the only one); ``rate_hz`` sets the reference's and the simulator's rate too.
"""

import dataclasses
from dataclasses import dataclass
import itertools
import math
import re
from typing import Dict, List, Optional, Sequence, Tuple, Union

from adaptive_rbf_control import parameters
from adaptive_rbf_control.config import Scenario
import numpy as np

#: A point: ``{axis label: value}`` (a number, or a tuple for a whole vector).
Point = Dict[str, Union[float, int, Tuple[float, ...]]]
#: A range spanning at least this ratio (two decades) is drawn log-uniformly.
DECADES = 100.0
#: Parameters a sweep never changes: they are not gains nor the network's structure.
FIXED = frozenset(('law', 'plant', 'trigger', 'joints', 'effort_output', 'thread_priority',
                   'cpu_affinity', 'lock_memory'))

_AXIS = re.compile(r'^\s*([A-Za-z_][\w.]*)\s*(?:\[\s*(\d+)\s*\])?\s*=\s*(.+?)\s*$')
_RANGE = re.compile(r'^([^:]+):([^:]+):([^:]+)$')


@dataclass(frozen=True)
class Axis:
    """
    One swept parameter.

    Attributes
    ----------
    name : str
        The controller parameter (``rbf.width``).
    index : int or None
        The element of a vector parameter, or None for the whole parameter.
    values : tuple
        The values of a grid, in order (numbers, or tuples for whole vectors).
    low, high : float or None
        The range random draws come from (None for whole vectors: those are drawn from
        ``values``).
    integer : bool
        The parameter takes integers (``rbf.neurons``).

    """

    name: str
    index: Optional[int]
    values: tuple
    low: Optional[float]
    high: Optional[float]
    integer: bool

    @property
    def label(self) -> str:
        """Return the axis as written: ``kv``, ``lambda[1]``."""
        return self.name if self.index is None else '%s[%d]' % (self.name, self.index)

    @property
    def logarithmic(self) -> bool:
        """Tell whether the range spans decades (:data:`DECADES`): drawn log-uniformly."""
        return (self.low is not None and self.low > 0.0
                and self.high / self.low >= DECADES)


def sweepable(law: str) -> Dict[str, parameters.ParameterSpec]:
    """Return the controller parameters of ``law`` a sweep may set, by name."""
    return {spec.name: spec for spec in parameters.law_table(law)
            if spec.name not in FIXED and spec.kind in ('double', 'int', 'double_array',
                                                        'int_array')}


def resolve(name: str, law: str) -> parameters.ParameterSpec:
    """Return the spec of ``name`` (or the one ``rbf.`` group entry it abbreviates)."""
    specs = sweepable(law)
    if name in specs:
        return specs[name]
    matches = [spec for full, spec in specs.items() if full.rsplit('.', 1)[-1] == name]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise ValueError('%s is ambiguous for law %s: one of %s' % (
            name, law, ', '.join(spec.name for spec in matches)))
    raise ValueError('%s is not a parameter a sweep of law %s can set; it can set: %s' % (
        name, law, ', '.join(sorted(specs))))


def _number(text: str, integer: bool, label: str) -> Union[int, float]:
    try:
        value = float(text)
    except ValueError:
        raise ValueError('%s: %r is not a number' % (label, text)) from None
    if not math.isfinite(value):
        raise ValueError('%s: %r is not a finite number' % (label, text))
    if integer:
        if value != round(value):
            raise ValueError('%s takes integers (got %r)' % (label, text))
        return int(round(value))
    return value


def _spaced(low: float, high: float, count: int, integer: bool) -> list:
    values = [low] if count == 1 else list(np.linspace(low, high, count))
    if integer:
        return sorted({int(round(v)) for v in values})
    return [float(v) for v in values]


def parse_axis(text: str, law: str) -> Axis:
    """
    Return the axis of one ``--set NAME=VALUES`` for a controller of ``law``.

    Raises
    ------
    ValueError
        If the text is not ``NAME=VALUES``, the name is not a sweepable parameter of the law,
        an index is given for a scalar, or a value is not a number of the parameter's type.

    """
    match = _AXIS.match(text)
    if match is None:
        raise ValueError('--set %r: write NAME=VALUES (kv=5:50:10, lambda=5,10,20, '
                         'lambda[1]=5,10, width=[0.5,1];[1,2])' % text)
    short, index, body = match.group(1), match.group(2), match.group(3)
    spec = resolve(short, law)
    vector = spec.kind.endswith('_array')
    integer = spec.kind.startswith('int')
    label = spec.name if index is None else '%s[%s]' % (spec.name, index)
    if index is not None and not vector:
        raise ValueError('%s is a scalar: it takes no [index]' % spec.name)
    if body.startswith('['):
        if not vector or index is not None:
            raise ValueError('%s: [...] is a whole vector; %s takes numbers' % (label, label))
        values = []
        for item in body.split(';'):
            item = item.strip()
            if not (item.startswith('[') and item.endswith(']')):
                raise ValueError('%s: whole vectors are written [a,b];[c,d] (got %r)' % (
                    label, body))
            values.append(tuple(_number(v, integer, label)
                                for v in item[1:-1].split(',') if v.strip()))
        return Axis(spec.name, None, tuple(values), None, None, integer)
    ranged = _RANGE.match(body)
    if ranged is not None:
        low, high = (_number(ranged.group(i), integer, label) for i in (1, 2))
        count = _number(ranged.group(3), True, label + ' (count)')
        if count < 1:
            raise ValueError('%s: the count of start:stop:count must be >= 1' % label)
        values = _spaced(float(low), float(high), count, integer)
    else:
        values = [_number(v, integer, label) for v in body.split(',') if v.strip()]
        if not values:
            raise ValueError('%s: no values' % label)
    return Axis(spec.name, None if index is None else int(index), tuple(values),
                float(min(values)), float(max(values)), integer)


def grid(axes: Sequence[Axis]) -> List[Point]:
    """Return every combination of the axes' values, the last axis varying fastest."""
    labels = [axis.label for axis in axes]
    return [dict(zip(labels, values)) for values in itertools.product(
        *(axis.values for axis in axes))]


def draw(axes: Sequence[Axis], count: int, seed: int = 0) -> List[Point]:
    """
    Return ``count`` points drawn in the axes' ranges, reproducibly for a ``seed``.

    Each coordinate is uniform in [low, high], or log-uniform where the range spans decades
    (`Axis.logarithmic`); integers are rounded; whole vectors are drawn among the
    values given.
    """
    if count < 1:
        raise ValueError('--random must be >= 1 (got %d)' % count)
    generator = np.random.default_rng(seed)
    points: List[Point] = [{} for _ in range(count)]
    for axis in axes:
        if axis.low is None:
            picks = generator.integers(len(axis.values), size=count)
            drawn = [axis.values[i] for i in picks]
        elif axis.logarithmic:
            drawn = np.exp(generator.uniform(math.log(axis.low), math.log(axis.high), count))
        else:
            drawn = generator.uniform(axis.low, axis.high, count)
        for point, value in zip(points, drawn):
            if axis.integer and not isinstance(value, tuple):
                value = int(round(float(value)))
            elif not isinstance(value, tuple):
                value = float(value)
            point[axis.label] = value
    return points


def controller_values(scenario: Scenario, point: Point) -> Dict[str, object]:
    """Return the controller parameters ``point`` changes, as the scenario file would hold them."""
    law = scenario.controller['law']
    changed: Dict[str, object] = {}
    for label, value in point.items():
        match = _AXIS.match(label + '=0')
        spec = resolve(match.group(1), law)
        index = match.group(2)
        current = changed.get(spec.name, scenario.controller[spec.name])
        if isinstance(value, tuple):
            new = list(value)
        elif spec.kind.endswith('_array'):
            if index is None:
                new = [value] * len(current)
            else:
                index = int(index)
                if index >= len(current):
                    raise ValueError('%s has %d elements: %s is out of range' % (
                        spec.name, len(current), label))
                new = list(current)
                new[index] = value
        else:
            new = value
        if spec.kind.startswith('double'):
            new = [float(v) for v in new] if isinstance(new, list) else float(new)
        changed[spec.name] = new
    return changed


def scenario_of(scenario: Scenario, point: Point) -> Scenario:
    """
    Return ``scenario`` with the point's values in its controller section, validated.

    Raises
    ------
    ValueError
        If the values break the controller's rules (the reason names the parameter).

    """
    changed = controller_values(scenario, point)
    controller = parameters.validate(parameters.CONTROLLER, {**scenario.controller, **changed},
                                     '%s [controller]' % scenario.path)
    replaced = {'controller': controller}
    if 'rate_hz' in changed:
        rate = controller['rate_hz']
        replaced['reference'] = {**scenario.reference, 'rate_hz': rate}
        replaced['simulator'] = {**scenario.simulator, 'rate_hz': rate}
    return dataclasses.replace(scenario, **replaced)
