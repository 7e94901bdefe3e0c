"""
The batch form of Theorem 3 against B single controllers.

Each single controller runs its own closed loop (the scenario's plant and reference, RK4 at
1 kHz) with gains of its own; the batch, built from copies of the same controllers, is fed the
inputs they saw, stacked, tick by tick, and must give the efforts they gave, to 1e-12 relative
to the terms summed into each entry, for 2000 ticks: Theorem 3's three robust modifications,
effort limits hit, and per-row kv, lambda, F, widths, seeds, W(0) and normalisation. A row the
single controller refuses is refused alone and left as it was.
"""

import dataclasses
import math
from pathlib import Path

from adaptive_rbf_control import factory
from adaptive_rbf_control.batch.mimo import _two_link_input_gain, BatchTheorem3
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.laws import (NonFiniteInput, Theorem3Controller, Theorem3Gains)
from adaptive_rbf_control.offline import build_loop
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np
from plant_sims import TwoLinkArm
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
TICKS = 2000
DT = 0.001
RTOL = 1e-12

#: Per-row changes of the controller section: gains, widths, seeds that differ by row.
DIFFERENT = [{}, {'kv': 20.0, 'F': 50.0}, {'lambda': [10.0, 15.0], 'rbf.width': [2.0]},
             {'rbf.seed': 3, 'kv': 40.0, 'rbf.width': [0.8, 1.2, 1.5, 0.9]}]
THEOREM3_CASES = {
    'none': ('two_link.yaml', DIFFERENT),
    'sigma': ('two_link.yaml', [
        dict(row, robust_modification='sigma', sigma=0.1 * (i + 1),
             **{'rbf.initial_weight': 0.5 * (i % 2)}) for i, row in enumerate(DIFFERENT)]),
    'e_modification': ('two_link_wide.yaml', [
        dict(row, robust_modification='e_modification', sigma=0.05 * (i + 1))
        for i, row in enumerate(DIFFERENT)]),
    'mixed': ('two_link_wide.yaml', [
        {}, {'robust_modification': 'sigma', 'sigma': 0.2, 'F': 100.0},
        {'robust_modification': 'e_modification', 'sigma': 0.1, 'rbf.normalised': True},
        {'rbf.normalised': True, 'rbf.seed': 5, 'lambda': [25.0, 15.0]}]),
    'limits': ('two_link_wide.yaml', [
        {'effort_min': [-130.0], 'effort_max': [130.0]},
        {'effort_min': [-150.0, -25.0], 'effort_max': [140.0, 25.0], 'kv': 40.0},
        {'effort_min': [-120.0], 'effort_max': [120.0], 'rbf.width': [4.0]},
        {}]),
}


def loops_of(name, changes):
    """Return one loop (plant, controller, input map, reference, simulator) per change."""
    scenario = load_scenario(CONFIG / name)
    return [build_loop(dataclasses.replace(scenario, controller={**scenario.controller,
                                                                 **change}))
            for change in changes]


def run_alone(loops, ticks=TICKS):
    """
    Run every loop on its own; return what its controller saw and gave, tick by tick.

    Returns states (K, B, 2n), the references (K, n, 3), efforts (K, B, m) and the scale of
    each effort entry (K, B, m): the sum of the magnitudes of the terms summed into it.
    """
    states, references, efforts, scales = [], [], [], []
    for k in range(ticks):
        t = k * DT
        rows, gave, scale = [], [], []
        reference = loops[0].reference.sample(t).copy()
        for loop in loops:
            np.testing.assert_array_equal(loop.reference.sample(t), reference)
            z = loop.controller_input(loop.simulator.state)
            norm = np.linalg.norm(loop.controller.weights)
            result = loop.controller.step(t, DT, z, reference)
            rows.append(z)
            gave.append(result.effort.copy())
            scale.append(term_scale(loop, z, reference, result.internals, norm))
            loop.simulator.advance(result.effort)
        states.append(rows)
        references.append(reference)
        efforts.append(gave)
        scales.append(scale)
    return np.array(states), np.array(references), np.array(efforts), np.array(scales)


