"""Fixed-step RK4 simulation of a plant under a zero-order-hold effort (ROS-free)."""

import math
import numbers
from typing import Iterable, Optional

from adaptive_rbf_control.timebase import NS_PER_S
import numpy as np
from plant_sims.base import ArrayLike, PlantModel, PlantOutOfRange
from plant_sims.disturbances import OutputDisturbance


def _is_integer(value: object) -> bool:
    """Tell whether `value` is an integer (Python or numpy), bool excluded."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def bound_disturbances(disturbances: Iterable[OutputDisturbance], plant: PlantModel) -> list:
    """
    Return [disturbance, ((state index, magnitude), ...), 0.0] of each disturbance.

    The pairs are the plant's output states the disturbance moves and by how much; the last
    entry is its profile at the last tick, 0 before the first, which the simulator keeps.

    Raises
    ------
    ValueError
        If one is not an `OutputDisturbance`.

    """
    bound = []
    for disturbance in disturbances:
        if not isinstance(disturbance, OutputDisturbance):
            raise ValueError(f'disturbances must be OutputDisturbance objects (got '
                             f'{disturbance!r}); use parse_disturbances for config')
        magnitudes = disturbance.magnitudes(plant.n_outputs)
        targets = tuple((index, magnitude) for index, magnitude
                        in zip(plant.output_index, magnitudes) if magnitude != 0.0)
        bound.append([disturbance, targets, 0.0])
    return bound


class Timeline:
    """
    The time of a fixed-step simulation: its plant, period, substeps, disturbances and step.

    The base of `Simulator` and `plant_sims.batch.BatchSimulator`, which set ``_plant``,
    ``_period_ns``, ``_substeps``, ``_disturbances`` and ``_step_index``; time is the integer
    step k, and t_ns = k * period_ns exactly.
    """

    @property
    def plant(self) -> PlantModel:
        """Return the plant simulated."""
        return self._plant

    @property
    def step_index(self) -> int:
        """Return the number of periods advanced, k."""
        return self._step_index

    @property
    def t_ns(self) -> int:
        """Return the simulation time in integer nanoseconds, exactly k * period_ns."""
        return self._step_index * self._period_ns

    @property
    def t(self) -> float:
        """Return the simulation time (s), t_ns / 1e9."""
        return self.t_ns / NS_PER_S

    @property
    def period_ns(self) -> int:
        """Return the controller period (ns)."""
        return self._period_ns

    @property
    def dt(self) -> float:
        """Return the controller period (s)."""
        return self._period_ns / NS_PER_S

    @property
    def substeps(self) -> int:
        """Return the number of RK4 substeps per period."""
        return self._substeps

    @property
    def disturbances(self) -> tuple[OutputDisturbance, ...]:
        """Return the output disturbances applied."""
        return self._disturbances


class Simulator(Timeline):
    """
    Advance a plant one controller period at a time: RK4 substeps, effort held, disturbances.

    Parameters
    ----------
    plant : PlantModel
        The plant.
    initial_state : array_like, optional
        Physical initial state; `plant.default_initial_state` if None.
    period_ns : int, optional
        Controller period in integer nanoseconds. Give this or `dt`, not both.
    substeps : int
        RK4 steps per period (>= 1); the step is h = period / substeps.
    disturbances : iterable of OutputDisturbance
        Output disturbances (see `plant_sims.disturbances`).
    dt : float, optional
        Controller period in seconds, rounded to the nearest nanosecond (`period_ns` and `dt`
        report the period actually used).
    check_valid : bool
        Call `plant.check_valid` on the initial state and after every period (default True).

    Notes
    -----
    Time is kept as the integer tick count k, and t_ns = k * period_ns exactly, so no rounding
    error accumulates however long the run; `t` is t_ns / 1e9. The effort given to `advance`
    is held constant over the whole period (zero-order hold, as a sampled controller applies
    it). Each substep of length h is classical RK4 on s' = F(s, u):

        k1 = F(s, u), k2 = F(s + h/2 k1, u), k3 = F(s + h/2 k2, u), k4 = F(s + h k3, u),
        s <- s + h/6 (k1 + 2 k2 + 2 k3 + k4).

    After the period's substeps, every disturbance adds magnitude * (profile(t_k) -
    profile(t_{k-1})) to its output state(s), then the state is checked. A period that ends
    out of range raises PlantOutOfRange and leaves the simulator as it was before the call.

    """

    def __init__(self, plant: PlantModel, initial_state: Optional[ArrayLike] = None,
                 period_ns: Optional[int] = None, substeps: int = 1,
                 disturbances: Iterable[OutputDisturbance] = (), *, dt: Optional[float] = None,
                 check_valid: bool = True) -> None:
        if not isinstance(plant, PlantModel):
            raise ValueError(f'plant must be a PlantModel (got {plant!r})')
        self._plant = plant
        self._n_inputs = plant.n_inputs
        self._period_ns = self._period(period_ns, dt)
        if not _is_integer(substeps) or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1 (got {substeps!r})')
        self._substeps = int(substeps)
        self._h = self._period_ns / NS_PER_S / substeps
        self._half_h = 0.5 * self._h
        self._sixth_h = self._h / 6.0
        self._check = bool(check_valid)
        if initial_state is None:
            initial_state = plant.default_initial_state
        try:
            self._state = [float(v) for v in initial_state]
        except (TypeError, ValueError):
            self._state = None
        if self._state is None or len(self._state) != plant.n_states:
            raise ValueError(f'initial_state must be {plant.n_states} numbers '
                             f'{plant.state_names} (got {initial_state!r})')
        self._effort = (0.0,) * plant.n_inputs
        self._step_index = 0
        self._disturbances = tuple(disturbances)
        self._bound = bound_disturbances(self._disturbances, plant)
        # A disturbance already active at t = 0 (a step at time 0) displaces the initial state.
        self._state, profiles = self._disturbed(self._state, 0)
        for entry, profile in zip(self._bound, profiles):
            entry[2] = profile
        if self._check:
            plant.check_valid(self._state)

    @staticmethod
    def _period(period_ns: Optional[int], dt: Optional[float]) -> int:
        """Return the period in integer nanoseconds from exactly one of `period_ns` and `dt`."""
        if (period_ns is None) == (dt is None):
            raise ValueError('give exactly one of period_ns (int, ns) and dt (float, s) '
                             f'(got period_ns={period_ns!r}, dt={dt!r})')
        if period_ns is not None:
            if not _is_integer(period_ns) or period_ns < 1:
                raise ValueError(f'period_ns must be an integer >= 1 (got {period_ns!r})')
            return int(period_ns)
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real) or not (
                math.isfinite(dt) and round(dt * NS_PER_S) >= 1):
            raise ValueError(f'dt must be a finite number of seconds >= 1e-9 (got {dt!r})')
        return round(dt * NS_PER_S)

    def _disturbed(self, state: list[float], t_ns: int) -> tuple[list[float], list[float]]:
        """Add the disturbances' jumps up to `t_ns` to `state`; return it and the new profiles."""
        profiles = []
        for disturbance, targets, last in self._bound:
            profile = disturbance.profile(t_ns)
            profiles.append(profile)
            jump = profile - last
            if jump != 0.0:
                for index, magnitude in targets:
                    state[index] += magnitude * jump
        return state, profiles

    def advance(self, effort: ArrayLike) -> None:
        """
        Advance one controller period with `effort` held constant over it.

        Parameters
        ----------
        effort : array_like
            Effort, shape (n_inputs,), finite.

        Raises
        ------
        ValueError
            If the effort has the wrong length or a non-finite entry.
        PlantOutOfRange
            If the state at the end of the period is outside the plant's valid region (the
            simulator is then left unchanged).

        """
        try:
            # float() of ndarray.tolist()'s items is quicker than of numpy scalars.
            values = effort.tolist() if isinstance(effort, np.ndarray) else effort
            u = tuple(map(float, values))
        except (TypeError, ValueError):
            u = None
        if u is None or len(u) != self._n_inputs or not all(map(math.isfinite, u)):
            raise ValueError(f'effort must be {self._plant.n_inputs} finite numbers '
                             f'{self._plant.input_names} (got {effort!r})')
        # Plain Python floats: for these 2- to 4-state plants one RK4 substep costs ~12 us this
        # way against ~144 us with numpy arrays (timeit, two-link arm), numpy's per-call
        # overhead dominating such small vectors. The lists made here are the only allocations.
        # A two-state plant's substep is written out: four list comprehensions cost more than
        # its four rates (the same operations on the same floats, so the same doubles).
        rates = self._plant.rates
        h = self._h
        half_h = self._half_h
        sixth_h = self._sixth_h
        s = self._state
        if len(s) == 2:
            for _ in range(self._substeps):
                s0, s1 = s
                a0, a1 = rates(s, u)
                b0, b1 = rates([s0 + half_h * a0, s1 + half_h * a1], u)
                c0, c1 = rates([s0 + half_h * b0, s1 + half_h * b1], u)
                d0, d1 = rates([s0 + h * c0, s1 + h * c1], u)
                s = [s0 + sixth_h * (a0 + 2.0 * (b0 + c0) + d0),
                     s1 + sixth_h * (a1 + 2.0 * (b1 + c1) + d1)]
        else:
            for _ in range(self._substeps):
                k1 = rates(s, u)
                k2 = rates([a + half_h * b for a, b in zip(s, k1)], u)
                k3 = rates([a + half_h * b for a, b in zip(s, k2)], u)
                k4 = rates([a + h * b for a, b in zip(s, k3)], u)
                s = [a + sixth_h * (b1 + 2.0 * (b2 + b3) + b4)
                     for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        step_index = self._step_index + 1
        t_ns = step_index * self._period_ns
        if self._bound:
            s, profiles = self._disturbed(s, t_ns)
        if self._check:
            try:
                self._plant.check_valid(s)
            except PlantOutOfRange as error:
                raise PlantOutOfRange(
                    f'at t = {t_ns / NS_PER_S} s (step {step_index}): {error}') from error
        self._state = s
        self._effort = u
        self._step_index = step_index
        if self._bound:
            for entry, profile in zip(self._bound, profiles):
                entry[2] = profile

    def joint_state(self) -> tuple[list[float], list[float]]:
        """Return `plant.to_joint_state` of the state and the effort held over the last period."""
        return self._plant.to_joint_state(self._state, self._effort)

    @property
    def state(self) -> np.ndarray:
        """Return the physical state at `t` (a new array)."""
        return np.array(self._state)

    @property
    def effort(self) -> np.ndarray:
        """Return the effort held over the last period (zeros before the first `advance`)."""
        return np.array(self._effort)
