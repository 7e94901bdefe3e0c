"""
B copies of one plant stepped at once, the state an array with a leading batch axis (ROS-free).

`BatchSimulator.of(simulators)` gathers B `plant_sims.Simulator` objects of one plant, period,
number of substeps and set of disturbances (their states may differ). Each `advance(efforts)`
then moves every row one period exactly as its Simulator would, with numpy over the batch::

    batch = BatchSimulator.of([make_simulator(params, plant) for params in sweep])
    for _ in range(steps):
        x = plant.controller_state_batch(batch.measured())
        batch.advance(efforts_of(x))

A row that ends a period outside the plant's valid region keeps its state from before that
period and stops there; `failures` says why, and the other rows go on.
"""

import math
import numbers
from typing import Iterable, Optional

from adaptive_rbf_control.timebase import NS_PER_S
import numpy as np
from plant_sims.base import ArrayLike, PlantModel
from plant_sims.disturbances import OutputDisturbance
from plant_sims.integrator import bound_disturbances, Simulator, Timeline


def _count(name: str, value: object, low: int) -> int:
    """Return `value` as an int, raising ValueError unless it is an integer >= `low`."""
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < low:
        raise ValueError(f'{name} must be an integer >= {low} (got {value!r})')
    return int(value)


def _plant_difference(plant: PlantModel, other: PlantModel) -> Optional[str]:
    """Return how `other` differs from `plant` (class, then parameters), None if it does not."""
    if type(other) is not type(plant):
        return f'plant {type(other).__name__} instead of {type(plant).__name__}'
    mine, theirs = vars(plant), vars(other)
    keys = [key for key in sorted(set(mine) | set(theirs)) if mine.get(key) != theirs.get(key)]
    shown = [key for key in keys if not key.startswith('_')] or keys
    if not shown:
        return None
    return 'plant parameters ' + ', '.join(
        f'{key} = {theirs.get(key)!r} instead of {mine.get(key)!r}' for key in shown)


def _simulator_difference(first: Simulator, other: Simulator) -> Optional[str]:
    """Return how `other` differs from `first` in what a batch must share, None if nothing."""
    difference = _plant_difference(first.plant, other.plant)
    if difference is not None:
        return difference
    for name, mine, theirs in (
            ('period_ns', first.period_ns, other.period_ns),
            ('substeps', first.substeps, other.substeps),
            ('disturbances', first.disturbances, other.disturbances),
            ('check_valid', first._check, other._check),
            ('step_index', first.step_index, other.step_index)):
        if mine != theirs:
            return f'{name} = {theirs!r} instead of {mine!r}'
    return None


