"""Tests of the plant models: (43), (44)-(48) and (49)-(50), and the plant registry."""

import math

import numpy as np
from plant_sims import make_plant, PlantOutOfRange, PLANTS, Simulator
from plant_sims.benchmark import _sinc
from plant_sims.mems import MemsActuator
import pytest

PLANT_NAMES = sorted(PLANTS)
RNG_SEED = 20090301


def _effort(plant):
    """Return an effort typical of the plant's operation."""
    if plant.name == 'mems':
        return np.array([plant.equilibrium(0.5).voltage])
    return np.linspace(0.5, 1.5, plant.n_inputs)


# Registry and the common interface.

@pytest.mark.parametrize('name', PLANT_NAMES)
def test_metadata_is_consistent(name):
    plant = make_plant(name)
    assert plant.name == name
    assert len(plant.state_units) == plant.n_states
    assert len(plant.input_units) == plant.n_inputs
    assert len(plant.output_index) == plant.n_outputs
    assert plant.n_states == plant.relative_degree * plant.n_outputs
    state = plant.default_initial_state
    assert state.shape == (plant.n_states,)
    plant.check_valid(state)
    np.testing.assert_array_equal(plant.output(state), state[list(plant.output_index)])
    assert plant.derivative(0.0, state, _effort(plant)).shape == (plant.n_states,)


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_joint_state_round_trip(name):
    plant = make_plant(name)
    state = plant.default_initial_state + 0.01
    position, velocity = plant.to_joint_state(state, _effort(plant))
    assert len(position) == len(velocity) == len(plant.joint_names)
    np.testing.assert_array_equal(plant.from_joint_state(position, velocity), state)


def test_unknown_plant_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"unknown plant 'pendulum'.*'benchmark'.*'mems'"):
        make_plant('pendulum')


def test_unknown_parameter_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"no parameter 'mass_kg'; allowed: 'area'.*'resistance'"):
        make_plant('mems', mass_kg=1.0)
    with pytest.raises(ValueError, match=r"'benchmark' has no parameter 'a1'; allowed: 'g_scale'"):
        make_plant('benchmark', a1=1.0)


@pytest.mark.parametrize('name, scaled', [
    ('two_link', lambda plant: [plant.a1, plant.a2, plant.a3, plant.a4, plant.a5]),
    ('benchmark', lambda plant: [plant.input_gain([0.3, 0.0])])])
def test_a_scaled_plant_has_its_parameters_times_the_scale(name, scaled):
    """plant_scale: the arm's a1..a5 (a payload), the benchmark's g; f untouched."""
    plant = make_plant(name)
    heavier = plant.scaled(1.3)
    assert scaled(heavier) == pytest.approx([1.3 * v for v in scaled(plant)])
    assert plant.scaled(1.0) is plant


def test_a_plant_without_parameters_to_scale_refuses_a_scale():
    with pytest.raises(ValueError, match='plant_scale must be 1.0 for it'):
        make_plant('mems').scaled(1.3)


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_non_finite_state_is_out_of_range(name):
    plant = make_plant(name)
    state = plant.default_initial_state
    state[-1] = math.nan
    with pytest.raises(PlantOutOfRange, match=f'{plant.state_names[-1]} = nan is not finite'):
        plant.check_valid(state)


def test_wrong_state_length_is_rejected():
    with pytest.raises(ValueError, match='state must be a sequence of 4 numbers'):
        make_plant('two_link').derivative(0.0, [0.0, 0.0], [0.0, 0.0])


# Example 1, (43).

@pytest.mark.parametrize('y', [0.0, 1e-300, -1e-12, 1e-8, 0.25, -0.5, 1.0, 2.0, 3.7])
def test_sinc_matches_numpy(y):
    assert _sinc(y) == pytest.approx(float(np.sinc(y)), rel=1e-15, abs=1e-16)


@pytest.mark.parametrize('x1, x2', [(0.125, 0.5), (0.3, -0.7), (-0.45, 0.2), (0.9, 1.3)])
def test_benchmark_f_g_match_43(x1, x2):
    plant = make_plant('benchmark')
    f = 4.0 * (math.sin(4 * math.pi * x1) / (math.pi * x1)) * (
        math.sin(math.pi * x2) / (math.pi * x2)) ** 2
    g = 2.0 + math.sin(3 * math.pi * (x1 - 0.5))
    assert plant.drift([x1, x2]) == pytest.approx(f, rel=1e-13)
    assert plant.input_gain([x1, x2]) == pytest.approx(g, rel=1e-15)
    np.testing.assert_allclose(plant.derivative(0.0, [x1, x2], [0.7]), [x2, f + 0.7 * g],
                               rtol=1e-13)


@pytest.mark.parametrize('x1, x2', [(0.0, 0.0), (0.0, 0.4), (0.3, 0.0), (0.3, -0.7),
                                    (-1.2, 2.5), (1e-300, 1e-300)])
