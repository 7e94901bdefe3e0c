"""
Pieces shared by the adaptive laws and the baselines.

The step result, the `NonFiniteInput` error, validation of gains, effort limits, the sliding
switch of Theorem 2 and the network weights with the (optionally robust) gradient step of the
weight update laws (`NetworkWeights`).
"""

from dataclasses import dataclass
import math
import operator
from typing import Sequence

from adaptive_rbf_control.choices import SLIDING_SWITCHES
from adaptive_rbf_control.filtered_error import FilteredError
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np

# Arrays up to this size are checked entry by entry (quicker than a numpy reduction).
_FEW = 8
_FLOAT = np.dtype(float)
# NetworkWeights.propose's pending step when it is the whole new W, not a scale of phi.
_WHOLE = object()


@dataclass
class StepResult:
    """
    What a controller's ``step`` returns.

    Attributes
    ----------
    effort : numpy.ndarray
        The effort to apply, shape (n_inputs,), already clipped into the effort limits.
    internals : tuple of float
        Values aligned with the controller's ``internal_names``.

    Notes
    -----
    The effort array belongs to the controller and is overwritten by its next ``step``: copy
    it to keep it. The internals are a new tuple each step; storing them (a row of an array,
    a message's bytes) is the caller's, which spares the law a conversion it may not need.

    """

    effort: np.ndarray
    internals: tuple


class NonFiniteInput(ValueError):
    """
    A step was refused: NaN/Inf in the state or reference, a bad dt, or a non-finite effort.

    Raised before any weight or integrator state is changed, so the controller is exactly as it
    was before the call.
    """


def finite_number(name: str, value: object, minimum: float = -math.inf,
                  strict: bool = False) -> float:
    """
    Return ``value`` as a float, or raise ValueError naming ``name`` and what is allowed.

    Parameters
    ----------
    name : str
        Name used in the error message.
    value : object
        The value to check (a real number; bool is refused).
    minimum : float
        Lower bound.
    strict : bool
        If True the bound is exclusive (``value > minimum``), else inclusive.

    Returns
    -------
    float
        The checked value.

    """
    what = 'a finite number'
    if minimum > -math.inf:
        what += f' {">" if strict else ">="} {minimum:g}'
    shown = value.item() if isinstance(value, np.generic) else value
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be {what} (got {shown!r})') from None
    if not math.isfinite(number) or number < minimum or (strict and number == minimum):
        raise ValueError(f'{name} must be {what} (got {shown!r})')
    return number


