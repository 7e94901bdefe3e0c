"""Tests of the reference generators: exact derivatives against finite differences."""

import math

from adaptive_rbf_control.references import (
    ConstantReference, SineReference, SmoothStepReference)
import numpy as np
import pytest


def make(kind, order):
    if kind == 'sine':
        return SineReference(1.0, 1.0, order=order)
    if kind == 'sine_vector':
        return SineReference([math.pi / 6, 0.5], [1.0 / math.pi, 2.0], phase=[0.0, math.pi / 2],
                             offset=[0.0, 0.3], order=order)
    if kind == 'constant':
        return ConstantReference([0.5, -1.0], order=order)
    return SmoothStepReference([0.0, 1.0], [1.0, -2.0], [0.5, 0.2], [1.0, 2.0], order=order)


KINDS = ['sine', 'sine_vector', 'constant', 'smooth_step']
TIMES = [0.0, 0.31, 0.77, 1.13, 1.9, 2.6]


@pytest.mark.parametrize('order', [2, 3])
@pytest.mark.parametrize('kind', KINDS)
def test_derivatives_match_finite_differences(kind, order):
    reference = make(kind, order)
    h = 1e-5
    for t in TIMES:
        sample = reference.sample(t).copy()
        assert sample.shape == (reference.n_outputs, order + 1)
        ahead = reference.sample(t + h).copy()
        behind = reference.sample(t - h).copy()
        central = (ahead[:, :-1] - behind[:, :-1]) / (2.0 * h)
        scale = 1.0 + np.abs(sample[:, 1:])
        np.testing.assert_allclose(central / scale, sample[:, 1:] / scale, atol=1e-5)


def test_sine_values():
    reference = SineReference(2.0, 0.5, phase=0.1, offset=1.0, order=3)
    w = math.pi
    sample = reference.sample(0.4)
    np.testing.assert_allclose(sample[0], [1.0 + 2.0 * math.sin(w * 0.4 + 0.1),
                                           2.0 * w * math.cos(w * 0.4 + 0.1),
                                           -2.0 * w ** 2 * math.sin(w * 0.4 + 0.1),
                                           -2.0 * w ** 3 * math.cos(w * 0.4 + 0.1)])
    two_link = SineReference(math.pi / 6, 1.0 / math.pi, phase=[0.0, math.pi / 2])
    np.testing.assert_allclose(two_link.sample(0.3)[:, 0],
                               [math.pi / 6 * math.sin(0.6), math.pi / 6 * math.cos(0.6)])


@pytest.mark.parametrize('order', [0, 1, 2, 3, 4])
def test_smooth_step_ends_and_continuity(order):
    reference = SmoothStepReference(1.0, 3.0, 2.0, 0.5, order=order)
    np.testing.assert_array_equal(reference.sample(0.0)[0], [1.0] + [0.0] * order)
    np.testing.assert_array_equal(reference.sample(2.0)[0], [1.0] + [0.0] * order)
    np.testing.assert_array_equal(reference.sample(10.0)[0], [3.0] + [0.0] * order)
    assert reference.sample(2.25)[0, 0] == pytest.approx(2.0)  # symmetric about the middle
    # Every derivative returned is continuous at both ends of the window: the jump towards
    # the outside value shrinks with the distance to the edge (at least linearly).
    for edge, inward in ((2.0, 1.0), (2.5, -1.0)):
        outside = reference.sample(edge).copy()

        def jump(h):
            return np.abs(reference.sample(edge + inward * h) - outside).max()

        assert jump(1e-9) <= 1e-2 * jump(1e-6) + 1e-12


def test_smooth_step_order_two_is_minimum_jerk():
    reference = SmoothStepReference(0.0, 1.0, 0.0, 1.0, order=2)
    for s in (0.1, 0.5, 0.8):
        assert reference.sample(s)[0, 0] == pytest.approx(10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


def test_constant_and_buffer_reuse():
    reference = ConstantReference(0.5, order=3)
    assert reference.n_outputs == 1 and reference.order == 3
    first = reference.sample(0.0)
    np.testing.assert_array_equal(first, [[0.5, 0.0, 0.0, 0.0]])
    assert reference.sample(5.0) is first  # documented: the buffer is reused


@pytest.mark.parametrize('factory, message', [
    (lambda: SineReference(1.0, -1.0), 'frequency_hz must be >= 0'),
    (lambda: SineReference([1.0, 2.0], [1.0, 2.0, 3.0]), 'common length'),
    (lambda: SmoothStepReference(0.0, 1.0, 0.0, 0.0), 'duration_s must be > 0'),
    (lambda: ConstantReference(float('nan')), 'finite'),
    (lambda: ConstantReference(1.0, order=-1), 'order must be an integer >= 0'),
])
def test_invalid_parameters_say_why(factory, message):
    with pytest.raises(ValueError, match=message):
        factory()


def test_sample_rejects_non_finite_time():
    with pytest.raises(ValueError, match='finite'):
        SineReference(1.0, 1.0).sample(float('nan'))
