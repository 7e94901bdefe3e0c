"""The interface every plant model of this package implements (ROS-free)."""

from abc import ABC, abstractmethod
import math
import numbers
from typing import Optional, Sequence, Union

import numpy as np

ArrayLike = Union[Sequence[float], np.ndarray]
_FLOAT = np.dtype(float)


def stacked_rows(states: np.ndarray, out: np.ndarray) -> Optional[np.ndarray]:
    """
    Return the rows of ``states`` and then ``out`` as one array, a view; None if they are apart.

    For a `PlantModel._second_order_kernels` stage whose ``out`` rows directly follow its
    ``states`` rows in one C-contiguous buffer (as `plant_sims.batch.BatchSimulator` lays them
    out), so a kernel may use ``out`` as scratch and work on the stacked rows in one call.
    """
    base = states.base
    if base is None or out.base is not base or base.ndim != 2 \
            or not (base.flags.c_contiguous and states.flags.c_contiguous
                    and out.flags.c_contiguous) \
            or base.shape != (states.shape[0] + out.shape[0], states.shape[1]) \
            or states.ctypes.data != base.ctypes.data \
            or out.ctypes.data != base.ctypes.data + states.nbytes:
        return None
    return base


class PlantOutOfRange(ValueError):
    """A plant state outside the region where the model (or its controller form) holds."""


def finite_number(owner: str, key: str, value: object, positive: bool = False) -> float:
    """
    Return `value` as a float, raising ValueError unless it is a finite real (and > 0).

    Parameters
    ----------
    owner : str
        Who validates (named in the message), e.g. 'mems'.
    key : str
        Parameter name (named in the message).
    value : object
        The value given.
    positive : bool
        Require value > 0.

    """
    is_real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (is_real and math.isfinite(value) and (value > 0 or not positive)):
        required = 'a finite number > 0' if positive else 'a finite number'
        raise ValueError(f'{owner}: {key} must be {required} (got {value!r})')
    return float(value)


