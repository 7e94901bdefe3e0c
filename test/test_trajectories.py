"""Tests of the JointTrajectory sampler against closed-form polynomials."""

from adaptive_rbf_control.trajectories import Trajectory

import numpy as np
from numpy.polynomial import polynomial

import pytest

S = 1_000_000_000                  # ns per second
START = 7 * S + 123                # an arbitrary start instant, not a round number

#: Per joint, coefficients (ascending powers of t - START in s) of a cubic and a quintic.
CUBIC = [[0.3, -0.5, 1.2, -0.4], [-1.0, 0.25, 0.0, 0.7]]
QUINTIC = [[0.1, 0.4, -0.6, 0.9, -0.35, 0.04], [1.0, 0.0, 0.5, -0.2, 0.0, 0.03]]


def exact(coefficients, t_ns, order):
    """Return y^(k)(t) of each joint's polynomial, k = 0..order, as (m, order + 1)."""
    t = (t_ns - START) / S
    result = np.zeros((len(coefficients), order + 1))
    for i, c in enumerate(coefficients):
        for k in range(order + 1):
            result[i, k] = polynomial.polyval(t, polynomial.polyder(c, k)) if k < len(c) \
                else 0.0
    return result


def state(coefficients, t_ns, fields):
    """Return the first `fields` derivatives of the polynomials at t_ns as point fields."""
    values = exact(coefficients, t_ns, 2)
    return tuple(values[:, k].tolist() for k in range(fields))


def sample(trajectory, t_ns, m=2, order=2):
    """Sample into a fresh NaN-filled array; return a copy."""
    return trajectory.sample(t_ns, np.full((m, order + 1), np.nan)).copy()


def close(actual, expected, atol=1e-9):
    """Assert equal to rounding."""
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=atol)


def times_inside(knots_s):
    """Instants (ns from START) at the knots and inside every segment."""
    result = []
    for a, b in zip(knots_s[:-1], knots_s[1:]):
        result += [round((a + f * (b - a)) * S) for f in (0.0, 0.1, 0.37, 0.5, 0.81, 0.999)]
    return result


def polynomial_trajectory(coefficients, fields, first_s, order):
    """Points (and the state before them) taken on one polynomial, uneven spacing."""
    knots = [first_s, first_s + 0.3, first_s + 1.0, first_s + 1.25, first_s + 2.0]
    points = [state(coefficients, START + round(t * S), fields) for t in knots]
    before = state(coefficients, START, max(fields, 2))
    trajectory = Trajectory(START, [round(t * S) for t in knots], points, before, order)
    return trajectory, [0.0] + knots if first_s > 0 else knots


@pytest.mark.parametrize('first_s', [0.0, 0.5])
@pytest.mark.parametrize('order', [1, 2, 3])
@pytest.mark.parametrize('coefficients, fields', [(CUBIC, 2), (QUINTIC, 3)],
                         ids=['cubic-from-p-v', 'quintic-from-p-v-a'])
def test_points_on_one_polynomial_reproduce_it(coefficients, fields, order, first_s):
    """Points on one cubic (p, v) or quintic (p, v, a): every segment is it, derivatives too."""
    trajectory, knots = polynomial_trajectory(coefficients, fields, first_s, order)
    for t in times_inside(knots):
        close(sample(trajectory, START + t, order=order),
              exact(coefficients, START + t, order))


def test_positions_only_are_linear_with_the_slope_as_velocity():
    """Positions only: piecewise linear, velocity the slope, higher derivatives zero."""
    knots = [0.0, 0.4, 1.0, 2.5]
    positions = [[0.0, 1.0], [0.8, 1.0], [-0.4, 2.0], [0.2, 0.5]]
    trajectory = Trajectory(START, [round(t * S) for t in knots], [(p,) for p in positions],
                            ([0.0, 1.0], [0.0, 0.0]), order=3)
    table = np.array(positions)
    for t in times_inside(knots):
        out = sample(trajectory, START + t, order=3)
        seconds = t / S
        segment = np.searchsorted(knots, seconds, side='right') - 1
        slope = (table[segment + 1] - table[segment]) / (knots[segment + 1] - knots[segment])
        expected = [np.interp(seconds, knots, table[:, i]) for i in range(2)]
        close(out[:, 0], expected)
        close(out[:, 1], slope)
        close(out[:, 2:], 0.0)


