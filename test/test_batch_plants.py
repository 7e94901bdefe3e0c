"""Tests of the batch simulator and the plants' vectorised methods, against B Simulators."""

import functools
import math
import re
import warnings

from adaptive_rbf_control.config import load_scenario, scenario_dir
import numpy as np
from plant_sims import BatchSimulator, make_plant, make_simulator, PlantOutOfRange, PLANTS
from plant_sims import Simulator
from plant_sims.base import PlantModel
import pytest

PLANT_NAMES = sorted(PLANTS)
SCENARIOS = {'benchmark': 'example1_f_g_unknown.yaml', 'mems': 'mems_adaptive.yaml',
             'two_link': 'two_link.yaml'}
DISTURBANCE_KEYS = ('disturbance_kinds', 'disturbance_times_s', 'disturbance_magnitudes',
                    'disturbance_durations_s', 'disturbance_frequencies_hz')
#: The MEMS scenario's step and sine, moved from 20 s and 30 s into the runs below.
DISTURBANCE_TIMES_S = (0.05, 0.1)
PERIODS = 450
RTOL = 1e-12
#: Plants whose batch gives the Simulator's doubles bit for bit (any other: to RTOL).
EXACT_PLANTS = ('benchmark', 'mems', 'two_link')
SEED = 20090301
#: Per plant, initial states besides the scenario's own.
EXTRA_STATES = {
    'benchmark': ([0.0, 0.0], [0.3, -1.0], [-0.45, 0.5]),
    'mems': ([6.0, 0.78, 0.05], [4.0, 0.9, -0.1], [6.324555320336759, 0.8, 0.0]),
    'two_link': ([0.0, 0.0, 0.0, 0.0], [0.4, -0.3, 0.5, -0.2], [-0.2, 1.0, 0.0, 0.3]),
}
#: Per plant, an effort that takes a row out of the valid region within a few periods.
BAD_EFFORT = {'benchmark': [1e308], 'mems': [-1.0], 'two_link': [1e308, -1e308]}


@functools.lru_cache(maxsize=None)
def _scenario(name):
    return load_scenario(scenario_dir() / SCENARIOS[name])


def simulator_params(name, initial_state, times_s=DISTURBANCE_TIMES_S, **changes):
    """Return the plant's scenario simulator section with the MEMS scenario's disturbances."""
    params = dict(_scenario(name).simulator)
    mems = _scenario('mems').simulator
    params.update({key: list(mems[key]) for key in DISTURBANCE_KEYS})
    params['disturbance_times_s'] = list(times_s)
    params['initial_state'] = list(initial_state)
    params.update(changes)
    return params


def initial_states(name):
    """Return the scenario's initial state and the extra ones of `name`."""
    return [list(_scenario(name).simulator['initial_state'])] + [
        list(state) for state in EXTRA_STATES[name]]


def simulators_of(name, states=None, **changes):
    """Return the plant and one Simulator per initial state, built as the project does."""
    plant = make_plant(name)
    states = initial_states(name) if states is None else states
    return plant, [make_simulator(simulator_params(name, state, **changes), plant)
                   for state in states]


def effort_of(plant, measured, rng):
    """Return an effort for one measured state: rough feedback plus noise, staying in range."""
    if plant.name == 'benchmark':
        x1, x2 = measured
        return [-(25.0 * (x1 - 0.2) + 10.0 * x2) + rng.normal(0.0, 0.5)]
    if plant.name == 'mems':
        voltage = plant.equilibrium(0.8).voltage
        return [max(0.0, voltage * (1.0 + 0.2 * rng.uniform(-1.0, 1.0))
                    + 0.05 * (measured[1] - 0.8))]
    theta, rate = measured[:2], measured[2:]
    accel = 40.0 * (np.array([0.2, 0.4]) - theta) - 12.0 * rate
    torque = plant.inverse_dynamics(theta, np.zeros(2), accel) + rng.normal(0.0, 1.0, 2)
    return torque.tolist()


def efforts_of(plant, measured, rng):
    """Return the efforts of measured states (B, n_states), shape (B, n_inputs)."""
    return np.array([effort_of(plant, row, rng) for row in measured])


def measured_of(plant, simulators):
    """Return what the controller reads back from each simulator's JointState."""
    return np.array([plant.from_joint_state(*simulator.joint_state())
                     for simulator in simulators])


