"""
Build a plant's simulator from the ``simulator`` parameters of a scenario.

The simulator node and the offline runner both call :func:`make_simulator` on the validated
values (:data:`adaptive_rbf_control.parameters.SIMULATOR`), so both integrate the same plant
from the same initial state with the same disturbances::

    plant = make_plant(scenario.plant)
    simulator = make_simulator(scenario.simulator, plant)
"""

import math

from adaptive_rbf_control.timebase import period_ns
import numpy as np
from plant_sims.base import PlantModel
from plant_sims.disturbances import parse_disturbances
from plant_sims.integrator import Simulator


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
    # A model mismatch: the plant integrated is scaled, the controller's model is not.
    return Simulator(plant.scaled(params['plant_scale']), np.asarray(initial, dtype=float),
                     period_ns=period_ns(params['rate_hz']), substeps=params['substeps'],
                     disturbances=parse_disturbances(disturbance_specs(params)))
