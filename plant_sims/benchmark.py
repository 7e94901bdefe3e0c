"""Example 1 of Kar and Behera (2009): the second-order SISO benchmark plant (43)."""

import math
from typing import Sequence

import numpy as np

from plant_sims.base import ArrayLike, finite_number, PlantModel, stacked_rows

_PI = math.pi
_THREE_PI = 3.0 * math.pi
_sin = math.sin


def _sinc(y: float) -> float:
    """
    Return sinc(y) = sin(pi y) / (pi y), 1 at y = 0 (the normalised sinc of np.sinc).

    Notes
    -----
    np.sinc on one float costs about 11 us against 0.2 us for this (timeit, Python 3.11,
    numpy 2.4); the simulator evaluates f four times per RK4 substep, so the scalar form is
    used. The quotient is exact enough near 0 because sin(pi y) ~ pi y there; only y == 0
    itself needs the limit. test_plants.py checks it against np.sinc.

    """
    if y == 0.0:
        return 1.0
    arg = math.pi * y
    return math.sin(arg) / arg


_SINC_SCALES = np.array([[4.0 * _PI], [_PI]])


def _sincs(states: np.ndarray) -> np.ndarray:
    """
    Return (sinc(4 x1), sinc(x2)) of states as columns (2, B), the doubles `_sinc` gives.

    Notes
    -----
    (4 pi) x1 rounds the same exact product as pi (4 x1), 4 x1 being exact. With z = (arg ==
    0) as 0.0 or 1.0, sin(arg) / (arg + z) + z is sin(arg) / arg where arg != 0 (adding 0.0
    changes no double there) and 0 / 1 + 1 = 1 where arg == 0, without a 0 / 0.

    """
    arg = _SINC_SCALES * states
    zero = arg == 0.0
    return np.sin(arg) / (arg + zero) + zero


