"""
The adaptive control laws of Kar and Behera (2009), Theorems 1, 2 and 3, and their protocol.

Beyond the paper: `ModelFreeController`, a MIMO law for robots that needs no model.
"""

from adaptive_rbf_control.laws.common import NonFiniteInput, StepResult
from adaptive_rbf_control.laws.model_free import (ModelFreeController, ModelFreeGains,
                                                  RobotRegressor)
from adaptive_rbf_control.laws.protocol import Controller, GainedController, Gains
from adaptive_rbf_control.laws.theorem1 import Theorem1Controller, Theorem1Gains
from adaptive_rbf_control.laws.theorem2 import Theorem2Controller, Theorem2Gains
from adaptive_rbf_control.laws.theorem3 import Theorem3Controller, Theorem3Gains

__all__ = [
    'Controller',
    'GainedController',
    'Gains',
    'ModelFreeController',
    'ModelFreeGains',
    'RobotRegressor',
    'NonFiniteInput',
    'StepResult',
    'Theorem1Controller',
    'Theorem1Gains',
    'Theorem2Controller',
    'Theorem2Gains',
    'Theorem3Controller',
    'Theorem3Gains',
]
