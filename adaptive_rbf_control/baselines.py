"""
Baseline controllers for comparison with the adaptive laws: PID and LQR, plus linearisation.

Both implement the laws' `Controller` protocol (:mod:`adaptive_rbf_control.laws.protocol`).
"""

from dataclasses import dataclass
import math
import operator
from typing import Callable, Sequence

from adaptive_rbf_control.choices import ANTI_WINDUP
from adaptive_rbf_control.laws.common import (
    as_reference, as_state, check_dt, choice, limit_arrays, NonFiniteInput, positive_number,
    scalar_or_vector, StepResult)
from adaptive_rbf_control.laws.protocol import GainedController, Gains
import numpy as np
import scipy.linalg


def _indexed(base: str, count: int) -> tuple[str, ...]:
    """Return internal names: ('e',) for one axis, ('e_1', ..., 'e_m') for several."""
    return (base,) if count == 1 else tuple(f'{base}_{i}' for i in range(1, count + 1))


def _output_index(output_index: Sequence[int] | None, n_outputs: int) -> np.ndarray:
    """Check the state index of each output (default 0..m-1)."""
    if output_index is None:
        return np.arange(n_outputs)
    index = np.array(output_index).reshape(-1)
    if index.shape != (n_outputs,) or not np.issubdtype(index.dtype, np.integer) \
            or (index < 0).any() or np.unique(index).size != n_outputs:
        raise ValueError(f'output_index must hold {n_outputs} distinct integers >= 0 '
                         f'(got {output_index!r})')
    return index.astype(int)


@dataclass(frozen=True)
class PIDGains(Gains):
    """
    Gains of the PID baseline (validated on construction).

    Parameters
    ----------
    kp, ki, kd : float or sequence of float
        Proportional, integral and derivative gains (>= 0), scalar or one per axis.
    effort_min, effort_max : float or sequence of float
        Output limits, effort_min < effort_max; +-inf allowed.
    anti_windup : {'back_calculation', 'clamping'}
        'back_calculation': the integral term is driven back by (u_sat - u) / tracking_time;
        'clamping': the integral is frozen while the output is saturated and the error would
        drive it further into saturation (conditional integration).
    tracking_time : float
        T_t > 0 (s) of the back-calculation.

    """

    kp: float | Sequence[float]
    ki: float | Sequence[float]
    kd: float | Sequence[float]
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf
    anti_windup: str = 'back_calculation'
    tracking_time: float = 0.1

    def validated(self) -> dict:
        """Return the fields checked: kp, ki, kd (>= 0), the limits, T_t (> 0)."""
        fields = {name: scalar_or_vector(name, getattr(self, name), 0.0, strict=False)
                  for name in ('kp', 'ki', 'kd')}
        fields.update(self.limits())
        choice('anti_windup', self.anti_windup, ANTI_WINDUP)
        fields['tracking_time'] = positive_number('tracking_time', self.tracking_time)
        return fields