def assert_same(actual, expected, exact=False):
    """Assert equal shapes and every entry equal to 1e-12 relative (`exact`: bit for bit)."""
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape
    if exact:
        assert np.array_equal(actual, expected, equal_nan=True), (actual, expected)
    else:
        np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=0.0)


def sample_states(plant, rng, count):
    """Return `count` finite states around the default, some with entries exactly zero."""
    scale = np.abs(plant.default_initial_state) + 1.0
    states = plant.default_initial_state + rng.uniform(-0.5, 0.5, (count, plant.n_states)) * scale
    states[:4] = 0.0
    states[1, 0] = 0.3
    states[2, -1] = -0.7
    return states


# The plants' vectorised methods.

@pytest.mark.parametrize('name', PLANT_NAMES)
def test_rates_batch_rows_are_the_scalar_rates(name):
    plant = make_plant(name)
    rng = np.random.default_rng(SEED)
    states = sample_states(plant, rng, 64)
    efforts = rng.normal(0.0, 2.0, (64, plant.n_inputs))
    rates = plant.rates_batch(states, efforts)
    assert_same(rates, [plant.rates(s.tolist(), e.tolist()) for s, e in zip(states, efforts)])
    assert_same(plant.rates_columns(states.T, efforts.T), rates.T)


def test_benchmark_rates_batch_takes_the_sinc_limit_at_zero():
    plant = make_plant('benchmark')
    states = np.array([[0.0, 0.0], [-0.0, 0.5], [0.25, 0.0], [1e-300, -1e-300]])
    efforts = np.array([[0.0], [1.0], [-1.0], [0.5]])
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        rates = plant.rates_batch(states, efforts)
    np.testing.assert_array_equal(rates, [plant.rates(s, e) for s, e in zip(states, efforts)])
    assert rates[0, 1] == 16.0


@pytest.mark.parametrize('size', [1, 64])
@pytest.mark.parametrize('name, scale', [(name, 1.0) for name in PLANT_NAMES] + [
    ('benchmark', 1.5), ('two_link', 0.75)])
def test_second_order_kernels_write_the_doubles_of_rates_columns(name, scale, size):
    plant = make_plant(name).scaled(scale)
    n_states, half = plant.n_states, plant.n_states // 2
    stages = [(buffer[:n_states], buffer[n_states:])
              for buffer in (np.empty((n_states + half, size)) for _ in range(2))]
    found = plant._second_order_kernels(stages)
    if name == 'mems':
        assert found is None
        return
    check_kernels(plant, stages, found, size)


@pytest.mark.parametrize('name, scale', [('benchmark', 1.0), ('benchmark', 1.5),
                                         ('two_link', 1.0)])
def test_second_order_kernels_of_stages_in_separate_buffers(name, scale):
    plant = make_plant(name).scaled(scale)
    n_states, half = plant.n_states, plant.n_states // 2
    stages = [(np.empty((n_states, 16)), np.empty((half, 16))) for _ in range(2)]
    check_kernels(plant, stages, plant._second_order_kernels(stages), 16)