def test_benchmark_rates_are_f_and_g_bit_for_bit(x1, x2):
    # rates() writes f and g out for speed; it must give the same doubles as drift, input_gain.
    plant = make_plant('benchmark')
    u = 0.7
    assert plant.rates([x1, x2], [u]) == (x2, plant.drift([x1, x2])
                                          + plant.input_gain([x1, x2]) * u)


def test_benchmark_known_values():
    plant = make_plant('benchmark')
    assert plant.drift([0.125, 0.5]) == pytest.approx(128.0 / math.pi ** 3, rel=1e-14)
    assert plant.input_gain([0.125, 0.5]) == pytest.approx(2.0 + math.sin(math.pi / 8))
    assert plant.input_gain([0.0, 0.0]) == pytest.approx(3.0)
    assert plant.drift([0.5, 0.3]) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize('x1, x2, limit', [
    (0.0, 0.0, 16.0),
    (0.0, 0.5, 16.0 * (2.0 / math.pi) ** 2),
    (0.1, 0.0, 4.0 * math.sin(0.4 * math.pi) / (0.1 * math.pi)),
])
def test_benchmark_removable_singularity(x1, x2, limit):
    plant = make_plant('benchmark')
    assert plant.drift([x1, x2]) == pytest.approx(limit, rel=1e-15)
    # Continuity: approaching the axes gives the same value.
    for eps in (1e-5, 1e-9):
        near = [x1 + eps if x1 == 0.0 else x1, x2 - eps if x2 == 0.0 else x2]
        assert plant.drift(near) == pytest.approx(limit, rel=10 * eps)


# Example 2, (44)-(48).

def test_mems_equilibrium_at_half_gap():
    plant = make_plant('mems')
    eq = plant.equilibrium(0.5)
    assert eq.charge == pytest.approx(10.0, rel=1e-15)
    assert eq.voltage == pytest.approx(0.05, rel=1e-15)
    np.testing.assert_allclose(eq.state, [10.0, 0.5, 0.0])
    np.testing.assert_allclose(plant.derivative(0.0, eq.state, [eq.voltage]), 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.controller_state(eq.state), eq.controller_state,
                               atol=1e-15)
    x = eq.controller_state
    assert plant.input_gain(x) == pytest.approx(-100.0, rel=1e-14)
    assert plant.drift(x) + plant.input_gain(x) * eq.voltage == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('gap', [0.1, 0.5, 0.8, 1.0])
@pytest.mark.parametrize('params', [{}, {'mass': 2.0, 'resistance': 0.01, 'area': 50.0}])
def test_mems_equilibria_are_stationary(gap, params):
    plant = make_plant('mems', **params)
    eq = plant.equilibrium(gap)
    np.testing.assert_allclose(plant.derivative(0.0, eq.state, [eq.voltage]), 0.0, atol=1e-12)


def _mems_samples(plant, count):
    """Return random valid physical states and efforts."""
    rng = np.random.default_rng(RNG_SEED)
    states = np.column_stack([rng.uniform(0.5, 14.0, count), rng.uniform(0.05, 1.0, count),
                              rng.uniform(-2.0, 2.0, count)])
    return states, rng.uniform(-0.2, 0.3, count)


def test_mems_controller_form_matches_physical_model():
    """d/dt of (gap, gap', gap'') along (44)-(45) equals (x2, x3, f(x) + g(x) V_in) of (48)."""
    plant = make_plant('mems')
    states, voltages = _mems_samples(plant, 25)
    delta = 1e-5
    for state, voltage in zip(states, voltages):
        rate = plant.derivative(0.0, state, [voltage])
        # The map is quadratic in the state, so the central difference is exact up to rounding.
        fd = (plant.controller_state(state + delta * rate)
              - plant.controller_state(state - delta * rate)) / (2 * delta)
        x = plant.controller_state(state)
        expected = [x[1], x[2], plant.drift(x) + plant.input_gain(x) * voltage]
        np.testing.assert_allclose(fd, expected, rtol=1e-7, atol=1e-7)


def test_mems_physical_state_inverts_controller_state():
    plant = make_plant('mems')
    states, _ = _mems_samples(plant, 10)
    for state in states:
        np.testing.assert_allclose(plant.physical_state(plant.controller_state(state)), state,
                                   rtol=1e-12)


def _jacobian(function, point, delta=1e-6):
    """Return the central-difference Jacobian of `function` at `point`."""
    point = np.asarray(point, dtype=float)
    columns = []
    for i in range(point.size):
        step = np.zeros_like(point)
        step[i] = delta
        columns.append((np.asarray(function(point + step)) - np.asarray(function(point - step)))
                       / (2 * delta))
    return np.column_stack(columns)


@pytest.mark.parametrize('state, voltage', [([10.0, 0.5, 0.0], 0.05), ([4.0, 0.8, -0.3], 0.2)])
def test_mems_linearisations_match_finite_differences(state, voltage):
    plant = make_plant('mems')
    a, b = plant.linearisation(state, [voltage])
    np.testing.assert_allclose(a, _jacobian(lambda s: plant.derivative(0, s, [voltage]), state),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, _jacobian(lambda u: plant.derivative(0, state, u), [voltage]),
                               rtol=1e-6)

    def controller_rhs(x, u):
        return [x[1], x[2], plant.drift(x) + plant.input_gain(x) * u[0]]

    x = plant.controller_state(state)
    a, b = plant.controller_linearisation(x, [voltage])
    np.testing.assert_allclose(a, _jacobian(lambda z: controller_rhs(z, [voltage]), x),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, _jacobian(lambda u: controller_rhs(x, u), [voltage]),
                               rtol=1e-6)