class PIDController(GainedController):
    """
    PID with output limits and anti-windup, SISO or per axis (decoupled MIMO).

    Parameters
    ----------
    gains : PIDGains
        Gains (scalars apply to every axis).
    n_outputs : int, optional
        Number of axes m (outputs, and effort entries: axis i drives input i); by default the
        length of the gains given as sequences longer than 1 (else 1).
    output_index : sequence of int, optional
        Index in the state of each output y_i; its rate is at output_index[i] + m. Default
        (0, ..., m-1): the state holds the outputs first and their rates next (SISO
        x = (x1, x2, ...), MIMO z = (z1, z2)); the MEMS physical state (Q, gap, gap') needs
        output_index=(1,).

    Notes
    -----
    With e = y_d - y and e' = y_d' - y' (the derivative from the measured state and the
    reference's exact derivative, so a set-point change gives no derivative kick):

        u_unsat = kp e + I + kd e',    u = clip(u_unsat, effort_min, effort_max)

    where I is the integral term (in effort units, so a change of ki via `set_gains` does not
    bump the output), updated after u with forward Euler:

        back_calculation:  I <- I + dt ki e + min(dt / T_t, 1) (u - u_unsat)
        clamping:          I <- I + dt ki e, unless u_unsat is beyond a limit and ki e
                           pushes further (then I is held)

    The factor min(dt / T_t, 1) keeps the discrete back-calculation from overshooting: with
    T_t < dt a full Euler step of (u - u_unsat) / T_t would carry I past the limit.

    Internals (SISO): e, e_dot, integral, u_unsat; MIMO: e_1.., e_dot_1.., integral_1..,
    u_unsat_1...

    """

    gains_type = PIDGains
    #: Order of the reference the PID needs (y_d and y_d').
    order = 1

    def __init__(self, gains: PIDGains, n_outputs: int | None = None,
                 output_index: Sequence[int] | None = None) -> None:
        self._checked(gains)
        if n_outputs is None:
            lengths = {len(v) for v in (gains.kp, gains.ki, gains.kd) if isinstance(v, tuple)}
            lengths.discard(1)
            if len(lengths) > 1:
                raise ValueError(f'kp, ki and kd have different lengths {sorted(lengths)}')
            n_outputs = lengths.pop() if lengths else 1
        if isinstance(n_outputs, bool) or not isinstance(n_outputs, (int, np.integer)) \
                or n_outputs < 1:
            raise ValueError(f'n_outputs must be an integer >= 1 (got {n_outputs!r})')
        self._m = m = int(n_outputs)
        self._positions = _output_index(output_index, m)
        self._rates = self._positions + m
        self._position_list = self._positions.tolist()
        self._rate_list = self._rates.tolist()
        self._state_size = int(self._rates.max()) + 1
        self._integral = np.zeros(m)
        self._effort = np.empty(m)
        self.internal_names = (_indexed('e', m) + _indexed('e_dot', m)
                               + _indexed('integral', m) + _indexed('u_unsat', m))
        self._adopt(gains)

    def _install(self, gains: PIDGains, swapping: bool) -> None:
        m = self._m
        arrays = []
        for name in ('kp', 'ki', 'kd'):
            value = np.asarray(getattr(gains, name), dtype=float)
            if value.size not in (1, m):
                raise ValueError(f'{name} has {value.size} entries but the controller has '
                                 f'{m} axes; the number of axes cannot change via set_gains')
            arrays.append(np.full(m, float(value.reshape(-1)[0])) if value.size == 1
                          else value.copy())
        low, high = limit_arrays(gains.effort_min, gains.effort_max, m)
        self._gains = gains
        self._kp, self._ki, self._kd = (tuple(a.tolist()) for a in arrays)
        self._low, self._high = tuple(low.tolist()), tuple(high.tolist())

    def reset(self) -> None:
        """Zero the integral term."""
        self._integral[...] = 0.0

    @property
    def integral(self) -> np.ndarray:
        """Integral term I, shape (m,) (a copy)."""
        return self._integral.copy()

    @property
    def n_outputs(self) -> int:
        """Return the number of axes m."""
        return self._m

    @property
    def n_inputs(self) -> int:
        """Return the number of effort entries (m)."""
        return self._m

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute the effort and then update the integral over dt.

        As `Controller.step`, with ``state`` holding y_i at output_index[i] and y_i' at
        output_index[i] + m (other entries are ignored) and ``reference`` (m, >= 2), row i
        y_d_i, y_d_i', ...; a refused step leaves the integral unchanged.
        """
        dt = check_dt(dt)
        m = self._m
        x = np.asarray(state, dtype=float)
        if x.ndim != 1 or x.size < self._state_size:
            raise ValueError(f'state must be 1-D with at least {self._state_size} entries '
                             f'(outputs at {tuple(self._positions)}, rates m further) (got '
                             f'shape {x.shape})')
        ref = as_reference(reference, m, 2).tolist()
        # Per axis on Python floats, in the order of the Notes: for a few axes a numpy call
        # costs more than the arithmetic.
        values = x.tolist()
        y = [values[i] for i in self._position_list]
        y_dot = [values[i] for i in self._rate_list]
        if not all(map(math.isfinite, y + y_dot)):
            raise NonFiniteInput(f'state has NaN or Inf entries: {x}')
        e = [row[0] - v for row, v in zip(ref, y)]
        e_dot = [row[1] - v for row, v in zip(ref, y_dot)]
        integral = self._integral.tolist()
        u_unsat = [kp * a + i + kd * b
                   for kp, a, i, kd, b in zip(self._kp, e, integral, self._kd, e_dot)]
        effort = [min(max(u, low), high) for u, low, high in zip(u_unsat, self._low, self._high)]
        new = [ki * a * dt for ki, a in zip(self._ki, e)]
        if self._gains.anti_windup == 'back_calculation':
            back = min(dt / self._gains.tracking_time, 1.0)
            new = [n + back * (v - u) for n, v, u in zip(new, effort, u_unsat)]
        else:
            new = [0.0 if (u > high and ki * a > 0) or (u < low and ki * a < 0) else n
                   for n, u, high, low, ki, a in zip(new, u_unsat, self._high, self._low,
                                                     self._ki, e)]
        integral = [n + i for n, i in zip(new, integral)]
        self._integral[:] = integral
        self._effort[:] = effort
        return StepResult(self._effort, tuple(e + e_dot + integral + u_unsat))


@dataclass(frozen=True)
class LQRDesign:
    """
    Result of an LQR design.

    Attributes
    ----------
    gain : numpy.ndarray
        K, shape (m, n_states).
    riccati : numpy.ndarray
        Solution P of the algebraic Riccati equation.
    closed_loop_eigenvalues : numpy.ndarray
        Eigenvalues of A - B K (continuous) or A_d - B_d K (discrete).
    dt : float or None
        Sampling period of the discrete design, None for the continuous one.
    a_matrix, b_matrix : numpy.ndarray
        The (A, B) the design used: the continuous pair, or the ZOH discretisation.

    """

    gain: np.ndarray
    riccati: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    dt: float | None
    a_matrix: np.ndarray
    b_matrix: np.ndarray


def zoh_discretise(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Zero-order-hold discretisation: A_d = e^(A dt), B_d = int_0^dt e^(A s) ds B.

    Computed from one matrix exponential, exp([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]].
    """
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    exponential = scipy.linalg.expm(block * dt)
    return exponential[:n, :n], exponential[:n, n:]


