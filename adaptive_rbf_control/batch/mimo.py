"""
Theorem 3 in batch form: B controllers of the MIMO law at once.

Row b of a batch is one controller, with its own gains, networks and weights; `step` takes the
B states as the rows of one array and a reference shared by every row, and returns the B
efforts and which rows it stepped::

    controllers = [make_controller(values, plant) for values in sweep]     # factory
    batch = BatchTheorem3.of(controllers)
    effort, ok = batch.step(dt, states, reference, active=alive)   # states (B, 2n)

A row's effort is its single controller's for the same inputs, to rounding (the same
arithmetic, reassociated); a row the single controller would refuse (`NonFiniteInput`) has ok
False and is left as it was. The arithmetic is numpy over the batch axis, with no loop over
rows.
"""

import math
from typing import Callable, Optional, Sequence

from adaptive_rbf_control.laws.common import (all_finite, as_reference, check_dt, diagonal,
                                              limit_arrays, NonFiniteInput)
from adaptive_rbf_control.laws.protocol import MimoController
from adaptive_rbf_control.laws.theorem3 import Theorem3Controller
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np
from plant_sims.two_link import TwoLinkArm


class _RowBases:
    """
    The Gaussian bases of B rows of networks, evaluated as one product and one exp.

    Parameters
    ----------
    networks : sequence of sequence of RBFNetwork
        ``networks[b][j]``: network j of row b, on the first d_j of the d inputs x. Network j
        has the same neurons N_j and inputs d_j in every row; centres, widths and
        normalisation may differ.

    Notes
    -----
    With a_i and the scale s of `RBFNetwork` (phi_i(x) = exp(a_i |s (x - c_i)|^2)), the
    exponent of neuron i is the product of the row (-2 a_i s^2 c_i, a_i s^2, a_i |s c_i|^2)
    with (x, x * x, 1), zero where network j does not see an input. A row's phi is
    (phi_1, ..., phi_k), each network's normalised ones divided by their sum (shifted by
    their largest exponent).

    """

    def __init__(self, networks: Sequence[Sequence[RBFNetwork]]) -> None:
        first = networks[0]
        for index, row in enumerate(networks):
            shapes = [(net.n_neurons, net.n_inputs) for net in row]
            if shapes != [(net.n_neurons, net.n_inputs) for net in first]:
                raise ValueError(
                    f'every row must have networks of the same neurons and inputs (N, d): row 0 '
                    f'has {[(net.n_neurons, net.n_inputs) for net in first]}, row {index} has '
                    f'{shapes}')
        d = max(net.n_inputs for net in first)
        rows = np.array([np.concatenate([_exponent_rows(net, d) for net in row])
                         for row in networks])
        self._size, self.n_neurons = rows.shape[:2]
        self._shared = rows[0].T.copy() if bool((rows == rows[0]).all()) else None
        self._rows = rows
        self._augmented = np.ones((self._size, 2 * d + 1))
        self._head = self._augmented[:, :d]
        self._squares = self._augmented[:, d:2 * d]
        self._phi = np.empty((self._size, self.n_neurons))
        self._column = self._phi[:, :, np.newaxis]
        self._normalised = []
        start = 0
        for j, net in enumerate(first):
            stop = start + net.n_neurons
            mask = np.array([row[j].normalised for row in networks])
            if mask.all():
                self._normalised.append((self._phi[:, start:stop], None, None))
            elif mask.any():
                self._normalised.append((self._phi[:, start:stop], mask[:, np.newaxis] * 1.0,
                                         (~mask)[:, np.newaxis] * 1.0))
            start = stop

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """Return phi of every row at its x (B, d): shape (B, N), an internal buffer."""
        self._head[...] = x
        np.multiply(x, x, out=self._squares)
        phi = self._phi
        if self._shared is not None:
            np.matmul(self._augmented, self._shared, out=phi)
        else:
            np.matmul(self._rows, self._augmented[:, :, np.newaxis], out=self._column)
        np.minimum(phi, 0.0, out=phi)
        for block, mask, _ in self._normalised:
            largest = block.max(axis=1, keepdims=True)
            if mask is not None:
                largest *= mask
            block -= largest
        np.exp(phi, out=phi)
        for block, mask, unmasked in self._normalised:
            total = block.sum(axis=1, keepdims=True)
            if mask is not None:
                total *= mask
                total += unmasked
            block /= total
        return phi


