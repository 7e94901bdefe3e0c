"""
Build a loop's controller and reference from validated parameter dicts: the registry of laws.

The controller node and the offline runner both call these functions on the same flat
parameter dicts (:mod:`adaptive_rbf_control.parameters`), so the controller that runs offline,
in the tests and inside the ``controller`` node is the same object, built the same way::

    controller = make_controller(values, plant)     # values['law'] picks the REGISTRY entry
    gains = controller_gains(values, plant)         # what set_gains takes (live retuning)

A law is added with :func:`register` (a `Law`: how its gains and its controller are built from
the parameters, what it takes as state); its parameters are those of the table whose
``laws`` name it (:func:`adaptive_rbf_control.parameters.law_table`). The plant and its
simulator are built by :mod:`plant_sims` (``make_plant``, ``make_simulator``).
"""

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

from adaptive_rbf_control import parameters
from adaptive_rbf_control.baselines import linearise, LQRController, PIDController, PIDGains
from adaptive_rbf_control.laws import (Controller, ModelFreeController, ModelFreeGains,
                                       RobotRegressor, Theorem1Controller, Theorem1Gains,
                                       Theorem2Controller, Theorem2Gains, Theorem3Controller,
                                       Theorem3Gains)
from adaptive_rbf_control.rbf import RBFNetwork
from adaptive_rbf_control.references import (ConstantReference, SineReference,
                                             SmoothStepReference)
import numpy as np
from plant_sims.base import PlantModel
from scipy import optimize

__all__ = ['controller_gains', 'controller_input', 'Law', 'law_of', 'make_controller',
           'make_reference', 'operating_point', 'register', 'REGISTRY', 'robot_joints',
           'robot_outputs']


@dataclass(frozen=True)
class Law:
    """
    One entry of the registry: how a law's gains and controller are built from parameters.

    Attributes
    ----------
    name : str
        The value of the ``law`` parameter.
    gains : callable
        ``gains(values, plant)``: the gains object `set_gains` takes, from validated values
        (raise ValueError with the reason).
    build : callable
        ``build(values, plant)``: the controller (a `Controller`).
    model_state : bool
        True: the law takes the paper's controller coordinates (``plant.controller_state``:
        x of (1), z of (30)); False: the physical state.
    outputs : str
        The plants it fits: ``siso``, ``mimo`` or ``any``.
    tunable : bool
        Whether its gains may change while it runs (False: designed once, at start).

    """

    name: str
    gains: Callable[[dict, PlantModel], Any]
    build: Callable[[dict, PlantModel], Controller]
    model_state: bool
    outputs: str = 'any'
    tunable: bool = True

    @property
    def parameters(self) -> Tuple[str, ...]:
        """Return the names of the law's own and the common controller parameters."""
        return tuple(spec.name for spec in parameters.law_table(self.name))

    def fits(self, plant: PlantModel) -> bool:
        """Tell whether the law can control ``plant`` (SISO or MIMO)."""
        return self.outputs == 'any' or (self.outputs == 'mimo') == (plant.n_outputs > 1)


_REGISTRY: Dict[str, Law] = {}
#: The laws by name, in the order of :data:`adaptive_rbf_control.choices.LAWS`.
REGISTRY: Mapping[str, Law] = MappingProxyType(_REGISTRY)


def register(law: Law) -> Law:
    """Add ``law`` to the registry (its name must be one of ``parameters.LAWS``)."""
    if law.name not in parameters.LAWS:
        raise ValueError('law %r is not in choices.LAWS (%s): add its name there and its '
                         'parameters to parameters.CONTROLLER' % (
                             law.name, ', '.join(parameters.LAWS)))
    _REGISTRY[law.name] = law
    return law


def law_of(params: dict, plant: Optional[PlantModel] = None) -> Law:
    """Return the registry entry of ``params['law']``, checked against ``plant``."""
    law = _REGISTRY.get(params['law'])
    if law is None:
        raise ValueError('law must be one of %s (got %r)' % (
            ', '.join(_REGISTRY), params['law']))
    if plant is not None and not law.fits(plant):
        fitting = [name for name, entry in _REGISTRY.items() if entry.fits(plant)]
        raise ValueError('law %s does not fit plant %s (%d outputs): use %s or %s' % (
            law.name, plant.name, plant.n_outputs, ', '.join(fitting[:-1]), fitting[-1]))
    return law