def check_kernels(plant, stages, found, size):
    """Check the kernels of `found` write the doubles of rates_columns into the stages."""
    half = plant.n_states // 2
    efforts, kernels = found
    assert efforts.shape == (plant.n_inputs, size) and efforts.flags.c_contiguous
    rng = np.random.default_rng(SEED + 3)
    for trial in range(4):
        states = sample_states(plant, rng, size + 8)[trial:trial + size] * 3.0 ** trial
        if trial == 2:
            states[0] = 0.0
        if trial == 3:
            states[-1, 0] = math.inf
        efforts[:] = rng.normal(0.0, 20.0, (plant.n_inputs, size))
        for (buffer, out), kernel in zip(stages, kernels):
            buffer[:] = states.T
            with np.errstate(all='ignore'):
                kernel()
                expected = plant.rates_columns(states.T, efforts)
            assert np.array_equal(out, expected[half:], equal_nan=True), (trial, out, expected)
            assert np.array_equal(buffer, states.T)


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_controller_state_and_measured_batch_rows_are_the_scalar_maps(name):
    plant = make_plant(name)
    rng = np.random.default_rng(SEED + 1)
    states = sample_states(plant, rng, 32)
    efforts = rng.normal(0.0, 2.0, (32, plant.n_inputs))
    assert_same(plant.controller_state_batch(states),
                [plant.controller_state(s) for s in states])
    measured = plant.measured_batch(states, efforts)
    assert_same(measured, [plant.from_joint_state(*plant.to_joint_state(s, e))
                           for s, e in zip(states, efforts)])
    measured[0, 0] = 99.0
    assert states[0, 0] != 99.0


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_valid_batch_is_false_exactly_where_check_valid_raises(name):
    plant = make_plant(name)
    rng = np.random.default_rng(SEED + 2)
    states = sample_states(plant, rng, 40)
    for row, value in zip(range(4, 7), (math.nan, math.inf, -math.inf)):
        states[row, row % plant.n_states] = value
    if name == 'mems':
        states[7:10, 0] = (-1e-9, -3.0, 0.0)
        states[10:13, 1] = (0.0, -0.2, 1e-12)
    valid = plant.valid_batch(states)
    assert valid.dtype == bool and valid.shape == (40,)
    for row, state in enumerate(states):
        try:
            plant.check_valid(state)
        except PlantOutOfRange as error:
            assert not valid[row], row
            assert plant.invalid_reason(state) == str(error)
        else:
            assert valid[row], row
            assert plant.invalid_reason(state) is None
    assert not valid[4:7].any()
    if name == 'mems':
        np.testing.assert_array_equal(valid[7:13], [False, False, True, False, False, True])


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_batch_methods_refuse_a_wrong_shape(name):
    plant = make_plant(name)
    states = np.zeros((3, plant.n_states))
    with pytest.raises(ValueError, match=rf'states must be an array of shape \(B, '
                                         rf'{plant.n_states}\) \(got shape \(3,\)\)'):
        plant.valid_batch(states[:, 0])
    with pytest.raises(ValueError, match=rf'efforts must be an array of shape \(3, '
                                         rf'{plant.n_inputs}\) \(got shape \(2, '):
        plant.rates_batch(states, np.zeros((2, plant.n_inputs)))
    with pytest.raises(ValueError, match='states must be an array of shape'):
        plant.controller_state_batch(np.zeros((3, plant.n_states + 1)))
    with pytest.raises(ValueError, match='efforts must be an array of shape'):
        plant.measured_batch(states, np.zeros((3, plant.n_inputs + 1)))


# BatchSimulator against single Simulators.