def _matrix(name: str, value: object, shape: tuple[int, int]) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.ndim == 0 and shape[0] == shape[1]:
        array = array * np.eye(shape[0])
    elif array.ndim == 1 and shape[0] == shape[1] and array.size == shape[0]:
        array = np.diag(array)
    if array.shape != shape:
        raise ValueError(f'{name} must have shape {shape} (got {array.shape})')
    if not np.isfinite(array).all():
        raise ValueError(f'{name} must be finite')
    return array


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
             dt: float | None = None) -> LQRDesign:
    """
    Design an LQR state feedback u = -K x.

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix of x' = A x + B u.
    b : array_like, shape (n, m)
        Input matrix.
    q : array_like
        State weight, (n, n) symmetric positive semidefinite (or its diagonal, or a scalar).
    r : array_like
        Input weight, (m, m) symmetric positive definite (or its diagonal, or a scalar).
    dt : float, optional
        If given, the design is discrete: the discrete ARE of the zero-order-hold
        discretisation with period dt (the controller then holds u over each period).

    Returns
    -------
    LQRDesign
        K, the Riccati solution and the closed-loop eigenvalues.

    Raises
    ------
    ValueError
        For wrong shapes, Q not positive semidefinite, R not positive definite, no
        stabilising solution (e.g. (A, B) not stabilisable), or an unstable result.

    Notes
    -----
    Continuous: A^T P + P A - P B R^-1 B^T P + Q = 0, K = R^-1 B^T P.
    Discrete: P = A_d^T P A_d - A_d^T P B_d (R + B_d^T P B_d)^-1 B_d^T P A_d + Q,
    K = (R + B_d^T P B_d)^-1 B_d^T P A_d.

    """
    a = np.array(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f'A must be square (got shape {a.shape})')
    n = a.shape[0]
    b = np.array(b, dtype=float)
    if b.ndim == 1:
        b = b[:, np.newaxis]
    if b.ndim != 2 or b.shape[0] != n:
        raise ValueError(f'B must have shape ({n}, m) (got {b.shape})')
    m = b.shape[1]
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError('A and B must be finite')
    q = _matrix('Q', q, (n, n))
    r = _matrix('R', r, (m, m))
    if not (np.allclose(q, q.T) and np.linalg.eigvalsh(0.5 * (q + q.T)).min() >= -1e-12):
        raise ValueError('Q must be symmetric positive semidefinite')
    if not (np.allclose(r, r.T) and np.linalg.eigvalsh(0.5 * (r + r.T)).min() > 0.0):
        raise ValueError('R must be symmetric positive definite')
    if dt is not None:
        dt = positive_number('dt', dt)
        a, b = zoh_discretise(a, b, dt)
    try:
        if dt is None:
            riccati = scipy.linalg.solve_continuous_are(a, b, q, r)
            gain = np.linalg.solve(r, b.T @ riccati)
        else:
            riccati = scipy.linalg.solve_discrete_are(a, b, q, r)
            gain = np.linalg.solve(r + b.T @ riccati @ b, b.T @ riccati @ a)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise ValueError(f'no stabilising LQR solution ({error}); (A, B) must be stabilisable '
                         'and (A, Q) detectable') from None
    eigenvalues = np.linalg.eigvals(a - b @ gain)
    stable = (np.abs(eigenvalues) < 1.0).all() if dt is not None else (
        eigenvalues.real < 0.0).all()
    if not (np.isfinite(gain).all() and stable):
        raise ValueError(f'the LQR design is not stabilising (closed-loop eigenvalues '
                         f'{eigenvalues}); (A, B) must be stabilisable and (A, Q) detectable')
    return LQRDesign(gain, riccati, eigenvalues, dt, a, b)


