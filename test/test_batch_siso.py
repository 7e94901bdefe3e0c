"""
The batch forms of Theorems 1 and 2 against the single controllers, tick by tick (no ROS).

Each case builds B controllers from a scenario's controller section with different gains and
options, runs each in its own offline loop (the offline runner's order: state, controller,
effort, plant), records what it saw and did, and feeds the stacked states to one batch law:
every effort must equal the single controller's to 1e-12 relative, at every tick, relative to
the larger of |u| and the size of the terms u is the sum of (`effort_scale`): where they
cancel, a reassociated sum differs in the last places of the terms, not of u. The loops are
well conditioned (g^ > 0.5 throughout); one whose g^ passes near 0 (projection 'paper' with
an unnormalised g network) amplifies every rounding difference, the single run's own too.
"""

import copy
import dataclasses
import functools
import math
from pathlib import Path
from typing import NamedTuple

from adaptive_rbf_control import factory, timebase
from adaptive_rbf_control.batch import siso
from adaptive_rbf_control.batch.siso import BatchTheorem1, BatchTheorem2
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.laws import NonFiniteInput, Theorem1Controller, Theorem1Gains
from adaptive_rbf_control.laws.common import SisoTerms
from adaptive_rbf_control.offline import build_loop
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np
from plant_sims import BenchmarkPlant, make_plant, MemsActuator
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
TICKS = 2000
RTOL = 1e-12
THEOREM1 = 'example1_f_unknown'
THEOREM2 = 'example1_f_g_unknown'
MEMS = 'mems_adaptive'


def per_row(*columns):
    """Merge the rows of several option columns: row b takes row b of each."""
    return tuple(functools.reduce(lambda merged, row: {**merged, **row}, rows, {})
                 for rows in zip(*columns))


def uniform(**options):
    """Return five rows with the same options."""
    return (options,) * 5


def each(name, values):
    """Return five rows setting ``name`` to each of ``values``."""
    return tuple({name: value} for value in values)


# Five rows of gains, networks and seeds (Example 1: n = 2; the MEMS actuator: n = 3).
EXAMPLE1_ROWS = (
    {},
    {'kv': 10.0, 'lambda': [8.0], 'F': 3.0, 'rbf.width': [0.5, 0.7], 'rbf.seed': 2},
    {'kv': 30.0, 'lambda': [20.0], 'F': 0.5, 'rbf.width': [1.5, 1.5], 'rbf.seed': 3},
    {'kv': 25.0, 'lambda': [12.0], 'F': 8.0, 'rbf.width': [0.8, 1.2], 'rbf.seed': 4},
    {'kv': 15.0, 'lambda': [5.0], 'F': 2.0, 'rbf.width': [2.0, 0.6], 'rbf.seed': 5},
)
THEOREM2_ROWS = tuple({**row, **extra} for row, extra in zip(EXAMPLE1_ROWS, (
    {},
    {'G': 0.5, 'boundary_layer': 0.02},
    {'G': 3.0, 'boundary_layer': 0.1, 'g_l': 0.8},
    {'G': 2.0, 'g_hat_initial': 2.5},
    {'G': 5.0, 'boundary_layer': 0.2, 'g_l': 1.2},
)))
MEMS_ROWS = (
    {},
    {'kv': 20.0, 'lambda': [12.0, 8.0], 'rbf.seed': 3},
    {'F': 2.0, 'rbf.width': [0.5, 0.8, 1.0], 'rbf.seed': 2},
    {'kv': 40.0, 'lambda': [20.0, 30.0], 'F': 0.1, 'rbf.width': [2.0, 2.0, 2.0]},
    {'kv': 25.0, 'F': 1.0, 'rbf.seed': 7, 'rbf.normalised': True},
)
ROBUST = ({}, {'robust_modification': 'sigma', 'sigma': 0.5},
          {'robust_modification': 'e_modification', 'sigma': 0.3},
          {'robust_modification': 'sigma', 'sigma': 2.0},
          {'robust_modification': 'e_modification', 'sigma': 1.0})
