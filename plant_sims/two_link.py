"""Example 3 of Kar and Behera (2009): two-link manipulator (links 2, 3 of a PUMA 560)."""

import math
from typing import Sequence

import numpy as np

from plant_sims.base import ArrayLike, finite_number, PlantModel


class TwoLinkArm(PlantModel):
    """
    Two-link manipulator (49)-(50) in SI units: rad, rad/s, N m.

    Physical state (theta1, theta2, theta1', theta2'), which is also the controller state
    z = (z1, z2) with z1 = (theta1, theta2), z2 = (theta1', theta2'); inputs the joint torques
    (tau1, tau2); outputs y = z1; joints 'joint1', 'joint2' (position theta, velocity theta').
    An output disturbance may displace either joint angle (a magnitude per output).

    Parameters
    ----------
    a1, a2, a3, a4, a5 : float
        Coefficients of (49): a1..a3 inertias (kg m^2), a4, a5 gravity torques (N m). They
        must be finite, with a3 > 0 and a3 (a1 - a3) > a2^2 / 4, which makes M positive
        definite for every theta2 (det M = a3 (a1 - a3) - (a2^2 / 4) cos^2 theta2).

    Notes
    -----
    Eq. (49), written as M(theta) theta'' + v(theta, theta') = tau (50):

        m11 = a1 + a2 cos theta2,  m12 = m21 = a3 + (a2/2) cos theta2,  m22 = a3,
        v1 = a4 cos theta1 - a2 sin theta2 (theta1' theta2' + theta2'^2 / 2)
             + a5 cos(theta1 + theta2),
        v2 = a2 sin theta2 theta1'^2 / 2 + a5 cos(theta1 + theta2),
        theta'' = M^-1 (tau - v),  so in (30): f(z) = -M^-1 v,  g(z) = M^-1.

    M^-1 is the explicit 2x2 inverse (1/D) [[m22, -m12], [-m21, m11]], D = m11 m22 - m12 m21,
    as in the paper. The model is valid for every finite state. The paper gives no initial
    state; the default is at rest at theta = 0.

    """

    name = 'two_link'
    state_names = ('theta1', 'theta2', 'theta1_rate', 'theta2_rate')
    state_units = ('rad', 'rad', 'rad/s', 'rad/s')
    input_names = ('joint1', 'joint2')
    input_units = ('N m', 'N m')
    output_names = ('joint1', 'joint2')
    joint_names = ('joint1', 'joint2')
    relative_degree = 2
    output_index = (0, 1)

    def __init__(self, a1: float = 3.82, a2: float = 2.12, a3: float = 0.71,
                 a4: float = 81.82, a5: float = 24.06) -> None:
        self.a1 = finite_number('two_link', 'a1', a1)
        self.a2 = finite_number('two_link', 'a2', a2)
        self.a3 = finite_number('two_link', 'a3', a3, positive=True)
        self.a4 = finite_number('two_link', 'a4', a4)
        self.a5 = finite_number('two_link', 'a5', a5)
        min_det = self.a3 * (self.a1 - self.a3) - 0.25 * self.a2 * self.a2
        if not min_det > 0.0:
            raise ValueError(
                f'two_link: the mass matrix must be positive definite for every theta2, which '
                f'needs a3 (a1 - a3) > a2^2 / 4 (got {self.a3 * (self.a1 - self.a3)} <= '
                f'{0.25 * self.a2 * self.a2})')

    def _scaled(self, scale: float) -> 'TwoLinkArm':
        """Return the arm with a1..a5 times ``scale`` (a payload: inertias and gravity)."""
        return TwoLinkArm(*(scale * a for a in (self.a1, self.a2, self.a3, self.a4, self.a5)))

    @property
    def default_initial_state(self) -> np.ndarray:
        """Return the state at rest at theta = (0, 0); the paper gives none."""
        return np.zeros(4)

    def _mass_entries(self, theta2: float) -> tuple[float, float, float]:
        """Return (m11, m12, m22) of (50)."""
        half_a2_cos = 0.5 * self.a2 * math.cos(theta2)
        return (self.a1 + 2.0 * half_a2_cos, self.a3 + half_a2_cos, self.a3)

    def _bias_entries(self, theta1: float, theta2: float, rate1: float,
                      rate2: float) -> tuple[float, float]:
        """Return (v1, v2) of (50)."""
        a2_sin = self.a2 * math.sin(theta2)
        gravity2 = self.a5 * math.cos(theta1 + theta2)
        return (self.a4 * math.cos(theta1) - a2_sin * (rate1 * rate2 + 0.5 * rate2 * rate2)
                + gravity2,
                0.5 * a2_sin * rate1 * rate1 + gravity2)

    def mass_matrix(self, theta: ArrayLike) -> np.ndarray:
        """Return M(theta) of (50), shape (2, 2)."""
        m11, m12, m22 = self._mass_entries(float(theta[1]))
        return np.array([[m11, m12], [m12, m22]])

    def bias(self, theta: ArrayLike, theta_rate: ArrayLike) -> np.ndarray:
        """Return v(theta, theta') of (50): Coriolis, centripetal, gravity torques, shape (2,)."""
        return np.array(self._bias_entries(float(theta[0]), float(theta[1]),
                                           float(theta_rate[0]), float(theta_rate[1])))

    def inverse_dynamics(self, theta: ArrayLike, theta_rate: ArrayLike,
                         theta_accel: ArrayLike) -> np.ndarray:
        """
        Return the joint torques tau of (49) for given angles, rates and accelerations, shape (2,).

        Written term by term from (49), independently of `mass_matrix` and `bias`.

        """
        th1, th2 = float(theta[0]), float(theta[1])
        w1, w2 = float(theta_rate[0]), float(theta_rate[1])
        acc1, acc2 = float(theta_accel[0]), float(theta_accel[1])
        a1, a2, a3, a4, a5 = self.a1, self.a2, self.a3, self.a4, self.a5
        tau1 = ((a1 + a2 * math.cos(th2)) * acc1 + (a3 + a2 / 2 * math.cos(th2)) * acc2
                + a4 * math.cos(th1) - a2 * math.sin(th2) * (w1 * w2 + w2 ** 2 / 2)
                + a5 * math.cos(th1 + th2))
        tau2 = ((a3 + a2 / 2 * math.cos(th2)) * acc1 + a3 * acc2
                + a2 * math.sin(th2) * w1 ** 2 / 2 + a5 * math.cos(th1 + th2))
        return np.array([tau1, tau2])

    def rates(self, state: Sequence[float], effort: Sequence[float]) -> tuple[float, ...]:
        """Return (theta', theta'') with theta'' = M^-1 (tau - v) (50)."""
        theta1, theta2, rate1, rate2 = state
        m11, m12, m22 = self._mass_entries(theta2)
        v1, v2 = self._bias_entries(theta1, theta2, rate1, rate2)
        r1 = effort[0] - v1
        r2 = effort[1] - v2
        det = m11 * m22 - m12 * m12
        return (rate1, rate2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)

    def rates_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Return (theta', theta'') of (50) for states as columns, the operations of `rates`."""
        theta1, theta2, rate1, rate2 = states
        half_a2_cos = 0.5 * self.a2 * np.cos(theta2)
        m11 = self.a1 + 2.0 * half_a2_cos
        m12 = self.a3 + half_a2_cos
        m22 = self.a3
        a2_sin = self.a2 * np.sin(theta2)
        gravity2 = self.a5 * np.cos(theta1 + theta2)
        r1 = efforts[0] - (self.a4 * np.cos(theta1)
                           - a2_sin * (rate1 * rate2 + 0.5 * rate2 * rate2) + gravity2)
        r2 = efforts[1] - (0.5 * a2_sin * rate1 * rate1 + gravity2)
        det = m11 * m22 - m12 * m12
        return np.array((rate1, rate2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det))

    def _second_order_kernels(self, stages: Sequence[tuple[np.ndarray, np.ndarray]]
                              ) -> tuple[np.ndarray, list]:
        """
        Return kernels writing theta'' = M^-1 (tau - v) (50) in place, the operations of `rates`.

        Notes
        -----
        Work rows are laid out so that contiguous pairs of the same operation are one numpy
        call: one np.cos of (theta1, theta2, theta1 + theta2), their cosines and sin theta2
        scaled by (a4, a2 / 2, a5, a2) at once, 0.5 (a2_sin, theta2') times (theta1',
        theta2'), tau - v, and (m22, m11) (r1, r2); broadcast or strided operands cost as much
        as two rows, so the rest goes row by row.

        """
        size = stages[0][0].shape[1]
        angles = np.empty((3, size))
        trig = np.empty((4, size))
        scaled = np.empty((5, size))
        scales = np.empty((4, size))
        scales[0] = self.a4
        scales[1] = 0.5 * self.a2
        scales[2] = self.a5
        scales[3] = self.a2
        mass = np.empty((3, size))
        mass[0] = self.a3
        rows = np.empty((5, size))
        halves = np.empty((2, size))
        products = np.empty((2, size))
        partial = np.empty((2, size))
        bias = np.empty((2, size))
        torque = np.empty((2, size))
        terms = np.empty((2, size))
        shares = np.empty((2, size))
        efforts = np.empty((2, size))
        half, two, a1, a3 = (np.array(value) for value in (0.5, 2.0, self.a1, self.a3))
        pair, angle_sum, cosines, sine = angles[:2], angles[2], trig[:3], trig[3]
        gravity1, half_a2_cos, gravity2, a2_sin, rate2_copy = scaled
        head, tail = scaled[:4], scaled[3:]
        m11, m12, lower = mass[1], mass[2], mass[:2]
        row_0, row_1, row_2, row_3, det = rows
        product_0, product_1 = products
        partial_0, partial_1 = partial
        bias_1, bias_2 = bias
        torque_1, torque_2 = torque
        share_0, share_1 = shares
        multiply, subtract, add, divide = np.multiply, np.subtract, np.add, np.divide
        cos, sin, copyto = np.cos, np.sin, np.copyto

        def kernel_of(states: np.ndarray, out: np.ndarray):
            theta1, theta2, rate1, rate2 = states
            theta, rates = states[:2], states[2:]
            accel_1, accel_2 = out

            def kernel() -> None:
                copyto(pair, theta)
                add(theta1, theta2, angle_sum)
                cos(angles, cosines)
                sin(theta2, sine)
                multiply(trig, scales, head)
                copyto(rate2_copy, rate2)
                multiply(tail, half, halves)
                multiply(halves, rates, products)
                multiply(rate1, rate2, row_0)
                add(row_0, product_1, row_1)
                multiply(a2_sin, row_1, row_0)
                subtract(gravity1, row_0, partial_0)
                multiply(product_0, rate1, partial_1)
                add(partial_0, gravity2, bias_1)
                add(partial_1, gravity2, bias_2)
                subtract(efforts, bias, torque)
                multiply(two, half_a2_cos, row_2)
                add(a1, row_2, m11)
                add(a3, half_a2_cos, m12)
                multiply(m11, a3, row_2)
                multiply(m12, m12, row_3)
                subtract(row_2, row_3, det)
                multiply(lower, torque, terms)
                multiply(m12, torque_2, share_0)
                multiply(m12, torque_1, share_1)
                subtract(terms, shares, products)
                divide(product_0, det, accel_1)
                divide(product_1, det, accel_2)
            return kernel

        return efforts, [kernel_of(states, out) for states, out in stages]

    def drift(self, z: ArrayLike) -> np.ndarray:
        """Return f(z) = -M^-1 v of (50) in controller coordinates, shape (2,)."""
        theta1, theta2, rate1, rate2 = self._floats(z, 4, 'z')
        m11, m12, m22 = self._mass_entries(theta2)
        v1, v2 = self._bias_entries(theta1, theta2, rate1, rate2)
        det = m11 * m22 - m12 * m12
        return np.array([(m12 * v2 - m22 * v1) / det, (m12 * v1 - m11 * v2) / det])

    def input_gain(self, z: ArrayLike) -> np.ndarray:
        """Return g(z) = M^-1 of (50), shape (2, 2); it depends on theta2 only."""
        m11, m12, m22 = self._mass_entries(float(z[1]))
        det = m11 * m22 - m12 * m12
        return np.array([[m22 / det, -m12 / det], [-m12 / det, m11 / det]])