@pytest.mark.parametrize('substeps', [1, 3])
@pytest.mark.parametrize('name', PLANT_NAMES)
def test_batch_follows_single_simulators(name, substeps):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name, substeps=substeps)
    assert len(simulators[0].disturbances) == 2
    batch = BatchSimulator.of(simulators)
    assert (batch.size, batch.period_ns, batch.substeps) == (
        len(simulators), simulators[0].period_ns, substeps)
    assert batch.disturbances == simulators[0].disturbances
    rng = np.random.default_rng(SEED)
    for _ in range(PERIODS):
        measured = measured_of(plant, simulators)
        assert_same(batch.measured(), measured, exact)
        assert_same(plant.controller_state_batch(batch.measured()),
                    [plant.controller_state(row) for row in measured], exact)
        efforts = efforts_of(plant, measured, rng)
        for simulator, effort in zip(simulators, efforts):
            simulator.advance(effort)
        advanced = batch.advance(efforts)
        assert advanced.dtype == bool and advanced.all()
        assert (batch.step_index, batch.t_ns) == (simulators[0].step_index, simulators[0].t_ns)
        assert_same(batch.state, [simulator.state for simulator in simulators], exact)
        assert_same(batch.effort, [simulator.effort for simulator in simulators], exact)
    assert batch.t == simulators[0].t == PERIODS / 1000.0
    assert batch.alive.all() and batch.failures == {}


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_advance_unchecked_and_measured_view_follow_single_simulators(name):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name, substeps=2)
    batch = BatchSimulator.of(simulators)
    rng = np.random.default_rng(SEED + 4)
    active = np.ones(batch.size, dtype=bool)
    for _ in range(60):
        measured = measured_of(plant, simulators)
        view = batch.measured_view()
        assert_same(view, measured, exact)
        efforts = np.array(efforts_of(plant, measured, rng), dtype=float)
        for simulator, effort in zip(simulators, efforts):
            simulator.advance(effort)
        with np.errstate(all='ignore'):
            advanced = batch.advance_unchecked(efforts, active)
        assert advanced.dtype == bool and advanced.all()
        assert_same(batch.state, [simulator.state for simulator in simulators], exact)
        assert_same(batch.effort, [simulator.effort for simulator in simulators], exact)
    assert batch.t_ns == simulators[0].t_ns


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_a_step_at_time_zero_displaces_every_initial_state(name):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name, times_s=(0.0, 0.02))
    batch = BatchSimulator.of(simulators)
    states = np.array(initial_states(name))
    index = plant.output_index[0]
    np.testing.assert_allclose(batch.state[:, index] - states[:, index], 0.2, rtol=1e-12)
    rng = np.random.default_rng(SEED)
    for _ in range(60):
        efforts = efforts_of(plant, measured_of(plant, simulators), rng)
        for simulator, effort in zip(simulators, efforts):
            simulator.advance(effort)
        assert batch.advance(efforts).all()
    assert_same(batch.state, [simulator.state for simulator in simulators], exact)


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_a_row_leaving_the_valid_region_fails_alone(name):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name)
    batch = BatchSimulator.of(simulators)
    bad_row, bad_from = 2, 10
    rng = np.random.default_rng(SEED)
    raised = None
    for k in range(200):
        efforts = efforts_of(plant, measured_of(plant, simulators), rng)
        if k >= bad_from:
            efforts[bad_row] = BAD_EFFORT[name]
        for row, (simulator, effort) in enumerate(zip(simulators, efforts)):
            if row == bad_row and raised is not None:
                continue
            try:
                simulator.advance(effort)
            except ValueError as error:
                assert row == bad_row
                raised = (k, error)
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            advanced = batch.advance(efforts)
        expected = np.ones(len(simulators), dtype=bool)
        expected[bad_row] = raised is None
        np.testing.assert_array_equal(advanced, expected)
        np.testing.assert_array_equal(batch.alive, expected)
        assert_same(batch.state, [simulator.state for simulator in simulators], exact)
        assert_same(batch.measured(), measured_of(plant, simulators), exact)
    assert raised is not None and raised[0] < bad_from + 10
    failed_at, error = raised
    assert list(batch.failures) == [bad_row]
    reason = batch.failures[bad_row]
    step = failed_at + 1
    assert reason.startswith(f'at t = {step / 1000.0} s (step {step}): {name}: ')
    if isinstance(error, PlantOutOfRange):
        assert reason == str(error)
    else:
        assert str(error) == 'math domain error'
        assert re.search(r': state \w+ = (nan|-?inf) is not finite', reason), reason


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_a_non_finite_effort_fails_its_row_with_the_simulator_message(name):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name)
    batch = BatchSimulator.of(simulators)
    rng = np.random.default_rng(SEED)
    for k in range(30):
        efforts = efforts_of(plant, measured_of(plant, simulators), rng)
        if k == 5:
            efforts[1, -1] = math.nan
            with pytest.raises(ValueError) as raised:
                simulators[1].advance(efforts[1].tolist())
        if k > 5:
            efforts[1] = math.inf
        for row, (simulator, effort) in enumerate(zip(simulators, efforts)):
            if row != 1 or k < 5:
                simulator.advance(effort)
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            advanced = batch.advance(efforts)
        assert advanced[1] == (k < 5) and advanced[[0, 2, 3]].all()
        assert_same(batch.state, [simulator.state for simulator in simulators], exact)
        assert_same(batch.effort, [simulator.effort for simulator in simulators], exact)
    assert batch.failures == {1: f'at t = 0.005 s (step 5): {raised.value}'}


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_rows_left_out_of_active_keep_their_state_and_are_retired(name):
    exact = name in EXACT_PLANTS
    plant, simulators = simulators_of(name)
    batch = BatchSimulator.of(simulators)
    rng = np.random.default_rng(SEED)
    active = np.array([True, False, True, True])
    for k in range(40):
        efforts = efforts_of(plant, measured_of(plant, simulators), rng)
        for row, (simulator, effort) in enumerate(zip(simulators, efforts)):
            if row != 1 or k < 10:
                simulator.advance(effort)
        advanced = batch.advance(efforts, active if k == 10 else None)
        np.testing.assert_array_equal(advanced, [True, k < 10, True, True])
        assert_same(batch.state, [simulator.state for simulator in simulators], exact)
    assert batch.failures == {}
    assert batch.step_index == 40
    with pytest.raises(ValueError, match=r'active must be a bool array of shape \(4,\)'):
        batch.advance(efforts, [True, True])
    with pytest.raises(ValueError, match=r'active must be a bool array of shape \(4,\)'):
        batch.advance(efforts, [1, 0, 1, 1])


