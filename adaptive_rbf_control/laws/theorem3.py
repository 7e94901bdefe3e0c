"""Theorem 3: MIMO plant (30), f unknown (multi-output RBF network), g known; (31), (41)."""

from dataclasses import dataclass
import math
from typing import Callable, Sequence

from adaptive_rbf_control.laws.common import (
    all_finite, checked_weights, clip_effort, leakage, NetworkWeights, NonFiniteInput, norm,
    StepResult)
from adaptive_rbf_control.laws.protocol import MimoController, MimoGains
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np


@dataclass(frozen=True)
class Theorem3Gains(MimoGains):
    """
    Gains of the Theorem 3 controller (validated on construction).

    Parameters
    ----------
    kv : float or sequence of float
        Diagonal of K_v (a scalar or one entry: K_v = kv I), entries > 0.
    lambdas : float or sequence of float
        Diagonal of Lambda in r = e' + Lambda e (a scalar or one entry: Lambda = lambda I),
        entries > 0.
    adaptation_gain : float or sequence of float
        F of (41): a scalar (or one entry) or the N diagonal entries, > 0.
    effort_min, effort_max : float or sequence of float
        Effort limits per input, effort_min < effort_max; +-inf allowed.
    robust_modification : {'none', 'sigma', 'e_modification'}
        'none' is the paper's (41).
    sigma : float
        Leakage gain (>= 0).

    Notes
    -----
    With W0 the initial weights and c = 0, sigma or sigma |r| (|r| the Euclidean norm):

        W' = -F (phi r^T + c (W - W0))                                      (41)

    """

    kv: float | Sequence[float]
    lambdas: float | Sequence[float]
    adaptation_gain: float | Sequence[float]
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf
    robust_modification: str = 'none'
    sigma: float = 0.0

    def validated(self) -> dict:
        """Return the fields checked: kv, lambdas, F (same lengths), the limits, the leakage."""
        return {**self.filtered_error(), **self.limits(), **self.robust()}