@dataclass(frozen=True)
class LQRGains(Gains):
    """
    Gains of the LQR baseline (validated on construction).

    Parameters
    ----------
    gain : array_like, shape (m, n_states)
        State feedback K (see `lqr_gain`); kept as a tuple of rows.
    effort_min, effort_max : float or sequence of float
        Effort limits, effort_min < effort_max; +-inf allowed.

    """

    gain: Sequence[Sequence[float]]
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf

    def validated(self) -> dict:
        """Return the fields checked: K finite and 2-D, and the limits."""
        gain = np.array(self.gain, dtype=float)
        if gain.ndim == 1:
            gain = gain[np.newaxis, :]
        if gain.ndim != 2 or not np.isfinite(gain).all():
            raise ValueError(f'gain must be a finite (m, n_states) array (got {gain.shape})')
        return {'gain': tuple(map(tuple, gain.tolist())), **self.limits()}


class LQRController(GainedController):
    """
    LQR tracking baseline u = u_eq - K (x - x_ref) about an equilibrium.

    Parameters
    ----------
    gain : array_like, shape (m, n_states)
        State feedback K (see `lqr_gain` and `design`).
    x_eq : array_like, shape (n_states,)
        Equilibrium state of the linearisation.
    u_eq : array_like, shape (m,)
        Equilibrium effort.
    n_outputs : int
        Number of outputs m (reference rows).
    output_index : sequence of int, optional
        State index of each output y_i (default 0..m-1). State output_index[i] + k m is
        taken as y_i^(k), for every k >= 0 that stays inside the state; the other states
        are held at x_eq. So x = (y, y', ..., y^(n-1)) (SISO), z = (z1, z2) (MIMO) and the
        MEMS physical state (Q, gap, gap') with output_index=(1,) all map as expected.
    reference_map : sequence, optional
        Explicit map instead: for each state entry j, the pair (output i, derivative k) with
        x_ref_j = y_d_i^(k), or None to hold x_ref_j = x_eq_j.
    effort_min, effort_max : float or sequence of float
        Effort limits, effort_min < effort_max.

    Notes
    -----
    The state given to `step` is in the coordinates of the linearisation (A, B) (for the
    MEMS comparison of Example 2, the physical state). Internals: e (or e_1..) = y_d - y from
    the states mapped to (i, 0), and u_unsat (or u_unsat_1..) before clipping. Every output
    needs a state mapped to (i, 0).

    """

    gains_type = LQRGains

    def __init__(self, gain: np.ndarray, x_eq: np.ndarray, u_eq: np.ndarray,
                 n_outputs: int = 1, reference_map: Sequence | None = None,
                 effort_min: float | Sequence[float] = -math.inf,
                 effort_max: float | Sequence[float] = math.inf,
                 output_index: Sequence[int] | None = None) -> None:
        gains = LQRGains(gain, effort_min, effort_max)
        m, n_states = self._shape = len(gains.gain), len(gains.gain[0])
        self._x_eq = np.array(x_eq, dtype=float).reshape(-1)
        self._u_eq = np.array(u_eq, dtype=float).reshape(-1)
        if self._x_eq.shape != (n_states,) or not np.isfinite(self._x_eq).all():
            raise ValueError(f'x_eq must be finite with shape ({n_states},) '
                             f'(got {self._x_eq.shape})')
        if self._u_eq.shape != (m,) or not np.isfinite(self._u_eq).all():
            raise ValueError(f'u_eq must be finite with shape ({m},) (got {self._u_eq.shape})')
        if isinstance(n_outputs, bool) or not isinstance(n_outputs, (int, np.integer)) \
                or n_outputs < 1:
            raise ValueError(f'n_outputs must be an integer >= 1 (got {n_outputs!r})')
        self._n_outputs = int(n_outputs)
        if reference_map is None:
            derivative_of = {int(index) + k * n_outputs: (i, k)
                             for i, index in enumerate(_output_index(output_index, n_outputs))
                             for k in range(n_states)}
            reference_map = [derivative_of.get(j) for j in range(n_states)]
        elif output_index is not None:
            raise ValueError('give reference_map or output_index, not both')
        self._map = self._check_map(reference_map, n_states)
        self.design_result: LQRDesign | None = None
        # (state j, output i, derivative k) with x_ref_j = y_d_i^(k).
        self._mapping = [(j, entry[0], entry[1]) for j, entry in enumerate(self._map)
                         if entry is not None]
        self._output_list = [self._map.index((i, 0)) for i in range(n_outputs)]
        self._order = max((k for _, _, k in self._mapping), default=0)
        self._x_eq_list = self._x_eq.tolist()
        self._u_eq_list = self._u_eq.tolist()
        self._effort = np.empty(m)
        self.internal_names = _indexed('e', n_outputs) + _indexed('u_unsat', m)
        self._adopt(gains)

    def _install(self, gains: LQRGains, swapping: bool) -> None:
        shape = (len(gains.gain), len(gains.gain[0]))
        if shape != self._shape:
            raise ValueError(f'gain has shape {shape} but this controller has '
                             f'{self._shape} (inputs, states); build a new controller')
        low, high = limit_arrays(gains.effort_min, gains.effort_max, shape[0])
        self._gains, self._gain_rows = gains, [list(row) for row in gains.gain]
        self._low_list, self._high_list = low.tolist(), high.tolist()

    def _check_map(self, reference_map: Sequence, n_states: int) -> list:
        entries = list(reference_map)
        if len(entries) != n_states:
            raise ValueError(f'reference_map needs one entry per state ({n_states}), got '
                             f'{len(entries)}')
        checked = []
        for entry in entries:
            if entry is None:
                checked.append(None)
                continue
            output, derivative = (int(v) for v in entry)
            if not (0 <= output < self._n_outputs and derivative >= 0):
                raise ValueError(f'reference_map entry {entry!r}: output must be in '
                                 f'0..{self._n_outputs - 1} and derivative >= 0')
            checked.append((output, derivative))
        for i in range(self._n_outputs):
            if (i, 0) not in checked:
                raise ValueError(f'reference_map has no state for output {i} itself '
                                 f'(entry ({i}, 0)); LQR tracking needs y in the state')
        return checked

    @classmethod
    def design(cls, a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
               x_eq: np.ndarray, u_eq: np.ndarray, dt: float | None = None,
               n_outputs: int = 1, reference_map: Sequence | None = None,
               effort_min: float | Sequence[float] = -math.inf,
               effort_max: float | Sequence[float] = math.inf,
               output_index: Sequence[int] | None = None) -> 'LQRController':
        """
        Design K with `lqr_gain` on the linearisation (A, B) and build the controller.

        Continuous ARE, or, when ``dt`` is given, the discrete ARE of the zero-order-hold
        discretisation. The design is kept in ``design_result``. Other parameters as for the
        constructor.
        """
        result = lqr_gain(a, b, q, r, dt)
        controller = cls(result.gain, x_eq, u_eq, n_outputs=n_outputs,
                         reference_map=reference_map, effort_min=effort_min,
                         effort_max=effort_max, output_index=output_index)
        controller.design_result = result
        return controller

    @property
    def gain(self) -> np.ndarray:
        """K (a copy)."""
        return np.array(self._gains.gain)

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs (reference rows)."""
        return self._n_outputs

    @property
    def n_inputs(self) -> int:
        """Return the number of effort entries m."""
        return self._shape[0]

    @property
    def order(self) -> int:
        """Highest reference derivative used (reference columns needed minus one)."""
        return self._order

    def reset(self) -> None:
        """Do nothing: the LQR has no state (kept for the common interface)."""

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Return u = u_eq - K (x - x_ref), clipped into the effort limits.

        As `Controller.step`, with ``state`` in the coordinates of the linearisation and
        ``reference`` (n_outputs, >= order + 1); t is unused and dt only checked.
        """
        check_dt(dt)
        x = as_state('state', state, self._x_eq.shape).tolist()
        ref = as_reference(reference, self._n_outputs, self._order + 1).tolist()
        # On Python floats: for a few states a numpy call costs more than the arithmetic.
        x_ref = list(self._x_eq_list)
        for j, i, k in self._mapping:
            x_ref[j] = ref[i][k]
        deviation = [a - b for a, b in zip(x, x_ref)]
        u_unsat = [u_eq - sum(map(operator.mul, row, deviation))
                   for u_eq, row in zip(self._u_eq_list, self._gain_rows)]
        self._effort[:] = [min(max(u, low), high)
                           for u, low, high in zip(u_unsat, self._low_list, self._high_list)]
        return StepResult(self._effort,
                          tuple([-deviation[j] for j in self._output_list] + u_unsat))