RANDOM = np.random.default_rng(3)


@pytest.mark.parametrize('fields', [2, 3])
def test_position_and_velocity_are_continuous_at_the_points(fields):
    """At each point its own values, and no jump from the segment before it."""
    times = [round(t * S) for t in (0.2, 0.5, 1.4, 1.5, 2.7)]
    points = [tuple(RANDOM.uniform(-1.0, 1.0, 2).tolist() for _ in range(fields))
              for _ in times]
    trajectory = Trajectory(START, times, points, ([0.0, 0.0], [0.0, 0.0]), order=2)
    for t, point in zip(times[:-1], points[:-1]):
        at = sample(trajectory, START + t)
        close(at[:, 0], point[0])
        close(at[:, 1], point[1])
        if fields == 3:
            close(at[:, 2], point[2])
        just_before = sample(trajectory, START + t - 1)
        close(just_before[:, :2], at[:, :2], atol=1e-4)


def hermite(p_a, v_a, p_b, v_b, duration, tau):
    """Value and first derivative of the cubic Hermite segment (closed form, basis polys)."""
    s = tau / duration
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, \
        s**3 - s**2
    d00, d10, d01, d11 = (6 * s**2 - 6 * s) / duration, 3 * s**2 - 4 * s + 1, \
        (-6 * s**2 + 6 * s) / duration, 3 * s**2 - 2 * s
    value = h00 * p_a + h10 * duration * v_a + h01 * p_b + h11 * duration * v_b
    return value, d00 * p_a + d10 * v_a + d01 * p_b + d11 * v_b


