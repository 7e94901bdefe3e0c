"""
ROS-free models of the three plants of Kar and Behera (2009) and their simulator.

`make_plant(name, **params)` builds a plant by registry name: 'benchmark' (Example 1, (43)),
'mems' (Example 2, (44)-(48)) or 'two_link' (Example 3, (49)-(50)). `Simulator` integrates
one with RK4 under a zero-order-hold effort; `parse_disturbances` builds the output
disturbances of Section 4.2 from configuration; `make_simulator(values, plant)` builds the
simulator from the ``simulator`` parameters (`plant_sims.build`). Nothing here imports rclpy
(the ROS node is plant_sims.sim_node) nor anything of the controller side.
"""

import inspect
from types import MappingProxyType
from typing import Mapping

from plant_sims.base import PlantModel, PlantOutOfRange
from plant_sims.batch import BatchSimulator
from plant_sims.benchmark import BenchmarkPlant
from plant_sims.build import disturbance_specs, make_simulator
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


__all__ = [
    'BatchSimulator', 'BenchmarkPlant', 'disturbance_specs', 'make_plant', 'make_simulator',
    'MemsActuator', 'parse_disturbances', 'PLANTS', 'PlantModel', 'PlantOutOfRange',
    'SineDisturbance', 'Simulator', 'StepDisturbance', 'TwoLinkArm',
]