def term_scale(loop, z, reference, internals, norm):
    """
    Return sum |term| of each effort entry: what its rounding is relative to.

    Theorem 3: u = M [K_v r - f^ + Lambda e' + z2d''] (g = M^-1); the model-free law:
    tau = K_v r + f^ + kz (|W| + Z_B) r.
    """
    gains = loop.controller.gains
    n = loop.controller.n_outputs
    values = np.array(internals[:3 * n]).reshape(3, n)
    e, r, f_hat = values
    kv = np.asarray(gains.kv) * np.ones(n)
    if isinstance(loop.controller, Theorem3Controller):
        lambdas = np.asarray(gains.lambdas) * np.ones(n)
        terms = np.abs(kv * r) + np.abs(f_hat) + np.abs(lambdas * (r - lambdas * e))
        terms += np.abs(reference[:, 2])
        return np.abs(loop.plant.mass_matrix(z[:2])) @ terms
    return (np.abs(kv * r) + np.abs(f_hat)
            + gains.kz * (norm + gains.weight_bound) * np.abs(r))


def assert_same_efforts(batch, states, references, efforts, scales):
    """Step ``batch`` on the recorded inputs; every effort as recorded, to RTOL of its terms."""
    for k in range(len(states)):
        effort, ok = batch.step(DT, states[k], references[k])
        assert ok.all(), k
        difference = np.abs(effort - efforts[k])
        bound = RTOL * np.maximum(np.abs(efforts[k]), scales[k])
        assert (difference <= bound).all(), (k, effort, efforts[k], difference / bound)


def check_against_singles(cls, name, changes):
    """Run the loops of ``changes`` alone and their batch on their inputs; compare."""
    loops = loops_of(name, changes)
    batch = cls.of([loop.controller for loop in loops])
    states, references, efforts, scales = run_alone(loops)
    assert_same_efforts(batch, states, references, efforts, scales)
    singles = np.array([loop.controller.weights for loop in loops])
    np.testing.assert_allclose(batch.weights, singles, rtol=1e-9,
                               atol=1e-12 * np.abs(singles).max())
    np.testing.assert_allclose(batch.weight_norms, np.linalg.norm(singles, axis=(1, 2)),
                               rtol=1e-10)
    return loops, efforts


@pytest.mark.parametrize('case', list(THEOREM3_CASES))
def test_batch_theorem3_gives_each_single_controllers_effort(case):
    loops, efforts = check_against_singles(BatchTheorem3, *THEOREM3_CASES[case])
    if case == 'limits':
        assert_limits_hit(loops, efforts)


def assert_limits_hit(loops, efforts):
    """Every row of the limits case but the last (without) spends ticks at a limit."""
    for row, loop in enumerate(loops[:-1]):
        gains = loop.controller.gains
        limits = np.concatenate([np.atleast_1d(gains.effort_min),
                                 np.atleast_1d(gains.effort_max)])
        assert np.isin(efforts[:, row], limits).sum() >= 10, row


def test_the_batch_copies_the_controllers_current_weights():
    """Built from controllers that have run, the batch goes on from their weights."""
    loops = loops_of('two_link.yaml', DIFFERENT)
    run_alone(loops, ticks=50)
    batch = BatchTheorem3.of([loop.controller for loop in loops])
    np.testing.assert_array_equal(batch.weights,
                                  [loop.controller.weights for loop in loops])
    assert np.abs(batch.weights).max() > 0.0
    np.testing.assert_array_equal(batch.initial_weights, np.zeros_like(batch.weights))
    states, references, efforts, scales = run_alone(loops, ticks=200)
    assert_same_efforts(batch, states, references, efforts, scales)


def test_the_two_link_input_gain_of_rows_is_the_arms():
    rng = np.random.default_rng(3)
    arms = [TwoLinkArm(), TwoLinkArm().scaled(1.3), TwoLinkArm(a1=5.0, a2=1.0, a3=0.5),
            TwoLinkArm().scaled(0.7)] * 8
    theta2 = rng.uniform(-10.0, 10.0, len(arms))
    g = _two_link_input_gain(np.array([arm.a1 for arm in arms]),
                             np.array([0.5 * arm.a2 for arm in arms]),
                             np.array([arm.a3 for arm in arms]), theta2,
                             np.empty((4, len(arms))))
    expected = [arm.input_gain([0.3, angle, 0.1, -0.2]) for arm, angle in zip(arms, theta2)]
    np.testing.assert_allclose(g.T.reshape(-1, 2, 2), expected, rtol=1e-15, atol=0.0)


def stepped_pair(cls, name, ticks=20):
    """Return loops and their batch after ``ticks`` ticks stepped side by side."""
    loops = loops_of(name, DIFFERENT)
    batch = cls.of([loop.controller for loop in loops])
    states, references, efforts, scales = run_alone(loops, ticks)
    assert_same_efforts(batch, states, references, efforts, scales)
    return loops, batch