def positive_number(name: str, value: object) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise ValueError."""
    return finite_number(name, value, 0.0, strict=True)


def scalar_or_vector(name: str, value: object, minimum: float = 0.0,
                     strict: bool = True) -> float | tuple[float, ...]:
    """
    Validate a gain given as a scalar or as a sequence (a diagonal).

    Parameters
    ----------
    name : str
        Name used in the error message.
    value : object
        A number or a non-empty one-dimensional sequence of numbers.
    minimum, strict : float, bool
        Every entry must be ``> minimum`` (strict) or ``>= minimum``.

    Returns
    -------
    float or tuple of float
        The scalar, or the entries as a tuple (hashable, so the gains stay frozen values).

    """
    array = np.asarray(value, dtype=object)
    if array.ndim == 0:
        return finite_number(name, value, minimum, strict)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f'{name} must be a number or a non-empty 1-D sequence of numbers '
                         f'(got {value!r})')
    return tuple(finite_number(f'{name}[{i}]', v, minimum, strict) for i, v in enumerate(array))


def diagonal(name: str, value: float | tuple[float, ...], size: int) -> np.ndarray:
    """
    Broadcast a validated scalar-or-vector gain to an array of length ``size``.

    A scalar or a one-entry sequence applies to every element.

    Raises
    ------
    ValueError
        If ``value`` is a sequence whose length is neither 1 nor ``size``.

    """
    array = np.asarray(value, dtype=float)
    if array.size == 1:
        return np.full(size, float(array.reshape(-1)[0]))
    if array.shape != (size,):
        raise ValueError(f'{name} has {array.size} entries but {size} are needed '
                         '(give a scalar, one entry, or one entry per element)')
    return array.copy()


def effort_limits(effort_min: object, effort_max: object
                  ) -> tuple[float | tuple[float, ...], float | tuple[float, ...]]:
    """
    Validate effort limits: scalars or sequences, not NaN, ``effort_min < effort_max``.

    Infinite limits are allowed (no limit). Returns the two limits as floats or tuples.
    """
    limits = []
    for name, value in (('effort_min', effort_min), ('effort_max', effort_max)):
        array = np.asarray(value, dtype=object)
        if array.ndim > 1 or array.size == 0:
            raise ValueError(f'{name} must be a number or a 1-D sequence of numbers '
                             f'(got {value!r})')
        entries = []
        for v in array.reshape(-1):
            try:
                if isinstance(v, (bool, np.bool_)):
                    raise TypeError
                number = float(v)
            except (TypeError, ValueError):
                number = math.nan
            if math.isnan(number):
                raise ValueError(f'{name} must hold numbers, +-inf allowed (got {value!r})')
            entries.append(number)
        limits.append(entries[0] if array.ndim == 0 else tuple(entries))
    low, high = (np.asarray(limit, dtype=float) for limit in limits)
    try:
        ordered = bool(np.all(low < high))
    except ValueError:
        raise ValueError(f'effort_min and effort_max have different lengths '
                         f'({low.size} and {high.size})') from None
    if low.shape and high.shape and low.shape != high.shape:
        raise ValueError(f'effort_min and effort_max have different lengths '
                         f'({low.size} and {high.size})')
    if not ordered:
        raise ValueError(f'effort_min must be < effort_max for every input '
                         f'(got {limits[0]!r} and {limits[1]!r})')
    return limits[0], limits[1]


def limit_arrays(effort_min: object, effort_max: object, n_inputs: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast validated effort limits to two arrays of shape (n_inputs,)."""
    return (diagonal('effort_min', effort_min, n_inputs),
            diagonal('effort_max', effort_max, n_inputs))


def choice(name: str, value: object, allowed: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise ValueError listing them."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f'{name} must be one of {", ".join(map(repr, allowed))} '
                         f'(got {value!r})')
    return value


def validate_switch(sliding_switch: object, boundary_layer: object) -> tuple[str, float]:
    """Validate the sliding switch and its boundary layer (> 0 unless the switch is 'sign')."""
    kind = choice('sliding_switch', sliding_switch, SLIDING_SWITCHES)
    if kind == 'sign':
        return kind, finite_number('boundary_layer', boundary_layer, 0.0)
    try:
        return kind, positive_number('boundary_layer', boundary_layer)
    except ValueError as error:
        raise ValueError(f'{error}; sliding_switch={kind!r} needs a boundary layer '
                         'width > 0') from None


def sliding_switch(r: float, kind: str, boundary_layer: float) -> float:
    """
    Return the switching function s(r) of the sliding term u2 of Theorem 2.

    Parameters
    ----------
    r : float
        Filtered error (2).
    kind : {'sign', 'saturation', 'tanh'}
        'sign' is the paper's sgn(r); 'saturation' is r / boundary_layer clipped to [-1, 1];
        'tanh' is tanh(r / boundary_layer).
    boundary_layer : float
        Width of the boundary layer (> 0 for 'saturation' and 'tanh'; unused for 'sign').

    Returns
    -------
    float
        s(r) in [-1, 1].

    Notes
    -----
    u2 = (|g^| / g_l) |u1| s(r); the paper (Theorem 2, (16)) uses s = sgn, which chatters in
    discrete time; the boundary-layer forms trade an O(boundary_layer) band of r for a smooth
    effort.

    """
    if kind == 'sign':
        return math.copysign(1.0, r) if r != 0.0 else 0.0
    if kind == 'saturation':
        return min(1.0, max(-1.0, r / boundary_layer))
    return math.tanh(r / boundary_layer)