def controller_gains(params: dict, plant: PlantModel):
    """
    Return the gains object of ``params['law']`` built from ``params``.

    This is the one place a set of parameter values becomes gains: the node's on-set callback
    calls it on the candidate set, and a ValueError (with the reason) rejects the whole set.
    """
    return law_of(params, plant).gains(params, plant)


def controller_input(params: dict, plant: PlantModel) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return the map from the plant's physical state to what the law takes.

    The adaptive laws take the paper's controller coordinates (x of (1), z of (30)); the LQR,
    designed on the physical model's linearisation as in Example 2, and the PID take the
    physical state, whose first entries are the outputs and their rates for these plants.
    """
    return plant.controller_state if law_of(params).model_state else np.asarray


def make_controller(params: dict, plant: PlantModel) -> Controller:
    """Return the controller object of ``params['law']`` for ``plant``."""
    return law_of(params, plant).build(params, plant)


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


def _network_inputs(plant: PlantModel) -> int:
    """Return the number of controller coordinates the networks see (x, or z = (z1, z2))."""
    return plant.relative_degree * plant.n_outputs


def _network(params: dict, plant: PlantModel, of_g: bool = False,
             inputs: Optional[int] = None) -> RBFNetwork:
    """
    Return the f network, or (``of_g``) the g network: seed + 1, own normalisation.

    ``inputs``: a network on the first ``inputs`` coordinates of the box only (the model-free
    law's on q of z = (q, q')), seed + 1.
    """
    count = _network_inputs(plant)
    box = [_per(params[key], count, key)[:inputs]
           for key in ('rbf.centre_low', 'rbf.centre_high', 'rbf.width')]
    return RBFNetwork.random(
        params['rbf.neurons'], *box, seed=params['rbf.seed'] + int(of_g or inputs is not None),
        normalised=params['rbf.normalised_g' if of_g else 'rbf.normalised'])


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


def robot_joints(params: Mapping, plant: PlantModel) -> Tuple[str, ...]:
    """
    Return the robot's names of the plant's joints: the ``joints`` parameter, or the plant's.

    Raises
    ------
    ValueError
        If ``joints`` does not name each of the plant's joints once.

    """
    joints = tuple(params.get('joints') or plant.joint_names)
    if len(joints) != len(plant.joint_names) or len(set(joints)) != len(joints):
        raise ValueError('joints must name each of the %d joints of %s (%s), once, in that '
                         'order (got %s)' % (len(plant.joint_names), plant.name,
                                             ', '.join(plant.joint_names), list(joints)))
    return joints


def robot_outputs(joints: Sequence[str], plant: PlantModel) -> Tuple[str, ...]:
    """Return the robot's names of the plant's outputs (the joints that are outputs)."""
    return tuple(joints[plant.joint_names.index(name)] for name in plant.output_names)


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


def _filtered_error_gains(params: dict, plant: PlantModel) -> dict:
    """Return the gains fields every network law takes: kv, the lambdas, F, the limits."""
    low, high = _effort_limits(params, plant)
    return {'kv': params['kv'], 'lambdas': tuple(params['lambda']), 'effort_min': low,
            'effort_max': high}


def _adaptive_gains(params: dict, plant: PlantModel) -> dict:
    """Return the gains fields every paper's law takes: `_filtered_error_gains`, leakage."""
    return {**_filtered_error_gains(params, plant),
            'robust_modification': params['robust_modification'], 'sigma': params['sigma']}


