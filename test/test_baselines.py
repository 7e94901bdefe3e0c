"""Tests of the PID and LQR baselines and of the linearisation helper."""

import dataclasses
import math

from adaptive_rbf_control.baselines import (
    linearise, lqr_gain, LQRController, PIDController, PIDGains, zoh_discretise)
from adaptive_rbf_control.laws import NonFiniteInput
import numpy as np
import pytest
import scipy.linalg

DOUBLE_INTEGRATOR = (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]))


# ------------------------------------------------------------------------------------ PID


def test_pid_one_step_by_hand():
    controller = PIDController(PIDGains(kp=2.0, ki=3.0, kd=0.5))
    result = controller.step(0.0, 0.1, [0.2, -0.4], [[1.0, 0.5, 0.0]])
    e, e_dot = 0.8, 0.9
    assert result.effort[0] == pytest.approx(2.0 * e + 0.5 * e_dot)
    np.testing.assert_allclose(controller.integral, [0.1 * 3.0 * e])
    values = dict(zip(controller.internal_names, result.internals))
    assert controller.internal_names == ('e', 'e_dot', 'integral', 'u_unsat')
    assert values['e'] == pytest.approx(e) and values['e_dot'] == pytest.approx(e_dot)
    result = controller.step(0.1, 0.1, [0.2, -0.4], [[1.0, 0.5, 0.0]])
    assert result.effort[0] == pytest.approx(2.0 * e + 0.5 * e_dot + 0.1 * 3.0 * e)


def test_pid_has_no_derivative_kick_on_a_set_point_step():
    controller = PIDController(PIDGains(kp=2.0, ki=0.0, kd=5.0))
    before = controller.step(0.0, 0.01, [0.0, 0.0], [[0.0, 0.0]]).effort[0]
    after = controller.step(0.01, 0.01, [0.0, 0.0], [[1.0, 0.0]]).effort[0]
    assert after - before == pytest.approx(2.0)  # kp only: e' comes from the state


@pytest.mark.parametrize('anti_windup', ['back_calculation', 'clamping'])
def test_pid_anti_windup_keeps_the_integral_bounded(anti_windup):
    """A plant y'' = -y - 2 y' + u, |u| <= 1, cannot reach y_d = 3: no integral wind-up."""
    gains = PIDGains(kp=2.0, ki=1.0, kd=0.5, effort_min=-1.0, effort_max=1.0,
                     anti_windup=anti_windup, tracking_time=0.5)
    controller = PIDController(gains)
    a = np.array([[0.0, 1.0], [-1.0, -2.0]])
    b = np.array([[0.0], [1.0]])
    dt = 0.01
    a_d, b_d = zoh_discretise(a, b, dt)
    x = np.zeros(2)
    integrals, outputs, naive = [], [], 0.0
    for k in range(3000):
        target = 3.0 if k < 2000 else 0.5
        result = controller.step(k * dt, dt, x, [[target, 0.0]])
        naive += dt * 1.0 * (target - x[0])
        integrals.append(controller.integral[0])
        outputs.append(x[0])
        x = a_d @ x + b_d @ result.effort
    integrals = np.array(integrals)
    assert naive > 30.0  # what a plain integrator would hold after 20 s
    assert np.abs(integrals).max() < 5.0
    assert np.abs(integrals[1000:2000]).max() <= np.abs(integrals[:1000]).max() + 1e-9
    # It recovers at once when the reference becomes reachable again.
    assert abs(outputs[-1] - 0.5) < 0.02


def test_pid_back_calculation_step_does_not_overshoot_with_short_tracking_time():
    gains = PIDGains(kp=0.0, ki=0.0, kd=0.0, effort_min=-1.0, effort_max=1.0,
                     tracking_time=1e-4)
    controller = PIDController(gains)
    controller._integral[...] = 5.0  # wound up from before
    controller.step(0.0, 0.01, [0.0, 0.0], [[0.0, 0.0]])
    assert controller.integral[0] == pytest.approx(1.0)  # pulled exactly to the limit


