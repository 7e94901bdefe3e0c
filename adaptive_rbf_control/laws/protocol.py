"""
What every law and baseline is: the `Controller` protocol, and the code they share for gains.

A controller is built from its gains and its parts (networks, known model), then stepped once
per tick::

    result = controller.step(t, dt, x, reference)   # StepResult: effort, internals
    controller.set_gains(new_gains)                 # refused whole (ValueError) or swapped in
    controller.reset()                              # the adaptive state back to its start

`Gains` is the base of every law's frozen gains dataclass (validated on construction) and
`GainedController` the base of every controller (the gains' type check and swap, ``gains``,
``reset`` of the network weights), so each law writes only what is its own.
"""

from typing import Any, Mapping, Protocol, runtime_checkable, Sequence

from adaptive_rbf_control.choices import ROBUST_MODIFICATIONS
from adaptive_rbf_control.filtered_error import check_hurwitz
from adaptive_rbf_control.laws.common import (
    choice, diagonal, effort_limits, finite_number, NetworkWeights, positive_number,
    StepResult)
import numpy as np


@runtime_checkable
class Controller(Protocol):
    """
    The interface of every control law and baseline (what the node and offline runner call).

    Attributes
    ----------
    internal_names : tuple of str
        Names of the values ``step`` returns as internals, in order.
    order : int
        The highest reference derivative the law uses: ``step`` needs columns y_d^(0..order).
    n_inputs, n_outputs : int
        Effort entries, and reference rows (outputs).
    gains : object
        The gains in use (a `Gains`).

    """

    internal_names: tuple
    order: int
    n_inputs: int
    n_outputs: int
    gains: Any

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute the effort for this period, then update the law's state over dt.

        Parameters
        ----------
        t : float
            Time (s); the laws are time invariant, t is for the common interface.
        dt : float
            Measured period (s), finite and > 0: the forward Euler step of the updates.
        state : array_like
            What the law takes: x of (1), z of (30), or the physical state (baselines).
        reference : array_like, shape (n_outputs, >= order + 1)
            Row i: y_d_i and its derivatives; columns beyond ``order`` are ignored.

        Returns
        -------
        StepResult
            The effort (n_inputs,) clipped into the limits (an array reused between calls),
            and the internals.

        Raises
        ------
        NonFiniteInput
            NaN/Inf in the state or the reference, a bad dt, or a non-finite effort or
            update; the law's state is then unchanged.
        ValueError
            A state or reference of the wrong shape (a programming error).

        """

    def set_gains(self, gains: Any) -> None:
        """Swap ``gains`` in (the adaptive state is kept), or raise ValueError changing nothing."""

    def reset(self) -> None:
        """Restore the initial adaptive state (weights, integral)."""


class Gains:
    """
    Base of the laws' gains: a frozen dataclass whose fields `validated` checks and normalises.

    Subclasses are ``@dataclass(frozen=True)`` and define `validated`; construction raises
    ValueError naming the field and what is allowed, so a gains object is always valid.
    """

    def __post_init__(self) -> None:
        """Validate and normalise the fields (tuples and floats, so the gains stay frozen)."""
        for name, value in self.validated().items():
            object.__setattr__(self, name, value)

    def validated(self) -> Mapping[str, Any]:
        """Return the normalised value of every field that needs it, or raise ValueError."""
        raise NotImplementedError

    def limits(self) -> dict:
        """Validate ``effort_min`` and ``effort_max``: scalars or sequences, min < max."""
        low, high = effort_limits(self.effort_min, self.effort_max)
        return {'effort_min': low, 'effort_max': high}

    def robust(self) -> dict:
        """Validate ``robust_modification`` and its leakage gain ``sigma`` (>= 0)."""
        choice('robust_modification', self.robust_modification, ROBUST_MODIFICATIONS)
        return {'sigma': finite_number('sigma', self.sigma, 0.0)}


class SisoGains(Gains):
    """Base of the gains of a SISO law (Theorems 1 and 2): ``kv`` and the lambdas of (2)."""

    def filtered_error(self) -> dict:
        """Validate ``kv`` (> 0) and ``lambdas`` of the filtered error (2) (Hurwitz)."""
        check_hurwitz(self.lambdas)
        return {'kv': positive_number('kv', self.kv),
                'lambdas': tuple(float(v) for v in self.lambdas)}

    @property
    def order(self) -> int:
        """Relative degree n = len(lambdas) + 1 (of a SISO law's gains)."""
        return len(self.lambdas) + 1


class GainedController:
    """
    Base of the controllers: the gains' type check, ``gains``, `set_gains` and `reset`.

    A subclass sets ``gains_type``, calls `_adopt` at the end of its constructor and defines
    ``_install(gains, swapping)``, which builds everything derived from the gains before it
    assigns anything, so a failure changes nothing. `reset` restores ``_adaptive`` (the
    `NetworkWeights` of the law's networks); a baseline with other state overrides it.
    """

    #: The gains class the controller takes.
    gains_type: type = Gains
    _adaptive: Sequence[NetworkWeights] = ()

    def _checked(self, gains: Any) -> Any:
        if not isinstance(gains, self.gains_type):
            raise ValueError(f'gains must be {self.gains_type.__name__} '
                             f'(got {type(gains).__name__})')
        return gains

    def _adopt(self, gains: Any) -> None:
        """Install the first gains."""
        self._install(self._checked(gains), False)

    def _install(self, gains: Any, swapping: bool) -> None:
        raise NotImplementedError

    @property
    def gains(self) -> Any:
        """Return the gains in use."""
        return self._gains

    def set_gains(self, new_gains: Any) -> None:
        """
        Validate ``new_gains`` and swap them in; the adaptive state (weights, integral) is kept.

        Raises
        ------
        ValueError
            If they are not of the controller's gains type, or do not fit what it was built
            for (the order n, the outputs, the neurons, the inputs); the old gains stay.

        """
        self._install(self._checked(new_gains), True)

    def reset(self) -> None:
        """Restore the initial weights."""
        for weights in self._adaptive:
            weights.reset()


def install_adaptation(gains: Any, weights: Mapping[str, NetworkWeights]) -> None:
    """
    Set each network's adaptation gain from the field of ``gains`` named by its key.

    Every diagonal is checked against its network's size before any is set, so a bad length
    (a ValueError) changes nothing.
    """
    arrays = [diagonal(name, getattr(gains, name), network.size)
              for name, network in weights.items()]
    for network, array in zip(weights.values(), arrays):
        network.set_gain(array)
