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
from adaptive_rbf_control.filtered_error import check_hurwitz, MimoFilteredError
from adaptive_rbf_control.laws.common import (
    as_reference, as_state, check_dt, choice, diagonal, effort_limits, finite_number,
    limit_arrays, NetworkWeights, positive_number, scalar_or_vector, StepResult)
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


class MimoGains(Gains):
    """Base of the gains of a MIMO law: diagonals ``kv``, ``lambdas`` and ``adaptation_gain``."""

    def filtered_error(self) -> dict:
        """Validate kv, lambdas (> 0, scalars or n entries, the same n) and F (> 0)."""
        fields = {name: scalar_or_vector(name, getattr(self, name))
                  for name in ('kv', 'lambdas', 'adaptation_gain')}
        kv_size, lambda_size = np.size(fields['kv']), np.size(fields['lambdas'])
        if kv_size > 1 and lambda_size > 1 and kv_size != lambda_size:
            raise ValueError(f'kv and lambdas must have the same length n (got {kv_size} and '
                             f'{lambda_size})')
        return fields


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


class MimoController(GainedController):
    """
    Base of the MIMO laws: n outputs, m inputs, one weight matrix W (N, n), their internals.

    A subclass sets ``_n``, ``_m`` and ``_weights`` (the `NetworkWeights` of W) before `_adopt`.
    """

    _n = 0
    _m = 0
    _weights: NetworkWeights

    @staticmethod
    def mimo_internal_names(n: int) -> tuple:
        """Return e_1..e_n, r_1..r_n, f_hat_1..f_hat_n, weight_norm_f."""
        return tuple(f'{name}_{i}' for name in ('e', 'r', 'f_hat') for i in range(1, n + 1)) + (
            'weight_norm_f',)

    def _adopt_mimo(self, gains: Any) -> None:
        """Name the internals, make W the adaptive state and install the first gains."""
        self.internal_names = self.mimo_internal_names(self._n)
        self._adaptive = (self._weights,)
        self._adopt(gains)

    def _mimo_terms(self, gains: Any, swapping: bool) -> tuple:
        """
        Check the gains for this controller; return K_v, Lambda, the filtered error, limits.

        The adaptation gain is installed too, last (a bad length changes nothing).
        """
        n = self._n
        self._check_outputs(gains, swapping)
        kv = diagonal('kv', gains.kv, n)
        lambdas = diagonal('lambdas', gains.lambdas, n)
        low, high = limit_arrays(gains.effort_min, gains.effort_max, self._m)
        error = MimoFilteredError(lambdas)
        install_adaptation(gains, {'adaptation_gain': self._weights})
        return kv, lambdas, error, low, high

    def _tracking(self, dt: object, state: object, reference: object) -> tuple:
        """
        Check a step's inputs; return dt, z, the reference, e, e' and r = e' + Lambda e.

        ``state`` is z = (z1, z2) (2n,), ``reference`` (n, >= 3) rows z1d, z1d', z1d''.
        """
        dt = check_dt(dt)
        z = as_state('state', state, (2 * self._n,))
        ref = as_reference(reference, self._n, 3)
        e, e_dot = self._error.errors(z, ref)
        return dt, z, ref, e, e_dot, self._error.filtered(e, e_dot)

    def _check_outputs(self, gains: Any, swapping: bool) -> None:
        """Refuse a kv or lambdas with other than 1 or n entries (n is fixed at build)."""
        n = self._n
        for name in ('kv', 'lambdas'):
            value = getattr(gains, name)
            if isinstance(value, tuple) and len(value) not in (1, n):
                reason = ('the number of outputs cannot change via set_gains (build a new '
                          'controller)' if swapping else
                          f'the network has 2n = {2 * n} inputs (give a scalar or n entries)')
                raise ValueError(f'{name} has {len(value)} entries but this controller has '
                                 f'n = {n} outputs; {reason}')

    @property
    def weights(self) -> np.ndarray:
        """W, shape (N, n) (a copy)."""
        return self._weights.weights

    weights_f = weights

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs n (reference rows)."""
        return self._n

    @property
    def n_inputs(self) -> int:
        """Return the number of effort entries m."""
        return self._m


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
