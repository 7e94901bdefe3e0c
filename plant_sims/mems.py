"""Example 2 of Kar and Behera (2009): the MEMS electrostatic actuator (44)-(48), Table 1."""

import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from plant_sims.base import ArrayLike, finite_number, PlantModel, PlantOutOfRange

#: Gap of the default initial state, an equilibrium (the paper gives no initial state).
DEFAULT_INITIAL_GAP = 0.8


class MemsEquilibrium(NamedTuple):
    """An equilibrium of (44)-(45) at a given gap."""

    charge: float
    voltage: float
    state: np.ndarray
    controller_state: np.ndarray


class MemsActuator(PlantModel):
    """
    Electrostatic parallel-plate actuator (44)-(45) and its strict-feedback form (48).

    Physical state (Q, gap, gap') (charge, gap between plate and base, its rate), input V_in,
    output gap. Controller state x = (gap, gap', gap''), gap'' from (45); relative degree 3.
    Joints ('gap', 'charge'): position (gap, Q), velocity (gap', Q'), Q' from (44) at the
    applied effort, so `to_joint_state` needs the effort.

    Parameters
    ----------
    area, permittivity, initial_gap, mass, damping, stiffness, resistance : float
        A, eps, g0, m, b, k and R of Table 1; each must be finite and > 0. `initial_gap` is
        Table 1's name for g0, the gap at zero charge (the spring's rest gap), not the
        simulation's initial state.

    Notes
    -----
    Units are Table 1's: mm, mg, s, charge in C, voltage in V, R in ohm (printed "V"). The
    values form a normalised model; they do not combine into SI.

    Physical model:

        Q' = (1/R) (V_in - Q gap / (eps A))                                 (44)
        m gap'' + b gap' + k (gap - g0) + Q^2 / (2 eps A) = 0               (45)

    Controller form (46)-(48), with S = k g0 - k x1 - b x2 - m x3 = Q^2 / (2 eps A):

        x1' = x2,  x2' = x3,  x3' = f(x) + g(x) V_in,
        f(x) = 2 x1 S / (m eps A R) - (k/m) x2 - (b/m) x3,
        g(x) = -sqrt(2) sqrt(S) / (m R sqrt(eps A)).

    The printed (48) lacks the 1/R of f's first term; the form above is the one that agrees
    with (44)-(45) (EQUATIONS.md). sqrt(S) stands for Q / sqrt(2 eps A), so the form holds for
    Q >= 0 only; g is negative and vanishes at Q = 0. Valid region: Q >= 0 and
    0 < gap <= g0 (plate neither through the base nor beyond its rest gap).

    """

    name = 'mems'
    state_names = ('charge', 'gap', 'gap_rate')
    state_units = ('C', 'mm', 'mm/s')
    input_names = ('v_in',)
    input_units = ('V',)
    output_names = ('gap',)
    joint_names = ('gap', 'charge')
    relative_degree = 3
    output_index = (1,)

    def __init__(self, area: float = 100.0, permittivity: float = 1.0,
                 initial_gap: float = 1.0, mass: float = 1.0, damping: float = 0.5,
                 stiffness: float = 1.0, resistance: float = 0.001) -> None:
        self.area = finite_number('mems', 'area', area, positive=True)
        self.permittivity = finite_number('mems', 'permittivity', permittivity, positive=True)
        self.initial_gap = finite_number('mems', 'initial_gap', initial_gap, positive=True)
        self.mass = finite_number('mems', 'mass', mass, positive=True)
        self.damping = finite_number('mems', 'damping', damping, positive=True)
        self.stiffness = finite_number('mems', 'stiffness', stiffness, positive=True)
        self.resistance = finite_number('mems', 'resistance', resistance, positive=True)
        eps_a = self.permittivity * self.area
        self._eps_a = eps_a
        self._inv_r = 1.0 / self.resistance
        self._inv_m = 1.0 / self.mass
        # 2 / (m eps A R): f's first coefficient in (48) with the 1/R fix.
        self._f_coeff = 2.0 / (self.mass * eps_a * self.resistance)
        # |g| = gain_coeff * sqrt(S), from Q / (eps A) = sqrt(2 S / (eps A)) in (44).
        self._gain_coeff = math.sqrt(2.0) / (self.mass * self.resistance * math.sqrt(eps_a))

    @property
    def default_initial_state(self) -> np.ndarray:
        """
        Return the equilibrium at gap = DEFAULT_INITIAL_GAP * g0 (0.8 mm with Table 1).

        At Q = 0 the input gain g vanishes and (3) divides by zero, so the default is charged.

        """
        return self.equilibrium(DEFAULT_INITIAL_GAP * self.initial_gap).state

    def rates(self, state: Sequence[float], effort: Sequence[float]) -> tuple[float, ...]:
        """Return (Q', gap', gap'') from (44) and (45)."""
        charge, gap, gap_rate = state
        charge_rate = (effort[0] - charge * gap / self._eps_a) * self._inv_r
        return (charge_rate, gap_rate, self._gap_accel(charge, gap, gap_rate))

    def _gap_accel(self, charge: float, gap: float, gap_rate: float) -> float:
        """Return gap'' solved from (45) (on floats, or elementwise on arrays)."""
        return -(self.damping * gap_rate + self.stiffness * (gap - self.initial_gap)
                 + charge * charge / (2.0 * self._eps_a)) * self._inv_m

    def rates_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Return (Q', gap', gap'') of (44)-(45) for states as columns, as `rates` computes it."""
        charge, gap, gap_rate = states
        return np.array(((efforts[0] - charge * gap / self._eps_a) * self._inv_r, gap_rate,
                         self._gap_accel(charge, gap, gap_rate)))

    def _check_region(self, values: Sequence[float]) -> None:
        charge, gap, _ = values
        if charge < 0.0:
            raise PlantOutOfRange(
                f'mems: charge Q = {charge} < 0; the controller form (48) writes Q as '
                'sqrt(2 eps A S), so Q must be >= 0')
        # The plate may swing past its rest gap g0 (the spring-mass is underdamped, b^2 < 4 m k);
        # only contact with the base (gap <= 0) ends the model.
        if not gap > 0.0:
            raise PlantOutOfRange(f'mems: gap = {gap} must be > 0 (the plate touches the base '
                                  'at 0)')

    def _region_batch(self, states: np.ndarray) -> np.ndarray:
        """Return Q >= 0 and gap > 0 per row, the region `_check_region` enforces."""
        return (states[:, 0] >= 0.0) & (states[:, 1] > 0.0)

    def controller_state(self, state: ArrayLike) -> np.ndarray:
        """Return x = (gap, gap', gap'') with gap'' from (45)."""
        charge, gap, gap_rate = self._floats(state, 3, 'state')
        return np.array([gap, gap_rate, self._gap_accel(charge, gap, gap_rate)])

    def controller_state_batch(self, states: ArrayLike) -> np.ndarray:
        """Return x = (gap, gap', gap'') of B states, shape (B, 3), `controller_state` per row."""
        states = self._batch(states, 3, 'states')
        charge, gap, gap_rate = states.T
        return np.array((gap, gap_rate, self._gap_accel(charge, gap, gap_rate))).T

    def spring_term(self, x: ArrayLike) -> float:
        """Return S = k g0 - k x1 - b x2 - m x3 (= Q^2 / (2 eps A) by (45)) of a state x."""
        return (self.stiffness * (self.initial_gap - float(x[0]))
                - self.damping * float(x[1]) - self.mass * float(x[2]))

    def _checked_spring_term(self, x: ArrayLike) -> float:
        """Return S of `x`, raising PlantOutOfRange if no real Q >= 0 gives it (S < 0)."""
        spring = self.spring_term(x)
        if not spring >= 0.0:
            raise PlantOutOfRange(
                f'mems: controller state {list(map(float, x))} has S = k g0 - k x1 - b x2 - '
                f'm x3 = {spring}; S = Q^2 / (2 eps A) must be >= 0')
        return spring

    def physical_state(self, x: ArrayLike) -> np.ndarray:
        """Return (Q, gap, gap') of a controller state, Q = sqrt(2 eps A S) >= 0."""
        spring = self._checked_spring_term(x)
        return np.array([math.sqrt(2.0 * self._eps_a * spring), float(x[0]), float(x[1])])

    def drift(self, x: ArrayLike) -> float:
        """Return f(x) of (48) with the 1/R fix (defined for any x; S enters linearly)."""
        x1, x2, x3 = float(x[0]), float(x[1]), float(x[2])
        return (self._f_coeff * x1 * self.spring_term(x)
                - self.stiffness * self._inv_m * x2 - self.damping * self._inv_m * x3)

    def input_gain(self, x: ArrayLike) -> float:
        """
        Return g(x) = -sqrt(2) sqrt(S) / (m R sqrt(eps A)) of (48); <= 0, zero at Q = 0.

        Raises
        ------
        PlantOutOfRange
            If S < 0 (no charge Q >= 0 corresponds to `x`).

        """
        return -self._gain_coeff * math.sqrt(self._checked_spring_term(x))

    def equilibrium(self, gap: float) -> MemsEquilibrium:
        """
        Return the equilibrium holding the plate at `gap`.

        Notes
        -----
        With gap' = gap'' = 0, (45) gives Q^2 = 2 eps A k (g0 - gap) and (44) with Q' = 0 gives
        V_in = Q gap / (eps A). Table 1 and gap = 0.5: Q = 10, V_in = 0.05 (Section 4.2).

        """
        gap = finite_number('mems', 'equilibrium gap', gap)
        if not 0.0 < gap <= self.initial_gap:
            raise ValueError(
                f'mems: equilibrium gap must be in (0, g0] = (0, {self.initial_gap}] (got {gap})')
        charge = math.sqrt(2.0 * self._eps_a * self.stiffness * (self.initial_gap - gap))
        voltage = charge * gap / self._eps_a
        return MemsEquilibrium(charge, voltage, np.array([charge, gap, 0.0]),
                               np.array([gap, 0.0, 0.0]))

    def linearisation(self, state: ArrayLike, effort: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the Jacobians A = d(rates)/d(state), B = d(rates)/d(V_in) of (44)-(45).

        Returns
        -------
        A : numpy.ndarray, shape (3, 3)
        B : numpy.ndarray, shape (3, 1)

        Notes
        -----
        The model the paper's LQR is designed on, about (Q, gap, gap') = (10, 0.5, 0). The
        effort does not enter A because (44) is affine in V_in; it is taken for symmetry with
        `controller_linearisation`.

        """
        charge, gap, _ = self._floats(state, 3, 'state')
        self._floats(effort, 1, 'effort')
        a = np.array([
            [-gap / self._eps_a * self._inv_r, -charge / self._eps_a * self._inv_r, 0.0],
            [0.0, 0.0, 1.0],
            [-charge / self._eps_a * self._inv_m, -self.stiffness * self._inv_m,
             -self.damping * self._inv_m],
        ])
        b = np.array([[self._inv_r], [0.0], [0.0]])
        return a, b

    def controller_linearisation(
            self, x: ArrayLike, effort: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the Jacobians A, B of (x2, x3, f(x) + g(x) V_in) in controller coordinates.

        Returns
        -------
        A : numpy.ndarray, shape (3, 3)
        B : numpy.ndarray, shape (3, 1)

        Raises
        ------
        PlantOutOfRange
            If S <= 0: g = -c sqrt(S) has no derivative at S = 0.

        Notes
        -----
        With c = sqrt(2) / (m R sqrt(eps A)), dS/dx = (-k, -b, -m) and dg/dS = -c / (2 sqrt(S)):
        d(f + g u)/dx_i = 2 S/(m eps A R) [i=1] + 2 x1/(m eps A R) dS/dx_i - (k/m) [i=2]
        - (b/m) [i=3] + u (c / (2 sqrt(S))) (-dS/dx_i).

        """
        x1, x2, x3 = self._floats(x, 3, 'x')
        (voltage,) = self._floats(effort, 1, 'effort')
        spring = self._checked_spring_term((x1, x2, x3))
        if spring == 0.0:
            raise PlantOutOfRange(
                'mems: controller_linearisation needs S > 0 (Q > 0): g = -c sqrt(S) has no '
                'derivative at S = 0')
        d_spring = (-self.stiffness, -self.damping, -self.mass)
        gain_slope = voltage * self._gain_coeff / (2.0 * math.sqrt(spring))
        row = [self._f_coeff * x1 * ds - gain_slope * ds for ds in d_spring]
        row[0] += self._f_coeff * spring
        row[1] -= self.stiffness * self._inv_m
        row[2] -= self.damping * self._inv_m
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], row])
        b = np.array([[0.0], [0.0], [-self._gain_coeff * math.sqrt(spring)]])
        return a, b

    def to_joint_state(
            self, state: ArrayLike, effort: Optional[ArrayLike] = None
    ) -> tuple[list[float], list[float]]:
        """
        Return joints ('gap', 'charge'): position [gap, Q], velocity [gap', Q'].

        Parameters
        ----------
        state : array_like
            Physical state (Q, gap, gap').
        effort : array_like
            The V_in being applied, shape (1,): Q' of (44) depends on it. Required.

        Raises
        ------
        ValueError
            If `effort` is None.

        """
        if effort is None:
            raise ValueError(
                'mems: to_joint_state needs the applied effort (V_in) because the charge '
                "velocity Q' of (44) depends on it; pass effort=[v_in] (Simulator.joint_state "
                'passes the held effort)')
        values = self._floats(state, 3, 'state')
        charge_rate, gap_rate, _ = self.rates(values, self._floats(effort, 1, 'effort'))
        return [values[1], values[0]], [gap_rate, charge_rate]

    def measured_batch(self, states: ArrayLike, efforts: ArrayLike) -> np.ndarray:
        """
        Return B states read back through JointState: the states themselves (a new array).

        `to_joint_state` adds Q' of (44), which depends on the effort, as the charge velocity;
        `from_joint_state` drops it and keeps (Q, gap, gap') as they were, so row b equals
        `from_joint_state(*to_joint_state(states[b], efforts[b]))` whatever the effort.

        Raises
        ------
        ValueError
            If an array has the wrong shape, or the batch sizes differ.

        """
        states = self._batch(states, 3, 'states')
        self._batch(efforts, 1, 'efforts', len(states))
        return np.array(states)

    def _measured_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Return the states of columns as rows, what `measured_batch` gives (a new array)."""
        del efforts
        return np.array(states.T)

    def from_joint_state(self, position: ArrayLike, velocity: ArrayLike) -> np.ndarray:
        """Return (Q, gap, gap') of position [gap, Q], velocity [gap', Q'] (Q' is not a state)."""
        gap, charge = self._floats(position, 2, 'position')
        gap_rate = self._floats(velocity, 2, 'velocity')[0]
        return np.array([charge, gap, gap_rate])