def _exponent_rows(network: RBFNetwork, d: int) -> np.ndarray:
    """Return the rows (-2 a s^2 c, a s^2, a |s c|^2) of ``network`` over (x, x * x, 1)."""
    rows, scale_squared = network.exponent_rows
    inputs = network.n_inputs
    extended = np.zeros((network.n_neurons, 2 * d + 1))
    extended[:, :inputs] = rows[:, :inputs]
    extended[:, d:d + inputs] = np.multiply.outer(rows[:, inputs], scale_squared)
    extended[:, -1] = rows[:, inputs + 1]
    return extended


def _two_link_input_gain(a1: np.ndarray, half_a2: np.ndarray, a3: np.ndarray,
                         theta2: np.ndarray, out: np.ndarray) -> np.ndarray:
    """
    Return g(z) = M(theta)^-1 of the two-link arm (50) for B rows, as columns.

    ``a1``, ``half_a2`` = a2 / 2 and ``a3`` are each row's arm (B,), ``theta2`` its joint 2
    angle (B,); ``out`` (4, B) receives (g11, g12, g21, g22). The operations are those of
    `TwoLinkArm.input_gain`: m11 = a1 + a2 cos theta2, m12 = a3 + (a2/2) cos theta2,
    m22 = a3, and M^-1 = (1/D) [[m22, -m12], [-m12, m11]], D = m11 m22 - m12^2.
    """
    half_a2_cos = np.cos(theta2)
    half_a2_cos *= half_a2
    m11 = 2.0 * half_a2_cos
    m11 += a1
    m12 = np.add(half_a2_cos, a3, out=half_a2_cos)
    det = m11 * a3
    det -= m12 * m12
    out[0] = a3
    np.negative(m12, out=out[1])
    out[2] = out[1]
    out[3] = m11
    out /= det
    return out


def _right_inverse_2x2(g: np.ndarray, bracket: np.ndarray) -> np.ndarray:
    """
    Return u = g^T (g g^T)^-1 bracket for B 2 x 2 matrices g, as columns (2, B).

    ``g`` (4, B) holds (g11, g12, g21, g22) and ``bracket`` (2, B) the right-hand sides. The
    operations of the single controller's 2 x 2 solve (Cramer's rule, A = g g^T):
    y = (a22 b1 - a12 b2, a11 b2 - a12 b1) / (a11 a22 - a12^2), u = g^T y; a singular A gives
    a non-finite u.
    """
    squares = g * g
    diagonal_a = squares[0::2] + squares[1::2]
    cross = g[0:2] * g[2:4]
    a12 = cross[0] + cross[1]
    det = diagonal_a[0] * diagonal_a[1]
    det -= a12 * a12
    y = diagonal_a[::-1] * bracket
    y -= a12 * bracket[::-1]
    y /= det
    terms = g.reshape(2, 2, -1) * y[:, np.newaxis, :]
    return terms[0] + terms[1]


def _right_inverse(g: np.ndarray, bracket: np.ndarray) -> np.ndarray:
    """
    Return u = g^T (g g^T)^-1 bracket for B matrices g (B, n, m), as columns (m, B).

    ``bracket`` (n, B) holds the right-hand sides; a row where g g^T is singular gets NaN.
    """
    transposed = g.transpose(0, 2, 1)
    square = g @ transposed
    sides = bracket.T[:, :, np.newaxis]
    try:
        solution = np.linalg.solve(square, sides)
    except np.linalg.LinAlgError:
        singular = ~(np.linalg.det(square) != 0.0)
        square[singular] = np.eye(g.shape[1])
        solution = np.linalg.solve(square, sides)
        solution[singular] = np.nan
    return (transposed @ solution)[:, :, 0].T