class Theorem3Controller(MimoController):
    """
    Direct adaptive controller of Theorem 3 for the MIMO plant (30) with g known.

    Parameters
    ----------
    gains : Theorem3Gains
        Gains.
    network : RBFNetwork
        Network of f^(z) = W^T phi(z), with 2n inputs (z = (z1, z2)); W is (N, n).
    input_gain : callable
        g(z), the known input gain: an (n, m) array of full row rank (m >= n).
    initial_weights : array_like, shape (N, n), optional
        W(0); zeros by default.
    n_inputs : int, optional
        Number m of effort entries (columns of g); default n (square g).

    Notes
    -----
    With e = z1d - z1, e' = z1d' - z2 and r = e' + Lambda e, each `step` computes

        u = g^T (g g^T)^-1 [-W^T phi(z) + K_v r + Lambda e' + z2d']                  (31)

    (the right pseudo-inverse: g u equals the bracket exactly, and u is its minimum-norm
    solution when m > n) with the current weights, then integrates (41), W' = -F phi r^T,
    with forward Euler over dt. The closed loop is r' = -K_v r - W~^T phi (35).

    Internals: e_1..e_n, r_1..r_n, f_hat_1..f_hat_n, weight_norm_f (Frobenius norm of W after
    the update).

    """

    gains_type = Theorem3Gains

    def __init__(self, gains: Theorem3Gains, network: RBFNetwork,
                 input_gain: Callable[[np.ndarray], np.ndarray],
                 initial_weights: np.ndarray | None = None,
                 n_inputs: int | None = None) -> None:
        self._checked(gains)
        if not callable(input_gain):
            raise ValueError('input_gain must be a callable g(z) -> array (n, m)')
        if network.n_inputs % 2:
            raise ValueError(f'network must have 2n inputs (z = (z1, z2)); it has '
                             f'{network.n_inputs}')
        n = network.n_inputs // 2
        m = n if n_inputs is None else n_inputs
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < n:
            raise ValueError(f'n_inputs must be an integer >= n = {n} (the right '
                             f'pseudo-inverse needs g (n, m) of full row rank) (got {m!r})')
        self._n, self._m = n, int(m)
        self._network = network
        self._input_gain = input_gain
        self._weights = NetworkWeights(network, checked_weights(
            'initial_weights', initial_weights, (network.n_neurons, n)))
        self._bracket = np.empty(n)
        self._effort = np.empty(self._m)
        self._u = np.empty(self._m)
        self._adopt_mimo(gains)

    def _install(self, gains: Theorem3Gains, swapping: bool) -> None:
        kv, _, error, low, high = self._mimo_terms(gains, swapping)
        self._gains, self._kv, self._error, self._low, self._high = (
            gains, kv, error, low, high)

    @property
    def network(self) -> RBFNetwork:
        """Return the network of f^."""
        return self._network

    #: Order of the reference the law needs: columns z1d, z1d', z1d''.
    order = 2

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute u of (31) for this period, then take the forward Euler step of (41) over dt.

        As `Controller.step`, with ``state`` z = (z1, z2) of plant (30) (2n,) and
        ``reference`` (n, >= 3), row i z1d_i, z1d_i', z1d_i''; the effort (m,) is clipped into
        the limits. Also refused (`NonFiniteInput`, the weights unchanged): g(z) not finite or
        g g^T singular; a g(z) that is not (n, m) is a ValueError.
        """
        n = self._n
        dt, z, ref, e, e_dot, r = self._tracking(dt, state, reference)
        products = self._weights.evaluate(z)  # f^ = W^T phi (n entries), |phi|^2
        f_hat = products[:n]
        g = np.asarray(self._input_gain(z), dtype=float)
        if g.shape != (n, self._m):
            raise ValueError(f'input_gain must return shape ({n}, {self._m}) (got {g.shape}); '
                             'pass n_inputs to the controller for a non-square g')
        if not all_finite(g):
            raise NonFiniteInput(f'input_gain g(z) has NaN or Inf entries: {g}')
        bracket = self._bracket
        np.multiply(self._kv, r, out=bracket)
        bracket -= f_hat
        bracket += self._error.feedforward(e_dot)
        bracket += ref[:, 2]
        if n == 2 and self._m == 2:
            u = _right_inverse_2x2(g, bracket, z, self._u)
        else:
            try:
                solution = np.linalg.solve(g @ g.T, bracket)
            except np.linalg.LinAlgError:
                raise NonFiniteInput(_singular(z)) from None
            u = np.dot(g.T, solution, out=self._u)
        if not all_finite(u):
            raise NonFiniteInput(f'effort u = {u} is not finite')
        kind = self._gains.robust_modification
        leak = 0.0 if kind == 'none' else leakage(kind, self._gains.sigma, norm(r))
        weight_norm = self._weights.update(r.tolist(), leak, dt, products)  # (41)
        clip_effort(u, self._low, self._high, self._effort)
        return StepResult(self._effort, tuple(e.tolist() + r.tolist() + f_hat) + (weight_norm,))


def _singular(z: np.ndarray) -> str:
    return (f'g(z) g(z)^T is singular at z = {z}: g must have full row rank for the right '
            'pseudo-inverse of (31)')


def _right_inverse_2x2(g: np.ndarray, bracket: np.ndarray, z: np.ndarray,
                       out: np.ndarray) -> np.ndarray:
    """
    Return u = g^T (g g^T)^-1 bracket for a 2 x 2 g, on Python floats, into ``out``.

    The same formula as the general path, with the 2 x 2 solve written out (Cramer's rule):
    ``np.linalg.solve`` and the products around it cost about 15 us of call overhead for four
    numbers. A zero determinant is the singular case that makes LAPACK fail.
    """
    (g11, g12), (g21, g22) = g.tolist()
    b1, b2 = bracket.tolist()
    a11 = g11 * g11 + g12 * g12
    a12 = g11 * g21 + g12 * g22
    a22 = g21 * g21 + g22 * g22
    det = a11 * a22 - a12 * a12
    if det == 0.0:
        raise NonFiniteInput(_singular(z))
    y1 = (a22 * b1 - a12 * b2) / det
    y2 = (a11 * b2 - a12 * b1) / det
    out[0] = g11 * y1 + g21 * y2
    out[1] = g12 * y1 + g22 * y2
    return out
