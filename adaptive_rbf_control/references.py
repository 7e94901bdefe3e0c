"""
Reference trajectories with exact derivatives, vectorised over outputs.

``sample(t)`` returns an array (m, order + 1): row i holds output i's y_d, y_d', ...,
y_d^(order), the layout every controller's ``step`` takes. The laws need order n (SISO,
relative degree n) or 2 (MIMO).
"""

import math
from math import comb
from typing import Sequence

import numpy as np
from numpy.polynomial import polynomial


def _order(order: object) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f'order must be an integer >= 0 (got {order!r})')
    return int(order)


def _parameters(**named: object) -> tuple[int, dict[str, np.ndarray]]:
    """Broadcast scalar-or-sequence parameters to a common length m; check they are finite."""
    arrays = {}
    for name, value in named.items():
        array = np.array(value, dtype=float)
        if array.ndim > 1 or array.size == 0:
            raise ValueError(f'{name} must be a number or a 1-D sequence (got {value!r})')
        if not np.isfinite(array).all():
            raise ValueError(f'{name} must be finite (got {value!r})')
        arrays[name] = array.reshape(-1)
    try:
        size = np.broadcast_shapes(*(a.shape for a in arrays.values()))[0]
    except ValueError:
        lengths = {name: a.size for name, a in arrays.items()}
        raise ValueError(f'parameters must be scalars or sequences of one common length m '
                         f'(got lengths {lengths})') from None
    return size, {name: np.broadcast_to(a, (size,)).copy() for name, a in arrays.items()}


class Reference:
    """
    Base of the references: ``sample(t)`` into a preallocated (m, order + 1) array.

    Parameters
    ----------
    n_outputs : int
        Number of outputs m.
    order : int
        Highest derivative provided.

    """

    def __init__(self, n_outputs: int, order: int) -> None:
        self._order = _order(order)
        self._out = np.zeros((n_outputs, self._order + 1))

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs m (rows of a sample)."""
        return self._out.shape[0]

    @property
    def order(self) -> int:
        """Highest derivative (a sample has order + 1 columns)."""
        return self._order

    def sample(self, t: float) -> np.ndarray:
        """
        Return the reference and its derivatives at time t.

        Parameters
        ----------
        t : float
            Time (s), finite.

        Returns
        -------
        numpy.ndarray
            Shape (m, order + 1); an internal buffer overwritten by the next call.

        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f't must be finite (got {t})')
        self._fill(t, self._out)
        return self._out

    def _fill(self, t: float, out: np.ndarray) -> None:
        raise NotImplementedError


class SineReference(Reference):
    """
    y_d = offset + amplitude sin(2 pi frequency_hz t + phase), per output.

    Parameters
    ----------
    amplitude : float or sequence of float
        Amplitude (any finite value).
    frequency_hz : float or sequence of float
        Frequency (Hz, >= 0).
    phase : float or sequence of float
        Phase (rad).
    offset : float or sequence of float
        Offset added to y_d.
    order : int
        Highest derivative.

    Notes
    -----
    y_d^(k) = amplitude w^k sin(w t + phase + k pi / 2) for k >= 1, w = 2 pi frequency_hz.
    Example 1: amplitude 1, 1 Hz. Example 3: amplitude pi/6, frequency 1/pi Hz (2 rad/s),
    phases (0, pi/2) for z1d = (pi/6 sin 2t, pi/6 cos 2t).

    """

    def __init__(self, amplitude: float | Sequence[float], frequency_hz: float | Sequence[float],
                 phase: float | Sequence[float] = 0.0, offset: float | Sequence[float] = 0.0,
                 order: int = 2) -> None:
        size, p = _parameters(amplitude=amplitude, frequency_hz=frequency_hz, phase=phase,
                              offset=offset)
        if (p['frequency_hz'] < 0).any():
            raise ValueError(f'frequency_hz must be >= 0 (got {frequency_hz!r})')
        super().__init__(size, order)
        k = np.arange(self.order + 1)
        omega = 2.0 * np.pi * p['frequency_hz']
        scale = p['amplitude'][:, np.newaxis] * omega[:, np.newaxis] ** k
        shift = p['phase'][:, np.newaxis] + k * (np.pi / 2.0)
        # Per output (omega, offset, ((shift_k, scale_k), ...)) as Python floats: for a few
        # entries math.sin and one assignment cost less than five numpy calls.
        self._terms = [(w, offset, tuple(zip(shifts, scales))) for w, offset, shifts, scales
                       in zip(omega.tolist(), p['offset'].tolist(), shift.tolist(),
                              scale.tolist())]

    def _fill(self, t: float, out: np.ndarray) -> None:
        sin = math.sin
        rows = []
        for w, offset, columns in self._terms:
            angle = w * t
            row = [sin(angle + shift) * scale for shift, scale in columns]
            row[0] += offset
            rows.append(row)
        out[...] = rows


