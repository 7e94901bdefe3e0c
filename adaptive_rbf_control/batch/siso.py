"""
The SISO laws in batch form: B controllers of Theorem 1 or of Theorem 2 stepped at once.

Row b of a batch is one controller, with its own gains, networks and weights; `step` takes the
B states x as the rows of one array and a reference shared by every row, and returns the B
efforts and which rows it stepped::

    controllers = [make_controller(values, plant) for values in sweep]     # factory
    batch = BatchTheorem1.of(controllers, plant=plant)     # or BatchTheorem2.of(controllers)
    effort, ok = batch.step(dt, states, reference, active=alive)   # states (B, n)

A row's effort is its single controller's for the same inputs, to rounding (the same
arithmetic, reassociated); a row the single controller would refuse (`NonFiniteInput`) has ok
False and is left as it was. The arithmetic is numpy over the batch axis, with no loop over
rows.
"""

import copy
import math
from typing import Callable, Optional, Sequence

from adaptive_rbf_control.laws.common import (as_reference, check_dt, diagonal, NonFiniteInput,
                                              SisoTerms)
from adaptive_rbf_control.laws.theorem1 import Theorem1Controller
from adaptive_rbf_control.laws.theorem2 import Theorem2Controller
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np
from plant_sims.benchmark import BenchmarkPlant
from plant_sims.mems import MemsActuator

_SMALLEST_TOTAL = 1e-200
_EPS = float(np.finfo(float).eps)
_ATTEMPTS = 6
_any = np.logical_or.reduce
_all = np.logical_and.reduce


