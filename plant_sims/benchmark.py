"""Example 1 of Kar and Behera (2009): the second-order SISO benchmark plant (43)."""

import math
from typing import Sequence

import numpy as np

from plant_sims.base import ArrayLike, finite_number, PlantModel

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

    def drift(self, x: ArrayLike) -> float:
        """Return f(x) of (43)."""
        return self._f(float(x[0]), float(x[1]))

    def input_gain(self, x: ArrayLike) -> float:
        """Return g(x) of (43) (times ``g_scale``); it depends on x1 only, in [1, 3] at 1."""
        return self.g_scale * self._g(float(x[0]))