def leakage(kind: str, sigma: float, r_norm: float) -> float:
    """
    Coefficient c of the robust term c (W - W0) in a weight update law.

    Parameters
    ----------
    kind : {'none', 'sigma', 'e_modification'}
        Robust modification.
    sigma : float
        Leakage gain (>= 0).
    r_norm : float
        |r| (SISO) or the Euclidean norm of r (MIMO).

    Returns
    -------
    float
        0 for 'none', sigma for 'sigma', sigma |r| for 'e_modification'.

    """
    if kind == 'sigma':
        return sigma
    if kind == 'e_modification':
        return sigma * r_norm
    return 0.0


@dataclass(frozen=True)
class SisoTerms:
    """
    What the step of a SISO law (Theorem 1 or 2) needs of its gains, as Python floats.

    Attributes
    ----------
    filter_row : tuple of float
        Coefficients of the filtered error (2) over e^(0..n-1): r = sum_k filter_row[k] e^(k).
    feedforward_row : tuple of float
        Coefficients of the lambda term of (3) and (17), l1 e^(n-1) + ... + l_(n-1) e^(1),
        over e^(0..n-1).
    effort_min, effort_max : float
        The effort limits.

    Notes
    -----
    Both terms are linear in e: their coefficients, read from `FilteredError` once, let the
    step evaluate them on Python floats (a numpy call costs more than the arithmetic of n
    entries).

    """

    filter_row: tuple
    feedforward_row: tuple
    effort_min: float
    effort_max: float

    @classmethod
    def of(cls, gains, order: int) -> 'SisoTerms':
        """
        Return the terms of ``gains`` (Theorem1Gains or Theorem2Gains) for a law of ``order``.

        Raises
        ------
        ValueError
            If the gains are for another order n, which fixes the law's networks.

        """
        if gains.order != order:
            raise ValueError(f'the order cannot change via set_gains (controller built for '
                             f'n = {order}, gains have n = {gains.order}); build a new '
                             'controller')
        error = FilteredError(gains.lambdas)
        unit = np.eye(order)
        low, high = limit_arrays(gains.effort_min, gains.effort_max, 1)
        return cls(tuple(error.filtered(row) for row in unit),
                   tuple(error.feedforward(row) for row in unit), float(low[0]),
                   float(high[0]))