def test_segment_before_the_first_point_starts_from_before():
    """From the state at the start to point 0: the cubic Hermite segment."""
    before = ([0.2, -0.1], [0.5, 0.0])
    points = [([1.0, 0.3], [0.0, -0.2]), ([1.5, 0.3], [0.0, 0.0])]
    trajectory = Trajectory(START, [S // 2, 2 * S], points, before, order=1)
    close(sample(trajectory, START, order=1), np.array(before).T)
    for tau in (0.05, 0.25, 0.4999):
        value, velocity = hermite(np.array(before[0]), np.array(before[1]),
                                  np.array(points[0][0]), np.array(points[0][1]), 0.5, tau)
        out = sample(trajectory, START + round(tau * S), order=1)
        close(out[:, 0], value)
        close(out[:, 1], velocity)
    close(sample(trajectory, START + S // 2, order=1), np.array(points[0][:2]).T)


@pytest.mark.parametrize('accelerations', [[], [1.0, -2.0]])
def test_before_segment_is_quintic_when_the_first_point_has_accelerations(accelerations):
    """JTC zero-fills the state's accelerations when the first point has some."""
    before = ([0.0, 0.0], [0.5, -0.5], accelerations)
    point = ([1.0, 0.5], [0.0, 0.0], [0.0, 0.0])
    trajectory = Trajectory(START, [S], [point], before, order=2)
    at_start = sample(trajectory, START)
    close(at_start[:, 2], accelerations or [0.0, 0.0])
    close(sample(trajectory, START + S - 1)[:, :3], np.array(point).T, atol=1e-6)


def test_before_segment_is_linear_when_the_first_point_has_positions_only():
    """The state's velocity is then ignored, as by JTC's lowest common specification."""
    trajectory = Trajectory(START, [S // 4], [([1.0, -1.0],)], ([0.0, 0.0], [9.0, 9.0]), 2)
    close(sample(trajectory, START + S // 8), [[0.5, 4.0, 0.0], [-0.5, -4.0, 0.0]])


@pytest.mark.parametrize('fields', [1, 2, 3])
def test_holds_the_last_point_with_zero_derivatives_after_the_end(fields):
    """From the last point on: its positions, zero derivatives (even if it has velocities)."""
    last = ([0.7, -0.3], [0.4, 0.1], [1.0, 1.0])[:fields]
    points = [([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])[:fields], last]
    trajectory = Trajectory(START, [0, S], points, ([0.0, 0.0], [0.0, 0.0]), order=3)
    assert trajectory.end_ns == START + S
    for t in (START + S, START + S + 1, START + 10 * S, START + 10**8 * S):
        out = sample(trajectory, t, order=3)
        close(out[:, 0], last[0])
        close(out[:, 1:], 0.0)


@pytest.mark.parametrize('first', [0, S // 2])
def test_before_the_start_the_sample_at_the_start(first):
    """Before start_ns: the sample at start_ns (the state before, or point 0 at 0 s)."""
    before = ([0.2, 0.4], [1.0, -1.0], [0.5, 0.5])
    points = [([1.0, 0.0], [0.0, 0.0], [0.0, 0.0]), ([2.0, 1.0], [0.0, 0.0], [0.0, 0.0])]
    trajectory = Trajectory(START, [first, first + S], points, before, order=2)
    at_start = sample(trajectory, START)
    for t in (START - 1, START - S, 0):
        close(sample(trajectory, t), at_start)
    expected = np.array(before).T if first else np.array(points[0]).T
    close(at_start, expected)


@pytest.mark.parametrize('first', [0, S // 2])
def test_one_point_trajectory(first):
    """One point: a segment from the state before to it (if later than start), then held."""
    before = ([0.0, 1.0], [0.0, 0.0])
    point = ([1.0, 2.0], [0.0, 0.0])
    trajectory = Trajectory(START, [first], [point], before, order=2)
    assert trajectory.end_ns == START + first
    if first:
        close(sample(trajectory, START), [[0.0, 0.0, 24.0], [1.0, 0.0, 24.0]])
        close(sample(trajectory, START + first // 2)[:, 0], [0.5, 1.5])
    for t in (START + first, START + first + S):
        close(sample(trajectory, t), [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])


@pytest.mark.parametrize('fields', [2, 3])
def test_replacement_mid_way_is_continuous_and_goes_through_its_points(fields):
    """A new message from the current sample: no jump in p, v; then through its points."""
    first = Trajectory(START, [S, 2 * S],
                       [([1.0, -1.0], [0.5, 0.0], [0.0, 0.0])[:fields],
                        ([2.0, 0.0], [0.0, 0.0], [0.0, 0.0])[:fields]],
                       ([0.0, 0.0], [0.0, 0.0]), order=2)
    switch = START + 1_400_000_000
    current = sample(first, switch)
    times = [S // 2, S]
    points = [([0.0, 1.0], [-0.3, 0.2], [0.1, 0.0])[:fields],
              ([-1.0, 1.5], [0.0, 0.0], [0.0, 0.0])[:fields]]
    second = Trajectory(switch, times, points, tuple(current[:, :3].T), order=2)
    after = sample(second, switch)
    close(after[:, :2], current[:, :2])
    if fields == 3:
        close(after[:, 2], current[:, 2])
    close(sample(second, switch + 1)[:, :2], sample(first, switch - 1)[:, :2], atol=1e-5)
    for t, point in zip(times, points):
        out = sample(second, switch + t)
        close(out[:, 0], point[0])
        if t < times[-1]:
            close(out[:, 1], point[1])


@pytest.mark.parametrize('a, b, kind', [
    (([0.0], [1.0]), ([1.0],), 'linear'),
    (([0.0],), ([1.0], [1.0]), 'linear'),
    (([0.0], [], [2.0]), ([1.0], [], [0.0]), 'linear'),
    (([0.0], [1.0], [2.0]), ([1.0], [0.0]), 'cubic'),
    (([0.0], [1.0], [2.0]), ([1.0], [1.0], [0.0]), 'quintic'),
])
def test_mixed_points_use_their_lowest_common_specification(a, b, kind):
    """JTC: the lowest specification both share; accelerations count only with velocities."""
    trajectory = Trajectory(START, [0, S], [a, b], ([0.0], [0.0]), order=3)
    out = sample(trajectory, START + S // 4, m=1, order=3)[0]
    if kind == 'linear':
        close(out, [0.25, 1.0, 0.0, 0.0])
    elif kind == 'cubic':
        # p 0 -> 1, v 1 -> 0 over 1 s: y = t + t^2 - t^3
        close(out, [polynomial.polyval(0.25, polynomial.polyder([0, 1, 1, -1], k))
                    for k in range(4)])
    else:
        # p 0 -> 1, v 1 -> 1, a 2 -> 0 over 1 s: y = t + t^2 - 3 t^3 + 3 t^4 - t^5
        close(out, [polynomial.polyval(0.25, polynomial.polyder([0, 1, 1, -3, 3, -1], k))
                    for k in range(4)])


def test_sampling_out_of_order_and_into_any_layout():
    """The segment cache is right for any order of instants; a non-C out is written."""
    trajectory, knots = polynomial_trajectory(QUINTIC, 3, 0.5, 2)
    times = times_inside(knots)
    RANDOM.shuffle(times)
    fortran = np.zeros((2, 3), order='F')
    end = round(knots[-1] * S)
    for t in times + [end + 5, 0, end + 5]:
        result = trajectory.sample(START + t, fortran)
        assert result is fortran
        expected = exact(QUINTIC, START + min(t, end), 2)
        if t > end:
            expected[:, 1:] = 0.0
        close(result, expected)
    with pytest.raises(ValueError, match='shape'):
        trajectory.sample(START, np.zeros((3, 2)))


GOOD = {'start_ns': START, 'times_from_start_ns': [0, S],
        'points': [([0.0, 0.0], [0.0, 0.0]), ([1.0, 1.0], [0.0, 0.0])],
        'before': ([0.0, 0.0], [0.0, 0.0]), 'order': 2}


@pytest.mark.parametrize('change, message', [
    ({'start_ns': 1.5}, 'start_ns must be an integer'),
    ({'order': 0}, 'order must be an integer from 1 to 3'),
    ({'order': 4}, 'order must be an integer from 1 to 3'),
    ({'order': True}, 'order must be an integer'),
    ({'times_from_start_ns': [0, 0.5]}, r'times_from_start_ns\[1\] must be an integer'),
    ({'times_from_start_ns': [0]}, 'same length'),
    ({'times_from_start_ns': [], 'points': []}, 'at least one point'),
    ({'times_from_start_ns': [-1, S]}, 'must be >= 0'),
    ({'times_from_start_ns': [S, S]}, 'strictly increasing'),
    ({'times_from_start_ns': [S, 0]}, 'strictly increasing'),
    ({'before': ([0.0, 0.0],)}, 'before must be a sequence of 2 to 4 fields'),
    ({'before': ([], [])}, 'before positions must not be empty'),
    ({'before': ([0.0, 0.0], [])}, 'before velocities has length 0, must be 2'),
    ({'before': ([0.0, 0.0], [0.0, 0.0], [1.0])}, 'before accelerations has length 1'),
    ({'before': ([0.0, np.nan], [0.0, 0.0])}, 'before positions must be finite'),
    ({'points': [([0.0, 0.0],), ([1.0],)]}, 'point 1 positions has length 1, must be 2'),
    ({'points': [([0.0, 0.0],), ([],)]}, 'point 1 positions has length 0, must be 2'),
    ({'points': [([0.0, 0.0], [0.0]), ([1.0, 1.0],)]}, 'point 0 velocities has length 1'),
    ({'points': [([0.0, 0.0],), ([1.0, 1.0], [], [], [1.0, 2.0, 3.0])]},
     'point 1 effort has length 3, must be 2 or 0'),
    ({'points': [([0.0, 0.0],), ([1.0, np.inf],)]}, 'point 1 positions must be finite'),
    ({'points': [([0.0, 0.0],), ([0.0, 0.0], [np.nan, 0.0])]}, 'velocities must be finite'),
    ({'points': [([0.0, 0.0],), 'abc']}, 'point 1 must be a sequence of 1 to 4 fields'),
    ({'points': [([0.0, 0.0],), ([[1.0], [1.0]],)]}, 'point 1 positions must be a flat'),
    ({'points': [([0.0, 0.0],), (['a', 'b'],)]}, 'point 1 positions must be a sequence of'),
    ({'points': [([0.0, 0.0],), ()]}, 'point 1 must be a sequence of 1 to 4 fields'),
])
def test_bad_input_raises_naming_the_problem(change, message):
    """Each inconsistency raises ValueError naming the field."""
    with pytest.raises(ValueError, match=message):
        Trajectory(**{**GOOD, **change})


def test_good_input_is_accepted_with_numpy_types():
    """Accept integers and arrays of numpy for times, points, before and order."""
    trajectory = Trajectory(np.int64(START), np.array([0, S]), np.array(GOOD['points']),
                            np.zeros((2, 2)), np.int32(2))
    close(sample(trajectory, START + S), [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