@pytest.mark.parametrize('cls, name', [(BatchTheorem3, 'two_link.yaml')])
@pytest.mark.parametrize('bad', [math.nan, math.inf, 1e308])
def test_a_row_the_single_controller_refuses_is_refused_alone(cls, name, bad):
    loops, batch = stepped_pair(cls, name)
    t = 20 * DT
    reference = loops[0].reference.sample(t).copy()
    states = np.array([loop.controller_input(loop.simulator.state) for loop in loops])
    if bad == 1e308:
        states[2] = -bad
    else:
        states[2, 1] = bad
    before = batch.weights
    held = batch.effort
    effort, ok = batch.step(DT, states, reference)
    accepted = []
    for row, loop in enumerate(loops):
        try:
            with np.errstate(over='ignore', invalid='ignore'):
                result = loop.controller.step(t, DT, states[row], reference)
        except NonFiniteInput:
            accepted.append(False)
            continue
        accepted.append(True)
        np.testing.assert_allclose(effort[row], result.effort, rtol=1e-12)
    assert accepted == [True, True, False, True]
    np.testing.assert_array_equal(ok, accepted)
    np.testing.assert_array_equal(batch.weights[2], before[2])
    np.testing.assert_array_equal(effort[2], held[2])
    singles = np.array([loop.controller.weights for loop in loops])
    np.testing.assert_allclose(batch.weights, singles, rtol=1e-12, atol=1e-15)
    states[2] = loops[2].controller_input(loops[2].simulator.state)
    effort, ok = batch.step(DT, states, reference)
    assert ok.all()
    np.testing.assert_allclose(effort[2], loops[2].controller.step(
        t, DT, states[2], reference).effort, rtol=1e-12)


@pytest.mark.parametrize('cls, name', [(BatchTheorem3, 'two_link.yaml')])
@pytest.mark.parametrize('bad', ['reference', 'dt'])
def test_a_bad_reference_or_dt_refuses_every_row(cls, name, bad):
    loops, batch = stepped_pair(cls, name)
    reference = loops[0].reference.sample(20 * DT).copy()
    states = np.array([loop.controller_input(loop.simulator.state) for loop in loops])
    dt = DT
    if bad == 'reference':
        reference[1, 2] = math.nan
    else:
        dt = 0.0
    before, held = batch.weights, batch.effort
    effort, ok = batch.step(dt, states, reference)
    assert not ok.any()
    np.testing.assert_array_equal(batch.weights, before)
    np.testing.assert_array_equal(effort, held)


@pytest.mark.parametrize('cls, name', [(BatchTheorem3, 'two_link.yaml')])
def test_rows_not_active_are_not_touched(cls, name):
    loops, batch = stepped_pair(cls, name)
    t = 20 * DT
    reference = loops[0].reference.sample(t).copy()
    states = np.array([loop.controller_input(loop.simulator.state) for loop in loops])
    states[1] = math.nan
    active = np.array([True, False, True, False])
    before, held = batch.weights, batch.effort
    effort, ok = batch.step(DT, states, reference, active=active)
    np.testing.assert_array_equal(ok, active)
    for row in (1, 3):
        np.testing.assert_array_equal(batch.weights[row], before[row])
        np.testing.assert_array_equal(effort[row], held[row])
    for row in (0, 2):
        np.testing.assert_allclose(effort[row], loops[row].controller.step(
            t, DT, states[row], reference).effort, rtol=1e-12)
    with pytest.raises(ValueError, match='active'):
        batch.step(DT, states, reference, active=[True, False])


