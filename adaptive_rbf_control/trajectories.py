"""
Sampling a ``trajectory_msgs/JointTrajectory`` at each control tick, as JTC interpolates it.

A :class:`Trajectory` holds the points of one message (times in integer ns from its start)
and the state before it; ``sample(t_ns, out)`` writes y_d, y_d', ..., y_d^(order) at the
instant t_ns into ``out`` (m, order + 1), the layout of ``references.Reference.sample``::

    before = (y_d, y_d_dot, y_d_ddot)                 # the state at the start instant
    trajectory = Trajectory(now_ns, [500_000_000, 1_000_000_000],
                            [([0.1, 0.2], [0.0, 0.0], []), ([0.3, 0.0], [0.0, 0.0], [])],
                            before, order=2)
    trajectory.sample(tick_ns, out)                   # out: np.empty((2, 3))

A message replacing the current one mid-way starts from the current one's sample at the
switch: ``Trajectory(switch_ns, ..., before=tuple(out[:, :3].T), ...)``.
"""

import bisect
import math
from typing import Optional, Sequence

import numpy as np

Fields = Sequence[Sequence[float]]

_NAMES = ('positions', 'velocities', 'accelerations', 'effort')
_COLUMNS = 6                      # coefficients of a quintic, the highest degree used
_NS = 1e-9                        # seconds per nanosecond
_State = tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]


def _integer(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f'{name} must be an integer number of nanoseconds (got {value!r})')
    return int(value)


def _fields(fields: Fields, m: Optional[int], name: str,
            required: int) -> tuple[int, list[Optional[np.ndarray]]]:
    """Check a point's fields; return m and (positions, velocities, accelerations, effort)."""
    if isinstance(fields, (str, bytes)) or not hasattr(fields, '__len__') or not (
            required <= len(fields) <= len(_NAMES)):
        raise ValueError(f'{name} must be a sequence of {required} to {len(_NAMES)} fields '
                         f'({", ".join(_NAMES)}), got {fields!r}')
    arrays: list[Optional[np.ndarray]] = [None] * len(_NAMES)
    for index, field in enumerate(fields):
        field_name = f'{name} {_NAMES[index]}'
        try:
            array = np.array(field, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f'{field_name} must be a sequence of numbers (got {field!r})') \
                from None
        if array.ndim != 1:
            raise ValueError(f'{field_name} must be a flat sequence of numbers (got {field!r})')
        if m is None:
            if array.size == 0:
                raise ValueError(f'{field_name} must not be empty')
            m = array.size
        if array.size == 0 and index >= required:
            continue
        if array.size != m:
            allowed = f'{m}' if index < required else f'{m} or 0'
            raise ValueError(f'{field_name} has length {array.size}, must be {allowed} '
                             f'(the number of joints)')
        if not np.isfinite(array).all():
            raise ValueError(f'{field_name} must be finite (got {field!r})')
        arrays[index] = array
    assert m is not None
    return m, arrays


def _coefficients(a: _State, b: _State, duration: float) -> np.ndarray:
    """Polynomial coefficients (m, 6) in the time since point a, JTC's choice of degree."""
    p_a, v_a, acc_a = a
    p_b, v_b, acc_b = b
    c = np.zeros((p_a.size, _COLUMNS))
    c[:, 0] = p_a
    if v_a is None or v_b is None:                   # linear
        c[:, 1] = (p_b - p_a) / duration
        return c
    c[:, 1] = v_a
    if acc_a is None or acc_b is None:               # cubic (Hermite)
        h = p_b - p_a - v_a * duration
        dv = (v_b - v_a) * duration
        c[:, 2] = (3.0 * h - dv) / duration ** 2
        c[:, 3] = (dv - 2.0 * h) / duration ** 3
        return c
    c[:, 2] = 0.5 * acc_a                            # quintic
    h = p_b - p_a - v_a * duration - 0.5 * acc_a * duration ** 2
    dv = (v_b - v_a - acc_a * duration) * duration
    da = (acc_b - acc_a) * duration ** 2
    c[:, 3] = (10.0 * h - 4.0 * dv + 0.5 * da) / duration ** 3
    c[:, 4] = (-15.0 * h + 7.0 * dv - da) / duration ** 4
    c[:, 5] = (6.0 * h - 3.0 * dv + 0.5 * da) / duration ** 5
    return c