class PlantModel(ABC):
    """
    A continuous-time plant with a physical state and the paper's controller coordinates.

    Subclasses set the class attributes below and implement `rates`, `drift`, `input_gain` and
    `default_initial_state`; the rest has working defaults for mechanical plants whose state is
    (positions, velocities) and whose controller coordinates equal the physical state.

    Attributes
    ----------
    name : str
        Registry name (see `plant_sims.make_plant`).
    state_names, state_units : tuple of str
        Names and units of the physical state, in the order of `rates`.
    input_names, input_units : tuple of str
        Names and units of the effort entries (the `effort` topic's JointState names).
    output_names : tuple of str
        Names of the outputs y (the `reference` topic's joint names).
    joint_names : tuple of str
        Names of the `state` topic's JointState entries.
    relative_degree : int
        Order n of the controller form (1) or (30): number of controller coordinates per output.
    output_index : tuple of int
        For each output, the index of the physical state it is (and that an output
        disturbance displaces); ``output(state)[j] == state[output_index[j]]``.

    Notes
    -----
    The physical state is what the simulator integrates; the controller state x (SISO, plant
    (1)) or z = (z1, z2) (MIMO, plant (30)) is what the controllers see, from
    `controller_state`. `drift` and `input_gain` give f and g of x_n' = f(x) + g(x) u, or of
    z2' = f(z) + g(z) u, as functions of the controller state.

    """

    name: str = ''
    state_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    relative_degree: int = 0
    output_index: tuple[int, ...] = ()

    @property
    def n_states(self) -> int:
        """Return the number of physical states."""
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        """Return the number of effort entries."""
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs y."""
        return len(self.output_names)

    @property
    @abstractmethod
    def default_initial_state(self) -> np.ndarray:
        """Return the physical initial state used when a scenario gives none (a new array)."""

    @abstractmethod
    def rates(self, state: Sequence[float], effort: Sequence[float]) -> tuple[float, ...]:
        """
        Return d(state)/dt on plain floats (the simulator's hot path).

        Parameters
        ----------
        state : sequence of float
            Physical state, length `n_states`.
        effort : sequence of float
            Effort, length `n_inputs`.

        Returns
        -------
        tuple of float
            d(state)/dt.

        """

    def rates_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """
        Return d(state)/dt of B states at once, each state a column (the batch hot path).

        Parameters
        ----------
        states : numpy.ndarray, shape (n_states, B)
            Physical states, one per column (row i holds state entry i of every copy).
        efforts : numpy.ndarray, shape (n_inputs, B)
            Efforts, one per column.

        Returns
        -------
        numpy.ndarray, shape (n_states, B)
            Column b is `rates(states[:, b], efforts[:, b])`.

        Raises
        ------
        NotImplementedError
            If the plant has no vectorised rates (this default).

        """
        raise NotImplementedError(
            f'{self.name}: {type(self).__name__} has no rates_columns, the vectorised rates '
            'a batch simulation needs')

    def rates_batch(self, states: ArrayLike, efforts: ArrayLike) -> np.ndarray:
        """
        Return d(state)/dt of B states at once.

        Parameters
        ----------
        states : array_like, shape (B, n_states)
            Physical states, one per row.
        efforts : array_like, shape (B, n_inputs)
            Efforts, one per row.

        Returns
        -------
        numpy.ndarray, shape (B, n_states)
            Row b is `rates(states[b], efforts[b])`.

        Raises
        ------
        ValueError
            If an array has the wrong shape, or the batch sizes differ.

        """
        states = self._batch(states, self.n_states, 'states')
        efforts = self._batch(efforts, self.n_inputs, 'efforts', len(states))
        return self.rates_columns(states.T, efforts.T).T

    def _second_order_kernels(self, stages: Sequence[tuple[np.ndarray, np.ndarray]]
                              ) -> Optional[tuple[np.ndarray, list]]:
        """
        Return in-place kernels of the second half of `rates_columns`, None if there are none.

        Plants whose state is (positions, velocities), with the first half of d(state)/dt the
        second half of the state, may give them (the batch simulator's specialised RK4).

        Parameters
        ----------
        stages : sequence of (states, out) pairs of numpy.ndarray
            Fixed buffers: states (n_states, B), out (n_states // 2, B), both C-contiguous.

        Returns
        -------
        (efforts, kernels) or None
            efforts: a buffer (n_inputs, B) the caller fills before calling a kernel;
            kernels[i]: a callable of no arguments that writes into stages[i]'s `out` the
            rows n_states // 2 onwards of `rates_columns(states, efforts)`, the same doubles
            (floating-point errors ignored by the caller). The kernels share work buffers.

        """
        del stages
        return None

    def _measured_columns(self, states: np.ndarray, efforts: np.ndarray) -> np.ndarray:
        """
        Return `measured_batch(states.T, efforts.T)` of valid columns, unchecked (a new array).

        Parameters
        ----------
        states : numpy.ndarray, shape (n_states, B)
            Physical states, one per column.
        efforts : numpy.ndarray, shape (n_inputs, B)
            Efforts, one per column.

        """
        if type(self).measured_batch is PlantModel.measured_batch:
            return np.array(states.T)
        return self.measured_batch(states.T, efforts.T)

    @abstractmethod
    def drift(self, x: ArrayLike) -> Union[float, np.ndarray]:
        """Return f in controller coordinates: a float (SISO) or an ndarray (n,) (MIMO)."""

    @abstractmethod
    def input_gain(self, x: ArrayLike) -> Union[float, np.ndarray]:
        """Return g in controller coordinates: a float (SISO) or an ndarray (n, m) (MIMO)."""

    def scaled(self, scale: float) -> 'PlantModel':
        """
        Return this plant with its physical parameters times ``scale``: a model mismatch.

        The simulator integrates the scaled plant while the controller keeps this one's model.

        Raises
        ------
        ValueError
            If the plant has no parameters to scale (``scale`` must then be 1).

        """
        if scale == 1.0:
            return self
        return self._scaled(scale)

    def _scaled(self, scale: float) -> 'PlantModel':
        raise ValueError(f'plant {self.name} has no parameters to scale: plant_scale must be '
                         f'1.0 for it (got {scale})')

    def derivative(self, t: float, state: ArrayLike, effort: ArrayLike) -> np.ndarray:
        """
        Return the time derivative of the physical state as an ndarray.

        Parameters
        ----------
        t : float
            Time (s). The paper's plants are time-invariant, so it is not used.
        state : array_like
            Physical state, shape (n_states,).
        effort : array_like
            Effort, shape (n_inputs,).

        Returns
        -------
        numpy.ndarray
            d(state)/dt, shape (n_states,) (a new array).

        """
        del t
        values = self._floats(state, self.n_states, 'state')
        inputs = self._floats(effort, self.n_inputs, 'effort')
        return np.array(self.rates(values, inputs))

    def output(self, state: ArrayLike) -> np.ndarray:
        """Return the outputs y = (state[i] for i in output_index), shape (n_outputs,)."""
        return np.array([float(state[i]) for i in self.output_index])

    def check_valid(self, state: ArrayLike) -> None:
        """
        Raise PlantOutOfRange unless `state` lies in the model's valid region.

        Every plant requires a finite state; subclasses add their own bounds.

        Raises
        ------
        ValueError
            If the state has the wrong length.
        PlantOutOfRange
            If an entry is not finite or the state is outside the valid region.

        """
        values = self._floats(state, self.n_states, 'state')
        if not all(map(math.isfinite, values)):
            for name, value in zip(self.state_names, values):
                if not math.isfinite(value):
                    raise PlantOutOfRange(
                        f'{self.name}: state {name} = {value} is not finite; every state entry '
                        'must be a finite number')
        self._check_region(values)

    def _check_region(self, values: Sequence[float]) -> None:
        """Raise PlantOutOfRange if finite `values` are outside the model's region."""

    def valid_batch(self, states: ArrayLike) -> np.ndarray:
        """
        Tell, for each of B states, whether `check_valid` accepts it.

        Parameters
        ----------
        states : array_like, shape (B, n_states)
            Physical states, one per row.

        Returns
        -------
        numpy.ndarray of bool, shape (B,)
            False where `check_valid(states[b])` raises PlantOutOfRange (a non-finite entry or
            a state outside the valid region); `invalid_reason` gives the message.

        Raises
        ------
        ValueError
            If `states` has the wrong shape.

        """
        states = self._batch(states, self.n_states, 'states')
        finite = np.isfinite(states).all(axis=1)
        region = self._region_batch(states)
        return finite if region is None else finite & region

    def _region_batch(self, states: np.ndarray) -> Optional[np.ndarray]:
        """Return, per row of `states` (B, n_states), whether `_check_region` passes; None: all."""

    def invalid_reason(self, state: ArrayLike) -> Optional[str]:
        """Return the PlantOutOfRange message of `check_valid(state)`, None if it is valid."""
        try:
            self.check_valid(state)
        except PlantOutOfRange as error:
            return str(error)
        return None

    def controller_state(self, state: ArrayLike) -> np.ndarray:
        """
        Return the controller coordinates x (SISO) or z = (z1, z2) (MIMO) of a physical state.

        The default is the identity, right for plants whose physical state is already
        (positions, velocities).

        """
        if type(state) is np.ndarray and state.dtype == _FLOAT \
                and state.shape == (self.n_states,):
            return state.copy()
        return np.array(self._floats(state, self.n_states, 'state'))

    def controller_state_batch(self, states: ArrayLike) -> np.ndarray:
        """
        Return the controller coordinates of B physical states, shape (B, n_states).

        Row b is `controller_state(states[b])`; the default is the identity (a new array).

        Raises
        ------
        ValueError
            If `states` is not of shape (B, n_states).

        """
        return np.array(self._batch(states, self.n_states, 'states'))

    def measured_batch(self, states: ArrayLike, efforts: ArrayLike) -> np.ndarray:
        """
        Return what B states read back through JointState are, shape (B, n_states).

        Parameters
        ----------
        states : array_like, shape (B, n_states)
            Physical states, one per row.
        efforts : array_like, shape (B, n_inputs)
            The efforts being applied, one per row.

        Returns
        -------
        numpy.ndarray, shape (B, n_states)
            Row b is `from_joint_state(*to_joint_state(states[b], efforts[b]))` (a new array):
            the state itself for the default JointState maps (positions, then velocities).

        Raises
        ------
        ValueError
            If an array has the wrong shape, or the batch sizes differ.

        """
        states = self._batch(states, self.n_states, 'states')
        self._batch(efforts, self.n_inputs, 'efforts', len(states))
        return np.array(states)

    def to_joint_state(
            self, state: ArrayLike, effort: Optional[ArrayLike] = None
    ) -> tuple[list[float], list[float]]:
        """
        Return JointState (position, velocity) lists of a state, aligned with `joint_names`.

        Parameters
        ----------
        state : array_like
            Physical state.
        effort : array_like, optional
            The effort being applied. Not needed by the default (state = positions then
            velocities); plants whose joint velocities depend on the input require it.

        """
        del effort
        values = self._floats(state, self.n_states, 'state')
        n_joints = len(self.joint_names)
        return values[:n_joints], values[n_joints:]

    def from_joint_state(self, position: ArrayLike, velocity: ArrayLike) -> np.ndarray:
        """Return the physical state of JointState position and velocity (`to_joint_state`^-1)."""
        n_joints = len(self.joint_names)
        if type(position) is list and type(velocity) is list \
                and len(position) == n_joints and len(velocity) == n_joints:
            return np.array(list(map(float, position + velocity)))
        return np.array(self._floats(position, n_joints, 'position')
                        + self._floats(velocity, n_joints, 'velocity'))

    def _floats(self, values: ArrayLike, length: int, what: str) -> list[float]:
        """Return `values` as Python floats, checking the length."""
        if type(values) is np.ndarray and values.dtype == _FLOAT and values.shape == (length,):
            return values.tolist()
        try:
            count = len(values)
        except TypeError:
            count = None
        if count != length:
            raise ValueError(
                f'{self.name}: {what} must be a sequence of {length} numbers (got {values!r})')
        return list(map(float, values))

    def _batch(self, values: ArrayLike, width: int, what: str,
               count: Optional[int] = None) -> np.ndarray:
        """Return `values` as a float array of shape (B, width), checking it (and B = count)."""
        array = np.asarray(values, dtype=float)
        if array.ndim != 2 or array.shape[1] != width or (
                count is not None and array.shape[0] != count):
            rows = 'B' if count is None else str(count)
            raise ValueError(f'{self.name}: {what} must be an array of shape ({rows}, {width}) '
                             f'(got shape {array.shape})')
        return array