def test_theorem3_with_a_known_g_of_rows_and_more_inputs_than_outputs():
    """
    input_gain= for another plant: g (2, 3) of z, the right pseudo-inverse solved.

    With a gain F per neuron on one row and W(0) the leakage's anchor on two.
    """
    def g_of(z):
        return np.array([[1.0 + 0.1 * np.cos(z[1]), 0.2, 0.5],
                         [0.1, 2.0 + np.sin(z[0]), -0.3]])

    def g_of_rows(states):
        g = np.empty((len(states), 2, 3))
        g[:] = [[0.0, 0.2, 0.5], [0.1, 0.0, -0.3]]
        g[:, 0, 0] = 1.0 + 0.1 * np.cos(states[:, 1])
        g[:, 1, 1] = 2.0 + np.sin(states[:, 0])
        return g

    per_neuron = tuple(np.linspace(1.0, 8.0, 8))
    controllers = [
        Theorem3Controller(Theorem3Gains(kv=kv, lambdas=[2.0, 3.0], adaptation_gain=f,
                                         robust_modification=kind, sigma=0.1),
                           RBFNetwork.random(8, [-1.0] * 4, [1.0] * 4, width, seed=seed),
                           g_of, initial_weights=np.full((8, 2), w0), n_inputs=3)
        for kv, f, kind, width, seed, w0 in [
            (3.0, 5.0, 'none', 1.0, 1, 0.0), (5.0, per_neuron, 'sigma', 0.7, 2, 0.3),
            (4.0, 9.0, 'e_modification', 1.5, 3, -0.2)]]
    with pytest.raises(ValueError, match='known model'):
        BatchTheorem3.of(controllers)
    batch = BatchTheorem3.of(controllers, input_gain=g_of_rows)
    rng = np.random.default_rng(0)
    for k in range(200):
        states = rng.uniform(-1.0, 1.0, (3, 4))
        reference = rng.uniform(-1.0, 1.0, (2, 3))
        effort, ok = batch.step(0.01, states, reference)
        assert ok.all()
        for row, controller in enumerate(controllers):
            np.testing.assert_allclose(effort[row], controller.step(
                k * 0.01, 0.01, states[row], reference).effort, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(batch.weights, [c.weights for c in controllers], rtol=1e-11,
                               atol=1e-14)


def test_rows_of_another_law_or_other_neurons_are_refused_naming_what_differs():
    scenario = load_scenario(CONFIG / 'two_link.yaml')
    theorem3 = [loop.controller for loop in loops_of('two_link.yaml', DIFFERENT[:2])]
    model_free = [loop.controller for loop in loops_of('two_link_model_free.yaml', [{}])]
    with pytest.raises(ValueError, match='Theorem3Controller'):
        BatchTheorem3.of(theorem3 + model_free)
    with pytest.raises(ValueError, match='at least one'):
        BatchTheorem3.of([])
    plant = TwoLinkArm()
    fewer = factory.make_controller({**scenario.controller, 'rbf.neurons': 20}, plant)
    with pytest.raises(ValueError, match='neurons'):
        BatchTheorem3.of(theorem3 + [fewer])
    with pytest.raises(ValueError, match='plant must be one TwoLinkArm'):
        BatchTheorem3.of(theorem3, plant=[plant])
    with pytest.raises(ValueError, match='known model'):
        BatchTheorem3.of(theorem3, plant='two_link')
    batch = BatchTheorem3.of(theorem3, plant=plant)
    with pytest.raises(ValueError, match=r'states must have shape \(2, 4\)'):
        batch.step(DT, np.zeros((3, 4)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match='reference must have shape'):
        batch.step(DT, np.zeros((2, 4)), np.zeros((2, 2)))


def test_a_known_arm_per_row():
    """
    plant= one arm per row: each row's g is its own arm's (a payload on some rows).

    The same as each controller's own arm, and as a g of rows given as input_gain=.
    """
    arms = [TwoLinkArm(), TwoLinkArm().scaled(1.3), TwoLinkArm().scaled(0.8), TwoLinkArm()]
    scenario = load_scenario(CONFIG / 'two_link.yaml')
    controllers = [factory.make_controller({**scenario.controller, **change}, arm)
                   for change, arm in zip(DIFFERENT, arms)]
    batch = BatchTheorem3.of([factory.make_controller({**scenario.controller, **change},
                                                      TwoLinkArm()) for change in DIFFERENT],
                             plant=arms)
    own = BatchTheorem3.of(controllers)
    called = BatchTheorem3.of(controllers, input_gain=lambda states: np.array(
        [arm.input_gain(z) for arm, z in zip(arms, states)]))
    rng = np.random.default_rng(1)
    for k in range(100):
        states = rng.uniform(-1.0, 1.0, (4, 4))
        reference = rng.uniform(-1.0, 1.0, (2, 3))
        effort = batch.step(DT, states, reference)[0].copy()
        np.testing.assert_array_equal(effort, own.step(DT, states, reference)[0])
        np.testing.assert_allclose(called.step(DT, states, reference)[0], effort, rtol=1e-14)
        for row, controller in enumerate(controllers):
            np.testing.assert_allclose(effort[row], controller.step(
                k * DT, DT, states[row], reference).effort, rtol=1e-12)