class ConstantReference(Reference):
    """
    A constant set point y_d = value (all derivatives 0).

    Parameters
    ----------
    value : float or sequence of float
        Set point per output.
    order : int
        Highest derivative.

    """

    def __init__(self, value: float | Sequence[float], order: int = 2) -> None:
        size, p = _parameters(value=value)
        super().__init__(size, order)
        self._out[:, 0] = p['value']

    def _fill(self, t: float, out: np.ndarray) -> None:
        """Nothing to do: the buffer holds the constant sample."""


class SmoothStepReference(Reference):
    """
    A smooth step from ``initial`` to ``final`` over [start_s, start_s + duration_s].

    Parameters
    ----------
    initial, final : float or sequence of float
        Levels before and after the step.
    start_s : float or sequence of float
        Start of the transition (s).
    duration_s : float or sequence of float
        Length of the transition (s, > 0).
    order : int
        Highest derivative.

    Notes
    -----
    With s = (t - start_s) / duration_s in [0, 1] and N = max(order, 2),

        y_d = initial + (final - initial) S_N(s),
        S_N(s) = s^(N+1) sum_(k=0..N) C(N+k, k) C(2N+1, N-k) (-s)^k,

    the polynomial of degree 2N + 1 whose derivatives 1..N vanish at both ends (N = 2: the
    minimum-jerk 10 s^3 - 15 s^4 + 6 s^5). So y_d is C^N, every derivative returned is
    continuous, and y_d^(k) = (final - initial) S_N^(k)(s) / duration_s^k inside the window,
    0 outside.

    """

    def __init__(self, initial: float | Sequence[float], final: float | Sequence[float],
                 start_s: float | Sequence[float], duration_s: float | Sequence[float],
                 order: int = 2) -> None:
        size, p = _parameters(initial=initial, final=final, start_s=start_s,
                              duration_s=duration_s)
        if not (p['duration_s'] > 0).all():
            raise ValueError(f'duration_s must be > 0 (got {duration_s!r})')
        super().__init__(size, order)
        n = max(self.order, 2)
        degree = 2 * n + 1
        coefficients = np.zeros(degree + 1)
        for k in range(n + 1):
            coefficients[n + 1 + k] = comb(n + k, k) * comb(2 * n + 1, n - k) * (-1) ** k
        # Row k: ascending coefficients of S_N^(k), padded to degree + 1.
        derivatives = np.zeros((self.order + 1, degree + 1))
        current = coefficients
        for k in range(self.order + 1):
            derivatives[k, :current.size] = current
            current = polynomial.polyder(current)
        self._derivatives_t = derivatives.T.copy()
        self._initial = p['initial']
        self._start = p['start_s']
        self._duration = p['duration_s']
        self._scale = ((p['final'] - p['initial'])[:, np.newaxis]
                       / self._duration[:, np.newaxis] ** np.arange(self.order + 1))
        self._final = p['final']
        self._s = np.empty(size)
        self._exponents = np.arange(degree + 1)
        self._powers = np.empty((size, degree + 1))

    def _fill(self, t: float, out: np.ndarray) -> None:
        s = self._s
        np.subtract(t, self._start, out=s)
        s /= self._duration
        np.clip(s, 0.0, 1.0, out=s)
        np.power(s[:, np.newaxis], self._exponents, out=self._powers)
        np.matmul(self._powers, self._derivatives_t, out=out)
        out *= self._scale
        out[:, 0] += self._initial
        # Exact values outside the window (no rounding of S_N(1) = 1 or S_N^(k)(1) = 0).
        before = t <= self._start
        after = t >= self._start + self._duration
        out[before | after, 1:] = 0.0
        out[before, 0] = self._initial[before]
        out[after, 0] = self._final[after]