class NetworkWeights:
    """
    The output weights W of one RBF network and one forward Euler step of their update law.

    Parameters
    ----------
    network : RBFNetwork
        The network whose output W^T phi(x) the weights make.
    initial : numpy.ndarray
        W(0), shape (N,) (one output) or (N, k) (k outputs); also the anchor W0 that a robust
        modification leaks towards.

    Notes
    -----
    The update is W' = -F (phi s^T + c (W - W0)): (12), (24)/(25) or (41) with c = 0, and
    sigma- or e-modification otherwise (see `leakage`); s is the signal multiplying phi.

    W is kept transposed, (k, N), and stacked above a row that receives phi(x): one
    matrix-vector product of the stack with phi gives W^T phi and |phi|^2 together
    (`evaluate`). For the paper's law with F = F I (c = 0, one adaptation gain), one step is
    W <- W + phi a^T with a = -dt F s, so the squared Frobenius norm after it is

        |W + phi a^T|^2 = |W|^2 + 2 a . (W^T phi) + |a|^2 |phi|^2

    known from numbers already computed, before W is touched: `propose` checks the step
    finite (a non-finite entry makes the sum of squares non-finite) and `commit` applies it in
    place, so a refused step changes nothing and a tick costs one product and one scaled
    addition, the floor of the law. The norm is carried from step to step this way; its
    rounding error grows by a few units in the last place per step (relative 1e-10 after
    10^6 steps) and `reset` or any other change of W (`changed`) recomputes it exactly.
    Otherwise (a gain per neuron, or leakage) the new W is computed whole into a spare array
    and its norm exactly.

    """

    def __init__(self, network: RBFNetwork, initial: np.ndarray) -> None:
        size = network.n_neurons
        self._network = network
        self._shape = initial.shape
        self._rows = 1 if initial.ndim == 1 else initial.shape[1]
        self._initial = np.array(initial.reshape(size, self._rows).T)
        self._stack = np.zeros((self._rows + 1, size))
        self._weights = self._stack[:self._rows]
        #: phi(x) of the last `evaluate` (a row of the stack).
        self.basis = self._stack[self._rows]
        self._weights[...] = self._initial
        self._spare = np.empty((self._rows, size))
        self._scratch = np.empty((self._rows, size))
        self._scratch_row = self._scratch[0]
        self._step = np.zeros(())
        self._gain: float | np.ndarray = 1.0
        self._squared = _squared_norm(self._weights)
        self._pending: float | list | None = None
        self._proposed = self._squared
        self._phi_squared = 0.0

    @property
    def size(self) -> int:
        """Return the number of neurons N."""
        return self._network.n_neurons

    def set_gain(self, gain: np.ndarray) -> None:
        """Use the adaptation gain F: its diagonal, shape (N,), entries > 0."""
        first = float(gain[0])
        self._gain = first if bool((gain == first).all()) else gain[np.newaxis, :].copy()

    @property
    def weights(self) -> np.ndarray:
        """W in its own shape, (N,) or (N, k) (a copy)."""
        return self._weights.T.reshape(self._shape).copy()

    @property
    def rows(self) -> np.ndarray:
        """W^T, shape (k, N) (the live array: a change must be followed by `changed`)."""
        return self._weights

    @property
    def norm(self) -> float:
        """Frobenius norm |W|."""
        return math.sqrt(max(self._squared, 0.0))

    def reset(self) -> None:
        """Restore W(0)."""
        self._weights[...] = self._initial
        self.changed()

    def changed(self) -> None:
        """Recompute the norm after W was changed in place (a projection)."""
        self._squared = _squared_norm(self._weights)

    def evaluate(self, x: np.ndarray) -> list[float]:
        """Evaluate phi(x) into `basis`; return W^T phi(x) (k entries) then |phi(x)|^2."""
        self._network.basis(x, out=self.basis)
        return self._stack.dot(self.basis).tolist()

    def propose(self, signal: float | Sequence[float], leak: float, dt: float,
                products: Sequence[float]) -> float:
        """
        Prepare one step of the update law over dt; return the norm of W after it.

        Parameters
        ----------
        signal : float or sequence of float
            s, one entry per output (a float for one output).
        leak : float
            The robust modification's coefficient c (0: the paper's law).
        dt : float
            Step (s).
        products : sequence of float
            What `evaluate` returned at the state of this step.

        Raises
        ------
        NonFiniteInput
            If the step is not finite (or its squared norm overflows, |W| > 1e154); W is
            unchanged and nothing is pending.

        """
        self._pending = None
        phi_squared = self._phi_squared = products[-1]
        if leak == 0.0 and type(self._gain) is float:
            scale = -dt * self._gain
            if self._rows == 1:
                step = scale * signal
                squared = self._squared + step * (2.0 * products[0] + step * phi_squared)
            else:
                step = [scale * value for value in signal]
                squared = self._squared + sum(
                    a * (2.0 * output + a * phi_squared) for a, output in zip(step, products))
        else:
            step = _WHOLE
            delta = self._scratch
            np.multiply.outer(np.reshape(signal, self._rows), self.basis, out=delta)
            if leak != 0.0:
                np.subtract(self._weights, self._initial, out=self._spare)
                self._spare *= leak
                delta += self._spare
            delta *= self._gain
            delta *= -dt
            np.add(self._weights, delta, out=self._spare)
            squared = _squared_norm(self._spare)
        if not math.isfinite(squared):
            raise NonFiniteInput('the weight update is not finite; weights left unchanged')
        self._pending, self._proposed = step, squared
        return math.sqrt(max(squared, 0.0))

    def update(self, signal: float | Sequence[float], leak: float, dt: float,
               products: Sequence[float]) -> float:
        """`propose` and `commit` in one: take the step; return the norm of W after it."""
        if leak != 0.0 or self._rows != 1 or type(self._gain) is not float:
            weight_norm = self.propose(signal, leak, dt, products)
            self.commit()
            return weight_norm
        self._pending = None
        phi_squared = self._phi_squared = products[-1]
        step = -dt * self._gain * signal
        squared = self._squared + step * (2.0 * products[0] + step * phi_squared)
        if not math.isfinite(squared):
            raise NonFiniteInput('the weight update is not finite; weights left unchanged')
        self._step[()] = step
        np.multiply(self.basis, self._step, out=self._scratch_row)
        np.add(self._weights, self._scratch, out=self._weights)
        self._squared = self._proposed = squared
        return math.sqrt(max(squared, 0.0))

    def output_change(self) -> float:
        """Return how much the pending step changes W^T phi(x) (one output)."""
        if self._pending is _WHOLE:
            return float(self._spare[0].dot(self.basis) - self._weights[0].dot(self.basis))
        return self._pending * self._phi_squared

    def commit(self) -> None:
        """Apply the step `propose` prepared."""
        step, self._pending = self._pending, None
        if step is _WHOLE:
            self._weights[...] = self._spare
        elif self._rows == 1:
            self._step[()] = step  # a 0-d array multiplies quicker than a float
            np.multiply(self.basis, self._step, out=self._scratch_row)
            np.add(self._weights, self._scratch, out=self._weights)
        else:
            np.multiply.outer(step, self.basis, out=self._scratch)
            np.add(self._weights, self._scratch, out=self._weights)
        self._squared = self._proposed


