"""
Build the core objects of a loop from validated parameter dicts.

The ROS nodes and the offline runner both call these functions on the same flat parameter
dicts (:mod:`adaptive_rbf_control.parameters`), so the controller object that runs offline, in
the tests and inside the ``controller`` node is the same, built the same way.
"""

from typing import Callable, Sequence, Tuple

from adaptive_rbf_control.baselines import linearise, LQRController, PIDController, PIDGains
from adaptive_rbf_control.laws import (Theorem1Controller, Theorem1Gains, Theorem2Controller,
                                       Theorem2Gains, Theorem3Controller, Theorem3Gains)
from adaptive_rbf_control.rbf import RBFNetwork
from adaptive_rbf_control.references import (ConstantReference, SineReference,
                                             SmoothStepReference)
import numpy as np
from plant_sims import make_plant, make_simulator
from plant_sims.base import PlantModel
from scipy import optimize

__all__ = ['controller_gains', 'controller_input', 'make_controller', 'make_plant',
           'make_reference', 'make_simulator', 'operating_point']


def _per(values: Sequence[float], count: int, name: str) -> np.ndarray:
    """Broadcast one value to ``count``, or check there are exactly ``count`` of them."""
    values = np.asarray(values, dtype=float)
    if values.size == 1:
        return np.full(count, float(values[0]))
    if values.size != count:
        raise ValueError('%s must have 1 or %d values (got %d)' % (name, count, values.size))
    return values


def _effort_limits(params: dict, plant: PlantModel) -> Tuple[np.ndarray, np.ndarray]:
    low = _per(params['effort_min'], plant.n_inputs, 'effort_min')
    high = _per(params['effort_max'], plant.n_inputs, 'effort_max')
    return low, high


def _is_mimo(plant: PlantModel) -> bool:
    return plant.n_outputs > 1


def _network_inputs(plant: PlantModel) -> int:
    """Return the number of controller coordinates the networks see (x, or z = (z1, z2))."""
    return plant.relative_degree * plant.n_outputs


def _network(params: dict, plant: PlantModel, of_g: bool = False) -> RBFNetwork:
    """Return the f network, or (``of_g``) the g network: seed + 1, own normalisation."""
    inputs = _network_inputs(plant)
    return RBFNetwork.random(
        params['rbf.neurons'], _per(params['rbf.centre_low'], inputs, 'rbf.centre_low'),
        _per(params['rbf.centre_high'], inputs, 'rbf.centre_high'),
        _per(params['rbf.width'], inputs, 'rbf.width'), seed=params['rbf.seed'] + int(of_g),
        normalised=params['rbf.normalised_g' if of_g else 'rbf.normalised'])


def controller_gains(params: dict, plant: PlantModel):
    """
    Return the gains object of ``params['law']`` built from ``params``.

    This is the one place a set of parameter values becomes gains: the node's on-set callback
    calls it on the candidate set, and a ValueError (with the reason) rejects the whole set.
    """
    law = params['law']
    low, high = _effort_limits(params, plant)
    if law in ('theorem1', 'theorem2', 'theorem3') and (law == 'theorem3') != _is_mimo(plant):
        raise ValueError('law %s does not fit plant %s (%d outputs): use %s' % (
            law, plant.name, plant.n_outputs,
            'theorem3, pid or lqr' if _is_mimo(plant) else 'theorem1, theorem2, pid or lqr'))
    lambdas = params['lambda']
    if law in ('theorem1', 'theorem2') and len(lambdas) != plant.relative_degree - 1:
        raise ValueError('lambda must have %d value%s (lambda_1..lambda_%d of (2): plant %s has '
                         'relative degree %d) (got %d)' % (
                             plant.relative_degree - 1, '' if plant.relative_degree == 2 else 's',
                             plant.relative_degree - 1, plant.name, plant.relative_degree,
                             len(lambdas)))
    common = {'kv': params['kv'], 'lambdas': tuple(params['lambda']), 'effort_min': low,
              'effort_max': high, 'robust_modification': params['robust_modification'],
              'sigma': params['sigma']}
    if law == 'theorem1':
        return Theorem1Gains(adaptation_gain=params['F'], **common)
    if law == 'theorem2':
        return Theorem2Gains(adaptation_gain_f=params['F'], adaptation_gain_g=params['G'],
                             g_lower=params['g_l'], sliding_switch=params['sliding_switch'],
                             boundary_layer=params['boundary_layer'],
                             projection=params['projection'], **common)
    if law == 'theorem3':
        return Theorem3Gains(adaptation_gain=params['F'], **common)
    if law == 'pid':
        n = plant.n_outputs
        return PIDGains(kp=_per(params['kp'], n, 'kp'), ki=_per(params['ki'], n, 'ki'),
                        kd=_per(params['kd'], n, 'kd'), effort_min=low, effort_max=high,
                        anti_windup=params['anti_windup'])
    if law == 'lqr':
        return None  # The LQR's gain is designed once, from read-only weights.
    raise ValueError('law must be one of theorem1, theorem2, theorem3, pid, lqr (got %r)' % law)