def test_pid_per_axis_mimo_and_output_index():
    gains = PIDGains(kp=(1.0, 10.0), ki=0.0, kd=(0.0, 1.0))
    controller = PIDController(gains)
    assert controller.n_outputs == 2
    assert controller.internal_names[:2] == ('e_1', 'e_2')
    result = controller.step(0.0, 0.01, [0.1, 0.2, 0.3, 0.4], [[1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(result.effort, [0.9, 10.0 * 0.8 + 1.0 * 0.6])
    # MEMS-like physical state (Q, gap, gap'): output at index 1, its rate at 2.
    mems = PIDController(PIDGains(kp=1.0, ki=0.0, kd=1.0), output_index=(1,))
    result = mems.step(0.0, 0.01, [10.0, 0.4, 0.1], [[0.5, 0.0]])
    assert result.effort[0] == pytest.approx(0.1 - 0.1)


def test_pid_set_gains_is_bumpless_and_validated():
    controller = PIDController(PIDGains(kp=1.0, ki=2.0, kd=0.0))
    for k in range(10):
        controller.step(0.01 * k, 0.01, [0.0, 0.0], [[1.0, 0.0]])
    integral = controller.integral.copy()
    controller.set_gains(PIDGains(kp=1.0, ki=20.0, kd=0.0))
    np.testing.assert_array_equal(controller.integral, integral)
    with pytest.raises(ValueError, match='axes'):
        controller.set_gains(PIDGains(kp=(1.0, 2.0), ki=0.0, kd=0.0))
    with pytest.raises(ValueError, match='kp must be a finite number >= 0'):
        PIDGains(kp=-1.0, ki=0.0, kd=0.0)
    with pytest.raises(ValueError, match="one of 'back_calculation', 'clamping'"):
        PIDGains(kp=1.0, ki=0.0, kd=0.0, anti_windup='none')
    with pytest.raises(ValueError, match='effort_min must be < effort_max'):
        PIDGains(kp=1.0, ki=0.0, kd=0.0, effort_min=1.0, effort_max=1.0)
    controller.reset()
    np.testing.assert_array_equal(controller.integral, [0.0])


@pytest.mark.parametrize('bad', ['state', 'reference', 'dt'])
def test_pid_non_finite_input_keeps_the_integral(bad):
    controller = PIDController(PIDGains(kp=1.0, ki=2.0, kd=0.0))
    controller.step(0.0, 0.01, [0.0, 0.0], [[1.0, 0.0]])
    integral = controller.integral
    state, reference, dt = [0.0, 0.0], [[1.0, 0.0]], 0.01
    if bad == 'state':
        state = [np.nan, 0.0]
    elif bad == 'reference':
        reference = [[np.inf, 0.0]]
    else:
        dt = 0.0
    with pytest.raises(NonFiniteInput):
        controller.step(0.01, dt, state, reference)
    np.testing.assert_array_equal(controller.integral, integral)


# ------------------------------------------------------------------------------------ LQR


def test_lqr_continuous_double_integrator_matches_analytic_gain():
    """Q = I, R = 1: P = [[sqrt 3, 1], [1, sqrt 3]] and K = [1, sqrt 3]."""
    a, b = DOUBLE_INTEGRATOR
    design = lqr_gain(a, b, np.eye(2), 1.0)
    np.testing.assert_allclose(design.gain, [[1.0, math.sqrt(3.0)]], rtol=1e-9)
    np.testing.assert_allclose(design.riccati, [[math.sqrt(3.0), 1.0], [1.0, math.sqrt(3.0)]],
                               rtol=1e-9)
    assert (design.closed_loop_eigenvalues.real < 0).all()
    assert design.dt is None


def test_zoh_discretisation_of_the_double_integrator():
    a, b = DOUBLE_INTEGRATOR
    a_d, b_d = zoh_discretise(a, b, 0.1)
    np.testing.assert_allclose(a_d, [[1.0, 0.1], [0.0, 1.0]], atol=1e-14)
    np.testing.assert_allclose(b_d, [[0.005], [0.1]], atol=1e-14)


def test_lqr_discrete_matches_riccati_recursion_and_is_stable():
    a, b = DOUBLE_INTEGRATOR
    q, r, dt = np.diag([2.0, 0.5]), np.array([[0.3]]), 0.1
    design = lqr_gain(a, b, q, r, dt=dt)
    assert (np.abs(design.closed_loop_eigenvalues) < 1.0).all()
    a_d, b_d = zoh_discretise(a, b, dt)
    p = q.copy()
    for _ in range(5000):  # value iteration of the discrete Riccati equation
        k = np.linalg.solve(r + b_d.T @ p @ b_d, b_d.T @ p @ a_d)
        p = q + a_d.T @ p @ (a_d - b_d @ k)
    np.testing.assert_allclose(design.gain, k, rtol=1e-8)
    np.testing.assert_allclose(design.a_matrix, a_d)


def test_lqr_discrete_tends_to_continuous_for_small_dt():
    a, b = DOUBLE_INTEGRATOR
    design = lqr_gain(a, b, np.eye(2), 1.0, dt=1e-4)
    np.testing.assert_allclose(design.gain, [[1.0, math.sqrt(3.0)]], rtol=1e-3)


@pytest.mark.parametrize('a, b, q, r, message', [
    (np.eye(2), np.array([[1.0], [0.0]]), np.eye(2), 1.0, 'stabilis'),
    (DOUBLE_INTEGRATOR[0], DOUBLE_INTEGRATOR[1], np.eye(2), 0.0, 'R must be'),
    (DOUBLE_INTEGRATOR[0], DOUBLE_INTEGRATOR[1], -np.eye(2), 1.0, 'Q must be'),
    (DOUBLE_INTEGRATOR[0], np.ones((3, 1)), np.eye(2), 1.0, 'B must have shape'),
])
def test_lqr_design_rejects_bad_problems(a, b, q, r, message):
    with pytest.raises(ValueError, match=message):
        lqr_gain(a, b, q, r)


def test_lqr_controller_tracks_and_builds_x_ref_from_the_reference():
    a, b = DOUBLE_INTEGRATOR
    controller = LQRController.design(a, b, np.eye(2), 1.0, x_eq=[0.0, 0.0], u_eq=[0.0])
    assert controller.internal_names == ('e', 'u_unsat')
    assert controller.order == 1
    result = controller.step(0.0, 0.01, [0.2, 0.1], [[1.0, 0.5, 0.0]])
    k = controller.gain
    expected = -k @ (np.array([0.2, 0.1]) - np.array([1.0, 0.5]))
    np.testing.assert_allclose(result.effort, expected)
    values = dict(zip(controller.internal_names, result.internals))
    assert values['e'] == pytest.approx(0.8)
    # Closed loop on x'' = u: converges to the set point.
    a_d, b_d = zoh_discretise(a, b, 0.01)
    x = np.zeros(2)
    for step in range(1500):
        x = a_d @ x + b_d @ controller.step(step * 0.01, 0.01, x, [[1.0, 0.0]]).effort
    np.testing.assert_allclose(x, [1.0, 0.0], atol=1e-3)


def test_lqr_reference_map_and_output_index_hold_other_states_at_equilibrium():
    gain = np.array([[1.0, 2.0, 3.0]])
    x_eq, u_eq = [10.0, 0.5, 0.0], [0.05]
    by_index = LQRController(gain, x_eq, u_eq, output_index=(1,))
    by_map = LQRController(gain, x_eq, u_eq, reference_map=[None, (0, 0), (0, 1)])
    state = np.array([9.0, 0.4, 0.2])
    reference = np.array([[0.6, 0.1, 0.0]])
    x_ref = np.array([10.0, 0.6, 0.1])
    expected = 0.05 - gain @ (state - x_ref)
    for controller in (by_index, by_map):
        result = controller.step(0.0, 0.01, state, reference)
        np.testing.assert_allclose(result.effort, expected)
        assert result.internals[0] == pytest.approx(0.2)
    mimo = LQRController(np.ones((2, 4)), np.zeros(4), np.zeros(2), n_outputs=2)
    assert mimo.internal_names == ('e_1', 'e_2', 'u_unsat_1', 'u_unsat_2')
    with pytest.raises(ValueError, match='no state for output 0'):
        LQRController(gain, x_eq, u_eq, reference_map=[None, (0, 1), None])


def test_lqr_effort_limits_and_non_finite_input():
    controller = LQRController([[10.0, 10.0]], [0.0, 0.0], [0.0], effort_min=-1.0,
                               effort_max=1.0)
    result = controller.step(0.0, 0.01, [1.0, 0.0], [[0.0, 0.0]])
    assert result.effort[0] == -1.0 and result.internals[1] == pytest.approx(-10.0)
    with pytest.raises(NonFiniteInput):
        controller.step(0.0, 0.01, [np.nan, 0.0], [[0.0, 0.0]])
    with pytest.raises(NonFiniteInput):
        controller.step(0.0, -1.0, [0.0, 0.0], [[0.0, 0.0]])


# ------------------------------------------------------------------------------ linearise


def test_linearise_matches_the_analytic_jacobian():
    def pendulum(x, u):
        return np.array([x[1], -math.sin(x[0]) + u[0] * math.cos(x[0]) - 0.1 * x[1]])

    a, b = linearise(pendulum, [0.3, 0.2], [0.5])
    np.testing.assert_allclose(a, [[0.0, 1.0], [-math.cos(0.3) - 0.5 * math.sin(0.3), -0.1]],
                               atol=1e-8)
    np.testing.assert_allclose(b, [[0.0], [math.cos(0.3)]], atol=1e-8)


def test_linearise_then_lqr_on_a_linear_plant_recovers_its_matrices():
    a_true = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]])
    b_true = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    a, b = linearise(lambda x, u: a_true @ x + b_true @ u, [1.0, -2.0, 3.0], [0.5, -0.5])
    np.testing.assert_allclose(a, a_true, atol=1e-7)
    np.testing.assert_allclose(b, b_true, atol=1e-7)
    design = lqr_gain(a, b, np.eye(3), np.eye(2), dt=0.05)
    assert (np.abs(design.closed_loop_eigenvalues) < 1.0).all()
    continuous = lqr_gain(a, b, np.eye(3), np.eye(2))
    residual = (a.T @ continuous.riccati + continuous.riccati @ a
                - continuous.riccati @ b @ b.T @ continuous.riccati + np.eye(3))
    np.testing.assert_allclose(residual, 0.0, atol=1e-8)
    assert scipy.linalg.norm(continuous.gain - b.T @ continuous.riccati) < 1e-9
    assert dataclasses.is_dataclass(continuous)