LIMITS = tuple({'effort_min': [low], 'effort_max': [high]}
               for low, high in ((-3.0, 3.0), (-5.0, 5.0), (-2.0, 8.0), (-10.0, 10.0),
                                 (-100.0, 100.0)))
# g_l just below g^(0) = 2 and a fast G: the projection acts in every row.
HELD = per_row(each('G', (20.0, 10.0, 30.0, 15.0, 25.0)), uniform(g_l=1.99, g_hat_initial=2.0))
SHARED = tuple({'F': gain, 'robust_modification': 'sigma', 'sigma': sigma}
               for gain, sigma in ((1.0, 0.0), (2.0, 0.1), (0.5, 0.2), (5.0, 0.0), (3.0, 1.0)))


def scenario_of(name, changes):
    """Return the scenario file ``name`` with its controller section changed."""
    scenario = load_scenario(CONFIG / f'{name}.yaml')
    return dataclasses.replace(scenario, controller={**scenario.controller, **changes})


class Recording(NamedTuple):
    """What one single controller saw and did, tick by tick (`effort_scale` in ``scales``)."""

    states: np.ndarray
    references: list
    dts: list
    efforts: np.ndarray
    internals: dict
    controller: object
    scales: np.ndarray


def effort_scale(controller, internals, references):
    """
    Return the size of the terms u is made of at each tick, what its rounding is relative to.

    (|f^| + kv |r| + sum_k |l_k e^(k)| + |y_d^(n)|) / |g^| for u of (3) or u1 of (17), times
    1 + |g^| / g_l for u = u1 + u2 of (16): where they cancel (u near 0) a reassociated sum
    differs from the single controller's by a few units of this size's last place.
    """
    gains, n = controller.gains, controller.order
    row = SisoTerms.of(gains, n).feedforward_row
    errors = np.array([internals[name] for name in controller.internal_names[:n]])
    terms = (np.abs(internals['f_hat']) + gains.kv * np.abs(internals['r'])
             + np.abs(np.array(row)[:, np.newaxis] * errors).sum(axis=0)
             + np.abs([reference[0, n] for reference in references]))
    scale = terms / np.abs(internals['g_hat'])
    if hasattr(gains, 'g_lower'):
        scale *= 1.0 + np.abs(internals['g_hat']) / gains.g_lower
    return scale


def assert_efforts_equal(effort, expected, scales, message=''):
    """Check |u - u_single| <= 1e-12 max(|u_single|, the size of its terms), per entry."""
    expected = np.asarray(expected, dtype=float)
    bound = RTOL * np.maximum(np.abs(expected), scales)
    error = np.abs(np.asarray(effort, dtype=float) - expected)
    assert (error <= bound).all(), (
        f'{message}: efforts {effort} instead of {expected} (error / bound {error / bound})')


def build(name, changes, tweak=None):
    """Return a fresh controller of the scenario, as the factory builds it (then ``tweak``)."""
    scenario = scenario_of(name, dict(changes))
    controller = factory.make_controller(scenario.controller, make_plant(scenario.plant))
    if tweak is not None:
        tweak(controller)
    return controller


@functools.lru_cache(maxsize=None)
def record(name, changes, tweak=None, ticks=TICKS):
    """Run one single loop as the offline runner does and record it."""
    scenario = scenario_of(name, dict(changes))
    plant, controller, controller_input, reference, simulator = build_loop(scenario)
    if tweak is not None:
        tweak(controller)
    nominal_ns = timebase.period_ns(scenario.controller['rate_hz'])
    states, references, dts, efforts, internals = [], [], [], [], []
    previous_ns = None
    for _ in range(ticks):
        t_ns = simulator.t_ns
        x = controller_input(plant.from_joint_state(*simulator.joint_state()))
        now = timebase.seconds(t_ns)
        sample = reference.sample(now)
        dt = timebase.tick_dt(t_ns, previous_ns, nominal_ns)
        result = controller.step(now, dt, x, sample)
        previous_ns = t_ns
        states.append(np.array(x))
        references.append(np.array(sample))
        dts.append(dt)
        efforts.append(result.effort[0])
        internals.append(result.internals)
        simulator.advance(result.effort.tolist())
    columns = dict(zip(controller.internal_names, np.array(internals).T))
    return Recording(np.array(states), references, dts, np.array(efforts), columns, controller,
                     effort_scale(controller, columns, references))