def _squared_norm(array: np.ndarray) -> float:
    """Return the sum of squares of a contiguous array (inf or NaN if an entry is not)."""
    flat = array.reshape(-1)
    return float(flat.dot(flat))


def all_finite(array: np.ndarray) -> bool:
    """
    Return True iff every entry of ``array`` is finite.

    A few entries are tested one by one as Python floats; for more, a NaN or an infinite
    entry always makes the sum of squares non-finite, so a finite one settles it in one
    product, and only one that overflows needs the element-wise test.
    """
    flat = array if array.ndim == 1 else array.reshape(-1)
    if flat.size <= _FEW:
        return all(map(math.isfinite, flat.tolist()))
    return math.isfinite(flat.dot(flat)) or bool(np.isfinite(flat).all())


def clip_effort(effort: np.ndarray, low: np.ndarray, high: np.ndarray,
                out: np.ndarray) -> np.ndarray:
    """Clip ``effort`` into [low, high] element-wise, into ``out``."""
    np.maximum(effort, low, out=out)
    return np.minimum(out, high, out=out)


def norm(array: np.ndarray) -> float:
    """Return the Euclidean (Frobenius for a matrix) norm of a contiguous array."""
    flat = array.reshape(-1)
    return math.sqrt(float(np.dot(flat, flat)))


def check_dt(dt: object) -> float:
    """Return dt as a float, or raise `NonFiniteInput` unless it is finite and > 0."""
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise NonFiniteInput(f'dt must be a finite number > 0 s (got {dt!r})') from None
    if not (math.isfinite(value) and value > 0.0):
        raise NonFiniteInput(f'dt must be a finite number > 0 s (got {dt!r})')
    return value