class BatchSimulator(Timeline):
    """
    Advance B copies of one plant a controller period at a time, as B `Simulator` objects would.

    Most code builds one with `of`. The arguments are what B simulators share and their
    current rows.

    Parameters
    ----------
    plant : PlantModel
        The plant; it must have vectorised rates (`PlantModel.rates_columns`).
    states : array_like, shape (B, n_states)
        Physical states at step `step_index`, the disturbances up to it already applied.
    efforts : array_like, shape (B, n_inputs)
        The efforts held over the last period (`measured` passes them to the JointState map).
    step_index : int
        Periods already advanced, k >= 0.
    period_ns : int
        Controller period in integer nanoseconds (>= 1).
    substeps : int
        RK4 steps per period (>= 1).
    disturbances : iterable of OutputDisturbance
        Output disturbances (see `plant_sims.disturbances`).
    check_valid : bool
        Check every row's state against the plant's valid region after every period.

    Attributes
    ----------
    alive : numpy.ndarray of bool, shape (B,)
        The rows still advanced (a new array).
    failures : dict of int to str
        Row -> why it stopped: the message Simulator's PlantOutOfRange (or ValueError, for a
        non-finite effort) gives, with the time.

    Notes
    -----
    Time is shared: t_ns = k * period_ns. Each `advance` applies to the rows S (n_states, B)
    the arithmetic of `Simulator.advance`, every operation elementwise over the batch: with
    the efforts U held and h = period / substeps, each substep is

        K1 = F(S, U), K2 = F(S + h/2 K1, U), K3 = F(S + h/2 K2, U), K4 = F(S + h K3, U),
        S <- S + h/6 (K1 + 2 (K2 + K3) + K4),

    F the plant's `rates_columns`. For a plant with `_second_order_kernels` (state
    (positions, velocities), so the first half of F is the second half of S: the benchmark
    plant, the two-link arm) the same operations run in preallocated buffers where each
    stage's (S, K) share their velocity rows, and only the second half of F is computed.
    Then every disturbance adds magnitude * (profile(t_k) - profile(t_{k-1})) to the output
    rows, and each row is checked (`PlantModel.valid_batch`). A row whose effort has a
    non-finite entry or whose new state is out of range keeps its state and held effort from
    before the period and is no longer advanced. Where Simulator's math functions meet an
    infinite intermediate (math.sin(inf): ValueError, "math domain error"), numpy gives NaN
    instead: the row ends the period non-finite and its reason is check_valid's "is not
    finite".

    """

    def __init__(self, plant: PlantModel, states: ArrayLike, efforts: ArrayLike,
                 step_index: int, period_ns: int, substeps: int,
                 disturbances: Iterable[OutputDisturbance], check_valid: bool = True) -> None:
        if not isinstance(plant, PlantModel):
            raise ValueError(f'plant must be a PlantModel (got {plant!r})')
        if type(plant).rates_columns is PlantModel.rates_columns:
            raise ValueError(f'plant {plant.name!r} ({type(plant).__name__}) has no '
                             'rates_columns: a batch needs its vectorised rates')
        self._plant = plant
        states = plant._batch(states, plant.n_states, 'states')
        self._size = len(states)
        if self._size < 1:
            raise ValueError('a batch needs at least one row (got states of shape (0, '
                             f'{plant.n_states}))')
        if not np.isfinite(states).all():
            raise ValueError(f'states must be finite (got {states.tolist()!r})')
        efforts = plant._batch(efforts, plant.n_inputs, 'efforts', self._size)
        self._states = np.array(states.T, order='C')
        self._efforts = np.array(efforts.T, order='C')
        self._step_index = _count('step_index', step_index, 0)
        self._period_ns = _count('period_ns', period_ns, 1)
        self._substeps = _count('substeps', substeps, 1)
        self._h = self._period_ns / NS_PER_S / self._substeps
        self._check = bool(check_valid)
        self._disturbances = tuple(disturbances)
        self._bound = bound_disturbances(self._disturbances, plant)
        t_ns = self.t_ns
        for entry in self._bound:
            entry[2] = entry[0].profile(t_ns)
        self._alive = np.ones(self._size, dtype=bool)
        self._failures = {}
        self._effort_shape = (self._size, plant.n_inputs)
        self._fast = self._second_order(plant)
        self._region = type(plant)._region_batch is not PlantModel._region_batch
        self._measured_is_state = (
            type(plant).measured_batch is PlantModel.measured_batch
            and type(plant)._measured_columns is PlantModel._measured_columns)

    def _second_order(self, plant: PlantModel) -> bool:
        """Set up the specialised RK4's buffers and kernels; tell whether the plant has them."""
        n_states = plant.n_states
        half = n_states // 2
        if n_states % 2:
            return False
        buffers = [np.empty((n_states + half, self._size)) for _ in range(6)]
        found = plant._second_order_kernels([(buffer[:n_states], buffer[n_states:])
                                             for buffer in buffers])
        if found is None:
            return False
        efforts, kernels = found
        if not efforts.flags.c_contiguous or efforts.shape != (plant.n_inputs, self._size):
            return False
        self._kernel_efforts = efforts
        self._effort_entries = (efforts.reshape(-1), np.ones(efforts.size))
        self._slots = [(buffer[:n_states], buffer[half:], kernel)
                       for buffer, kernel in zip(buffers, kernels)]
        self._state_entries = [buffer[:n_states].reshape(-1) for buffer in buffers[:3]]
        self._state_ones = np.ones(n_states * self._size)
        self._current = 0
        np.copyto(self._slots[0][0], self._states)
        self._states = self._slots[0][0]
        self._work = np.empty((n_states, self._size))
        self._steps = tuple(np.array(value) for value in (
            self._h, 0.5 * self._h, self._h / 6.0, 2.0))
        return True

    @classmethod
    def of(cls, simulators: Iterable[Simulator]) -> 'BatchSimulator':
        """
        Return the batch of `simulators`, row b holding simulators[b]'s state and held effort.

        Parameters
        ----------
        simulators : iterable of Simulator
            At least one; all of one plant class with equal parameters, period, substeps,
            disturbances, `check_valid` and step index. The simulators are not changed and
            play no further part.

        Raises
        ------
        ValueError
            If there is none, one is not a Simulator, or one differs from the first (naming
            it, what differs and both values).

        """
        simulators = list(simulators)
        if not simulators:
            raise ValueError('BatchSimulator.of needs at least one Simulator (got none)')
        for index, simulator in enumerate(simulators):
            if not isinstance(simulator, Simulator):
                raise ValueError(f'simulators[{index}] must be a Simulator (got {simulator!r})')
        first = simulators[0]
        for index, simulator in enumerate(simulators[1:], 1):
            difference = _simulator_difference(first, simulator)
            if difference is not None:
                raise ValueError(
                    f'simulators[{index}] differs from simulators[0]: {difference}; a batch '
                    'needs one plant (class and parameters), period, substeps and disturbances')
        return cls(first.plant, [simulator.state for simulator in simulators],
                   [simulator.effort for simulator in simulators], first.step_index,
                   first.period_ns, first.substeps, first.disturbances, first._check)

    def _integrated_second_order(self) -> int:
        """
        Run one period's RK4 substeps from slot `_current`; return the slot of the result.

        The state buffers are (positions, velocities, accelerations), so a stage's state
        derivative (velocities, accelerations) is a view and only the kernel's half is
        computed. Three slots take turns holding the states, the first left unchanged.

        """
        slots = self._slots
        h, half_h, sixth_h, two = self._steps
        work = self._work
        multiply, add = np.multiply, np.add
        (x2, k2, rates2), (x3, k3, rates3), (x4, k4, rates4) = slots[3:]
        start = index = self._current
        s, k1, rates1 = slots[index]
        for step in range(self._substeps):
            rates1()
            multiply(k1, half_h, work)
            add(s, work, x2)
            rates2()
            multiply(k2, half_h, work)
            add(s, work, x3)
            rates3()
            multiply(k3, h, work)
            add(s, work, x4)
            rates4()
            add(k2, k3, work)
            multiply(work, two, work)
            add(k1, work, work)
            add(work, k4, work)
            multiply(work, sixth_h, work)
            index = (start + 1 + step % 2) % 3
            add(s, work, slots[index][0])
            s, k1, rates1 = slots[index]
        return index

    def _integrated(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """Return `states` (n_states, B) after one period's RK4 substeps under `efforts`."""
        rates = self._plant.rates_columns
        h = self._h
        half_h = 0.5 * h
        sixth_h = h / 6.0
        s = states
        for _ in range(self._substeps):
            k1 = rates(s, efforts)
            k2 = rates(s + half_h * k1, efforts)
            k3 = rates(s + half_h * k2, efforts)
            k4 = rates(s + h * k3, efforts)
            s = s + sixth_h * (k1 + 2.0 * (k2 + k3) + k4)
        return s

    def _mask(self, active: ArrayLike) -> np.ndarray:
        """Return `active` as a bool array of shape (B,), raising ValueError otherwise."""
        mask = np.asarray(active)
        if mask.dtype != bool or mask.shape != (self._size,):
            raise ValueError(f'active must be a bool array of shape ({self._size},) (got '
                             f'{active!r})')
        return mask

    def advance(self, efforts: ArrayLike, active: Optional[ArrayLike] = None) -> np.ndarray:
        """
        Advance the live rows one controller period, row b with efforts[b] held over it.

        Parameters
        ----------
        efforts : array_like, shape (B, n_inputs)
            Effort of each row; rows not advanced may hold anything (NaN included).
        active : array_like of bool, shape (B,), optional
            Rows to advance (default: every live row). A live row left out is retired: its
            state stays as it is and it is not advanced again (it gets no `failures` entry).

        Returns
        -------
        numpy.ndarray of bool, shape (B,)
            The rows advanced that ended valid: the new `alive`.

        Raises
        ------
        ValueError
            If `efforts` or `active` has the wrong shape or type. A non-finite effort of an
            advanced row is not raised: that row stops, with the reason in `failures`.

        """
        try:
            efforts = np.asarray(efforts, dtype=float)
        except (TypeError, ValueError):
            efforts = None
        if efforts is None or efforts.shape != self._effort_shape:
            raise ValueError(f'efforts must be an array of shape {self._effort_shape} (got '
                             f'shape {getattr(efforts, "shape", None)})')
        running = self._alive if active is None else self._alive & self._mask(active)
        with np.errstate(all='ignore'):
            return self._advanced(efforts, running).copy()

    def advance_unchecked(self, efforts: np.ndarray, active: Optional[np.ndarray] = None
                          ) -> np.ndarray:
        """
        Return `advance` of inputs already checked: the loop's hot path.

        ``efforts`` a float array (B, n_inputs), ``active`` None or a bool array (B,); the
        caller holds `np.errstate` (floating-point warnings of the rows that fail are its
        own). The array returned is the new `alive` itself, to be read only, until the next
        advance.
        """
        return self._advanced(efforts, self._alive if active is None else self._alive & active)

    def _advanced(self, efforts: np.ndarray, running: np.ndarray) -> np.ndarray:
        """Advance the rows ``running`` one period under ``efforts`` (B, n_inputs); see advance."""
        size = self._size
        u = efforts.T
        fast = self._fast
        if fast:
            np.copyto(self._kernel_efforts, u)
            every_finite = math.isfinite(np.dot(*self._effort_entries))
        else:
            every_finite = math.isfinite(np.add.reduce(efforts, axis=None))
        if not every_finite:
            finite = np.isfinite(efforts).all(axis=1)
            bad = running & ~finite
            if bad.any():
                where = f'at t = {self.t_ns / NS_PER_S} s (step {self._step_index})'
                for row in np.flatnonzero(bad).tolist():
                    self._failures[row] = (
                        f'{where}: effort must be {self._plant.n_inputs} finite numbers '
                        f'{self._plant.input_names} (got {efforts[row].tolist()!r})')
                running = running & finite
        if fast:
            current = self._integrated_second_order()
            s = self._slots[current][0]
        else:
            s = self._integrated(self._states, u)
        step_index = self._step_index + 1
        t_ns = step_index * self._period_ns
        for entry in self._bound:
            disturbance, targets, last = entry
            profile = disturbance.profile(t_ns)
            jump = profile - last
            if jump != 0.0:
                for index, magnitude in targets:
                    s[index] += magnitude * jump
            entry[2] = profile
        ok = running
        if self._check and (self._region or not math.isfinite(
                np.dot(self._state_entries[current], self._state_ones) if fast
                else np.add.reduce(s, axis=None))):
            valid = self._plant.valid_batch(s.T)
            if np.count_nonzero(valid) != size:
                ok = running & valid
                failed = running & ~valid
                if failed.any():
                    where = f'at t = {t_ns / NS_PER_S} s (step {step_index})'
                    for row in np.flatnonzero(failed).tolist():
                        state = s[:, row]
                        reason = self._plant.invalid_reason(state) or (
                            f'{self._plant.name}: state {state.tolist()} is outside the '
                            'valid region')
                        self._failures[row] = f'{where}: {reason}'
        if np.count_nonzero(ok) == size:
            np.copyto(self._efforts, u)
        else:
            np.copyto(s, self._states, where=~ok)
            np.copyto(self._efforts, u, where=ok)
        self._states = s
        if fast:
            self._current = current
        self._alive = ok
        self._step_index = step_index
        return ok

    def measured(self) -> np.ndarray:
        """
        Return each row's state as the controller reads it back from JointState, (B, n_states).

        Row b is `plant.from_joint_state(*plant.to_joint_state(state[b], effort[b]))`, what
        `from_joint_state(*simulator.joint_state())` gives (a new array).

        """
        return self._plant._measured_columns(self._states, self._efforts)

    def measured_view(self) -> np.ndarray:
        """
        Return `measured` without a copy where it is the state itself: the loop's hot path.

        For a plant with the default JointState maps, the transposed view (B, n_states) of
        the states, to be read only, valid until the next `advance`; else `measured`.

        """
        if self._measured_is_state:
            return self._states.T
        return self._plant._measured_columns(self._states, self._efforts)

    @property
    def state(self) -> np.ndarray:
        """Return the physical states at `t`, shape (B, n_states) (a new array)."""
        return self._states.T.copy()

    @property
    def effort(self) -> np.ndarray:
        """Return the efforts held over the last period, shape (B, n_inputs) (a new array)."""
        return self._efforts.T.copy()

    @property
    def alive(self) -> np.ndarray:
        """Return the rows still advanced, bool of shape (B,) (a new array)."""
        return self._alive.copy()

    @property
    def failures(self) -> dict:
        """Return {row: why it stopped, with the time} of the rows that failed (a new dict)."""
        return dict(self._failures)

    @property
    def size(self) -> int:
        """Return the number of rows, B."""
        return self._size