class _BatchMimo:
    """
    The rows of MIMO filtered-error controllers: their errors, weights, update and limits.

    A row's vectors (e, r, the effort, the gains) are kept as columns, shape (n, B); the
    weights as rows, W^T (B, n, N). A subclass's constructor calls `_stack`, and its `step`
    calls `_inputs`, `_tracking`, `_propose`, `_finite` and `_deliver`.
    """

    #: Order of the reference the laws need: columns z1d, z1d', z1d''.
    order = 2

    def _stack(self, controllers: Sequence[MimoController], bases: _RowBases) -> None:
        """Stack the controllers' gains, weights W, W(0) and limits, and the rows' bases."""
        n, m = controllers[0].n_outputs, controllers[0].n_inputs
        for index, controller in enumerate(controllers):
            if (controller.n_outputs, controller.n_inputs) != (n, m):
                raise ValueError(
                    f'every controller must have the same outputs and inputs (n, m): row 0 has '
                    f'{(n, m)}, row {index} has {(controller.n_outputs, controller.n_inputs)}')
        size = len(controllers)
        self._n, self._m, self._size, self._bases = n, m, size, bases
        adaptive = [controller._weights for controller in controllers]
        self._weights = np.array([weights.rows for weights in adaptive])
        self._initial = np.array([weights._initial for weights in adaptive])
        self._anchored = bool(self._initial.any())
        neurons = self._weights.shape[2]
        gains = [controller.gains for controller in controllers]
        self._kv = np.array([diagonal('kv', g.kv, n) for g in gains]).T.copy()
        self._lambdas = np.array([diagonal('lambdas', g.lambdas, n) for g in gains]).T.copy()
        gain = np.array([diagonal('adaptation_gain', g.adaptation_gain, neurons)
                         for g in gains])
        self._uniform_gain = bool((gain == gain[:, :1]).all())
        self._gain = gain[:, 0].copy() if self._uniform_gain else gain
        self._leak_shape = (size,) if self._uniform_gain else (size, 1)
        limits = [limit_arrays(g.effort_min, g.effort_max, m) for g in gains]
        self._low = np.array([low for low, _ in limits]).T.copy()
        self._high = np.array([high for _, high in limits]).T.copy()
        self._next = np.empty_like(self._weights)
        self._spare = np.empty_like(self._weights)
        self._squared = self._squared_norms(self._weights, np.empty(size))
        self._next_squared = np.empty(size)
        self._rate = np.empty_like(self._gain)
        self._leak_rate = np.empty_like(self._gain)
        self._scaled_basis = np.empty((size, neurons))
        self._scaled_signal = np.empty((n, size))
        self._effort = np.zeros((m, size))
        self._clipped = np.empty((m, size))
        self._e = np.empty((n, size))
        self._e_dot = np.empty((n, size))
        self._r = np.empty((n, size))
        self._f_hat = np.empty((n, size))
        self._signal = np.empty((n, size))
        self._refused = np.zeros(size, dtype=bool)

    @staticmethod
    def _controllers(controllers: Sequence[MimoController], law: type) -> list:
        """Return the controllers as a list, checked to be of ``law`` (at least one)."""
        controllers = list(controllers)
        if not controllers:
            raise ValueError('a batch needs at least one controller')
        for index, controller in enumerate(controllers):
            if type(controller) is not law:
                raise ValueError(f'every controller must be a {law.__name__} (row {index} is a '
                                 f'{type(controller).__name__})')
        return controllers

    @staticmethod
    def _squared_norms(weights: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Return |W|_F^2 of every row, into ``out`` (B,)."""
        flat = weights.reshape(weights.shape[0], 1, -1)
        return np.matmul(flat, flat.transpose(0, 2, 1), out=out[:, np.newaxis, np.newaxis])[
            :, 0, 0]

    @property
    def size(self) -> int:
        """Return the number of rows B."""
        return self._size

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs n (reference rows)."""
        return self._n

    @property
    def n_inputs(self) -> int:
        """Return the number of effort entries m of a row."""
        return self._m

    @property
    def weights(self) -> np.ndarray:
        """W of every row, shape (B, N, n), as the single controllers' ``weights`` (a copy)."""
        return self._weights.transpose(0, 2, 1).copy()

    @property
    def initial_weights(self) -> np.ndarray:
        """W(0) of every row, the anchor of the leakage, shape (B, N, n) (a copy)."""
        return self._initial.transpose(0, 2, 1).copy()

    @property
    def weight_norms(self) -> np.ndarray:
        """Frobenius norm |W| of every row, shape (B,) (a copy)."""
        return np.sqrt(np.maximum(self._squared, 0.0))

    @property
    def effort(self) -> np.ndarray:
        """Return the effort of every row, shape (B, m), as the last `step` left it (a copy)."""
        return self._effort.T.copy()

    def _inputs(self, dt: object, states: object, reference: object,
                active: Optional[object]) -> Optional[tuple]:
        """
        Check a step's inputs; return dt, z (B, 2n), the reference and the rows to step.

        None if no row can step (a bad dt or reference). Rows of z with NaN or Inf, or not
        active, are not stepped and are read as zeros.
        """
        n, size = self._n, self._size
        z = np.asarray(states, dtype=float)
        if z.shape != (size, 2 * n):
            raise ValueError(f'states must have shape {(size, 2 * n)} (got {z.shape})')
        try:
            ref = as_reference(reference, n, 3)
            dt = check_dt(dt)
        except NonFiniteInput:
            return None
        rows = np.ones(size, dtype=bool) if all_finite(z) else np.isfinite(z).all(axis=1)
        if active is not None:
            active = np.asarray(active)
            if active.shape != (size,) or active.dtype != bool:
                raise ValueError(f'active must be a bool array of shape ({size},) (got '
                                 f'{active.dtype} {active.shape})')
            rows &= active
        if not rows.all():
            z = np.where(rows[:, np.newaxis], z, 0.0)
        return dt, z, ref, rows

    def _tracking(self, z: np.ndarray, ref: np.ndarray) -> tuple:
        """Return e = z1d - z1, e' = z1d' - z2 and r = e' + Lambda e of every row, (n, B)."""
        n = self._n
        columns = z.T
        e, e_dot, r = self._e, self._e_dot, self._r
        np.subtract(ref[:, 0:1], columns[:n], out=e)
        np.subtract(ref[:, 1:2], columns[n:], out=e_dot)
        np.multiply(self._lambdas, e, out=r)
        r += e_dot
        return e, e_dot, r

    def _network_output(self, basis: np.ndarray) -> np.ndarray:
        """Return W^T basis of every row, (n, B) (an internal buffer)."""
        return np.einsum('bij,bj->ib', self._weights, basis, out=self._f_hat)

    def _propose(self, dt: float, signal: np.ndarray, basis: np.ndarray,
                 leak: Optional[np.ndarray]) -> np.ndarray:
        """
        Compute W + dt W' of every row, W' = -F (basis s^T + c (W - W0)); return |W + dt W'|^2.

        ``signal`` s (n, B), ``basis`` (B, N), ``leak`` c (B,) or None (0 for every row).
        """
        weights, step = self._weights, self._next
        rate = np.multiply(self._gain, -dt, out=self._rate)
        if self._uniform_gain:
            signal = np.multiply(signal, rate, out=self._scaled_signal)
        else:
            basis = np.multiply(basis, rate, out=self._scaled_basis)
        np.einsum('ib,bj->bij', signal, basis, out=step)
        if leak is None:
            step += weights
            return self._squared_norms(step, self._next_squared)
        coefficient = np.multiply(rate, leak.reshape(self._leak_shape), out=self._leak_rate)
        coefficient = coefficient.reshape(self._size, 1, -1)
        if self._anchored:
            drift = np.subtract(weights, self._initial, out=self._spare)
            drift *= coefficient
            step += drift
            step += weights
        else:
            coefficient += 1.0
            step += np.multiply(weights, coefficient, out=self._spare)
        return self._squared_norms(step, self._next_squared)

    @staticmethod
    def _finite(effort: np.ndarray, squared: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Return the ``rows`` whose effort (m, B) and proposed |W|^2 (B,) are finite."""
        if all_finite(effort) and math.isfinite(np.add.reduce(squared)):
            return rows
        return rows & np.isfinite(effort).all(axis=0) & np.isfinite(squared)

    def _deliver(self, effort: np.ndarray, ok: np.ndarray) -> tuple:
        """Commit the proposed W of the rows that are ``ok``, clip their effort, return both."""
        clipped = np.maximum(effort, self._low, out=self._clipped)
        np.minimum(clipped, self._high, out=clipped)
        if ok.all():
            self._weights, self._next = self._next, self._weights
            self._squared, self._next_squared = self._next_squared, self._squared
            self._effort, self._clipped = clipped, self._effort
        else:
            np.copyto(self._weights, self._next, where=ok[:, np.newaxis, np.newaxis])
            np.copyto(self._squared, self._next_squared, where=ok)
            np.copyto(self._effort, clipped, where=ok)
        return self._effort.T, ok

    def _refuse_all(self) -> tuple:
        """Return the effort unchanged and no row stepped."""
        return self._effort.T, self._refused.copy()


class BatchTheorem3(_BatchMimo):
    """
    B controllers of Theorem 3 (plant (30), g known) stepped at once: `of`, then `step`.

    Notes
    -----
    Row b is the `Theorem3Controller` it was built from: with e = z1d - z1, e' = z1d' - z2
    and r = e' + Lambda e, each `step` computes

        u = g^T (g g^T)^-1 [-W^T phi(z) + K_v r + Lambda e' + z2d']                  (31)

    with the row's current weights and the known g(z) at its state, then takes the forward
    Euler step of (41), W' = -F (phi r^T + c (W - W0)), with c = 0, sigma or sigma |r| by the
    row's robust modification. K_v, Lambda, F, sigma, the modification, the limits, the
    network's centres, widths and normalisation and the known arm may all differ by row; the
    numbers of outputs, inputs and neurons may not.

    """

    @classmethod
    def of(cls, controllers: Sequence[Theorem3Controller], *,
           plant: Optional[object] = None,
           input_gain: Optional[Callable[[np.ndarray], np.ndarray]] = None
           ) -> 'BatchTheorem3':
        """
        Return the batch of ``controllers``, one row each, with their current weights.

        Parameters
        ----------
        controllers : sequence of Theorem3Controller
            B controllers (as `factory.make_controller` builds them); their gains, networks,
            weights W and W(0) are copied, so they and the batch go on independently.
        plant : TwoLinkArm or sequence of TwoLinkArm, optional
            The known arm of every row (one for all, or one per row), whose g = M^-1 the
            rows use. By default each controller's own: the arm whose ``input_gain`` it
            was built with.
        input_gain : callable, optional
            Instead of an arm (``plant`` is then not used): g of every row,
            ``input_gain(z)`` for z (B, 2n) returning an array (B, n, m).

        Raises
        ------
        ValueError
            If a controller is not a `Theorem3Controller`, the rows differ in outputs, inputs
            or neurons (naming them), or no known g is given and a controller's is not a
            two-link arm's.

        """
        return cls(controllers, plant=plant, input_gain=input_gain)

    def __init__(self, controllers: Sequence[Theorem3Controller], *,
                 plant: Optional[object] = None,
                 input_gain: Optional[Callable[[np.ndarray], np.ndarray]] = None) -> None:
        """Build the batch; see `of`."""
        controllers = self._controllers(controllers, Theorem3Controller)
        self._stack(controllers, _RowBases([[c.network] for c in controllers]))
        size, n, m = self._size, self._n, self._m
        gains = [c.gains for c in controllers]
        kinds = np.array([g.robust_modification for g in gains])
        sigma = np.array([g.sigma for g in gains])
        self._sigma_leak = np.where(kinds == 'sigma', sigma, 0.0)
        self._e_leak = np.where(kinds == 'e_modification', sigma, 0.0)
        self._leaks = bool(self._sigma_leak.any() or self._e_leak.any())
        self._e_modification = bool(self._e_leak.any())
        self._bracket = np.empty((n, size))
        self._feedforward = np.empty((n, size))
        self._g = np.empty((4, size))
        self._input_gain = input_gain
        if input_gain is None:
            arms = self._arms(controllers, plant)
            if (n, m) != (2, 2):
                raise ValueError(f'a two-link arm has n = m = 2 (the controllers have n = {n}, '
                                 f'm = {m})')
            self._a1 = np.array([arm.a1 for arm in arms])
            self._half_a2 = np.array([0.5 * arm.a2 for arm in arms])
            self._a3 = np.array([arm.a3 for arm in arms])
        elif not callable(input_gain):
            raise ValueError('input_gain must be a callable g(z) -> array (B, n, m) of z '
                             '(B, 2n)')

    def _arms(self, controllers: Sequence[Theorem3Controller], plant: Optional[object]
              ) -> list:
        """Return the known arm of every row: ``plant``, or each controller's."""
        if plant is None:
            arms = [getattr(c._input_gain, '__self__', None) for c in controllers]
        elif isinstance(plant, (list, tuple)):
            arms = list(plant)
            if len(arms) != self._size:
                raise ValueError(f'plant must be one TwoLinkArm or one per row ({self._size}) '
                                 f'(got {len(arms)})')
        else:
            arms = [plant] * self._size
        for index, arm in enumerate(arms):
            if not isinstance(arm, TwoLinkArm):
                raise ValueError(
                    f'row {index} has no known model a batch can evaluate: pass plant= (a '
                    'TwoLinkArm, or one per row) or input_gain= (g of z (B, 2n) -> (B, n, m))')
        return arms

    def _inverted(self, z: np.ndarray, bracket: np.ndarray) -> np.ndarray:
        """Return u = g^T (g g^T)^-1 bracket of every row, (m, B), with g = g(z) known."""
        if self._input_gain is None:
            g = _two_link_input_gain(self._a1, self._half_a2, self._a3, z[:, 1], self._g)
            return _right_inverse_2x2(g, bracket)
        g = np.asarray(self._input_gain(z), dtype=float)
        shape = (self._size, self._n, self._m)
        if g.shape != shape:
            raise ValueError(f'input_gain must return shape {shape} (got {g.shape})')
        if shape[1:] == (2, 2):
            return _right_inverse_2x2(g.reshape(-1, 4).T, bracket)
        return _right_inverse(g, bracket)

    def step(self, dt: float, states: np.ndarray, reference: np.ndarray,
             active: Optional[np.ndarray] = None) -> tuple:
        """
        Compute u of (31) for every row, then take the forward Euler step of (41) over dt.

        Parameters
        ----------
        dt : float
            Period (s), finite and > 0, the same for every row.
        states : array_like, shape (B, 2n)
            Row b: z = (z1, z2) of plant (30) for controller b (``plant.controller_state``).
        reference : array_like, shape (n, >= 3)
            Row i: z1d_i, z1d_i', z1d_i'', shared by every row; further columns are ignored.
        active : array_like of bool, shape (B,), optional
            The rows to step (default all); the others are not touched.

        Returns
        -------
        effort : numpy.ndarray, shape (B, m)
            Row b: u of controller b clipped into its limits; a row not stepped keeps its
            previous effort (zeros before its first step). A view of an internal array that
            later calls overwrite: copy it to keep it.
        ok : numpy.ndarray of bool, shape (B,)
            The rows stepped: active, and not refused where the single controller raises
            `NonFiniteInput` (NaN/Inf in z, a non-finite u or update, g g^T singular; a bad
            dt or a non-finite reference refuses every row). A refused row is left unchanged.

        Raises
        ------
        ValueError
            A state, reference or active mask of the wrong shape (a programming error).

        """
        with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
            checked = self._inputs(dt, states, reference, active)
            if checked is None:
                return self._refuse_all()
            dt, z, ref, rows = checked
            e, e_dot, r = self._tracking(z, ref)
            phi = self._bases.evaluate(z)
            bracket = np.multiply(self._kv, r, out=self._bracket)
            bracket -= self._network_output(phi)
            bracket += np.multiply(self._lambdas, e_dot, out=self._feedforward)
            bracket += ref[:, 2:3]
            u = self._inverted(z, bracket)
            leak = None
            if self._leaks:
                leak = self._sigma_leak
                if self._e_modification:
                    leak = np.sqrt(np.einsum('ib,ib->b', r, r))
                    leak *= self._e_leak
                    leak += self._sigma_leak
            squared = self._propose(dt, r, phi, leak)
            ok = self._finite(u, squared, rows)
        return self._deliver(u, ok)