def controller_input(params: dict, plant: PlantModel) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return the map from the plant's physical state to what the law takes.

    The adaptive laws take the paper's controller coordinates (x of (1), z of (30)); the LQR,
    designed on the physical model's linearisation as in Example 2, and the PID take the
    physical state, whose first entries are the outputs and their rates for these plants.
    """
    if params['law'] in ('theorem1', 'theorem2', 'theorem3'):
        return plant.controller_state
    return np.asarray


def make_controller(params: dict, plant: PlantModel):
    """Return the controller object of ``params['law']`` for ``plant``."""
    law = params['law']
    gains = controller_gains(params, plant)
    if law == 'theorem1':
        network = _network(params, plant)
        weights = np.full(network.n_neurons, params['rbf.initial_weight'])
        return Theorem1Controller(gains, network, plant.input_gain, initial_weights=weights)
    if law == 'theorem2':
        if not params['g_hat_initial'] > params['g_l']:
            raise ValueError('g_hat_initial must be > g_l = %g (got %g): the projection (26) '
                             'needs g_hat(0) > g_l' % (params['g_l'], params['g_hat_initial']))
        network_f = _network(params, plant)
        weights_f = np.full(network_f.n_neurons, params['rbf.initial_weight'])
        return Theorem2Controller(gains, network_f, _network(params, plant, of_g=True),
                                  initial_weights_f=weights_f,
                                  initial_input_gain=params['g_hat_initial'])
    if law == 'theorem3':
        network = _network(params, plant)
        weights = np.full((network.n_neurons, plant.n_outputs), params['rbf.initial_weight'])
        return Theorem3Controller(gains, network, plant.input_gain, initial_weights=weights)
    if law == 'pid':
        return PIDController(gains)
    return _make_lqr(params, plant)


def operating_point(plant: PlantModel,
                    set_point: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the equilibrium (x_eq, u_eq) of ``plant`` whose outputs equal ``set_point``.

    Solves derivative(x_eq, u_eq) = 0 with the output states fixed, from the plant's default
    initial state; for the MEMS actuator at gap 0.5 this is Q = 10, V_in = 0.05.
    """
    fixed = list(plant.output_index)
    free = [i for i in range(plant.n_states) if i not in fixed]
    target = _per(set_point, plant.n_outputs, 'lqr_set_point')

    def assemble(unknowns):
        x = np.array(plant.default_initial_state, dtype=float)
        x[fixed] = target
        x[free] = unknowns[:len(free)]
        return x, unknowns[len(free):]

    def residual(unknowns):
        x, u = assemble(unknowns)
        return plant.derivative(0.0, x, u)

    guess = np.concatenate([np.asarray(plant.default_initial_state, dtype=float)[free],
                            np.zeros(plant.n_inputs)])
    solution, info, ok, message = optimize.fsolve(residual, guess, full_output=True)
    x_eq, u_eq = assemble(solution)
    if ok != 1 or not np.allclose(residual(solution), 0.0, atol=1e-9):
        raise ValueError('no equilibrium of %s with output %s: %s'
                         % (plant.name, target, message))
    return x_eq, np.asarray(u_eq)


def _make_lqr(params: dict, plant: PlantModel) -> LQRController:
    """Design the LQR on the plant's linearisation about its operating point (Example 2)."""
    x_eq, u_eq = operating_point(plant, params['lqr_set_point'])
    a, b = linearise(lambda x, u: plant.derivative(0.0, x, u), x_eq, u_eq)
    q = np.diag(_per(params['lqr_q'], plant.n_states, 'lqr_q'))
    r = np.diag(_per(params['lqr_r'], plant.n_inputs, 'lqr_r'))
    dt = 1.0 / params['rate_hz'] if params['lqr_discrete'] else None
    low, high = _effort_limits(params, plant)
    return LQRController.design(a, b, q, r, x_eq, u_eq, dt=dt, n_outputs=plant.n_outputs,
                                output_index=plant.output_index, effort_min=low,
                                effort_max=high)


def make_reference(params: dict, plant: PlantModel):
    """Return the reference generator for ``plant``'s outputs."""
    m = plant.n_outputs
    order = params['order']
    kind = params['kind']
    if kind == 'sine':
        return SineReference(_per(params['amplitude'], m, 'amplitude'),
                             _per(params['frequency_hz'], m, 'frequency_hz'),
                             phase=_per(params['phase'], m, 'phase'),
                             offset=_per(params['offset'], m, 'offset'), order=order)
    if kind == 'constant':
        return ConstantReference(_per(params['offset'], m, 'offset'), order=order)
    return SmoothStepReference(_per(params['initial'], m, 'initial'),
                               _per(params['final'], m, 'final'), params['start_s'],
                               params['duration_s'], order=order)
