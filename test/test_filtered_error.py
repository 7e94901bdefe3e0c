"""Tests of the Hurwitz check and of the filtered error (2) and its MIMO form."""

from adaptive_rbf_control.filtered_error import check_hurwitz, FilteredError, MimoFilteredError
import numpy as np
import pytest


@pytest.mark.parametrize('lambdas', [
    (15.0,), (0.01,), (15.0, 10.0), (1.0, 5.0), (3.0, 3.0, 1.0), (6.0, 11.0, 6.0),
    (4.0, 6.0, 4.0, 1.0),
])
def test_hurwitz_accepts(lambdas):
    roots = check_hurwitz(lambdas)
    assert roots.shape == (len(lambdas),)
    assert (roots.real < 0).all()


@pytest.mark.parametrize('lambdas, condition', [
    ((0.0,), 'l1 > 0'),
    ((-1.0,), 'l1 > 0'),
    ((1.0, 0.0), 'l1 > 0 and l2 > 0'),
    ((0.0, 1.0), 'l1 > 0 and l2 > 0'),  # s^2 + 1: roots on the imaginary axis
    ((1.0, -2.0), 'l1 > 0 and l2 > 0'),
    ((1.0, 1.0, 2.0), 'l1 l2 > l3'),  # all coefficients > 0 but l1 l2 < l3
    ((1.0, 1.0, 1.0), 'l1 l2 > l3'),  # l1 l2 = l3: a pair on the imaginary axis
])
def test_hurwitz_rejects_with_reason(lambdas, condition):
    with pytest.raises(ValueError) as info:
        check_hurwitz(lambdas)
    message = str(info.value)
    assert 'open left half plane' in message
    assert condition in message
    assert 'roots' in message


@pytest.mark.parametrize('lambdas', [(), (float('nan'),), (float('inf'), 1.0), 'ab'])
def test_hurwitz_rejects_malformed(lambdas):
    with pytest.raises(ValueError, match='n - 1 >= 1 finite numbers'):
        check_hurwitz(lambdas)


def test_hurwitz_agrees_with_roots_on_random_polynomials():
    rng = np.random.default_rng(3)
    for _ in range(300):
        lambdas = rng.uniform(-1.0, 4.0, size=rng.integers(1, 5))
        stable = (np.roots(np.concatenate(([1.0], lambdas))).real < -1e-9).all()
        unstable = (np.roots(np.concatenate(([1.0], lambdas))).real > 1e-9).any()
        if stable:
            check_hurwitz(lambdas)
        elif unstable:
            with pytest.raises(ValueError):
                check_hurwitz(lambdas)


@pytest.mark.parametrize('lambdas', [(15.0,), (15.0, 10.0), (3.0, 3.0, 1.0)])
def test_filtered_error_and_feedforward(lambdas):
    fe = FilteredError(lambdas)
    n = len(lambdas) + 1
    assert fe.order == n
    x = np.arange(1.0, n + 1)
    ref_row = np.linspace(0.5, 2.0, n + 1)
    e = fe.errors(x, ref_row)
    np.testing.assert_allclose(e, ref_row[:n] - x)
    # r = e^(n-1) + l1 e^(n-2) + ... + l_(n-1) e  (2)
    expected_r = e[n - 1] + sum(lam * e[n - 2 - j] for j, lam in enumerate(lambdas))
    assert fe.filtered(e) == pytest.approx(expected_r)
    # l1 e^(n-1) + ... + l_(n-1) e^(1)  (3)
    expected_ff = sum(lam * e[n - 1 - j] for j, lam in enumerate(lambdas))
    assert fe.feedforward(e) == pytest.approx(expected_ff)


def test_filtered_error_n2_by_hand():
    fe = FilteredError([15.0])
    e = fe.errors(np.array([0.2, -1.0]), np.array([0.5, 1.0, 3.0]))
    np.testing.assert_allclose(e, [0.3, 2.0])
    assert fe.filtered(e) == pytest.approx(2.0 + 15.0 * 0.3)
    assert fe.feedforward(e) == pytest.approx(15.0 * 2.0)


def test_filtered_error_rejects_non_hurwitz():
    with pytest.raises(ValueError, match='open left half plane'):
        FilteredError([1.0, -1.0])


def test_mimo_filtered_error():
    fe = MimoFilteredError([20.0, 10.0])
    z = np.array([0.1, 0.2, 0.3, 0.4])
    reference = np.array([[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]])
    e, e_dot = fe.errors(z, reference)
    np.testing.assert_allclose(e, [0.9, -1.2])
    np.testing.assert_allclose(e_dot, [1.7, -2.4])
    np.testing.assert_allclose(fe.filtered(e, e_dot), [1.7 + 18.0, -2.4 - 12.0])
    np.testing.assert_allclose(fe.feedforward(e_dot), [34.0, -24.0])
    assert MimoFilteredError(5.0, n_outputs=3).n_outputs == 3


@pytest.mark.parametrize('lambdas', [[0.0, 1.0], [-1.0], [float('nan')]])
def test_mimo_rejects_non_positive(lambdas):
    with pytest.raises(ValueError, match='> 0'):
        MimoFilteredError(lambdas)