@pytest.mark.parametrize('name', PLANT_NAMES)
def test_advance_refuses_efforts_of_the_wrong_shape(name):
    plant, simulators = simulators_of(name)
    batch = BatchSimulator.of(simulators)
    for efforts in (np.zeros((3, plant.n_inputs)), np.zeros(4), [[0.0] * plant.n_inputs, [0.0]],
                    'effort'):
        with pytest.raises(ValueError, match=rf'efforts must be an array of shape \(4, '
                                             rf'{plant.n_inputs}\)'):
            batch.advance(efforts)
    assert batch.step_index == 0 and batch.alive.all()


def test_the_batch_copies_what_it_takes_and_gives():
    plant, simulators = simulators_of('two_link')
    before = [simulator.state for simulator in simulators]
    batch = BatchSimulator.of(simulators)
    state = batch.state
    state[:] = 1.0
    batch.alive[:] = False
    efforts = np.full((4, 2), 5.0)
    batch.advance(efforts)
    efforts[:] = math.nan
    assert np.isfinite(batch.effort).all() and batch.alive.all()
    assert not np.allclose(batch.state, 1.0)
    for simulator, state in zip(simulators, before):
        np.testing.assert_array_equal(simulator.state, state)
        assert simulator.step_index == 0


def _refusal(name, changes=None, advance=False):
    plant = make_plant(name)
    states = initial_states(name)
    first = make_simulator(simulator_params(name, states[0]), plant)
    other = make_simulator(simulator_params(name, states[1], **(changes or {})), plant)
    if advance:
        other.advance(first.effort)
    return [first, first, other]


@pytest.mark.parametrize('simulators, message', [
    (lambda: [_refusal('benchmark')[0], _refusal('two_link')[0]],
     r'simulators\[1\] differs from simulators\[0\]: plant TwoLinkArm instead of '
     r'BenchmarkPlant; a batch needs one plant'),
    (lambda: _refusal('benchmark', {'plant_scale': 1.5}),
     r'simulators\[2\] differs from simulators\[0\]: plant parameters g_scale = 1.5 instead '
     r'of 1.0'),
    (lambda: _refusal('two_link', {'plant_scale': 2.0}),
     r'plant parameters a1 = 7.64 instead of 3.82, a2 = 4.24 instead of 2.12'),
    (lambda: _refusal('mems', {'rate_hz': 500.0}), r'period_ns = 2000000 instead of 1000000'),
    (lambda: _refusal('mems', {'substeps': 2}), r'substeps = 2 instead of 1'),
    (lambda: _refusal('mems', {'disturbance_times_s': [0.05, 0.2]}),
     r'disturbances = \(StepDisturbance\(time_s=0.05, magnitude=0.2\), '
     r'SineDisturbance\(start_s=0.2, .*\) instead of \(.*start_s=0.1,'),
    (lambda: _refusal('two_link', advance=True), r'step_index = 1 instead of 0'),
    (lambda: [], r'needs at least one Simulator \(got none\)'),
    (lambda: _refusal('mems')[:1] + [make_plant('mems')],
     r'simulators\[1\] must be a Simulator \(got <plant_sims.mems.MemsActuator'),
])
def test_of_refuses_simulators_that_differ(simulators, message):
    with pytest.raises(ValueError, match=message):
        BatchSimulator.of(simulators())


class _ScalarOnlyPlant(PlantModel):
    """x' = u, with no vectorised rates."""

    name = 'scalar_only'
    state_names = ('x',)
    state_units = ('1',)
    input_names = ('u',)
    input_units = ('1',)
    output_names = ('x',)
    joint_names = ('x',)
    relative_degree = 1
    output_index = (0,)

    @property
    def default_initial_state(self):
        return np.zeros(1)

    def rates(self, state, effort):
        return (effort[0],)

    def drift(self, x):
        return 0.0

    def input_gain(self, x):
        return 1.0


def test_of_refuses_a_plant_without_vectorised_rates():
    plant = _ScalarOnlyPlant()
    simulators = [Simulator(plant, [0.0], period_ns=1000), Simulator(plant, [1.0], period_ns=1000)]
    with pytest.raises(ValueError, match=r"plant 'scalar_only' \(_ScalarOnlyPlant\) has no "
                                         'rates_columns'):
        BatchSimulator.of(simulators)
    with pytest.raises(NotImplementedError, match='scalar_only: _ScalarOnlyPlant has no '
                                                  'rates_columns'):
        plant.rates_batch(np.zeros((2, 1)), np.zeros((2, 1)))
    np.testing.assert_array_equal(plant.valid_batch([[0.0], [math.nan]]), [True, False])