def _siso_gains(params: dict, plant: PlantModel) -> dict:
    """`_adaptive_gains`, with lambda checked to have n - 1 values (n: relative degree)."""
    lambdas = params['lambda']
    if len(lambdas) != plant.relative_degree - 1:
        raise ValueError('lambda must have %d value%s (lambda_1..lambda_%d of (2): plant %s has '
                         'relative degree %d) (got %d)' % (
                             plant.relative_degree - 1, '' if plant.relative_degree == 2 else 's',
                             plant.relative_degree - 1, plant.name, plant.relative_degree,
                             len(lambdas)))
    return _adaptive_gains(params, plant)


def _initial_weights(params: dict, network, outputs: int = 1) -> np.ndarray:
    """Return W(0) of a network (or regressor): every weight ``rbf.initial_weight``."""
    shape = (network.n_neurons,) if outputs == 1 else (network.n_neurons, outputs)
    return np.full(shape, params['rbf.initial_weight'])


def _theorem1(params: dict, plant: PlantModel) -> Theorem1Controller:
    gains = controller_gains(params, plant)
    network = _network(params, plant)
    return Theorem1Controller(gains, network, plant.input_gain,
                              initial_weights=_initial_weights(params, network))


def _theorem2(params: dict, plant: PlantModel) -> Theorem2Controller:
    gains = controller_gains(params, plant)
    if not params['g_hat_initial'] > params['g_l']:
        raise ValueError('g_hat_initial must be > g_l = %g (got %g): the projection (26) '
                         'needs g_hat(0) > g_l' % (params['g_l'], params['g_hat_initial']))
    network_f = _network(params, plant)
    return Theorem2Controller(gains, network_f, _network(params, plant, of_g=True),
                              initial_weights_f=_initial_weights(params, network_f),
                              initial_input_gain=params['g_hat_initial'])


def _theorem3(params: dict, plant: PlantModel) -> Theorem3Controller:
    gains = controller_gains(params, plant)
    network = _network(params, plant)
    return Theorem3Controller(gains, network, plant.input_gain,
                              initial_weights=_initial_weights(params, network,
                                                               plant.n_outputs))


def _model_free(params: dict, plant: PlantModel) -> ModelFreeController:
    gains = controller_gains(params, plant)
    regressor = RobotRegressor(_network(params, plant, inputs=plant.n_outputs),
                               _network(params, plant))
    return ModelFreeController(gains, regressor, initial_weights=_initial_weights(
        params, regressor, plant.n_outputs))


def _pid_gains(params: dict, plant: PlantModel) -> PIDGains:
    n = plant.n_outputs
    low, high = _effort_limits(params, plant)
    return PIDGains(kp=_per(params['kp'], n, 'kp'), ki=_per(params['ki'], n, 'ki'),
                    kd=_per(params['kd'], n, 'kd'), effort_min=low, effort_max=high,
                    anti_windup=params['anti_windup'])


register(Law('theorem1', lambda params, plant: Theorem1Gains(
    adaptation_gain=params['F'], **_siso_gains(params, plant)), _theorem1, model_state=True,
    outputs='siso'))
register(Law('theorem2', lambda params, plant: Theorem2Gains(
    adaptation_gain_f=params['F'], adaptation_gain_g=params['G'], g_lower=params['g_l'],
    sliding_switch=params['sliding_switch'], boundary_layer=params['boundary_layer'],
    projection=params['projection'], **_siso_gains(params, plant)), _theorem2,
    model_state=True, outputs='siso'))
register(Law('theorem3', lambda params, plant: Theorem3Gains(
    adaptation_gain=params['F'], **_adaptive_gains(params, plant)), _theorem3,
    model_state=True, outputs='mimo'))
register(Law('model_free', lambda params, plant: ModelFreeGains(
    adaptation_gain=params['F'], kappa=params['kappa'], kz=params['kz'],
    weight_bound=params['weight_bound'], **_filtered_error_gains(params, plant)),
    _model_free, model_state=True, outputs='mimo'))
register(Law('pid', _pid_gains, lambda params, plant: PIDController(
    controller_gains(params, plant)), model_state=False))
# The LQR's gain is designed once, from read-only weights: its gains are the design's.
register(Law('lqr', lambda params, plant: _make_lqr(params, plant).gains, _make_lqr,
             model_state=False, tunable=False))