def frozen(rows):
    """Return rows of option dicts as hashable tuples (the cache's keys)."""
    return tuple(tuple(sorted((key, tuple(value) if isinstance(value, list) else value)
                              for key, value in row.items())) for row in rows)


def recordings(name, rows, tweaks=None):
    """Record every row's single loop."""
    tweaks = tweaks or (None,) * len(rows)
    return [record(name, row, tweak) for row, tweak in zip(frozen(rows), tweaks)]


def batch_of(law, name, rows, tweaks=None):
    """Return the batch of fresh controllers of the rows (not stepped yet)."""
    tweaks = tweaks or (None,) * len(rows)
    return law.of([build(name, row, tweak) for row, tweak in zip(frozen(rows), tweaks)])


def replay(batch, records, start=0, stop=TICKS):
    """Step ``batch`` with the recorded inputs; check every effort equals the single one."""
    for k in range(start, stop):
        states = np.array([rec.states[k] for rec in records])
        reference = records[0].references[k]
        for rec in records:
            assert np.array_equal(rec.references[k], reference)
            assert rec.dts[k] == records[0].dts[k]
        effort, ok = batch.step(records[0].dts[k], states, reference)
        assert effort.shape == (len(records), 1) and ok.all(), f'tick {k}: ok = {ok}'
        assert_efforts_equal(effort[:, 0], [rec.efforts[k] for rec in records],
                             [rec.scales[k] for rec in records], f'tick {k}')


def limited(records, rows):
    """Return how many ticks each row spent at one of its effort limits."""
    return [int(np.isin(rec.efforts, (row.get('effort_min', [-100.0])[0],
                                      row.get('effort_max', [100.0])[0])).sum())
            for rec, row in zip(records, rows)]


def per_neuron_gain(controller):
    """Give a controller one adaptation gain per neuron (F diagonal, not F I)."""
    gains = controller.gains
    size = controller.network.n_neurons
    controller.set_gains(dataclasses.replace(
        gains, adaptation_gain=tuple(np.linspace(0.5, 4.0, size).tolist())))


# ----------------------------------------------------------------------------- Theorem 1

THEOREM1_CASES = {
    'paper': EXAMPLE1_ROWS,
    'robust mixed': per_row(EXAMPLE1_ROWS, ROBUST),
    'sigma': per_row(EXAMPLE1_ROWS, uniform(robust_modification='sigma', sigma=0.4)),
    'e_modification': per_row(EXAMPLE1_ROWS, uniform(robust_modification='e_modification',
                                                     sigma=0.4)),
    'normalised': per_row(EXAMPLE1_ROWS, uniform(**{'rbf.normalised': True})),
    'normalised mixed': per_row(EXAMPLE1_ROWS, each('rbf.normalised',
                                                    (True, False, True, False, True))),
    'limits hit': per_row(EXAMPLE1_ROWS, LIMITS),
    'one network': SHARED,
    'everything mixed': per_row(EXAMPLE1_ROWS, ROBUST, LIMITS, each(
        'rbf.normalised', (False, True, True, False, True))),
}


@pytest.mark.parametrize('case', list(THEOREM1_CASES))
def test_theorem1_efforts_equal_the_single_controllers(case):
    rows = THEOREM1_CASES[case]
    records = recordings(THEOREM1, rows)
    if case.startswith('limits') or case == 'everything mixed':
        assert min(limited(records, rows)[:4]) > 0
    batch = batch_of(BatchTheorem1, THEOREM1, rows)
    replay(batch, records)
    np.testing.assert_allclose(batch.weights, [rec.controller.weights for rec in records],
                               rtol=1e-9, atol=1e-12)


def test_theorem1_per_neuron_adaptation_gain():
    tweaks = (per_neuron_gain, None, per_neuron_gain, None, None)
    rows = per_row(EXAMPLE1_ROWS, ROBUST)
    replay(batch_of(BatchTheorem1, THEOREM1, rows, tweaks), recordings(THEOREM1, rows, tweaks))


