"""Tests of the RK4 simulator: order, zero-order hold, integer-nanosecond time, validity."""

import copy
import math

from adaptive_rbf_control.config import load_scenario, scenario_files
from adaptive_rbf_control.offline import run_offline
import numpy as np
from plant_sims import make_plant, PlantOutOfRange, PLANTS, Simulator
from plant_sims.base import PlantModel
import pytest


class LinearPlant(PlantModel):
    """x' = A x + B u with y = x1: closed-form solutions for checking the integrator."""

    name = 'linear'
    input_names = ('u',)
    input_units = ('1',)
    output_names = ('x1',)
    joint_names = ('x1',)
    output_index = (0,)

    def __init__(self, a, b):
        self.a = [list(map(float, row)) for row in a]
        self.b = [float(v) for v in b]
        self.state_names = tuple(f'x{i + 1}' for i in range(len(self.b)))
        self.state_units = ('1',) * len(self.b)
        self.relative_degree = len(self.b)
        self.efforts_seen = None

    @property
    def default_initial_state(self):
        return np.zeros(len(self.b))

    def rates(self, state, effort):
        if self.efforts_seen is not None:
            self.efforts_seen.append(tuple(effort))
        return tuple(sum(a * s for a, s in zip(row, state)) + b * effort[0]
                     for row, b in zip(self.a, self.b))

    def drift(self, x):
        return sum(a * s for a, s in zip(self.a[-1], x))

    def input_gain(self, x):
        return self.b[-1]


def oscillator(omega=2.0):
    """Return the plant x'' = -omega^2 x + u."""
    return LinearPlant([[0.0, 1.0], [-omega * omega, 0.0]], [0.0, 1.0])


def double_integrator():
    """Return the plant x'' = u."""
    return LinearPlant([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0])


def _oscillator_error(substeps, periods=10, period_ns=100_000_000, omega=2.0):
    """|x(T) - cos(omega T)| from x(0) = (1, 0), u = 0."""
    sim = Simulator(oscillator(omega), [1.0, 0.0], period_ns, substeps)
    for _ in range(periods):
        sim.advance([0.0])
    t = sim.t
    exact = np.array([math.cos(omega * t), -omega * math.sin(omega * t)])
    return np.abs(sim.state - exact).max()


@pytest.mark.parametrize('substeps', [1, 2, 4])
def test_rk4_fourth_order_on_linear_system(substeps):
    ratio = _oscillator_error(substeps) / _oscillator_error(2 * substeps)
    assert 14.0 < ratio < 18.0


@pytest.mark.parametrize('name', sorted(PLANTS))
def test_rk4_fourth_order_on_paper_plants(name):
    plant = make_plant(name)
    effort = ([plant.equilibrium(0.5).voltage * 1.5] if name == 'mems'
              else [0.5] * plant.n_inputs)
    initial = plant.default_initial_state + [0.0, 0.05, 0.3, 0.1][:plant.n_states]

    def end_state(substeps):
        sim = Simulator(plant, initial, dt=0.05, substeps=substeps)
        for _ in range(4):
            sim.advance(effort)
        return sim.state

    reference = end_state(256)
    ratio = (np.abs(end_state(4) - reference).max()
             / np.abs(end_state(8) - reference).max())
    assert 12.0 < ratio < 20.0


def test_effort_is_held_over_the_period():
    plant = oscillator()
    sim = Simulator(plant, [1.0, 0.0], period_ns=1_000_000, substeps=5)
    for effort in (0.5, -2.0, 3.25):
        plant.efforts_seen = []
        sim.advance(np.array([effort]))
        assert plant.efforts_seen == [(effort,)] * 4 * 5
        np.testing.assert_array_equal(sim.effort, [effort])