def test_mems_joint_state_needs_effort_and_reports_charge_rate():
    plant = make_plant('mems')
    state = np.array([8.0, 0.6, 0.1])
    with pytest.raises(ValueError, match='needs the applied effort'):
        plant.to_joint_state(state)
    position, velocity = plant.to_joint_state(state, [0.07])
    assert position == [0.6, 8.0]
    assert velocity[0] == 0.1
    assert velocity[1] == pytest.approx((0.07 - 8.0 * 0.6 / 100.0) / 0.001)


@pytest.mark.parametrize('state, reason', [
    ([-1e-9, 0.5, 0.0], 'charge Q = -1e-09 < 0'),
    ([1.0, 0.0, 0.0], r'gap = 0.0 must be > 0'),
    ([1.0, -0.01, 0.0], r'gap = -0.01 must be > 0'),
])
def test_mems_valid_region(state, reason):
    with pytest.raises(PlantOutOfRange, match=reason):
        make_plant('mems').check_valid(state)


def test_mems_input_gain_rejects_negative_spring_term():
    plant = make_plant('mems')
    with pytest.raises(PlantOutOfRange, match=r'S = .* must be >= 0'):
        plant.input_gain([0.5, 0.0, 1.0])
    assert plant.input_gain(plant.controller_state([0.0, 1.0, 0.0])) == 0.0


@pytest.mark.parametrize('key', ['area', 'permittivity', 'initial_gap', 'mass', 'damping',
                                 'stiffness', 'resistance'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.inf, 'x'])
def test_mems_parameters_are_validated(key, value):
    with pytest.raises(ValueError, match=f'mems: {key} must be a finite number > 0'):
        MemsActuator(**{key: value})


def test_mems_equilibrium_rejects_gaps_outside_range():
    with pytest.raises(ValueError, match=r'in \(0, g0\] = \(0, 1.0\] \(got 1.5\)'):
        make_plant('mems').equilibrium(1.5)


# Example 3, (49)-(50).

def test_mass_matrix_positive_definite_over_theta2():
    plant = make_plant('two_link')
    for theta2 in np.linspace(-2 * math.pi, 2 * math.pi, 181):
        mass = plant.mass_matrix([0.3, theta2])
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass).min() > 0.1


def _arm_samples(count):
    rng = np.random.default_rng(RNG_SEED)
    return (rng.uniform(-math.pi, math.pi, (count, 4)) * [1, 1, 2, 2],
            rng.uniform(-100.0, 100.0, (count, 2)))


def test_forward_dynamics_reproduces_torque_via_49():
    """Feed theta'' = M^-1 (tau - v) to (49) written term by term: tau comes back."""
    plant = make_plant('two_link')
    for state, tau in zip(*_arm_samples(30)):
        accel = plant.derivative(0.0, state, tau)[2:]
        np.testing.assert_allclose(plant.inverse_dynamics(state[:2], state[2:], accel), tau,
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(
            plant.mass_matrix(state[:2]) @ accel + plant.bias(state[:2], state[2:]), tau,
            rtol=1e-10, atol=1e-10)


def test_arm_f_g_consistent_with_derivative():
    plant = make_plant('two_link')
    for z, tau in zip(*_arm_samples(30)):
        derivative = plant.derivative(0.0, z, tau)
        np.testing.assert_array_equal(derivative[:2], z[2:])
        np.testing.assert_allclose(derivative[2:], plant.drift(z) + plant.input_gain(z) @ tau,
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(plant.input_gain(z) @ plant.mass_matrix(z[:2]), np.eye(2),
                                   atol=1e-12)


def test_unforced_arm_conserves_energy():
    """(49) is a Lagrangian model: with tau = 0, kinetic plus gravity energy is constant."""
    plant = make_plant('two_link')

    def energy(state):
        rate = state[2:]
        return (0.5 * rate @ plant.mass_matrix(state[:2]) @ rate
                + plant.a4 * math.sin(state[0]) + plant.a5 * math.sin(state[0] + state[1]))

    sim = Simulator(plant, [0.4, -0.3, 1.0, -2.0], dt=0.001, substeps=4)
    start = energy(sim.state)
    for _ in range(500):
        sim.advance([0.0, 0.0])
    assert abs(energy(sim.state) - start) < 1e-7 * abs(start)


def test_arm_parameters_must_give_positive_definite_mass():
    with pytest.raises(ValueError, match=r'positive definite.*a3 \(a1 - a3\) > a2\^2 / 4'):
        make_plant('two_link', a1=1.0)
    with pytest.raises(ValueError, match='a3 must be a finite number > 0'):
        make_plant('two_link', a3=0.0)