MEMS_CASES = {
    'paper limits hit': MEMS_ROWS,
    'robust mixed': per_row(MEMS_ROWS, ROBUST),
}


@pytest.mark.parametrize('case', list(MEMS_CASES))
def test_theorem1_mems_efforts_equal_the_single_controllers(case):
    rows = MEMS_CASES[case]
    records = recordings(MEMS, rows)
    at_limits = [int(np.isin(rec.efforts, (0.0, 1.0)).sum()) for rec in records]
    assert min(at_limits) > 0 and max(at_limits) < TICKS
    replay(batch_of(BatchTheorem1, MEMS, rows), records)


# ----------------------------------------------------------------------------- Theorem 2

THEOREM2_CASES = {
    'scenario': THEOREM2_ROWS,
    'switches mixed': per_row(THEOREM2_ROWS, each(
        'sliding_switch', ('sign', 'saturation', 'tanh', 'sign', 'tanh')), each(
        'boundary_layer', (0.0, 0.05, 0.05, 0.0, 0.1))),
    'sign': per_row(THEOREM2_ROWS, uniform(sliding_switch='sign', boundary_layer=0.0)),
    'tanh': per_row(THEOREM2_ROWS, uniform(sliding_switch='tanh')),
    'projections mixed': per_row(THEOREM2_ROWS, each(
        'projection', ('paper', 'discrete_safe', 'paper', 'discrete_safe', 'discrete_safe')),
        each('rbf.normalised_g', (True, False, True, True, False))),
    'paper projection held': per_row(THEOREM2_ROWS, HELD, uniform(projection='paper')),
    'discrete_safe held': per_row(THEOREM2_ROWS, HELD, each(
        'rbf.normalised_g', (True, False, True, False, False))),
    'robust mixed': per_row(THEOREM2_ROWS, ROBUST),
    'normalised f mixed': per_row(THEOREM2_ROWS, each('rbf.normalised',
                                                      (True, False, True, True, False))),
    'limits hit': per_row(THEOREM2_ROWS, LIMITS),
    'one network': SHARED,
    'everything mixed': per_row(THEOREM2_ROWS, ROBUST, LIMITS, each(
        'sliding_switch', ('tanh', 'sign', 'saturation', 'saturation', 'sign')), each(
        'projection', ('discrete_safe', 'paper', 'discrete_safe', 'discrete_safe', 'paper')),
        each('rbf.normalised', (False, True, False, True, False)),
        each('rbf.normalised_g', (True, True, False, False, True))),
}