def test_zero_order_hold_is_exact_for_double_integrator():
    """Piecewise-constant efforts give the piecewise-quadratic solution (RK4 is exact)."""
    period = 0.01
    sim = Simulator(double_integrator(), [0.2, -1.0], dt=period, substeps=1)
    position, velocity = 0.2, -1.0
    for effort in (1.0, -3.0, 0.0, 2.5, 7.0):
        sim.advance([effort])
        position += velocity * period + 0.5 * effort * period ** 2
        velocity += effort * period
        np.testing.assert_allclose(sim.state, [position, velocity], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize('dt, steps', [(0.001, 20_000), (0.1, 10_000)])
def test_time_is_exact_integer_nanoseconds(dt, steps):
    """t_k = k * period exactly at every tick, where summing a float period drifts."""
    sim = Simulator(LinearPlant([[0.0]], [0.0]), [0.0], dt=dt, check_valid=False)
    period_ns = sim.period_ns
    float_time = 0.0
    exact = True
    for k in range(1, steps + 1):
        sim.advance((0.0,))
        float_time += dt
        exact = exact and sim.t_ns == k * period_ns and sim.t == k * period_ns / 1e9
    assert exact
    assert sim.step_index == steps
    assert sim.t == steps * dt
    # What accumulating the float period would have given instead.
    assert float_time != steps * dt


@pytest.mark.parametrize('dt, period_ns', [(0.001, 1_000_000), (0.0025, 2_500_000),
                                           (1 / 3, 333_333_333), (2, 2_000_000_000)])
def test_dt_is_rounded_to_nanoseconds(dt, period_ns):
    assert Simulator(oscillator(), None, np.int64(period_ns)).period_ns == period_ns
    sim = Simulator(oscillator(), None, dt=dt)
    assert sim.period_ns == period_ns
    assert sim.dt == period_ns / 1e9
    sim.advance([0.0])
    sim.advance([0.0])
    assert sim.t_ns == 2 * period_ns


@pytest.mark.parametrize('kwargs, message', [
    ({}, 'exactly one of period_ns'),
    ({'period_ns': 1000, 'dt': 1e-6}, 'exactly one of period_ns'),
    ({'period_ns': 0}, 'period_ns must be an integer >= 1'),
    ({'period_ns': 1e6}, 'period_ns must be an integer >= 1'),
    ({'dt': -0.001}, 'dt must be a finite number'),
    ({'dt': math.nan}, 'dt must be a finite number'),
    ({'dt': 0.001, 'substeps': 0}, 'substeps must be an integer >= 1'),
    ({'dt': 0.001, 'initial_state': [1.0]}, r"initial_state must be 2 numbers \('x1', 'x2'\)"),
    ({'dt': 0.001, 'initial_state': 'ab'}, r'initial_state must be 2 numbers'),
])
def test_bad_configuration_is_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Simulator(oscillator(), **kwargs)


@pytest.mark.parametrize('effort', [[math.nan], [math.inf], [1.0, 2.0], [], 'u', 3.0])
def test_bad_effort_is_rejected_and_state_unchanged(effort):
    sim = Simulator(oscillator(), [1.0, 0.0], dt=0.01)
    sim.advance([0.0])
    before = sim.state
    with pytest.raises(ValueError, match=r"effort must be 1 finite numbers \('u',\)"):
        sim.advance(effort)
    np.testing.assert_array_equal(sim.state, before)
    assert sim.step_index == 1


def test_leaving_the_valid_region_raises_and_keeps_the_last_state():
    plant = make_plant('mems')
    sim = Simulator(plant, plant.equilibrium(0.5).state, dt=0.001, substeps=2)
    before = sim.state
    # A large negative voltage drains the charge below zero within one period, by (44).
    with pytest.raises(PlantOutOfRange, match=r'at t = 0.001 s \(step 1\): mems: charge Q'):
        sim.advance([-100.0])
    np.testing.assert_array_equal(sim.state, before)
    assert sim.t_ns == 0


def test_invalid_initial_state_is_rejected():
    with pytest.raises(PlantOutOfRange, match='gap = -0.5 must be > 0'):
        Simulator(make_plant('mems'), [1.0, -0.5, 0.0], dt=0.001)


def test_joint_state_uses_the_held_effort():
    plant = make_plant('mems')
    eq = plant.equilibrium(0.5)
    sim = Simulator(plant, eq.state, dt=0.001)
    assert sim.joint_state()[1][1] == pytest.approx(-eq.voltage / 0.001)
    sim.advance([eq.voltage])
    position, velocity = sim.joint_state()
    np.testing.assert_allclose(position, [0.5, 10.0], atol=1e-12)
    np.testing.assert_allclose(velocity, [0.0, 0.0], atol=1e-9)


def test_equilibrium_is_kept_by_the_simulator():
    plant = make_plant('mems')
    eq = plant.equilibrium(0.5)
    sim = Simulator(plant, eq.state, dt=0.001, substeps=4)
    for _ in range(100):
        sim.advance([eq.voltage])
    np.testing.assert_allclose(sim.state, eq.state, atol=1e-12)


@pytest.mark.parametrize('path', scenario_files(), ids=lambda path: path.name)
def test_scenario_substeps_are_converged(path):
    # Each scenario's RK4 substeps per period must give the plant's response to its loop as
    # well as many more would: far below the tracking errors the runs report (>= 1e-4).
    scenario = load_scenario(path)
    finer = copy.deepcopy(scenario)
    finer.simulator['substeps'] = 16 * scenario.simulator['substeps']
    coarse_run, fine_run = (run_offline(s, duration_s=2.0) for s in (scenario, finer))
    assert np.abs(coarse_run.output - fine_run.output).max() < 1e-8