class _Bases:
    """
    The Gaussian bases of B rows of networks side by side, evaluated as one product and one exp.

    Parameters
    ----------
    networks : sequence of sequence of RBFNetwork
        ``networks[j][b]``: network j of row b, on the n inputs x. Network j has the same
        neurons N_j in every row; centres, widths and normalisation may differ.
    names : sequence of str
        The networks' names, for the messages.

    Notes
    -----
    `RBFNetwork.basis` row by row: with a_i and the scale s of a network (phi_i(x) =
    exp(a_i |s x - s c_i|^2)), the exponent of neuron i is the product of its column
    (-2 a_i s^2 c_i, a_i s^2, a_i |s c_i|^2) with (x, x^2, 1) (x^2 entry by entry), for every
    row and network at once: one matrix product when the rows share their networks, else one
    per row. A normalised network's phi is divided by its sum (shifted by its largest
    exponent where the sum falls below 1e-200).

    """

    def __init__(self, networks: Sequence[Sequence[RBFNetwork]], names: Sequence[str]) -> None:
        size = len(networks[0])
        inputs = networks[0][0].n_inputs
        blocks = []
        for name, row in zip(names, networks):
            counts = [network.n_neurons for network in row]
            if len(set(counts)) > 1:
                raise ValueError(f'{name} must have the same number of neurons N in every row '
                                 f'(got N = {counts} for rows 0..{size - 1})')
            blocks.append(np.stack([_exponent_matrix(network) for network in row]))
        width = 2 * inputs + 1
        sizes = [block.shape[2] for block in blocks]
        stacked = np.concatenate(blocks, axis=2)
        self.n_neurons = total = stacked.shape[2]
        self._exponent = np.empty((size, total))
        self._phi = np.empty((size, total))
        self._normalised = []
        start = 0
        for j, count in enumerate(sizes):
            stop = start + count
            mask = np.array([network.normalised for network in networks[j]])
            if mask.any():
                factor = np.empty(size)
                self._normalised.append((start, stop, None if mask.all() else ~mask,
                                         np.ones(count), np.empty(size), factor,
                                         self._phi[:, start:stop], factor[:, np.newaxis]))
            start = stop
        shared = bool((stacked == stacked[0]).all())
        self._shared = stacked[0].copy() if shared else None
        self._rows = None if shared else stacked
        self._columns = np.ones((width, size))
        self._augmented = self._columns.T
        self._row_augmented = self._augmented[:, np.newaxis, :]
        self._head = self._columns[:inputs]
        self._squares = self._columns[inputs:2 * inputs]
        self._row_exponent = self._exponent[:, np.newaxis, :]
        #: The buffer `evaluate` returns.
        self.phi = self._phi

    def load(self, x: np.ndarray) -> np.ndarray:
        """Take the rows' x (B, n) for `evaluate`; return x transposed, (n, B) (a buffer)."""
        head = self._head
        np.copyto(head, x.T)
        np.multiply(head, head, out=self._squares)
        return head

    def evaluate(self, x: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return phi of every row at its x (B, n): shape (B, N_1 + N_2 + ...), a buffer.

        Without ``x``, at the x of the last `load`.
        """
        if x is not None:
            self.load(x)
        exponent = self._exponent
        if self._rows is None:
            self._augmented.dot(self._shared, out=exponent)
        else:
            np.matmul(self._row_augmented, self._rows, out=self._row_exponent)
        phi = np.exp(exponent, out=self._phi)
        for start, stop, unnormalised, ones, total, factor, block, column in self._normalised:
            block.dot(ones, out=total)
            np.divide(1.0, total, out=factor)
            if unnormalised is not None:
                np.copyto(factor, 1.0, where=unnormalised)
            np.multiply(block, column, out=block)
            if np.minimum.reduce(total) <= _SMALLEST_TOTAL:
                self._shift(start, stop, unnormalised, total)
        return phi

    def _shift(self, start: int, stop: int, unnormalised: Optional[np.ndarray],
               total: np.ndarray) -> None:
        """Give the rows whose normalised sum underflowed exp(e - max e) / sum, as rbf does."""
        small = total <= _SMALLEST_TOTAL
        if unnormalised is not None:
            small &= ~unnormalised
        rows = np.flatnonzero(small)
        if rows.size:
            shifted = self._exponent[rows, start:stop]
            shifted -= np.maximum.reduce(shifted, axis=1, keepdims=True)
            np.exp(shifted, out=shifted)
            shifted /= np.add.reduce(shifted, axis=1, keepdims=True)
            self._phi[rows, start:stop] = shifted


def _exponent_matrix(network: RBFNetwork) -> np.ndarray:
    """Return the exponents' matrix (2 n + 1, N) of ``network`` over (x, x^2, 1)."""
    rows, scale_squared = network.exponent_rows
    inputs = network.n_inputs
    matrix = np.empty((2 * inputs + 1, rows.shape[0]))
    matrix[:inputs] = rows[:, :inputs].T
    matrix[inputs:2 * inputs] = np.multiply.outer(scale_squared, rows[:, inputs])
    matrix[-1] = rows[:, inputs + 1]
    return matrix


def _initial(controller: object) -> object:
    """
    Return a copy of ``controller`` with its initial adaptive state (W(0), P(0)).

    Its networks, gains and known plant, which `reset` does not change, are shared with
    ``controller`` rather than copied.
    """
    names = ('network', 'network_f', 'network_g', 'gains')
    shared = [getattr(controller, name, None) for name in names]
    shared.append(getattr(getattr(controller, '_input_gain', None), '__self__', None))
    memo = {id(value): value for value in shared if value is not None}
    restored = copy.deepcopy(controller, memo)
    restored.reset()
    return restored


def _controllers(controllers: Sequence[object], law: type) -> list:
    """Return the controllers as a list, checked to be of ``law`` and one order n."""
    controllers = list(controllers)
    if not controllers:
        raise ValueError('a batch needs at least one controller')
    for index, controller in enumerate(controllers):
        if type(controller) is not law:
            raise ValueError(f'every controller must be a {law.__name__} (row {index} is a '
                             f'{type(controller).__name__})')
    orders = [controller.order for controller in controllers]
    if len(set(orders)) > 1:
        raise ValueError(f'every controller must have the same order n (len(lambdas) + 1, the '
                         f'entries of x) (got n = {orders} for rows 0..{len(orders) - 1})')
    return controllers


def _raise_to_floor(p: np.ndarray, psi: np.ndarray, g_lower: np.ndarray, need: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """
    Move the rows ``need`` of P (in place) by the minimum-norm step to P . psi >= g_l.

    As `Theorem2Controller`'s: P <- P + (g_l - P . psi) psi / |psi|^2, retried aiming above
    g_l by 2^k N eps (|P| . psi + g_l) while rounding leaves P . psi below g_l. Returns
    P . psi of the rows ``need`` (in their order) and the rows (B,) where g^ cannot be held:
    psi vanishes, or g^ is not finite or still below g_l.
    """
    rows = np.flatnonzero(need)
    held, basis, floor = p[rows], psi[rows], g_lower[rows]
    squared = np.vecdot(basis, basis)
    vanishing = ~(squared > 0.0)
    g_hat = np.vecdot(held, basis)
    for attempt in range(_ATTEMPTS):
        deficit = floor - g_hat
        moving = (deficit > 0.0) & ~vanishing
        if not moving.any():
            break
        if attempt:
            margin = np.vecdot(np.abs(held), basis) + floor
            deficit += 2.0 ** attempt * p.shape[1] * _EPS * margin
        held[moving] += basis[moving] * (deficit[moving] / squared[moving])[:, np.newaxis]
        g_hat = np.vecdot(held, basis)
    p[rows] = held
    failed = np.zeros(need.shape, dtype=bool)
    failed[rows] = vanishing | ~(np.isfinite(g_hat) & (g_hat >= floor))
    return g_hat, failed


class _KnownGain:
    """g(x) of the benchmark plant (43) or of the MEMS actuator (48), for B rows of x."""

    def __init__(self, plants: Sequence[object]) -> None:
        kinds = {type(plant) for plant in plants}
        if kinds == {BenchmarkPlant}:
            self._scale = np.array([plant.g_scale for plant in plants])
            self._unit = bool((self._scale == 1.0).all())
            self._evaluate = self._benchmark
        elif kinds == {MemsActuator}:
            self._stiffness = np.array([plant.stiffness for plant in plants])
            self._rest_gap = np.array([plant.initial_gap for plant in plants])
            self._damping = np.array([plant.damping for plant in plants])
            self._mass = np.array([plant.mass for plant in plants])
            self._coefficient = np.array([
                -(math.sqrt(2.0) / (plant.mass * plant.resistance
                                    * math.sqrt(plant.permittivity * plant.area)))
                for plant in plants])
            self._evaluate = self._mems
        else:
            raise ValueError(
                f'no vectorised g(x) for plants {sorted(kind.__name__ for kind in kinds)}: '
                'pass plant= (a BenchmarkPlant or MemsActuator, one or one per row, or one '
                'plant with input_gain_batch) or input_gain_batch= (g of x (B, n) -> (B,))')
        size = len(plants)
        self._g = np.empty(size)
        self._spare = np.empty(size)
        self._half = np.full(size, 0.5)
        self._three_pi = np.full(size, 3.0 * math.pi)
        self._two = np.full(size, 2.0)

    def write_to(self, out: np.ndarray) -> None:
        """Make ``out`` (B,) the buffer `__call__` writes into and returns."""
        self._g = out

    @property
    def evaluator(self) -> Callable[[np.ndarray], np.ndarray]:
        """Return the method `__call__` calls (the same g, one call less)."""
        return self._evaluate

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Return g of every row of x (B, n), shape (B,) (an internal buffer)."""
        return self._evaluate(x)

    def _benchmark(self, x: np.ndarray) -> np.ndarray:
        """g_scale (2 + sin(3 pi (x1 - 0.5))), as `BenchmarkPlant.input_gain`."""
        g = np.subtract(x[:, 0], self._half, out=self._g)
        np.multiply(g, self._three_pi, out=g)
        np.sin(g, out=g)
        np.add(g, self._two, out=g)
        if not self._unit:
            g *= self._scale
        return g

    def _mems(self, x: np.ndarray) -> np.ndarray:
        """-sqrt(2 S) / (m R sqrt(eps A)), S = k (g0 - x1) - b x2 - m x3; NaN where S < 0."""
        spring = np.subtract(self._rest_gap, x[:, 0], out=self._g)
        spring *= self._stiffness
        spring -= np.multiply(self._damping, x[:, 1], out=self._spare)
        spring -= np.multiply(self._mass, x[:, 2], out=self._spare)
        np.sqrt(spring, out=spring)
        spring *= self._coefficient
        return spring


class _BatchSiso:
    """
    What the two batch laws share: the filtered error, the update, the leakage, the limits.

    A subclass's constructor calls `_stack` with its controllers, bases and weights, its
    `step` checks the inputs and calls `step_unchecked`, which calls `_tracking`, `_propose`
    (or `_scaled`), `_accept` and `_deliver`.
    """

    #: Effort entries (one input) and reference rows (one output) of a row.
    n_inputs = 1
    n_outputs = 1
    #: The checks hold f^ in a row of their own before the norms (not checked).
    _sums_f_hat = False

    def _stack(self, controllers: Sequence[object], bases: _Bases, weights: Sequence[np.ndarray],
               initial: Sequence[np.ndarray], gain: Sequence[np.ndarray],
               blocks: Sequence[int]) -> None:
        """
        Stack the gains, bases, weights (B, N), W(0) and adaptation gains into rows.

        ``blocks``: the neurons of each network, in the order of the columns.
        """
        order = controllers[0].order
        size = len(controllers)
        gains = [controller.gains for controller in controllers]
        terms = [SisoTerms.of(g, order) for g in gains]
        filter_rows = np.array([t.filter_row for t in terms])
        feedforward = np.array([t.feedforward_row for t in terms])
        kv = np.array([g.kv for g in gains])
        coefficients = np.stack((filter_rows, kv[:, np.newaxis] * filter_rows + feedforward),
                                axis=2)
        shared = bool((coefficients == coefficients[0]).all())
        self._coefficients = (coefficients[0].T.copy() if shared
                              else np.ascontiguousarray(coefficients.transpose(1, 2, 0)))
        self._shared_coefficients = shared
        self._order, self._size = order, size
        self._reference = self._desired = self._highest = None
        self._bases = bases
        self._weights = np.array(weights, dtype=float)
        self._initial = np.array(initial, dtype=float)
        self._next = np.empty_like(self._weights)
        self._spare = np.empty_like(self._weights)
        self._delta = np.empty_like(self._weights)
        self._gain = np.array(gain, dtype=float)
        self._gain_dt = np.empty_like(self._gain)
        self._dt = math.nan
        edges = np.cumsum([0, *blocks])
        self._blocks = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        self._row_gain = np.stack([self._gain[:, block][:, 0] for block in self._blocks])
        uniform = all(bool((self._gain[:, block] == self._gain[:, block][:, :1]).all())
                      for block in self._blocks)
        self._row_gain_dt = np.empty_like(self._row_gain)
        self._low = np.array([[t.effort_min] for t in terms])
        self._high = np.array([[t.effort_max] for t in terms])
        kinds = np.array([g.robust_modification for g in gains])
        sigma = np.array([g.sigma for g in gains])
        self._sigma_leak = np.where(kinds == 'sigma', sigma, 0.0)
        self._e_leak = np.where(kinds == 'e_modification', sigma, 0.0)
        self._leaks = bool(self._sigma_leak.any() or self._e_leak.any())
        self._e_modification = bool(self._e_leak.any())
        self._scalar_gain = uniform and not self._leaks
        self._leak = np.empty(size)
        self._e = np.empty((order, size))
        self._e_column = self._e[:, np.newaxis, :]
        self._products = np.empty((order, 2, size))
        self._terms = list(self._products)
        self._filtered = np.empty((2, size))
        self._r, self._v = self._filtered
        self._r_column = self._r[:, np.newaxis]
        self._effort = np.zeros((size, 1))
        self._clipped = np.empty((size, 1))
        extra = int(self._sums_f_hat)
        self._checks = np.empty((len(blocks) + 2 + extra, size))
        self._finite = np.empty(self._checks.shape, dtype=bool)
        self._finite_rows = [row for index, row in enumerate(self._finite)
                             if not (extra and index == 2)]
        self._u = self._checks[0]
        self._u_column = self._u[:, np.newaxis]
        self._norms = self._checks[2 + extra:]

    @property
    def size(self) -> int:
        """Return the number of rows B."""
        return self._size

    @property
    def order(self) -> int:
        """Relative degree n; the reference needs columns y_d^(0..n)."""
        return self._order

    @property
    def effort(self) -> np.ndarray:
        """Return the effort of every row, shape (B, 1), as the last `step` left it (a copy)."""
        return self._effort.copy()

    def step(self, dt: float, states: np.ndarray, reference: np.ndarray,
             active: Optional[np.ndarray] = None) -> tuple:
        """
        Step every row; see the subclass's `step_unchecked` for the law.

        Parameters
        ----------
        dt : float
            Period (s), finite and > 0, the same for every row.
        states : array_like, shape (B, n)
            Row b: x = (x1, ..., xn) of plant (1) for controller b.
        reference : array_like, shape (1, >= n + 1)
            y_d^(0..n), shared by every row; further columns are ignored.
        active : array_like of bool, shape (B,), optional
            The rows to step (default all); the others are not touched.

        Returns
        -------
        effort : numpy.ndarray, shape (B, 1)
            Row b: u of controller b clipped into its limits; a row not stepped keeps its
            previous effort (zeros before its first step). An internal array, overwritten by
            the next call.
        ok : numpy.ndarray of bool, shape (B,)
            The rows stepped: active, and not refused where the single controller raises
            `NonFiniteInput` (NaN/Inf in x, g(x) zero or not finite, a non-finite u or
            update; a bad dt or a non-finite reference refuses every row) or where g(x) is
            undefined (the MEMS actuator's S < 0, where it raises PlantOutOfRange). A
            refused row is left unchanged.

        Raises
        ------
        ValueError
            A state, reference or active mask of the wrong shape (a programming error).

        """
        checked = self._inputs(dt, states, reference, active)
        if checked is None:
            return self._refuse_all()
        with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
            return self.step_unchecked(*checked)

    def step_unchecked(self, dt: float, states: np.ndarray, reference: np.ndarray,
                       active: Optional[np.ndarray] = None) -> tuple:
        """
        Return `step` of inputs already checked: the loop's hot path.

        ``dt`` a float > 0, ``states`` a float array (B, n), ``reference`` a float array
        (1, >= n + 1), ``active`` None or a bool array (B,); the caller holds `np.errstate`
        (floating-point warnings of refused rows are its own). A non-finite reference makes
        every row's effort non-finite, so every row is refused, as `step` refuses it.
        """
        raise NotImplementedError

    def _inputs(self, dt: object, states: object, reference: object,
                active: Optional[object]) -> Optional[tuple]:
        """
        Check a step's inputs; return dt, x (B, n), y_d^(0..n) (1, n + 1) and the active rows.

        None if no row can step (a bad dt or a non-finite reference).
        """
        size, order = self._size, self._order
        x = np.asarray(states, dtype=float)
        if x.shape != (size, order):
            raise ValueError(f'states must have shape {(size, order)} (got {x.shape})')
        if active is not None:
            active = np.asarray(active)
            if active.shape != (size,) or active.dtype != bool:
                raise ValueError(f'active must be a bool array of shape ({size},) (got '
                                 f'{active.dtype} {active.shape})')
        try:
            ref = as_reference(reference, 1, order + 1)
            dt = check_dt(dt)
        except NonFiniteInput:
            return None
        return dt, x, ref, active

    def _tracking(self, x: np.ndarray, ref: np.ndarray) -> tuple:
        """
        Return r of (2) and v = kv r + l1 e^(n-1) + ... + l_(n-1) e^(1) of every row.

        ``x`` transposed, (n, B), as `_Bases.load` returns it.
        """
        if ref is not self._reference:
            self._reference = ref
            self._desired = ref[0, :self._order, np.newaxis]
            self._highest = ref[0, self._order, ...]
        e = np.subtract(self._desired, x, out=self._e)
        filtered = self._filtered
        if self._shared_coefficients:
            self._coefficients.dot(e, out=filtered)
        else:
            np.multiply(self._e_column, self._coefficients, out=self._products)
            terms = self._terms
            if len(terms) == 1:
                np.copyto(filtered, terms[0])
            else:
                np.add(terms[0], terms[1], out=filtered)
                for term in terms[2:]:
                    filtered += term
        return self._r, self._v

    def _leakage(self, r: np.ndarray) -> Optional[np.ndarray]:
        """Return c of every row: 0, sigma or sigma |r| by its robust modification (None: 0)."""
        if not self._leaks:
            return None
        if not self._e_modification:
            return self._sigma_leak
        leak = np.abs(r, out=self._leak)
        leak *= self._e_leak
        leak += self._sigma_leak
        return leak

    def _set_dt(self, dt: float) -> None:
        """Hold -dt F (B, N) and -dt F per row and network for ``dt``."""
        np.multiply(self._gain, -dt, out=self._gain_dt)
        np.multiply(self._row_gain, -dt, out=self._row_gain_dt)
        self._dt = dt

    def _propose(self, dt: float, weights: np.ndarray, delta: np.ndarray,
                 leak: Optional[np.ndarray]) -> np.ndarray:
        """
        Return W + dt W' of every row into a buffer, W' = -F (delta + c (W - W0)).

        ``delta`` (B, N) holds the basis times the signal (phi r; psi u1 r); ``leak`` c (B,).
        """
        if dt != self._dt:
            self._set_dt(dt)
        if leak is not None:
            drift = np.subtract(weights, self._initial, out=self._spare)
            drift *= leak[:, np.newaxis]
            delta += drift
        delta *= self._gain_dt
        return np.add(weights, delta, out=self._next)

    def _accept(self, active: Optional[np.ndarray], failed: Optional[np.ndarray] = None
                ) -> np.ndarray:
        """Return the rows whose checks (effort, update) are all finite, active, not failed."""
        np.isfinite(self._checks, out=self._finite)
        rows = self._finite_rows
        ok = np.logical_and(rows[0], rows[1])
        for row in rows[2:]:
            ok &= row
        if failed is not None:
            ok &= ~failed
        if active is not None:
            ok &= active
        return ok

    def _deliver(self, ok: np.ndarray) -> tuple:
        """Commit the proposed weights of the rows that are ``ok``, clip their effort."""
        clipped = np.maximum(self._u_column, self._low, out=self._clipped)
        np.minimum(clipped, self._high, out=clipped)
        if np.count_nonzero(ok) == self._size:
            self._weights, self._next = self._next, self._weights
            self._effort, self._clipped = clipped, self._effort
        else:
            column = ok[:, np.newaxis]
            np.copyto(self._weights, self._next, where=column)
            np.copyto(self._effort, clipped, where=column)
        return self._effort, ok

    def _refuse_all(self) -> tuple:
        """Return the effort unchanged and no row stepped."""
        return self._effort, np.zeros(self._size, dtype=bool)


class BatchTheorem1(_BatchSiso):
    """
    B controllers of Theorem 1 (plant (1), f unknown, g known) stepped at once.

    Build it with `of`, then `step` it once per tick.

    Notes
    -----
    Row b is the `Theorem1Controller` it was built from: with e^(k) = y_d^(k) - x_(k+1) and
    r of (2) at its state x_b, each `step` computes

        u = (1 / g(x)) [-W^T phi(x) + kv r + l1 e^(n-1) + ... + l_(n-1) e^(1) + y_d^(n)]   (3)

    with the row's current weights and the known g(x), then takes the forward Euler step of
    (12) over dt, W' = -F (phi(x) r + c (W - W0)), with c = 0 (the paper), sigma or sigma |r|
    by the row's robust modification. kv, the lambdas, F (scalar or per neuron), sigma, the
    modification, the effort limits and the network's centres, widths and normalisation may
    all differ by row; the order n and the number of neurons N may not.

    """

    _sums_f_hat = True

    @classmethod
    def of(cls, controllers: Sequence[Theorem1Controller], *,
           plant: Optional[object] = None,
           input_gain_batch: Optional[Callable[[np.ndarray], np.ndarray]] = None
           ) -> 'BatchTheorem1':
        """
        Return the batch of ``controllers``, one row each, with their current weights.

        Parameters
        ----------
        controllers : sequence of Theorem1Controller
            B controllers (as `factory.make_controller` builds them, fresh or stepped); their
            gains, networks, weights W and W(0) are copied, so they and the batch go on
            independently.
        plant : PlantModel or sequence of PlantModel, optional
            The known plant of every row (one for all, or one per row), whose g(x) the rows
            use: its ``input_gain_batch`` when it has one, else the benchmark plant's or the
            MEMS actuator's g, evaluated here. By default each controller's own: the plant
            whose ``input_gain`` it was built with.
        input_gain_batch : callable, optional
            Instead of a plant: g of every row, ``input_gain_batch(x)`` for x (B, n)
            returning an array (B,).

        Raises
        ------
        ValueError
            If a controller is not a `Theorem1Controller`, the rows differ in order or neurons
            (naming them), or no vectorised g is given or known for the plants.

        """
        return cls(controllers, plant=plant, input_gain_batch=input_gain_batch)

    def __init__(self, controllers: Sequence[Theorem1Controller], *,
                 plant: Optional[object] = None,
                 input_gain_batch: Optional[Callable[[np.ndarray], np.ndarray]] = None
                 ) -> None:
        """Build the batch; see `of`."""
        controllers = _controllers(controllers, Theorem1Controller)
        bases = _Bases([[controller.network for controller in controllers]], ('network',))
        self._stack(controllers, bases, [controller.weights for controller in controllers],
                    [_initial(controller).weights for controller in controllers],
                    [diagonal('adaptation_gain', controller.gains.adaptation_gain,
                              bases.n_neurons) for controller in controllers],
                    (bases.n_neurons,))
        if input_gain_batch is not None:
            if not callable(input_gain_batch):
                raise ValueError('input_gain_batch must be a callable g(x) -> array (B,) of x '
                                 '(B, n)')
            self._input_gain = input_gain_batch
        else:
            self._input_gain = self._known_gain(controllers, plant)
        self._g_row = self._checks[1]
        if isinstance(self._input_gain, _KnownGain):
            self._input_gain.write_to(self._g_row)
            self._input_gain = self._input_gain.evaluator
        self._f_hat = self._checks[2]
        self._summands = np.empty((2, self._size, bases.n_neurons))
        self._summand_rows = self._summands.reshape(2 * self._size, bases.n_neurons)
        self._sums = self._checks[2:4].reshape(-1)
        self._ones = np.ones(bases.n_neurons)
        self._a = np.empty(self._size)
        self._a_column = self._a[:, np.newaxis]

    def _known_gain(self, controllers: Sequence[Theorem1Controller], plant: Optional[object]
                    ) -> Callable[[np.ndarray], np.ndarray]:
        """Return g of x (B, n) for the rows: ``plant``'s, or each controller's plant's."""
        if plant is None:
            plants = [getattr(c._input_gain, '__self__', None) for c in controllers]
        elif isinstance(plant, (list, tuple)):
            plants = list(plant)
            if len(plants) != self._size:
                raise ValueError(f'plant must be one plant or one per row ({self._size}) (got '
                                 f'{len(plants)})')
        else:
            plants = [plant] * self._size
        if all(p is plants[0] for p in plants) and callable(
                getattr(plants[0], 'input_gain_batch', None)):
            return plants[0].input_gain_batch
        return _KnownGain(plants)

    @property
    def weights(self) -> np.ndarray:
        """W of every row, shape (B, N) (a copy)."""
        return self._weights.copy()

    weights_f = weights

    @property
    def initial_weights(self) -> np.ndarray:
        """W(0) of every row, the anchor of the leakage, shape (B, N) (a copy)."""
        return self._initial.copy()

    def step_unchecked(self, dt: float, states: np.ndarray, reference: np.ndarray,
                       active: Optional[np.ndarray] = None) -> tuple:
        """
        Compute u of (3) for every row, then take the forward Euler step of (12) over dt.

        As `step` (its parameters and returns), for inputs already checked: ``dt`` a float
        > 0, ``states`` a float array (B, n), ``reference`` a float array (1, >= n + 1),
        ``active`` None or a bool array (B,), with `np.errstate` held by the caller. A
        non-finite reference makes every effort non-finite: every row is refused, as by
        `step`.
        """
        bases = self._bases
        r, v = self._tracking(bases.load(states), reference)
        phi = bases.evaluate()
        weights = self._weights
        if self._scalar_gain:
            if dt != self._dt:
                self._set_dt(dt)
            np.multiply(r, self._row_gain_dt[0], out=self._a)
            delta = np.multiply(phi, self._a_column, out=self._delta)
            proposed = np.add(weights, delta, out=self._next)
        else:
            delta = np.multiply(phi, self._r_column, out=self._delta)
            proposed = self._propose(dt, weights, delta, self._leakage(r))  # (12)
        summands = self._summands
        np.multiply(weights, phi, out=summands[0])
        np.multiply(proposed, proposed, out=summands[1])
        self._summand_rows.dot(self._ones, out=self._sums)
        g = self._input_gain(states)
        if g is not self._g_row:
            np.copyto(self._g_row, g)
        u = np.subtract(v, self._f_hat, out=self._u)
        u += self._highest
        u /= g
        return self._deliver(self._accept(active))


class BatchTheorem2(_BatchSiso):
    """
    B controllers of Theorem 2 (plant (1), f and g unknown) stepped at once.

    Build it with `of`, then `step` it once per tick.

    Notes
    -----
    Row b is the `Theorem2Controller` it was built from: at its state x, with the current
    weights, each `step` computes

        u1 = (1 / g^(x)) [-f^(x) + kv r + l1 e^(n-1) + ... + l_(n-1) e^(1) + y_d^(n)]     (17)
        u2 = (|g^(x)| / g_l) |u1| s(r)                                    (16), s = sgn (paper)
        u = u1 + u2                                                                       (16)

    then integrates (24), W' = -F (phi r + c (W - W0)), and (25), P' = -G (psi u1 r +
    c (P - P0)), with forward Euler over dt, P' set to 0 when g^(x) < g_l and the step would
    lower g^(x) (26); c = 0, sigma or sigma |r| by the row's robust modification. The
    projection 'discrete_safe' also holds g^(x) >= g_l by the minimum-norm correction of P
    before u1 and after the update (and the box P >= g_l first, for a normalised g network),
    as `Theorem2Controller` does; s(r) is sgn(r), sat(r / boundary layer) or
    tanh(r / boundary layer). kv, the lambdas, F, G, g_l, the switch and its boundary layer,
    the projection, sigma, the modification, the effort limits and the networks' centres,
    widths and normalisation may all differ by row; the order n and the numbers of neurons
    N_f and N_g may not.

    """

    @classmethod
    def of(cls, controllers: Sequence[Theorem2Controller], *,
           plant: Optional[object] = None) -> 'BatchTheorem2':
        """
        Return the batch of ``controllers``, one row each, with their current weights.

        Parameters
        ----------
        controllers : sequence of Theorem2Controller
            B controllers (as `factory.make_controller` builds them, fresh or stepped); their
            gains, networks, weights W, P and W(0), P(0) are copied, so they and the batch go
            on independently.
        plant : object, optional
            Not used (the law estimates g); taken so every batch law is built alike.

        Raises
        ------
        ValueError
            If a controller is not a `Theorem2Controller`, or the rows differ in order or in
            either network's neurons (naming them).

        """
        return cls(controllers, plant=plant)

    def __init__(self, controllers: Sequence[Theorem2Controller], *,
                 plant: Optional[object] = None) -> None:
        """Build the batch; see `of`."""
        del plant
        controllers = _controllers(controllers, Theorem2Controller)
        networks_f = [controller.network_f for controller in controllers]
        networks_g = [controller.network_g for controller in controllers]
        bases = _Bases([networks_f, networks_g], ('network_f', 'network_g'))
        initial = [_initial(controller) for controller in controllers]
        size_f, size_g = networks_f[0].n_neurons, networks_g[0].n_neurons
        self._stack(
            controllers, bases, [np.concatenate(c.weights) for c in controllers],
            [np.concatenate(c.weights) for c in initial],
            [np.concatenate((diagonal('adaptation_gain_f', c.gains.adaptation_gain_f, size_f),
                             diagonal('adaptation_gain_g', c.gains.adaptation_gain_g, size_g)))
             for c in controllers], (size_f, size_g))
        size = self._size
        gains = [controller.gains for controller in controllers]
        self._size_f = size_f
        self._g_lower = np.array([g.g_lower for g in gains])
        safe = np.array([g.projection == 'discrete_safe' for g in gains])
        normalised = np.array([network.normalised for network in networks_g])
        self._safe = bool(safe.any())
        self._paper = not bool(safe.all())
        self._floor = np.where(safe, self._g_lower, -math.inf)
        clamp = safe & normalised
        self._clamps = bool(clamp.any())
        self._clamp = np.where(clamp, self._g_lower, -math.inf)[:, np.newaxis]
        kinds = np.array([g.sliding_switch for g in gains])
        self._boundary_layer = np.array([1.0 if g.sliding_switch == 'sign' else g.boundary_layer
                                         for g in gains])
        self._switches = [(kind, None if index == 0 else kinds == kind)
                          for index, kind in enumerate(dict.fromkeys(kinds.tolist()))]
        self._switched = np.empty(size)
        self._other = np.empty(size)
        self._numerator = np.empty(size)
        self._u1 = np.empty(size)
        self._signal = np.empty(size)
        self._held = np.empty(size)
        self._below = np.empty(size, dtype=bool)
        self._need = np.empty(size, dtype=bool)
        self._raised = np.empty_like(self._weights)
        self._spare_g = np.empty((size, size_g))
        self._ones_f, self._ones_g = np.ones(size_f), np.ones(size_g)
        phi = bases.phi
        self._phi_f, self._psi = phi[:, :size_f], phi[:, size_f:]
        self._paired = size_f == size_g
        if self._paired:
            self._hats, self._norm_pairs = np.empty((size, 2)), np.empty((size, 2))
            self._f_hat, self._g_hat = self._hats[:, 0], self._hats[:, 1]
            self._phi_pairs = phi.reshape(size, 2, size_f)
            self._delta_pairs = self._delta.reshape(size, 2, size_f)
            self._spare_pairs = self._spare.reshape(2 * size, size_f)
        else:
            self._hats, self._norm_pairs = np.empty((2, size)), np.empty((2, size))
            self._f_hat, self._g_hat = self._hats
        self._signals = np.empty((size, 2))
        self._signals_f, self._signals_g = self._signals[:, 0], self._signals[:, 1]
        self._signal_pairs = self._signals[:, :, np.newaxis]

    @property
    def weights(self) -> np.ndarray:
        """W of the f network of every row, shape (B, N_f) (a copy)."""
        return self._weights[:, :self._size_f].copy()

    weights_f = weights

    @property
    def weights_g(self) -> np.ndarray:
        """P of the g network of every row, shape (B, N_g) (a copy)."""
        return self._weights[:, self._size_f:].copy()

    @property
    def initial_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(W(0), P(0)) of every row, the anchors of the leakage, (B, N_f) and (B, N_g)."""
        return (self._initial[:, :self._size_f].copy(), self._initial[:, self._size_f:].copy())

    def _switch(self, r: np.ndarray) -> np.ndarray:
        """Return s(r) / g_l of every row, s its sliding switch (a buffer)."""
        switched = self._switched
        for kind, mask in self._switches:
            target = switched if mask is None else self._other
            if kind == 'sign':
                np.sign(r, out=target)
            else:
                np.divide(r, self._boundary_layer, out=target)
                if kind == 'saturation':
                    np.maximum(target, -1.0, out=target)
                    np.minimum(target, 1.0, out=target)
                else:
                    np.tanh(target, out=target)
            if mask is not None:
                np.copyto(switched, target, where=mask)
        return np.divide(switched, self._g_lower, out=switched)

    def _block_sums(self, products: np.ndarray, out: np.ndarray) -> None:
        """Sum the f and the g columns of ``products`` (B, N_f + N_g) into ``out``'s pair."""
        if self._paired:
            self._spare_pairs.dot(self._ones_f, out=out.reshape(-1))
        else:
            size_f = self._size_f
            np.vecdot(products[:, :size_f], self._ones_f, out=out[0])
            np.vecdot(products[:, size_f:], self._ones_g, out=out[1])

    def step_unchecked(self, dt: float, states: np.ndarray, reference: np.ndarray,
                       active: Optional[np.ndarray] = None) -> tuple:
        """
        Compute u = u1 + u2 of (16), (17) for every row, then integrate (24), (25) over dt.

        As `BatchTheorem1.step_unchecked`; a row is refused (ok False, left unchanged) where
        the single controller raises `NonFiniteInput`: NaN/Inf in x, g^(x) = 0 or not finite,
        a non-finite effort or update, or (discrete_safe) a psi(x) too small to hold
        g^(x) >= g_l.
        """
        size_f = self._size_f
        bases = self._bases
        r, v = self._tracking(bases.load(states), reference)
        phi = bases.evaluate()
        weights = self._weights
        spare = self._spare
        psi = self._psi
        np.multiply(weights, phi, out=spare)
        self._block_sums(spare, self._hats)
        f_hat, g_hat = self._f_hat, self._g_hat
        base, failed = weights, None
        if self._safe:
            low = np.less(g_hat, self._floor, out=self._need)
            if np.count_nonzero(low):
                base = self._raised
                np.copyto(base, weights)
                raised, failed = _raise_to_floor(base[:, size_f:], psi, self._g_lower, low)
                g_hat[low] = raised
        numerator = np.subtract(v, f_hat, out=self._numerator)
        numerator += self._highest
        u1 = np.divide(numerator, g_hat, out=self._u1)  # (17)
        u = np.abs(numerator, out=self._u)
        u *= self._switch(r)
        u += u1  # (16)
        delta = self._delta
        if self._scalar_gain:
            if dt != self._dt:
                self._set_dt(dt)
            row_gain_dt = self._row_gain_dt
            np.multiply(r, row_gain_dt[0], out=self._signals_f)
            np.multiply(u1, r, out=self._signals_g)
            self._signals_g *= row_gain_dt[1]
            if self._paired:
                np.multiply(self._phi_pairs, self._signal_pairs, out=self._delta_pairs)
            else:
                np.multiply(self._phi_f, self._signals[:, 0:1], out=delta[:, :size_f])
                np.multiply(psi, self._signals[:, 1:2], out=delta[:, size_f:])
            proposed = np.add(base, delta, out=self._next)  # (24), (25)
        else:
            np.multiply(self._phi_f, self._r_column, out=delta[:, :size_f])
            signal = np.multiply(u1, r, out=self._signal)
            np.multiply(psi, signal[:, np.newaxis], out=delta[:, size_f:])
            proposed = self._propose(dt, base, delta, self._leakage(r))  # (24), (25)
        np.multiply(proposed, proposed, out=spare)
        norms = self._norm_pairs
        self._block_sums(spare, norms)
        checks = self._checks
        np.copyto(checks[1], g_hat)
        np.copyto(self._norms, norms.T if self._paired else norms)
        p = proposed[:, size_f:]
        if self._paper:
            below = np.less(g_hat, self._g_lower, out=self._below)
            if np.count_nonzero(below):
                frozen = below & (np.vecdot(delta[:, size_f:], psi) < 0.0)  # (26)
                np.copyto(p, base[:, size_f:], where=frozen[:, np.newaxis])
        if self._safe:
            if self._clamps:
                np.maximum(p, self._clamp, out=p)
            held = np.multiply(p, psi, out=self._spare_g).dot(self._ones_g, out=self._held)
            need = np.less(held, self._floor, out=self._need)
            if np.count_nonzero(need):
                _, more = _raise_to_floor(p, psi, self._g_lower, need)
                failed = more if failed is None else failed | more
        return self._deliver(self._accept(active, failed))