class Trajectory:
    """
    A joint trajectory sampled by JTC's variable-degree spline, with the state before it.

    Parameters
    ----------
    start_ns : int
        The trajectory's start instant (ns); the points' times count from it.
    times_from_start_ns : sequence of int
        The points' ``time_from_start`` (ns), >= 0 and strictly increasing.
    points : sequence of Fields
        Per point (positions, velocities, accelerations[, effort]); positions of length m,
        the others of length m or empty. Effort is checked and ignored.
    before : Fields
        The state at ``start_ns``: positions and velocities of length m, accelerations of
        length m or empty (then zero where the first point has accelerations).
    order : int
        Highest derivative sampled, 1 to 3.

    Raises
    ------
    ValueError
        On lengths that disagree, times that are not integers or not strictly increasing,
        non-finite values or an order outside 1..3; the message names the field.

    Notes
    -----
    Between knots a (instant t_a) and b, with T = t_b - t_a and tau = t - t_a, each joint
    follows the polynomial of the lowest specification both knots share (JTC's rule):

    - positions only (linear): y = p_a + (p_b - p_a) tau / T;
    - velocities too (cubic Hermite): y = p_a + v_a tau + c2 tau^2 + c3 tau^3 with
      h = p_b - p_a - v_a T, c2 = (3 h - (v_b - v_a) T) / T^2,
      c3 = ((v_b - v_a) T - 2 h) / T^3;
    - accelerations too (quintic): y = p_a + v_a tau + a_a tau^2 / 2 + c3 tau^3 + c4 tau^4
      + c5 tau^5 with h = p_b - p_a - v_a T - a_a T^2 / 2, dv = v_b - v_a - a_a T,
      da = a_b - a_a: c3 = (10 h - 4 dv T + da T^2 / 2) / T^3,
      c4 = (-15 h + 7 dv T - da T^2) / T^4, c5 = (6 h - 3 dv T + da T^2 / 2) / T^5.

    Accelerations count only with velocities (a segment with accelerations but no velocities
    is linear; JTC has no branch for it). The derivatives are the polynomial's own (linear: the
    slope, then zero). The knots are the points at ``start_ns + time_from_start`` and, when
    the first is later than ``start_ns``, ``before`` at ``start_ns``. Each segment is the
    half-open interval [t_a, t_b). Before ``start_ns`` the sample is the one at ``start_ns``;
    from the last point on, its positions are held with zero derivatives.

    """

    def __init__(self, start_ns: int, times_from_start_ns: Sequence[int],
                 points: Sequence[Fields], before: Fields, order: int) -> None:
        """Check the message and keep its knots; coefficients are computed when first needed."""
        start = _integer(start_ns, 'start_ns')
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not (
                1 <= order <= 3):
            raise ValueError(f'order must be an integer from 1 to 3 (got {order!r})')
        times = [_integer(t, f'times_from_start_ns[{i}]')
                 for i, t in enumerate(times_from_start_ns)]
        if len(points) != len(times):
            raise ValueError(f'points ({len(points)}) and times_from_start_ns ({len(times)}) '
                             f'must have the same length')
        if not times:
            raise ValueError('a trajectory needs at least one point')
        if times[0] < 0:
            raise ValueError(f'times_from_start_ns[0] must be >= 0 (got {times[0]})')
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise ValueError(f'times_from_start_ns must be strictly increasing '
                                 f'(point {i}: {times[i]} after {times[i - 1]})')
        m, (p, v, a, _) = _fields(before, None, 'before', 2)
        states: list[_State] = []
        for i, point in enumerate(points):
            _, (p_i, v_i, a_i, _) = _fields(point, m, f'point {i}', 1)
            assert p_i is not None
            states.append((p_i, v_i, a_i))
        knots = [start + t for t in times]
        if times[0] > 0:
            # JTC's set_point_before_trajectory_msg: zero accelerations where point 0 has some.
            assert p is not None and v is not None
            if a is None and states[0][2] is not None:
                a = np.zeros(m)
            states.insert(0, (p, v, a))
            knots.insert(0, start)
        self._m = m
        self._order = int(order)
        self._start = start
        self._knots = knots
        self._states = states
        self._matrices: list[Optional[np.ndarray]] = [None] * len(knots)
        self._powers = np.empty(_COLUMNS)
        self._exponents = np.arange(_COLUMNS, dtype=float)
        # The current segment: [lo, hi), its matrix, whether it is the hold after the end.
        self._lo = 0
        self._hi = -1
        self._matrix = np.zeros(0)
        self._hold = False
        self._out: Optional[np.ndarray] = None
        self._flat = np.zeros(0)

    @property
    def end_ns(self) -> int:
        """Return the instant (ns) of the last point."""
        return self._knots[-1]

    def _derivatives(self, coefficients: np.ndarray) -> np.ndarray:
        """Stack the coefficients of y, y', ..., y^(order) as rows (m * (order + 1), 6)."""
        k_count = self._order + 1
        matrix = np.zeros((self._m, k_count, _COLUMNS))
        for k in range(k_count):
            for j in range(_COLUMNS - k):
                matrix[:, k, j] = coefficients[:, j + k] * (math.factorial(j + k)
                                                            / math.factorial(j))
        return matrix.reshape(self._m * k_count, _COLUMNS)

    def _select(self, t_ns: int) -> None:
        """Make the segment holding t_ns (>= start) the current one."""
        knots = self._knots
        index = bisect.bisect_right(knots, t_ns) - 1
        last = len(knots) - 1
        matrix = self._matrices[index]
        if matrix is None:
            if index == last:
                held = np.zeros((self._m, _COLUMNS))
                held[:, 0] = self._states[last][0]
                matrix = self._derivatives(held)
            else:
                duration = (knots[index + 1] - knots[index]) * _NS
                matrix = self._derivatives(_coefficients(
                    self._states[index], self._states[index + 1], duration))
            self._matrices[index] = matrix
        self._matrix = matrix
        self._lo = knots[index]
        self._hi = knots[index + 1] if index < last else math.inf
        self._hold = index == last

    def sample(self, t_ns: int, out: np.ndarray) -> np.ndarray:
        """
        Write y_d^(k)(t) for k = 0..order into out[:, k] (out shape (m, order+1)); return out.

        For t before start_ns, the value at start_ns (the 'before' state). After the end, the
        last point held.

        Parameters
        ----------
        t_ns : int
            The instant (ns), on the clock of ``start_ns``.
        out : numpy.ndarray
            Float array (m, order + 1) written in place.

        Returns
        -------
        numpy.ndarray
            ``out``.

        """
        if t_ns < self._start:
            t_ns = self._start
        if not self._lo <= t_ns < self._hi:
            self._select(t_ns)
        tau = 0.0 if self._hold else (t_ns - self._lo) * _NS
        powers = np.power(tau, self._exponents, out=self._powers)
        if out is not self._out:
            if out.shape != (self._m, self._order + 1):
                raise ValueError(f'out has shape {out.shape}, must be '
                                 f'{(self._m, self._order + 1)}')
            self._out = out
            if out.flags.c_contiguous and out.dtype == np.float64:
                self._flat = out.reshape(-1)
            else:
                self._flat = np.zeros(0)
        if self._flat.size:
            np.dot(self._matrix, powers, out=self._flat)
        else:
            out[...] = np.dot(self._matrix, powers).reshape(out.shape)
        return out