def as_state(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """
    Return ``value`` as a float array of ``shape``, checking it is finite.

    Raises
    ------
    ValueError
        If the shape is wrong (a programming error, not a bad sample).
    NonFiniteInput
        If any entry is NaN or infinite.

    """
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape} (got {array.shape})')
    if not all_finite(array):
        raise NonFiniteInput(f'{name} has NaN or Inf entries: {array}')
    return array


def as_reference(value: object, n_outputs: int, min_columns: int) -> np.ndarray:
    """
    Return the used columns of a reference array (n_outputs, >= min_columns), checked finite.

    A SISO reference may also be given as a 1-D row. Columns beyond ``min_columns`` are
    ignored (a reference of higher order than the law needs is fine).
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 1 and n_outputs == 1:
        array = array[np.newaxis, :]
    if array.ndim != 2 or array.shape[0] != n_outputs or array.shape[1] < min_columns:
        raise ValueError(f'reference must have shape ({n_outputs}, k) with k >= {min_columns} '
                         f'(rows: outputs, columns: derivatives 0..k-1) (got {array.shape})')
    used = array[:, :min_columns]
    if not all_finite(used):
        raise NonFiniteInput(f'reference has NaN or Inf entries: {used}')
    return used


def tracking_errors(state: object, reference: object, order: int
                    ) -> tuple[np.ndarray, list[float], list[float]]:
    """
    Return x, y_d^(0..n) and the errors e^(k) = y_d^(k) - x_(k+1) of a SISO law, checked finite.

    Parameters
    ----------
    state : array_like, shape (n,)
        x = (x1, ..., xn).
    reference : array_like, shape (1, >= n + 1) or (>= n + 1,)
        y_d^(0..n) (columns beyond n are ignored).
    order : int
        n.

    Returns
    -------
    x : numpy.ndarray
        The state as a float array (``state`` itself when it is one).
    reference : list of float
        y_d^(0..n).
    errors : list of float
        e^(0..n-1).

    Raises
    ------
    ValueError
        If a shape is wrong (a programming error, not a bad sample).
    NonFiniteInput
        If an entry is NaN or infinite, or an error overflows.

    Notes
    -----
    The arithmetic of n errors costs less on Python floats than one numpy call. A NaN or an
    infinite entry of x or y_d makes an error or y_d^(n) non-finite, and so their sum, so one
    test of the sum clears every entry; only a sample that fails it pays for finding the entry
    at fault, for the message.

    """
    if type(state) is np.ndarray and state.dtype == _FLOAT and state.shape == (order,):
        x = state
    else:
        x = np.asarray(state, dtype=float)
        if x.shape != (order,):
            raise ValueError(f'state must have shape {(order,)} (got {x.shape})')
    shape = reference.shape if type(reference) is np.ndarray else ()
    if len(shape) == 2 and shape[0] == 1 and shape[1] > order:
        desired = reference.tolist()[0][:order + 1]
    else:
        desired = as_reference(np.asarray(reference, dtype=float), 1, order + 1)[0].tolist()
    errors = list(map(operator.sub, desired, x.tolist()))
    if not math.isfinite(sum(errors) + desired[order]):
        as_state('state', x, (order,))
        as_reference(np.array([desired]), 1, order + 1)
        raise NonFiniteInput(f'the tracking errors {errors} overflow')
    return x, desired, errors


def checked_weights(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """Return initial weights as a new float array of ``shape`` (zeros if None), checked."""
    if value is None:
        return np.zeros(shape)
    array = np.array(value, dtype=float)
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape} (got {array.shape})')
    if not np.isfinite(array).all():
        raise ValueError(f'{name} must be finite')
    return array


def error_names(order: int) -> tuple[str, ...]:
    """Return the internal names of e^(0..order-1): e, e_dot, e_ddot, then e_d3, e_d4, ..."""
    names = ('e', 'e_dot', 'e_ddot')
    return names[:order] + tuple(f'e_d{k}' for k in range(3, order))