class BenchmarkPlant(PlantModel):
    """
    The benchmark plant (43): x1' = x2, x2' = f(x) + g(x) u, y = x1 (dimensionless).

    Physical and controller coordinates coincide: x = (x1, x2); joint 'x' has position x1
    and velocity x2. Both f and g are bounded and g(x) >= 1 > 0 everywhere, so the model is
    valid for every finite state.

    Parameters
    ----------
    g_scale : float
        A factor on g, > 0 (a model mismatch; 1: the paper's plant).

    Notes
    -----
    Eq. (43):

        f(x) = 4 (sin(4 pi x1) / (pi x1)) (sin(pi x2) / (pi x2))^2
             = 16 sinc(4 x1) sinc(x2)^2,
        g(x) = 2 + sin(3 pi (x1 - 0.5)),

    with sinc(y) = sin(pi y) / (pi y), whose removable singularity at y = 0 takes the value 1,
    so f(0, x2) = 16 sinc(x2)^2 and f(x1, 0) = 16 sinc(4 x1). The paper gives no initial
    state; the default is the origin (y_d = sin(2 pi t) starts there too).

    """

    name = 'benchmark'
    state_names = ('x1', 'x2')
    state_units = ('1', '1')
    input_names = ('u',)
    input_units = ('1',)
    output_names = ('x',)
    joint_names = ('x',)
    relative_degree = 2
    output_index = (0,)

    def __init__(self, g_scale: float = 1.0) -> None:
        self.g_scale = finite_number('benchmark', 'g_scale', g_scale, positive=True)

    def _scaled(self, scale: float) -> 'BenchmarkPlant':
        """Return the plant with g times ``scale`` (f is what every law estimates)."""
        return BenchmarkPlant(self.g_scale * scale)

    @property
    def default_initial_state(self) -> np.ndarray:
        """Return the origin (x1, x2) = (0, 0); the paper gives none."""
        return np.zeros(2)

    @staticmethod
    def _f(x1: float, x2: float) -> float:
        """Return f of (43) on floats."""
        sinc2 = _sinc(x2)
        return 16.0 * _sinc(4.0 * x1) * sinc2 * sinc2

    @staticmethod
    def _g(x1: float) -> float:
        """Return g of (43) on floats."""
        return 2.0 + math.sin(3.0 * math.pi * (x1 - 0.5))

    def rates(self, state: Sequence[float], effort: Sequence[float]) -> tuple[float, ...]:
        """
        Return (x2, f(x) + g(x) u) of (43).

        `_f`, `_g` and `_sinc` written out, the same operations in the same order (so the
        same doubles): the simulator calls this four times per RK4 substep, and the five calls
        they make cost more than their arithmetic.
        """
        x1, x2 = state
        y = 4.0 * x1
        if y == 0.0:
            sinc_1 = 1.0
        else:
            arg = _PI * y
            sinc_1 = _sin(arg) / arg
        if x2 == 0.0:
            sinc_2 = 1.0
        else:
            arg = _PI * x2
            sinc_2 = _sin(arg) / arg
        return (x2, 16.0 * sinc_1 * sinc_2 * sinc_2
                + self.g_scale * (2.0 + _sin(_THREE_PI * (x1 - 0.5))) * effort[0])

    def rates_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Return (x2, f(x) + g(x) u) of (43) for states as columns, the operations of `rates`."""
        x1, x2 = states
        sinc_1, sinc_2 = _sincs(states)
        return np.array((x2, 16.0 * sinc_1 * sinc_2 * sinc_2
                         + self.g_scale * (2.0 + np.sin(_THREE_PI * (x1 - 0.5))) * efforts[0]))

    def _second_order_kernels(self, stages: Sequence[tuple[np.ndarray, np.ndarray]]
                              ) -> tuple[np.ndarray, list]:
        """
        Return kernels writing f(x) + g(x) u of (43) in place, the operations of `rates`.

        Notes
        -----
        A work buffer holds the three sine arguments ((4 pi) x1, pi x2, 3 pi (x1 - 0.5)), so
        one np.sin serves all three, and one division both sincs. Where a stage's ``out``
        row follows its states in one buffer (`plant_sims.base.stacked_rows`), x1 - 0.5 is
        put there first and the three arguments are one product of (x1, x2, x1 - 0.5).
        (g(x), 16) times (u, sinc(4 x1)) is one product, the effort buffer being the row
        before the sincs. Where no angle is 0 the sincs are sin(arg) / arg, as `rates`
        divides; otherwise `_sincs`' limit handling gives the same doubles. With g_scale = 1
        its product is skipped: 1.0 * v is v exactly.

        """
        size = stages[0][0].shape[1]
        angles = np.empty((3, size))
        sines = np.empty((3, size))
        quotients = np.empty((3, size))
        factors = np.empty((2, size))
        products = np.empty((2, size))
        row = np.empty((1, size))
        scales = np.empty((3, size))
        scales[0] = 4.0 * _PI
        scales[1] = _PI
        scales[2] = _THREE_PI
        leading = scales[:2]
        factors[1] = 16.0
        half, three_pi, two, g_scale = (
            np.array(value) for value in (0.5, _THREE_PI, 2.0, self.g_scale))
        both, theta = angles[:2], angles[2]
        sincs, gain = sines[:2], sines[2]
        ratios, sinc_2 = quotients[1:], quotients[2]
        efforts = quotients[:1]
        paired = quotients[:2]
        g_row, g_term, f_row = factors[0], products[0], products[1]
        partial = row[0]
        unscaled = self.g_scale == 1.0
        nonzero = 2 * size
        multiply, subtract, add, divide = np.multiply, np.subtract, np.add, np.divide
        sin, count_nonzero = np.sin, np.count_nonzero

        def kernel_of(states: np.ndarray, out: np.ndarray):
            x1, accel = states[0], out[0]
            stacked = stacked_rows(states, out)
            if stacked is not None and stacked.shape[0] != 3:
                stacked = None

            def kernel() -> None:
                if stacked is None:
                    multiply(leading, states, both)
                    subtract(x1, half, partial)
                    multiply(partial, three_pi, theta)
                else:
                    subtract(x1, half, accel)
                    multiply(scales, stacked, angles)
                sin(angles, sines)
                if count_nonzero(both) == nonzero:
                    divide(sincs, both, ratios)
                else:
                    zero = both == 0.0
                    divide(sincs, both + zero, ratios)
                    add(ratios, zero, ratios)
                add(two, gain, g_row)
                if not unscaled:
                    multiply(g_scale, g_row, g_row)
                multiply(factors, paired, products)
                multiply(f_row, sinc_2, partial)
                multiply(partial, sinc_2, partial)
                add(partial, g_term, accel)
            return kernel

        return efforts, [kernel_of(states, out) for states, out in stages]

    def drift(self, x: ArrayLike) -> float:
        """Return f(x) of (43)."""
        return self._f(float(x[0]), float(x[1]))

    def input_gain(self, x: ArrayLike) -> float:
        """Return g(x) of (43) (times ``g_scale``); it depends on x1 only, in [1, 3] at 1."""
        return self.g_scale * self._g(float(x[0]))
