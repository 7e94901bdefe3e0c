"""
Pieces shared by the adaptive laws and the baselines.

The step result, the `NonFiniteInput` error, validation of gains, effort limits, the sliding
switch of Theorem 2 and the (optionally robust) gradient step of the weight update laws.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

#: Accepted values of the gains field ``robust_modification``.
ROBUST_MODIFICATIONS = ('none', 'sigma', 'e_modification')
#: Accepted values of the gains field ``sliding_switch`` (Theorem 2).
SLIDING_SWITCHES = ('sign', 'saturation', 'tanh')
# Arrays up to this size are checked entry by entry (quicker than a numpy reduction).
_FEW = 8


@dataclass
class StepResult:
    """
    What a controller's ``step`` returns.

    Attributes
    ----------
    effort : numpy.ndarray
        The effort to apply, shape (n_inputs,), already clipped into the effort limits.
    internals : numpy.ndarray
        Values aligned with the controller's ``internal_names``.

    Notes
    -----
    Both arrays belong to the controller and are overwritten by its next ``step``; copy them
    to keep them.

    """

    effort: np.ndarray
    internals: np.ndarray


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


def validate_robust(robust_modification: object, sigma: object) -> tuple[str, float]:
    """Validate the robust modification fields shared by all the laws' gains."""
    kind = choice('robust_modification', robust_modification, ROBUST_MODIFICATIONS)
    return kind, finite_number('sigma', sigma, 0.0)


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


def adaptation_step(weights: np.ndarray, basis: np.ndarray, signal: float | np.ndarray,
                    gain: float | np.ndarray, leak: float, anchor: np.ndarray, dt: float,
                    out: np.ndarray, scratch: np.ndarray) -> np.ndarray:
    """
    One forward Euler step of W' = -F (phi s^T + c (W - W0)), written into ``out``.

    Parameters
    ----------
    weights : numpy.ndarray
        Current weights, (N,) or (N, n).
    basis : numpy.ndarray
        Basis phi(x), (N,).
    signal : float or numpy.ndarray
        The factor multiplying phi: r (Theorem 1, (12)), u1 r (Theorem 2, (25)) or r (n,)
        (Theorem 3, (41)).
    gain : float or numpy.ndarray
        The adaptation gain F (or G): a float when F = F I (see `uniform_gain`), else its
        diagonal shaped to broadcast against ``weights``: (N,) for vector weights, (N, 1) for
        matrix weights.
    leak : float
        Robust modification coefficient c (see `leakage`); 0 gives the paper's law.
    anchor : numpy.ndarray
        W0, the weights the leakage pulls towards (the initial weights).
    dt : float
        Step (s).
    out, scratch : numpy.ndarray
        Preallocated arrays of the weights' shape; ``out`` receives the new weights (it must
        not be ``weights`` itself).

    Returns
    -------
    numpy.ndarray
        ``out``.

    Notes
    -----
    With c = 0 this is (12), (24)/(25) or (41). sigma-modification uses c = sigma and
    e-modification c = sigma |r| (Ioannou; Narendra and Annaswamy); leaking towards the initial
    weights rather than 0 keeps g^ of Theorem 2 near its chosen P(0) > g_l, and is the textbook
    form when W0 = 0.

    """
    if leak != 0.0:
        np.multiply.outer(basis, signal, out=scratch)
        np.subtract(weights, anchor, out=out)
        out *= leak
        out += scratch
        out *= gain
        out *= -dt
    elif isinstance(gain, float):
        # The paper's law with F = F I: one scaled copy of phi, then the sum (numpy's per-call
        # overhead, not arithmetic, is what a 30-neuron step costs).
        scale = signal * (-dt * gain)
        if out.ndim == 1:
            np.multiply(basis, scale, out=out)
        else:
            np.multiply.outer(basis, scale, out=out)
    else:
        np.multiply.outer(basis, signal, out=out)
        out *= gain
        out *= -dt
    out += weights
    return out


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


def finite_norm(array: np.ndarray) -> float:
    """
    Return the Euclidean (Frobenius) norm of ``array``, or NaN if an entry is not finite.

    One product gives both the norm that the internals report and the finiteness test of a
    weight update (see `all_finite`).
    """
    flat = array if array.ndim == 1 else array.reshape(-1)
    squared = float(flat.dot(flat))
    if not math.isfinite(squared) and not np.isfinite(flat).all():
        return math.nan
    return math.sqrt(squared)


def uniform_gain(gain: np.ndarray) -> float | np.ndarray:
    """Return a diagonal gain as a float when all its entries are equal, else unchanged."""
    first = float(gain.reshape(-1)[0])
    return first if bool((gain == first).all()) else gain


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


def state_values(name: str, value: object, size: int) -> tuple[np.ndarray, list[float]]:
    """
    Return a 1-D state as a float array of ``size`` and as Python floats, checked finite.

    The floats serve the scalar arithmetic of the SISO laws, which costs less on Python floats
    than one numpy call does for a few entries.

    Raises
    ------
    ValueError
        If the shape is wrong.
    NonFiniteInput
        If any entry is NaN or infinite.

    """
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f'{name} must have shape {(size,)} (got {array.shape})')
    values = array.tolist()
    if not all(map(math.isfinite, values)):
        raise NonFiniteInput(f'{name} has NaN or Inf entries: {array}')
    return array, values


def reference_row(value: object, min_columns: int) -> list[float]:
    """
    Return y_d^(0..min_columns-1) of a one-output reference as Python floats, checked finite.

    Takes the shapes `as_reference` takes for one output, (1, k) or (k,) with k >= min_columns.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 2 and array.shape[0] == 1 and array.shape[1] >= min_columns:
        row = array[0, :min_columns].tolist()
        if not all(map(math.isfinite, row)):
            raise NonFiniteInput(f'reference has NaN or Inf entries: {array[:, :min_columns]}')
        return row
    return as_reference(array, 1, min_columns)[0].tolist()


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