@pytest.mark.parametrize('case', list(THEOREM2_CASES))
def test_theorem2_efforts_equal_the_single_controllers(case):
    rows = THEOREM2_CASES[case]
    records = recordings(THEOREM2, rows)
    assert min(rec.internals['g_hat'].min() for rec in records) > 0.5
    if case.endswith('held'):
        held = [int(rec.internals['projection_active'].sum()) for rec in records]
        assert min(held) > 0, held
    if case.startswith('limits') or case == 'everything mixed':
        assert max(limited(records, rows)[:4]) > 0
    batch = batch_of(BatchTheorem2, THEOREM2, rows)
    replay(batch, records)
    np.testing.assert_allclose(batch.weights_f, [rec.controller.weights_f for rec in records],
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch.weights_g, [rec.controller.weights_g for rec in records],
                               rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize('law, name, rows', [(BatchTheorem1, THEOREM1, THEOREM1_CASES[
    'everything mixed']), (BatchTheorem2, THEOREM2, THEOREM2_CASES['everything mixed'])])
def test_a_reference_buffer_overwritten_in_place_steps_as_fresh_arrays(law, name, rows):
    """The reference buffer a Reference's sample reuses gives the efforts of new arrays."""
    records = recordings(name, rows)
    fresh, reused = batch_of(law, name, rows), batch_of(law, name, rows)
    buffer = np.array(records[0].references[0], dtype=float)
    for k in range(300):
        states = np.array([rec.states[k] for rec in records])
        reference = np.array(records[0].references[k], dtype=float)
        buffer[...] = reference
        with np.errstate(all='ignore'):
            expected, ok = fresh.step_unchecked(records[0].dts[k], states, reference)
            effort, same = reused.step_unchecked(records[0].dts[k], states, buffer)
        np.testing.assert_array_equal(effort, expected)
        np.testing.assert_array_equal(same, ok)


# ----------------------------------------------------------------------------- refusals


@pytest.mark.parametrize('law, name, rows', [(BatchTheorem1, THEOREM1, THEOREM1_CASES[
    'everything mixed']), (BatchTheorem2, THEOREM2, THEOREM2_CASES['everything mixed'])])
def test_a_nan_row_is_refused_alone_and_left_unchanged(law, name, rows):
    """Row 2 gets a NaN state at tick 400: refused, kept as is, then goes on as its twin."""
    records = recordings(name, rows)
    batch = batch_of(law, name, rows)
    twin = build(name, frozen(rows)[2])
    replay(batch, records, stop=400)
    for k in range(400):
        twin.step(0.0, records[2].dts[k], records[2].states[k], records[2].references[k])
    weights = batch.weights_f
    weights_g = getattr(batch, 'weights_g', weights)
    effort_before = batch.effort
    states = np.array([rec.states[400] for rec in records])
    states[2, 0] = math.nan
    effort, ok = batch.step(records[0].dts[400], states, records[0].references[400])
    assert ok.tolist() == [True, True, False, True, True]
    with pytest.raises(NonFiniteInput):
        twin.step(0.0, records[2].dts[400], states[2], records[2].references[400])
    np.testing.assert_array_equal(batch.weights_f[2], weights[2])
    np.testing.assert_array_equal(getattr(batch, 'weights_g', batch.weights_f)[2],
                                  weights_g[2])
    assert (batch.weights_f[[0, 1, 3, 4]] != weights[[0, 1, 3, 4]]).any(axis=1).all()
    assert effort[2, 0] == effort_before[2, 0]
    others = [0, 1, 3, 4]
    assert_efforts_equal(effort[others, 0], [records[b].efforts[400] for b in others],
                         [records[b].scales[400] for b in others], 'tick 400')
    np.testing.assert_allclose(batch.weights_f[2], twin.weights_f, rtol=1e-12, atol=1e-15)
    for k in range(401, 800):
        states = np.array([rec.states[k] for rec in records])
        effort, ok = batch.step(records[0].dts[k], states, records[0].references[k])
        assert ok.all()
        result = twin.step(0.0, records[0].dts[k], states[2], records[0].references[k])
        internals = {name: np.array([value])
                     for name, value in zip(twin.internal_names, result.internals)}
        assert_efforts_equal(effort[2], result.effort, effort_scale(
            twin, internals, [records[0].references[k]]), f'tick {k}, row 2')
        assert_efforts_equal(effort[others, 0], [records[b].efforts[k] for b in others],
                             [records[b].scales[k] for b in others], f'tick {k}')


@pytest.mark.parametrize('law, name, rows', [(BatchTheorem1, THEOREM1, EXAMPLE1_ROWS),
                                             (BatchTheorem2, THEOREM2, THEOREM2_ROWS)])
def test_inactive_rows_and_bad_inputs_touch_nothing(law, name, rows):
    records = recordings(name, rows)
    batch = batch_of(law, name, rows)
    replay(batch, records, stop=10)
    weights, effort_before = batch.weights_f, batch.effort
    states = np.array([rec.states[10] for rec in records])
    reference, dt = records[0].references[10], records[0].dts[10]
    active = np.array([True, False, True, False, True])
    effort, ok = batch.step(dt, states, reference, active=active)
    assert ok.tolist() == active.tolist()
    np.testing.assert_array_equal(batch.weights_f[~active], weights[~active])
    np.testing.assert_array_equal(effort[~active], effort_before[~active])
    stepped = [rec for rec, keep in zip(records, active) if keep]
    assert_efforts_equal(effort[active, 0], [rec.efforts[10] for rec in stepped],
                         [rec.scales[10] for rec in stepped], 'tick 10')
    weights, effort_before = batch.weights_f, batch.effort
    bad_reference = reference.copy()
    bad_reference[0, 1] = math.inf
    for bad in ((dt, states, bad_reference), (0.0, states, reference),
                (math.nan, states, reference)):
        effort, ok = batch.step(*bad)
        assert not ok.any()
        np.testing.assert_array_equal(batch.weights_f, weights)
        np.testing.assert_array_equal(effort, effort_before)
    with pytest.raises(ValueError, match='states must have shape'):
        batch.step(dt, states[:, :1], reference)
    with pytest.raises(ValueError, match='reference must have shape'):
        batch.step(dt, states, reference[:, :2])
    with pytest.raises(ValueError, match='active must be a bool array'):
        batch.step(dt, states, reference, active=np.ones(4, dtype=bool))


# ----------------------------------------------------------------------------- building


@pytest.mark.parametrize('law, name, rows', [
    (BatchTheorem1, THEOREM1, THEOREM1_CASES['everything mixed']),
    (BatchTheorem2, THEOREM2, THEOREM2_CASES['everything mixed'])])
def test_of_stepped_controllers_copies_their_state(law, name, rows):
    """Controllers stepped 700 ticks: the batch goes on from their weights and W(0)."""
    records = recordings(name, rows)
    controllers = [build(name, row) for row in frozen(rows)]
    for controller, rec in zip(controllers, records):
        for k in range(700):
            controller.step(0.0, rec.dts[k], rec.states[k], rec.references[k])
    kept = [flat(controller.weights) for controller in controllers]
    batch = law.of(controllers)
    fresh = law.of([build(name, row) for row in frozen(rows)])
    np.testing.assert_array_equal(flat(batch.initial_weights), flat(fresh.initial_weights))
    replay(batch, records, start=700, stop=1200)
    for controller, weights in zip(controllers, kept):
        np.testing.assert_array_equal(flat(controller.weights), weights)


def flat(weights):
    """Return weights, or a tuple of them (W, P), as one array (columns side by side)."""
    return np.hstack(weights) if isinstance(weights, tuple) else np.array(weights)


def test_rows_that_cannot_stack_are_refused_with_the_reason():
    example1 = build(THEOREM1, ())
    with pytest.raises(ValueError, match='same number of neurons'):
        BatchTheorem1.of([example1, build(THEOREM1, (('rbf.neurons', 20),))])
    with pytest.raises(ValueError, match='same order n'):
        BatchTheorem1.of([example1, build(MEMS, ())])
    with pytest.raises(ValueError, match='must be a Theorem1Controller'):
        BatchTheorem1.of([example1, build(THEOREM2, ())])
    with pytest.raises(ValueError, match='network_f must have the same number of neurons'):
        BatchTheorem2.of([build(THEOREM2, ()), build(THEOREM2, (('rbf.neurons', 20),))])
    with pytest.raises(ValueError, match='at least one'):
        BatchTheorem2.of([])
    with pytest.raises(ValueError, match='no vectorised g'):
        BatchTheorem1.of([example1], plant=object())


def test_the_known_input_gain_per_row():
    """g(x) of the benchmark plant (any g_scale) and of the MEMS actuator, row by row."""
    rng = np.random.default_rng(3)
    plants = [BenchmarkPlant(), BenchmarkPlant(g_scale=1.7), BenchmarkPlant(g_scale=0.4)]
    x = rng.uniform(-2.0, 2.0, (3, 2))
    g = siso._KnownGain(plants)(x)
    np.testing.assert_allclose(g, [p.input_gain(row) for p, row in zip(plants, x)],
                               rtol=1e-15)
    plants = [MemsActuator(), MemsActuator(mass=2.0, resistance=0.01)]
    x = np.array([[0.5, 0.1, -0.2], [0.8, -0.1, 0.05]])
    g = siso._KnownGain(plants)(x)
    np.testing.assert_allclose(g, [p.input_gain(row) for p, row in zip(plants, x)],
                               rtol=1e-15)
    with np.errstate(invalid='ignore'):
        assert np.isnan(siso._KnownGain(plants[:1])(np.array([[1.5, 0.0, 0.0]])))[0]


def test_mems_rows_where_g_is_undefined_are_refused():
    """S < 0 (no charge Q >= 0): the single plant raises PlantOutOfRange, the batch refuses."""
    rows = MEMS_ROWS[:3]
    records = recordings(MEMS, rows)
    batch = batch_of(BatchTheorem1, MEMS, rows)
    replay(batch, records, stop=5)
    states = np.array([rec.states[5] for rec in records])
    states[1] = (1.5, 0.0, 0.0)
    with pytest.raises(ValueError):
        make_plant('mems').input_gain(states[1])
    _, ok = batch.step(records[0].dts[5], states, records[0].references[5])
    assert ok.tolist() == [True, False, True]


def test_input_gain_batch_and_each_controllers_own_plant():
    rows = EXAMPLE1_ROWS[:3]
    records = [record(THEOREM1, row, None, 300) for row in frozen(rows)]
    plant = BenchmarkPlant()

    def known(x):
        return np.array([plant.input_gain(row) for row in x])

    for batch in (BatchTheorem1.of([build(THEOREM1, row) for row in frozen(rows)],
                                   input_gain_batch=known),
                  BatchTheorem1.of([build(THEOREM1, row) for row in frozen(rows)]),
                  BatchTheorem1.of([build(THEOREM1, row) for row in frozen(rows)],
                                   plant=[plant] * 3)):
        replay(batch, records, stop=300)


def check_single_and_batch(network, states, reference):
    """Step a Theorem 1 controller on ``network`` and its batch of one: equal efforts."""
    gains = Theorem1Gains(20.0, (15.0,), 2.0, robust_modification='sigma', sigma=0.1)
    controller = Theorem1Controller(gains, network, BenchmarkPlant().input_gain,
                                    initial_weights=np.linspace(-1.0, 1.0, network.n_neurons))
    batch = BatchTheorem1.of([copy.deepcopy(controller)], plant=BenchmarkPlant())
    for x in states:
        result = controller.step(0.0, 1e-3, x, reference)
        internals = {name: np.array([value])
                     for name, value in zip(controller.internal_names, result.internals)}
        effort, ok = batch.step(1e-3, x[np.newaxis, :], reference)
        assert ok.all()
        assert_efforts_equal(effort[0], result.effort, effort_scale(
            controller, internals, [reference]), f'x = {x}')


@pytest.mark.parametrize('widths', [np.array([[0.5, 2.0]]), np.array([[0.5], [2.0]]), 0.8])
def test_widths_per_input_or_per_neuron_when_n_equals_n(widths):
    """A network of N = n = 2 neurons: its widths' kind is read from the network itself."""
    network = RBFNetwork(np.array([[0.1, 0.4], [0.7, -0.3]]), widths)
    states = np.random.default_rng(1).uniform(-1.0, 1.0, (50, 2))
    check_single_and_batch(network, states, np.array([[0.2, 0.5, -1.0]]))


def test_normalised_basis_far_from_every_centre():
    """Where every exponential underflows the normalised basis is the shifted one, as rbf's."""
    network = RBFNetwork.random(30, [0.0, 0.0], [1.0, 1.0], 0.2, seed=4, normalised=True)
    states = np.array([[40.0, -35.0], [0.5, 0.5], [-60.0, 80.0]])
    assert network.basis(states[0]).sum() == pytest.approx(1.0)
    check_single_and_batch(network, states, np.array([[0.0, 0.0, 0.0]]))


def test_theorem2_rows_with_their_own_initial_input_gain():
    """P(0) from g_hat_initial and the g network's coverage, per row, as the singles'."""
    rows = per_row(THEOREM2_ROWS, each('g_hat_initial', (2.0, 3.0, 1.5, 2.5, 4.0)))
    controllers = [build(THEOREM2, row) for row in frozen(rows)]
    batch = BatchTheorem2.of(controllers)
    np.testing.assert_array_equal(batch.weights_g, [c.weights_g for c in controllers])
    np.testing.assert_array_equal(batch.initial_weights[1], [c.weights_g for c in controllers])
