"""Tests of the adaptive laws of Theorems 1, 2 and 3 (no ROS)."""

import dataclasses
import math

from adaptive_rbf_control.laws import (
    NonFiniteInput, Theorem1Controller, Theorem1Gains, Theorem2Controller, Theorem2Gains,
    Theorem3Controller, Theorem3Gains)
from adaptive_rbf_control.laws.common import NetworkWeights, sliding_switch
from adaptive_rbf_control.rbf import RBFNetwork
from adaptive_rbf_control.references import SineReference
import numpy as np
import pytest
import scipy.linalg


def rk4(rhs, x, u, dt):
    """One classical Runge-Kutta step of x' = rhs(x, u) with u held (zero-order hold)."""
    k1 = rhs(x, u)
    k2 = rhs(x + 0.5 * dt * k1, u)
    k3 = rhs(x + 0.5 * dt * k2, u)
    k4 = rhs(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def chain_rhs(drift, input_gain):
    """Plant (1): x1' = x2, ..., xn' = f(x) + g(x) u."""
    def rhs(x, u):
        dx = np.empty_like(x)
        dx[:-1] = x[1:]
        dx[-1] = drift(x) + input_gain(x) * u[0]
        return dx
    return rhs


def run(controller, rhs, x0, reference, dt, steps):
    """Close the loop; return times, tracking errors e = y_d - y and efforts."""
    x = np.array(x0, dtype=float)
    times, errors, efforts = [], [], []
    for k in range(steps):
        t = k * dt
        sample = reference.sample(t)
        result = controller.step(t, dt, x, sample)
        times.append(t)
        errors.append(sample[:, 0] - output(x, controller))
        efforts.append(result.effort.copy())
        x = rk4(rhs, x, result.effort.copy(), dt)
        assert np.isfinite(x).all()
    return np.array(times), np.array(errors), np.array(efforts)


def output(x, controller):
    n = controller.n_outputs
    return x[:n] if isinstance(controller, Theorem3Controller) else x[:1]


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


# ----------------------------------------------------------------------------- Theorem 1


def theorem1_setup(n, seed=5, kv=20.0, lambdas=None, adaptation_gain=10.0):
    lambdas = {2: (15.0,), 3: (20.0, 100.0)}[n] if lambdas is None else lambdas
    network = RBFNetwork.random(25, -1.5 * np.ones(n), 1.5 * np.ones(n), 0.8, seed=seed)
    ideal = np.random.default_rng(seed).normal(0.0, 4.0, network.n_neurons)

    def drift(x):
        return network.output(ideal, x)

    def input_gain(x):
        return 1.5 + 0.5 * math.cos(x[0])

    gains = Theorem1Gains(kv, lambdas, adaptation_gain)
    return network, ideal, drift, input_gain, gains


def test_theorem1_one_step_by_hand():
    network, _, _, input_gain, _ = theorem1_setup(2)
    gains = Theorem1Gains(20.0, (15.0,), 3.0)
    w0 = np.linspace(-1.0, 1.0, network.n_neurons)
    controller = Theorem1Controller(gains, network, input_gain, initial_weights=w0)
    x = np.array([0.3, -0.2])
    ref = np.array([[0.5, 1.0, -2.0]])
    dt = 0.01
    result = controller.step(0.0, dt, x, ref)
    e, e_dot = 0.5 - 0.3, 1.0 + 0.2
    r = e_dot + 15.0 * e
    phi = network.basis(x).copy()
    f_hat = w0 @ phi
    u = (-f_hat + 20.0 * r + 15.0 * e_dot + (-2.0)) / input_gain(x)  # (3)
    assert result.effort[0] == pytest.approx(u)
    np.testing.assert_allclose(controller.weights, w0 - dt * 3.0 * phi * r)  # (12)
    values = dict(zip(controller.internal_names, result.internals))
    assert values['e'] == pytest.approx(e) and values['e_dot'] == pytest.approx(e_dot)
    assert values['r'] == pytest.approx(r) and values['u1'] == pytest.approx(u)
    assert values['u2'] == 0.0 and values['g_hat'] == pytest.approx(input_gain(x))
    assert values['f_hat'] == pytest.approx(f_hat)
    assert values['weight_norm_f'] == pytest.approx(np.linalg.norm(controller.weights))


@pytest.mark.parametrize('n', [2, 3])
def test_theorem1_exact_model_error_decays(n):
    """With f^ = f exactly (W = W*, adaptation off) the loop is r' = -kv r (7): e decays."""
    network, ideal, drift, input_gain, gains = theorem1_setup(n, adaptation_gain=1e-12)
    controller = Theorem1Controller(gains, network, input_gain, initial_weights=ideal)
    reference = SineReference(0.5, 0.5, order=n)
    x0 = np.zeros(n)
    x0[0] = 0.4
    _, errors, _ = run(controller, chain_rhs(drift, input_gain), x0, reference, 1e-3, 2000)
    assert abs(errors[0, 0]) == pytest.approx(0.4)
    assert np.abs(errors[-500:, 0]).max() < 2e-4


@pytest.mark.parametrize('n, lambdas', [(2, (5.0,)), (3, (6.0, 9.0))])
def test_theorem1_adaptation_reduces_the_filtered_error(n, lambdas):
    """From W(0) = 0 the update (12) must learn: with F ~ 0, r stays near -f / kv (7)."""
    network, _, drift, input_gain, gains = theorem1_setup(n, kv=5.0, lambdas=lambdas)
    reference = SineReference(0.5, 0.5, order=n)
    finals = {}
    for label, gain in (('adaptive', 200.0), ('frozen', 1e-12)):
        controller = Theorem1Controller(dataclasses.replace(gains, adaptation_gain=gain),
                                        network, input_gain)
        index = controller.internal_names.index('r')
        x = np.zeros(n)
        dt = 4e-3
        filtered = []
        for k in range(2000):
            result = controller.step(k * dt, dt, x, reference.sample(k * dt))
            filtered.append(result.internals[index])
            x = rk4(chain_rhs(drift, input_gain), x, result.effort.copy(), dt)
        finals[label] = rms(filtered[-700:])
    assert finals['adaptive'] < 0.75 * finals['frozen']


def test_theorem1_effort_is_clipped_and_u1_is_not():
    network, _, _, input_gain, gains = theorem1_setup(2)
    controller = Theorem1Controller(dataclasses.replace(gains, effort_min=-1.0, effort_max=2.0),
                                    network, input_gain)
    result = controller.step(0.0, 1e-3, [0.0, 0.0], [[1.0, 0.0, 0.0]])
    values = dict(zip(controller.internal_names, result.internals))
    assert values['u1'] > 2.0
    assert result.effort[0] == 2.0


# ----------------------------------------------------------------------------- Theorem 2


def theorem2_setup(projection='discrete_safe', switch='sign', boundary_layer=0.0, seed=3,
                   adaptation_gain_g=1.0):
    network_f = RBFNetwork.random(25, [-1.5, -1.5], [1.5, 1.5], 0.8, seed=seed)
    network_g = RBFNetwork.random(25, [-1.5, -1.5], [1.5, 1.5], 0.8, seed=seed + 1,
                                  normalised=True)
    rng = np.random.default_rng(seed)
    ideal_f = rng.normal(0.0, 3.0, network_f.n_neurons)
    ideal_g = rng.uniform(1.5, 3.0, network_g.n_neurons)  # normalised: g in [1.5, 3] > g_l

    def drift(x):
        return network_f.output(ideal_f, x)

    def input_gain(x):
        return network_g.output(ideal_g, x)

    gains = Theorem2Gains(20.0, (15.0,), 5.0, adaptation_gain_g, 1.0, sliding_switch=switch,
                          boundary_layer=boundary_layer, projection=projection)
    return network_f, network_g, drift, input_gain, gains


def test_theorem2_one_step_by_hand():
    network_f, network_g, _, _, gains = theorem2_setup()
    gains = dataclasses.replace(gains, adaptation_gain_f=2.0, adaptation_gain_g=0.5)
    w0 = np.linspace(-1.0, 1.0, network_f.n_neurons)
    controller = Theorem2Controller(gains, network_f, network_g, initial_weights_f=w0,
                                    initial_input_gain=2.5)
    p0 = controller.weights_g
    np.testing.assert_allclose(p0, 2.5)  # normalised network: g^ = 2.5 everywhere
    x = np.array([0.3, -0.2])
    ref = np.array([[0.5, 1.0, -2.0]])
    dt = 0.01
    result = controller.step(0.0, dt, x, ref)
    e, e_dot = 0.2, 1.2
    r = e_dot + 15.0 * e
    phi = network_f.basis(x).copy()
    psi = network_g.basis(x).copy()
    f_hat = w0 @ phi
    g_hat = p0 @ psi
    assert g_hat == pytest.approx(2.5)
    u1 = (-f_hat + 20.0 * r + 15.0 * e_dot - 2.0) / g_hat  # (17)
    u2 = abs(g_hat) / 1.0 * abs(u1) * np.sign(r)  # (16)
    assert result.effort[0] == pytest.approx(u1 + u2)
    np.testing.assert_allclose(controller.weights_f, w0 - dt * 2.0 * phi * r)  # (24)
    np.testing.assert_allclose(controller.weights_g, p0 - dt * 0.5 * psi * u1 * r)  # (25)
    values = dict(zip(controller.internal_names, result.internals))
    assert values['u1'] == pytest.approx(u1) and values['u2'] == pytest.approx(u2)
    assert values['g_hat'] == pytest.approx(g_hat) and values['projection_active'] == 0.0


@pytest.mark.parametrize('switch, boundary_layer', [('sign', 0.0), ('saturation', 0.05),
                                                    ('tanh', 0.05)])
def test_theorem2_tracks_with_f_and_g_unknown(switch, boundary_layer):
    network_f, network_g, drift, input_gain, gains = theorem2_setup(switch=switch,
                                                                    boundary_layer=boundary_layer)
    controller = Theorem2Controller(gains, network_f, network_g, initial_input_gain=2.0)
    reference = SineReference(0.5, 0.5, order=2)
    _, errors, efforts = run(controller, chain_rhs(drift, input_gain), [0.3, 0.0], reference,
                             2e-3, 1500)
    assert abs(errors[0, 0]) == pytest.approx(0.3)
    assert np.abs(errors[-500:, 0]).max() < 0.01
    assert np.isfinite(efforts).all()


def moving_drive(controller, steps, dt, projection_check=None):
    """Drive a controller along a moving state with a reference far above it (r u1 > 0)."""
    g_used, g_after = [], []
    for k in range(steps):
        x = np.array([0.6 * math.sin(0.7 * k), 0.6 * math.cos(0.7 * k)])
        reference = np.array([[2.0, 0.0, 0.0]])
        result = controller.step(k * dt, dt, x, reference)
        values = dict(zip(controller.internal_names, result.internals))
        g_used.append(values['g_hat'])
        g_after.append(controller.input_gain_estimate(x))
    return np.array(g_used), np.array(g_after)


def test_theorem2_discrete_safe_keeps_g_hat_above_g_lower_where_paper_does_not():
    """Large G and dt with a moving state: (26) lets g^ fall through g_l, the safe form not."""
    results = {}
    for projection in ('paper', 'discrete_safe'):
        network_f, network_g, _, _, gains = theorem2_setup(projection=projection,
                                                           adaptation_gain_g=50.0)
        controller = Theorem2Controller(gains, network_f, network_g, initial_input_gain=1.2)
        results[projection] = moving_drive(controller, 200, 0.05)
    paper_used, paper_after = results['paper']
    safe_used, safe_after = results['discrete_safe']
    assert paper_used.min() < 1.0 and paper_after.min() < 0.0  # below g_l, through zero
    assert (safe_used >= 1.0).all()  # every u1 was computed with g^ >= g_l
    assert (safe_after >= 1.0).all()  # and g^(x_k) >= g_l after every step


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_theorem2_discrete_safe_floor_holds_on_random_jumps(seed):
    """Unnormalised g network, huge G and dt, states jumping at random inside the box."""
    network_f = RBFNetwork.random(20, [-1.0, -1.0], [1.0, 1.0], 0.5, seed=seed)
    network_g = RBFNetwork.random(20, [-1.0, -1.0], [1.0, 1.0], 0.5, seed=seed + 10)
    gains = Theorem2Gains(20.0, (15.0,), 5.0, 500.0, 0.5, sliding_switch='tanh',
                          boundary_layer=0.1)
    controller = Theorem2Controller(gains, network_f, network_g, initial_input_gain=0.6)
    rng = np.random.default_rng(seed)
    for k in range(150):
        x = rng.uniform(-1.0, 1.0, 2)
        reference = rng.normal(0.0, 2.0, (1, 3))
        result = controller.step(0.1 * k, 0.1, x, reference)
        values = dict(zip(controller.internal_names, result.internals))
        assert values['g_hat'] >= 0.5
        assert controller.input_gain_estimate(x) >= 0.5


def test_theorem2_paper_projection_is_26_exactly():
    """When g^ < g_l and psi u1 r > 0 the paper form leaves P unchanged; otherwise (25)."""
    network_f, network_g, _, _, gains = theorem2_setup(projection='paper')
    p0 = np.full(network_g.n_neurons, 0.8)  # normalised: g^ = 0.8 < g_l = 1 everywhere
    controller = Theorem2Controller(gains, network_f, network_g, initial_weights_g=p0)
    result = controller.step(0.0, 0.01, [0.0, 0.0], [[1.0, 0.0, 0.0]])  # e, r > 0, u1 > 0
    values = dict(zip(controller.internal_names, result.internals))
    assert values['u1'] * values['r'] > 0 and values['g_hat'] < 1.0
    np.testing.assert_array_equal(controller.weights_g, p0)
    assert values['projection_active'] == 1.0
    result = controller.step(0.01, 0.01, [0.0, 0.0], [[-1.0, 0.0, 0.0]])  # u1 r > 0 again
    np.testing.assert_array_equal(controller.weights_g, p0)
    # r < 0 with u1 > 0 (a large feedforward) raises g^: (25) applies.
    result = controller.step(0.02, 0.01, [0.0, 1.0], [[0.0, 0.0, 500.0]])
    values = dict(zip(controller.internal_names, result.internals))
    assert values['u1'] * values['r'] < 0
    assert controller.input_gain_estimate([0.0, 1.0]) > 0.8
    assert values['projection_active'] == 0.0


def test_theorem2_discrete_safe_corrects_a_low_initial_estimate():
    network_f, _, _, _, gains = theorem2_setup()
    network_g = RBFNetwork.random(25, [-1.5, -1.5], [1.5, 1.5], 0.8, seed=4)
    controller = Theorem2Controller(gains, network_f, network_g,
                                    initial_weights_g=np.zeros(network_g.n_neurons))
    result = controller.step(0.0, 0.01, [0.2, 0.1], [[0.0, 0.0, 0.0]])
    values = dict(zip(controller.internal_names, result.internals))
    assert values['g_hat'] >= 1.0 and values['projection_active'] == 1.0
    assert controller.input_gain_estimate([0.2, 0.1]) >= 1.0


def test_theorem2_paper_mode_zero_g_hat_raises_and_keeps_weights():
    network_f, network_g, _, _, gains = theorem2_setup(projection='paper')
    controller = Theorem2Controller(gains, network_f, network_g,
                                    initial_weights_g=np.zeros(network_g.n_neurons))
    before = controller.weights
    with pytest.raises(NonFiniteInput, match='g'):
        controller.step(0.0, 0.01, [0.2, 0.1], [[0.0, 0.0, 0.0]])
    for old, new in zip(before, controller.weights):
        np.testing.assert_array_equal(old, new)


def test_sliding_switch_functions():
    assert sliding_switch(0.3, 'sign', 0.0) == 1.0
    assert sliding_switch(-0.3, 'sign', 0.0) == -1.0
    assert sliding_switch(0.0, 'sign', 0.0) == 0.0
    assert sliding_switch(0.05, 'saturation', 0.1) == pytest.approx(0.5)
    assert sliding_switch(-3.0, 'saturation', 0.1) == -1.0
    assert sliding_switch(0.1, 'tanh', 0.1) == pytest.approx(math.tanh(1.0))


@pytest.mark.parametrize('switch', ['saturation', 'tanh'])
def test_boundary_layer_required(switch):
    with pytest.raises(ValueError, match='boundary_layer'):
        Theorem2Gains(20.0, (15.0,), 5.0, 1.0, 1.0, sliding_switch=switch)
    Theorem2Gains(20.0, (15.0,), 5.0, 1.0, 1.0, sliding_switch=switch, boundary_layer=0.1)


# ----------------------------------------------------------------------------- Theorem 3


def theorem3_setup(m=2, seed=9):
    network = RBFNetwork.random(30, -1.0 * np.ones(4), np.ones(4), 1.0, seed=seed)
    ideal = np.random.default_rng(seed).normal(0.0, 4.0, (network.n_neurons, 2))
    base = np.array([[2.0, 0.3, 0.5], [0.1, 1.5, -0.4]])[:, :m]

    def drift(z):
        return network.output(ideal, z)

    def input_gain(z):
        return base * (1.0 + 0.2 * math.cos(z[0]))

    gains = Theorem3Gains(kv=(20.0, 25.0), lambdas=(15.0, 10.0), adaptation_gain=10.0)
    return network, ideal, drift, input_gain, gains


def mimo_rhs(drift, input_gain):
    def rhs(z, u):
        return np.concatenate((z[2:], drift(z) + input_gain(z) @ u))
    return rhs


def test_theorem3_one_step_by_hand_non_square():
    network, _, _, input_gain, gains = theorem3_setup(m=3)
    w0 = np.random.default_rng(0).normal(size=(network.n_neurons, 2))
    controller = Theorem3Controller(gains, network, input_gain, initial_weights=w0, n_inputs=3)
    z = np.array([0.1, -0.2, 0.3, 0.05])
    ref = np.array([[0.4, 0.1, -1.0], [0.2, -0.3, 0.5]])
    dt = 0.01
    result = controller.step(0.0, dt, z, ref)
    e = ref[:, 0] - z[:2]
    e_dot = ref[:, 1] - z[2:]
    r = e_dot + np.array([15.0, 10.0]) * e
    phi = network.basis(z).copy()
    bracket = -w0.T @ phi + np.array([20.0, 25.0]) * r + np.array([15.0, 10.0]) * e_dot \
        + ref[:, 2]
    g = input_gain(z)
    np.testing.assert_allclose(g @ result.effort, bracket, rtol=1e-10)  # (31): g u = bracket
    np.testing.assert_allclose(result.effort, np.linalg.pinv(g) @ bracket, rtol=1e-9)
    np.testing.assert_allclose(controller.weights, w0 - dt * 10.0 * np.outer(phi, r))  # (41)
    values = dict(zip(controller.internal_names, result.internals))
    assert controller.internal_names[:2] == ('e_1', 'e_2')
    assert values['r_2'] == pytest.approx(r[1])
    assert values['f_hat_1'] == pytest.approx(w0[:, 0] @ phi)


def test_theorem3_error_decays():
    network, _, drift, input_gain, gains = theorem3_setup()
    controller = Theorem3Controller(gains, network, input_gain)
    reference = SineReference([0.4, 0.4], 1.0 / math.pi, phase=[0.0, math.pi / 2], order=2)
    _, errors, _ = run(controller, mimo_rhs(drift, input_gain), [0.2, 0.0, 0.0, 0.0],
                       reference, 4e-3, 1500)
    assert np.abs(errors[0]).max() > 0.1
    assert np.abs(errors[-500:]).max() < 0.02


def test_theorem3_one_entry_gains_apply_to_every_output():
    network, _, _, input_gain, _ = theorem3_setup()
    gains = Theorem3Gains(kv=(30.0,), lambdas=(20.0,), adaptation_gain=(20.0,))
    controller = Theorem3Controller(gains, network, input_gain)
    result = controller.step(0.0, 0.01, np.zeros(4), [[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    values = dict(zip(controller.internal_names, result.internals))
    assert values['r_1'] == pytest.approx(2.0) and values['r_2'] == pytest.approx(4.0)
    with pytest.raises(ValueError, match='2n = 4 inputs'):
        Theorem3Controller(Theorem3Gains(30.0, (1.0, 2.0, 3.0), 20.0), network, input_gain)


def test_theorem3_singular_input_gain_raises():
    network, _, _, _, gains = theorem3_setup()
    controller = Theorem3Controller(gains, network, lambda z: np.zeros((2, 2)))
    before = controller.weights
    with pytest.raises(NonFiniteInput, match='singular'):
        controller.step(0.0, 0.01, np.zeros(4), np.zeros((2, 3)))
    np.testing.assert_array_equal(before, controller.weights)


# ------------------------------------------------------------- common behaviour of all laws


def make(law, **changes):
    """Build one controller of each law on a small problem, with gains changed as asked."""
    if law == 'theorem1':
        network, _, _, input_gain, gains = theorem1_setup(2)
        return Theorem1Controller(dataclasses.replace(gains, **changes), network, input_gain,
                                  initial_weights=np.full(network.n_neurons, 0.1))
    if law == 'theorem2':
        network_f, network_g, _, _, gains = theorem2_setup()
        return Theorem2Controller(dataclasses.replace(gains, **changes), network_f, network_g,
                                  initial_weights_f=np.full(network_f.n_neurons, 0.1))
    network, _, _, input_gain, gains = theorem3_setup()
    return Theorem3Controller(dataclasses.replace(gains, **changes), network, input_gain,
                              initial_weights=np.full((network.n_neurons, 2), 0.1))


def good_inputs(law):
    if law == 'theorem3':
        return np.array([0.1, 0.2, 0.0, 0.1]), np.array([[0.3, 0.1, 0.0], [0.2, 0.0, 0.1]])
    return np.array([0.1, 0.2]), np.array([[0.3, 0.1, 0.0]])


def weights_of(controller):
    weights = controller.weights
    return [np.copy(w) for w in (weights if isinstance(weights, tuple) else (weights,))]


LAWS = ['theorem1', 'theorem2', 'theorem3']


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('bad', ['state_nan', 'state_inf', 'reference_nan', 'reference_inf',
                                 'dt_zero', 'dt_negative', 'dt_nan', 'dt_inf'])
def test_non_finite_input_leaves_weights_unchanged(law, bad):
    controller = make(law)
    state, reference = good_inputs(law)
    controller.step(0.0, 0.01, state, reference)  # weights now differ from the initial ones
    before = weights_of(controller)
    dt = 0.01
    if bad.startswith('state'):
        state = state.copy()
        state[1] = np.nan if bad.endswith('nan') else np.inf
    elif bad.startswith('reference'):
        reference = reference.copy()
        reference[0, 2] = np.nan if bad.endswith('nan') else -np.inf
    else:
        dt = {'dt_zero': 0.0, 'dt_negative': -0.01, 'dt_nan': np.nan, 'dt_inf': np.inf}[bad]
    with pytest.raises(NonFiniteInput):
        controller.step(0.01, dt, state, reference)
    for old, new in zip(before, weights_of(controller)):
        np.testing.assert_array_equal(old, new)
    assert isinstance(NonFiniteInput('x'), ValueError)


def test_theorem2_refused_step_undoes_the_floor_correction():
    # P starts below g_l, so discrete_safe raises g^(x) before u1; u1 then overflows (a huge
    # y_d''), and the step must leave P as it was, not as the correction left it.
    network_f, network_g, _, _, gains = theorem2_setup()
    controller = Theorem2Controller(gains, network_f, network_g,
                                    initial_weights_g=np.full(network_g.n_neurons, 0.5))
    before = weights_of(controller)
    state, reference = good_inputs('theorem2')
    reference = reference.copy()
    reference[0, 2] = 1e308
    with pytest.raises(NonFiniteInput):
        controller.step(0.0, 0.01, state, reference)
    for old, new in zip(before, weights_of(controller)):
        np.testing.assert_array_equal(old, new)


@pytest.mark.parametrize('outputs', [None, 3])
@pytest.mark.parametrize('gain, leak', [(2.0, 0.0), (2.0, 0.3), ('vector', 0.0)])
def test_network_weights_step_is_the_update_law(outputs, gain, leak):
    # W' = -F (phi s^T + c (W - W0)) by forward Euler, on every path (scaled phi, whole W).
    network = RBFNetwork.random(20, [-1.0, -1.0], [1.0, 1.0], 0.6, seed=4)
    rng = np.random.default_rng(4)
    shape = (20,) if outputs is None else (20, outputs)
    initial = rng.normal(size=shape)
    weights = NetworkWeights(network, initial)
    diagonal = rng.uniform(1.0, 3.0, 20) if gain == 'vector' else np.full(20, gain)
    weights.set_gain(diagonal)
    expected = initial.copy()
    for k in range(50):
        x = rng.uniform(-1.0, 1.0, 2)
        products = weights.evaluate(x)
        phi = network.basis(x).copy()
        np.testing.assert_allclose(products[:-1], phi @ expected, rtol=1e-12, atol=1e-12)
        assert products[-1] == pytest.approx(phi @ phi, rel=1e-12)
        signal = rng.normal() if outputs is None else rng.normal(size=outputs)
        norm = weights.update(signal if outputs is None else signal.tolist(), leak, 0.01,
                              products)
        scale = diagonal if outputs is None else diagonal[:, np.newaxis]
        expected = expected - 0.01 * scale * (np.multiply.outer(phi, signal)
                                              + leak * (expected - initial))
        np.testing.assert_allclose(weights.weights, expected, rtol=1e-12, atol=1e-12)
        assert norm == pytest.approx(np.linalg.norm(expected), rel=1e-12)


def test_carried_weight_norm_stays_the_norm_of_the_weights():
    # The paper's law carries |W| from step to step (no product per tick): after many steps
    # it must still be the norm of the weights, to rounding.
    network, _, _, input_gain, gains = theorem1_setup(2)
    controller = Theorem1Controller(gains, network, input_gain)
    rng = np.random.default_rng(8)
    for k in range(20000):
        state = rng.uniform(-1.5, 1.5, 2)
        result = controller.step(0.001 * k, 0.001, state, np.array([[0.5, 0.0, 0.0]]))
    norm = dict(zip(controller.internal_names, result.internals))['weight_norm_f']
    assert norm == pytest.approx(np.linalg.norm(controller.weights), rel=1e-10)


def test_network_weights_refuse_a_non_finite_step_and_keep_w():
    network = RBFNetwork.random(10, [-1.0], [1.0], 0.5, seed=1)
    weights = NetworkWeights(network, np.ones(10))
    weights.set_gain(np.full(10, 1.0))
    products = weights.evaluate(np.array([0.2]))
    for signal in (math.inf, math.nan, 1e300):
        with pytest.raises(NonFiniteInput):
            weights.propose(signal, 0.0, 1.0, products)
        np.testing.assert_array_equal(weights.weights, np.ones(10))
    assert weights.norm == pytest.approx(math.sqrt(10.0))


@pytest.mark.parametrize('law', LAWS)
def test_reset_and_weights_are_copies(law):
    controller = make(law)
    initial = weights_of(controller)
    state, reference = good_inputs(law)
    for k in range(5):
        controller.step(0.01 * k, 0.01, state, reference)
    changed = weights_of(controller)
    assert any(not np.array_equal(a, b) for a, b in zip(initial, changed))
    exposed = controller.weights
    for array in (exposed if isinstance(exposed, tuple) else (exposed,)):
        array[...] = 1e9
    for a, b in zip(changed, weights_of(controller)):
        np.testing.assert_array_equal(a, b)
    controller.reset()
    for a, b in zip(initial, weights_of(controller)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize('law', LAWS)
def test_set_gains_swaps_and_rejects_structural_changes(law):
    controller = make(law)
    new = dataclasses.replace(controller.gains, kv=7.0)
    controller.set_gains(new)
    assert controller.gains is new
    wrong_length = {'theorem1': 'adaptation_gain', 'theorem2': 'adaptation_gain_f',
                    'theorem3': 'adaptation_gain'}[law]
    with pytest.raises(ValueError, match='entries'):
        controller.set_gains(dataclasses.replace(new, **{wrong_length: (1.0, 2.0)}))
    order_change = {'lambdas': (15.0, 10.0)} if law != 'theorem3' else {
        'lambdas': (1.0, 2.0, 3.0), 'kv': 5.0}
    with pytest.raises(ValueError, match='cannot change'):
        controller.set_gains(dataclasses.replace(new, **order_change))
    assert controller.gains is new
    with pytest.raises(ValueError):
        controller.set_gains(object())


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('field, value, message', [
    ('kv', -1.0, r'kv must be a finite number > 0 \(got -1.0\)'),
    ('kv', float('nan'), 'kv must be a finite number > 0'),
    ('adaptation_gain', 0.0, 'must be a finite number > 0'),
    ('effort_min', 3.0, 'effort_min must be < effort_max'),
    ('robust_modification', 'leaky', "one of 'none', 'sigma', 'e_modification'"),
    ('sigma', -0.1, 'sigma must be a finite number >= 0'),
])
def test_gains_validation_says_what_is_allowed(law, field, value, message):
    gains = make(law).gains
    if law == 'theorem2' and field == 'adaptation_gain':
        field = 'adaptation_gain_g'
    changes = {field: value}
    if field == 'effort_min':
        changes['effort_max'] = 2.0
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(gains, **changes)


def test_gains_are_frozen_and_normalised():
    gains = Theorem1Gains(20, [15], [1, 2, 3])
    assert gains.lambdas == (15.0,) and gains.adaptation_gain == (1.0, 2.0, 3.0)
    assert gains == Theorem1Gains(20.0, (15.0,), (1.0, 2.0, 3.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        gains.kv = 3.0
    with pytest.raises(ValueError, match='open left half plane'):
        Theorem1Gains(20.0, (-1.0,), 1.0)
    with pytest.raises(ValueError, match="one of 'discrete_safe', 'paper'"):
        Theorem2Gains(20.0, (15.0,), 1.0, 1.0, 1.0, projection='exact')
    with pytest.raises(ValueError, match='g_lower must be a finite number > 0'):
        Theorem2Gains(20.0, (15.0,), 1.0, 1.0, 0.0)


# ------------------------------------------------------------------- robust modification


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('kind', ['sigma', 'e_modification'])
def test_robust_modification_one_step(law, kind):
    """W' = -F (phi r + c (W - W0)) with c = sigma or sigma |r|."""
    plain = make(law)
    robust = make(law, robust_modification=kind, sigma=0.5)
    state, reference = good_inputs(law)
    w0 = weights_of(plain)[0]
    plain.step(0.0, 0.01, state, reference)
    w_plain = weights_of(plain)[0]
    robust.step(0.0, 0.01, state, reference)
    np.testing.assert_allclose(weights_of(robust)[0], w_plain)  # W = W0: no leakage yet
    plain.step(0.01, 0.01, state, reference)
    result = robust.step(0.01, 0.01, state, reference)
    values = dict(zip(robust.internal_names, result.internals))
    r_norm = abs(values['r']) if law != 'theorem3' else math.hypot(values['r_1'], values['r_2'])
    c = 0.5 if kind == 'sigma' else 0.5 * r_norm
    gain = 10.0 if law != 'theorem2' else 5.0
    leak = -0.01 * gain * c * (w_plain - w0)
    np.testing.assert_allclose(weights_of(robust)[0] - weights_of(plain)[0], leak, rtol=1e-6,
                               atol=1e-12)


def saturated_plant_run(law, kind, duration):
    """
    Run a stable plant with a disturbance beyond the actuator's authority, reference 0.

    Plant per axis: y'' = -y - 2 y' + u + d with |u| <= 1 and d = 3 + 0.5 sin t. The loop
    cannot reach the reference, so r stays away from 0 and the paper's update integrates
    phi r forever (the weights drift), while sigma- and e-modification keep them bounded.
    """
    changes = {'effort_min': -1.0, 'effort_max': 1.0}
    if kind != 'none':
        changes.update(robust_modification=kind, sigma=0.2)
    controller = make(law, **changes)
    axes = 2 if law == 'theorem3' else 1
    a = np.zeros((2 * axes, 2 * axes))
    a[:axes, axes:] = np.eye(axes)
    a[axes:, :axes] = -np.eye(axes)
    a[axes:, axes:] = -2.0 * np.eye(axes)
    dt = 0.02
    block = np.zeros((3 * axes, 3 * axes))
    block[:2 * axes, :2 * axes] = a
    block[axes:2 * axes, 2 * axes:] = np.eye(axes)
    transition = scipy.linalg.expm(block * dt)
    a_d, b_d = transition[:2 * axes, :2 * axes], transition[:2 * axes, 2 * axes:]
    x = np.zeros(2 * axes)
    reference = np.zeros((axes, 3))
    norms = []
    for k in range(int(round(duration / dt))):
        t = k * dt
        result = controller.step(t, dt, x, reference)
        x = a_d @ x + b_d @ (result.effort + 3.0 + 0.5 * math.sin(t))
        assert np.abs(x).max() < 10.0  # the plant itself stays bounded
        norms.append(np.linalg.norm(weights_of(controller)[0]))
    return np.array(norms)


@pytest.mark.parametrize('law', LAWS)
def test_robust_modification_bounds_weights_where_plain_law_drifts(law):
    norms = saturated_plant_run(law, 'none', 40.0)
    half = norms.size // 2
    assert norms[-1] > 1.7 * norms[half]  # linear drift: W grows without bound
    for kind in ('sigma', 'e_modification'):
        norms = saturated_plant_run(law, kind, 40.0)
        # Bounded: the second half reaches no higher than the first (transient included).
        assert norms[half:].max() <= 1.05 * norms[:half].max()