def linearise(func: Callable[[np.ndarray, np.ndarray], np.ndarray], x_eq: np.ndarray,
              u_eq: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """
    Linearise x' = func(x, u) about (x_eq, u_eq) by central differences.

    Parameters
    ----------
    func : callable
        func(x, u) -> x', arrays of shapes (n,) and (m,) to (n,) (for a plant model:
        ``lambda x, u: plant.derivative(0.0, x, u)``).
    x_eq : array_like, shape (n,)
        Operating state.
    u_eq : array_like, shape (m,)
        Operating input.
    eps : float
        Relative step: entry j is perturbed by eps * max(1, |value_j|).

    Returns
    -------
    tuple of numpy.ndarray
        A = d func / dx (n, n) and B = d func / du (n, m).

    Notes
    -----
    Central differences have O(h^2) truncation error, so eps around 1e-5..1e-6 balances
    truncation against rounding for smooth models.

    """
    eps = positive_number('eps', eps)
    x_eq = np.array(x_eq, dtype=float).reshape(-1)
    u_eq = np.array(u_eq, dtype=float).reshape(-1)
    if not (np.isfinite(x_eq).all() and np.isfinite(u_eq).all()):
        raise ValueError('x_eq and u_eq must be finite')
    n, m = x_eq.size, u_eq.size

    def rate(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        value = np.asarray(func(x, u), dtype=float).reshape(-1)
        if value.shape != (n,):
            raise ValueError(f'func must return {n} derivatives (got {value.size})')
        return value

    a = np.empty((n, n))
    b = np.empty((n, m))
    for j in range(n + m):
        plus, minus = np.concatenate((x_eq, u_eq)), np.concatenate((x_eq, u_eq))
        h = eps * max(1.0, abs(plus[j]))
        plus[j] += h
        minus[j] -= h
        column = (rate(plus[:n], plus[n:]) - rate(minus[:n], minus[n:])) / (plus[j] - minus[j])
        if j < n:
            a[:, j] = column
        else:
            b[:, j - n] = column
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError('func returned non-finite values near (x_eq, u_eq)')
    return a, b
