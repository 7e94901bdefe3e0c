"""The interface every plant model of this package implements (ROS-free)."""

from abc import ABC, abstractmethod
import math
import numbers
from typing import Optional, Sequence, Union

import numpy as np

ArrayLike = Union[Sequence[float], np.ndarray]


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
        for name, value in zip(self.state_names, values):
            if not math.isfinite(value):
                raise PlantOutOfRange(
                    f'{self.name}: state {name} = {value} is not finite; every state entry must '
                    'be a finite number')
        self._check_region(values)

    def _check_region(self, values: Sequence[float]) -> None:
        """Raise PlantOutOfRange if finite `values` are outside the model's region."""

    def controller_state(self, state: ArrayLike) -> np.ndarray:
        """
        Return the controller coordinates x (SISO) or z = (z1, z2) (MIMO) of a physical state.

        The default is the identity, right for plants whose physical state is already
        (positions, velocities).

        """
        return np.array(self._floats(state, self.n_states, 'state'))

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
        return np.array(self._floats(position, n_joints, 'position')
                        + self._floats(velocity, n_joints, 'velocity'))

    def _floats(self, values: ArrayLike, length: int, what: str) -> list[float]:
        """Return `values` as Python floats, checking the length."""
        try:
            count = len(values)
        except TypeError:
            count = None
        if count != length:
            raise ValueError(
                f'{self.name}: {what} must be a sequence of {length} numbers (got {values!r})')
        return list(map(float, values))
