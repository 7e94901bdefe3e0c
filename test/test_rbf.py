"""Tests of the Gaussian RBF network against the direct formula."""

from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np
import pytest


def direct_basis(x, centres, widths_nd, normalised):
    """phi_i = exp(-sum_k (x_k - c_ik)^2 / (2 sigma_ik^2)), by the plain formula."""
    phi = np.exp(-np.sum((x[np.newaxis, :] - centres) ** 2 / (2.0 * widths_nd ** 2), axis=1))
    return phi / phi.sum() if normalised else phi


CENTRES = np.random.default_rng(7).uniform(-1.0, 1.0, size=(12, 3))
WIDTH_CASES = {
    'scalar': (0.7, np.full((12, 3), 0.7)),
    'per_neuron': (np.linspace(0.3, 1.2, 12), np.repeat(np.linspace(0.3, 1.2, 12)[:, None], 3,
                                                        axis=1)),
    'per_neuron_column': (np.linspace(0.3, 1.2, 12)[:, None],
                          np.repeat(np.linspace(0.3, 1.2, 12)[:, None], 3, axis=1)),
    'per_dimension': (np.array([0.4, 0.9, 1.5]), np.tile([0.4, 0.9, 1.5], (12, 1))),
    'per_dimension_row': (np.array([[0.4, 0.9, 1.5]]), np.tile([0.4, 0.9, 1.5], (12, 1))),
}


@pytest.mark.parametrize('normalised', [False, True])
@pytest.mark.parametrize('case', sorted(WIDTH_CASES))
def test_basis_matches_direct_formula(case, normalised):
    widths, widths_nd = WIDTH_CASES[case]
    net = RBFNetwork(CENTRES, widths, normalised=normalised)
    for x in np.random.default_rng(1).uniform(-2.0, 2.0, size=(20, 3)):
        np.testing.assert_allclose(net.basis(x), direct_basis(x, CENTRES, widths_nd, normalised),
                                   rtol=1e-10, atol=1e-14)


def test_batch_equals_single_and_output_shapes():
    net = RBFNetwork(CENTRES, 0.6)
    xs = np.random.default_rng(2).uniform(-1.0, 1.0, size=(5, 3))
    batch = net.basis(xs)
    assert batch.shape == (5, 12)
    for row, x in zip(batch, xs):
        np.testing.assert_allclose(row, net.basis(x), rtol=1e-12)
    w = np.arange(12.0)
    w_matrix = np.arange(24.0).reshape(12, 2)
    value = net.output(w, xs[0])
    assert isinstance(value, float)
    assert value == pytest.approx(float(w @ direct_basis(xs[0], CENTRES, np.full((12, 3), 0.6),
                                                         False)))
    assert net.output(w_matrix, xs[0]).shape == (2,)
    np.testing.assert_allclose(net.output(w_matrix, xs[0]), w_matrix.T @ net.basis(xs[0]))
    assert net.output(w, xs).shape == (5,)
    assert net.output(w_matrix, xs).shape == (5, 2)


def test_out_buffer_and_internal_buffer_reuse():
    net = RBFNetwork(CENTRES, 0.6)
    out = np.empty(12)
    result = net.basis(np.zeros(3), out=out)
    assert result is out
    first = net.basis(np.zeros(3))
    second = net.basis(np.ones(3))
    assert first is second  # the documented internal buffer


def test_normalised_far_from_centres_stays_a_partition_of_unity():
    net = RBFNetwork(CENTRES, 0.05, normalised=True)
    phi = net.basis(np.array([50.0, -40.0, 30.0]))
    assert np.isfinite(phi).all()
    assert phi.sum() == pytest.approx(1.0)
    raw = RBFNetwork(CENTRES, 0.05).basis(np.array([50.0, -40.0, 30.0]))
    assert raw.max() == 0.0  # all underflow without the normalisation


def test_random_is_reproducible_and_inside_the_box():
    a = RBFNetwork.random(30, [0.0, -1.0], [1.0, 2.0], 0.3, seed=11)
    b = RBFNetwork.random(30, [0.0, -1.0], [1.0, 2.0], 0.3, seed=11)
    c = RBFNetwork.random(30, [0.0, -1.0], [1.0, 2.0], 0.3, seed=12)
    np.testing.assert_array_equal(a.centres, b.centres)
    assert not np.array_equal(a.centres, c.centres)
    assert a.n_neurons == 30 and a.n_inputs == 2
    assert (a.centres >= [0.0, -1.0]).all() and (a.centres <= [1.0, 2.0]).all()
    scalar_box = RBFNetwork.random(4, 0.0, 1.0, 0.3, seed=1, n_inputs=3)
    assert scalar_box.n_inputs == 3


def test_equal_widths_are_not_ambiguous_when_n_equals_d():
    centres = np.eye(2)
    net = RBFNetwork(centres, [0.5, 0.5])
    np.testing.assert_allclose(net.basis(np.zeros(2)), np.exp(-1.0 / (2 * 0.25)) * np.ones(2))


@pytest.mark.parametrize('centres, widths, message', [
    (np.zeros(3), 1.0, '2-D'),
    (np.zeros((3, 2)), 0.0, 'widths'),
    (np.zeros((3, 2)), -1.0, 'widths'),
    (np.zeros((3, 2)), [1.0, 2.0, 3.0, 4.0], 'shape'),
    (np.zeros((2, 2)), [1.0, 2.0], 'ambiguous'),
    (np.full((2, 2), np.nan), 1.0, 'finite'),
])
def test_invalid_construction_says_why(centres, widths, message):
    with pytest.raises(ValueError, match=message):
        RBFNetwork(centres, widths)


def test_random_needs_dimension_for_scalar_bounds():
    with pytest.raises(ValueError, match='n_inputs'):
        RBFNetwork.random(3, 0.0, 1.0, 0.5, seed=0)
    with pytest.raises(ValueError, match='low < high'):
        RBFNetwork.random(3, [1.0], [0.0], 0.5, seed=0)


def test_wrong_input_shapes_raise():
    net = RBFNetwork(CENTRES, 0.6)
    with pytest.raises(ValueError, match='shape'):
        net.basis(np.zeros(2))
    with pytest.raises(ValueError, match='weights'):
        net.output(np.zeros(5), np.zeros(3))
