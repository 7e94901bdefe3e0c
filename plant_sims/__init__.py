"""
ROS-free models of the three plants of Kar and Behera (2009) and their simulator.

`make_plant(name, **params)` builds a plant by registry name: 'benchmark' (Example 1, (43)),
'mems' (Example 2, (44)-(48)) or 'two_link' (Example 3, (49)-(50)). `Simulator` integrates
one with RK4 under a zero-order-hold effort; `parse_disturbances` builds the output
disturbances of Section 4.2 from configuration, `make_simulator(params, plant)` the simulator of
a node's parameters. Nothing here imports rclpy (the ROS node is
plant_sims.sim_node).
"""

import inspect
import math
from types import MappingProxyType
from typing import Mapping

from adaptive_rbf_control.timebase import period_ns
import numpy as np
from plant_sims.base import PlantModel, PlantOutOfRange
from plant_sims.benchmark import BenchmarkPlant
from plant_sims.disturbances import parse_disturbances, SineDisturbance, StepDisturbance
from plant_sims.integrator import Simulator
from plant_sims.mems import MemsActuator
from plant_sims.two_link import TwoLinkArm

#: Plant classes by registry name.
PLANTS: Mapping[str, type] = MappingProxyType({
    BenchmarkPlant.name: BenchmarkPlant,
    MemsActuator.name: MemsActuator,
    TwoLinkArm.name: TwoLinkArm,
})


def make_plant(name: str, **params: float) -> PlantModel:
    """
    Build the plant registered as `name` with constructor parameters `params`.

    Parameters
    ----------
    name : str
        'benchmark', 'mems' or 'two_link'.
    **params : float
        The plant's constructor parameters (Table 1's for 'mems', a1..a5 for 'two_link';
        'benchmark' has none). Omitted ones take the paper's values.

    Raises
    ------
    ValueError
        For an unknown name or parameter (naming the allowed ones) or a bad value.

    """
    if name not in PLANTS:
        allowed = ', '.join(repr(n) for n in PLANTS)
        raise ValueError(f'unknown plant {name!r}; allowed: {allowed}')
    cls = PLANTS[name]
    allowed_params = list(inspect.signature(cls).parameters)
    for key in params:
        if key not in allowed_params:
            listed = ', '.join(repr(p) for p in allowed_params) or 'none'
            raise ValueError(f'plant {name!r} has no parameter {key!r}; allowed: {listed}')
    return cls(**params)


def disturbance_specs(params: dict) -> list:
    """Return the simulator's disturbances as the dicts plant_sims.disturbances parses."""
    kinds = params['disturbance_kinds']
    if list(kinds) == ['none']:
        return []
    columns = {name: params[key] for name, key in (
        ('time_s', 'disturbance_times_s'), ('magnitude', 'disturbance_magnitudes'),
        ('duration_s', 'disturbance_durations_s'),
        ('frequency_hz', 'disturbance_frequencies_hz'))}
    for name, values in columns.items():
        if len(values) != len(kinds):
            raise ValueError('disturbance_%s must have one value per disturbance kind (%d), '
                             'got %d' % (name, len(kinds), len(values)))
    specs = []
    for i, kind in enumerate(kinds):
        if kind == 'step':
            specs.append({'kind': 'step', 'time_s': columns['time_s'][i],
                          'magnitude': columns['magnitude'][i]})
        else:
            specs.append({'kind': 'sine', 'start_s': columns['time_s'][i],
                          'duration_s': columns['duration_s'][i],
                          'magnitude': columns['magnitude'][i],
                          'frequency_hz': columns['frequency_hz'][i]})
    return specs


def make_simulator(params: dict, plant: PlantModel) -> Simulator:
    """Return the fixed-step simulator of ``plant`` with its initial state and disturbances."""
    initial = params['initial_state']
    if list(initial) == [0.0]:
        initial = plant.default_initial_state
    elif len(initial) != plant.n_states:
        raise ValueError('initial_state must have %d values (%s) or be [0.0] for the '
                         'default (got %d)' % (plant.n_states, ', '.join(plant.state_names),
                                               len(initial)))
    if not all(math.isfinite(v) for v in initial):
        raise ValueError('initial_state must be finite (got %r)' % (list(initial),))
    return Simulator(plant, np.asarray(initial, dtype=float),
                     period_ns=period_ns(params['rate_hz']), substeps=params['substeps'],
                     disturbances=parse_disturbances(disturbance_specs(params)))


__all__ = [
    'BenchmarkPlant', 'disturbance_specs', 'make_plant', 'make_simulator', 'MemsActuator',
    'parse_disturbances', 'PLANTS',
    'PlantModel', 'PlantOutOfRange', 'SineDisturbance', 'Simulator', 'StepDisturbance',
    'TwoLinkArm',
]
