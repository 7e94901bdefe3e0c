"""Theorem 1: SISO plant (1), f unknown (RBF network), g known; law (3), update (12)."""

from dataclasses import dataclass
import math
import operator
from typing import Callable, Sequence

from adaptive_rbf_control.laws.common import (
    check_dt, checked_weights, error_names, leakage, NetworkWeights, NonFiniteInput,
    scalar_or_vector, SisoTerms, StepResult, tracking_errors)
from adaptive_rbf_control.laws.protocol import GainedController, install_adaptation, SisoGains
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np


@dataclass(frozen=True)
class Theorem1Gains(SisoGains):
    """
    Gains of the Theorem 1 controller (validated on construction).

    Parameters
    ----------
    kv : float
        Feedback gain k_v > 0 of (3).
    lambdas : sequence of float
        (l1, ..., l_(n-1)) of the filtered error (2), Hurwitz; n = len(lambdas) + 1 is the
        plant's relative degree.
    adaptation_gain : float or sequence of float
        F of (12): a scalar (F = F I) or the N diagonal entries, all > 0.
    effort_min, effort_max : float or sequence of float
        Effort limits (one input: scalar or length 1), effort_min < effort_max; +-inf allowed.
    robust_modification : {'none', 'sigma', 'e_modification'}
        'none' is the paper's (12); see Notes.
    sigma : float
        Leakage gain of the robust modification (>= 0).

    Notes
    -----
    Update law with the robust modification (W0 the initial weights):

        'none':            W' = -F phi r                                  (12)
        'sigma':           W' = -F (phi r + sigma (W - W0))
        'e_modification':  W' = -F (phi r + sigma |r| (W - W0))

    """

    kv: float
    lambdas: Sequence[float]
    adaptation_gain: float | Sequence[float]
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf
    robust_modification: str = 'none'
    sigma: float = 0.0

    def validated(self) -> dict:
        """Return the fields checked: kv, lambdas, F, the limits and the leakage."""
        return {**self.filtered_error(),
                'adaptation_gain': scalar_or_vector('adaptation_gain', self.adaptation_gain),
                **self.limits(), **self.robust()}


class Theorem1Controller(GainedController):
    """
    Direct adaptive controller of Theorem 1 (f unknown, g known), any relative degree n >= 2.

    Parameters
    ----------
    gains : Theorem1Gains
        Gains; they fix the order n.
    network : RBFNetwork
        The network of f^(x) = W^T phi(x), with n inputs (the state x).
    input_gain : callable
        g(x): the known input gain, a nonzero finite float for the state x (n,).
    initial_weights : array_like, shape (N,), optional
        W(0); zeros by default (the paper: "very small values").

    Notes
    -----
    With e^(k) = y_d^(k) - x_(k+1) and r of (2), each `step` computes

        u = (1 / g(x)) [-W^T phi(x) + kv r + l1 e^(n-1) + ... + l_(n-1) e^(1) + y_d^(n)]   (3)

    with the current weights, and then integrates (12), W' = -F phi(x) r, with forward Euler
    over the measured dt. The closed loop is r' = -kv r - W~^T phi (7); with an approximation
    error |eps| < eps_N the filtered error ends within |r| <= eps_N / kv (Section 2.1.1).

    Internals: e, e_dot, ... (e^(0..n-1)), r, u1 (the law's u before clipping), u2 (0),
    f_hat, g_hat (the known g(x)), weight_norm_f (|W| after the update), weight_norm_g (0).

    """

    gains_type = Theorem1Gains
    #: Effort entries (one input) and reference rows (one output).
    n_inputs = 1
    n_outputs = 1

    def __init__(self, gains: Theorem1Gains, network: RBFNetwork,
                 input_gain: Callable[[np.ndarray], float],
                 initial_weights: np.ndarray | None = None) -> None:
        self._checked(gains)
        if not callable(input_gain):
            raise ValueError('input_gain must be a callable g(x) -> float')
        self._order = gains.order
        if network.n_inputs != self._order:
            raise ValueError(f'network has {network.n_inputs} inputs but the state x of a '
                             f'relative degree {self._order} plant has {self._order}')
        self._network = network
        self._input_gain = input_gain
        self._weights = NetworkWeights(network, checked_weights(
            'initial_weights', initial_weights, (network.n_neurons,)))
        self._effort = np.empty(1)
        self.internal_names = error_names(self._order) + (
            'r', 'u1', 'u2', 'f_hat', 'g_hat', 'weight_norm_f', 'weight_norm_g')
        self._adaptive = (self._weights,)
        self._adopt(gains)

    def _install(self, gains: Theorem1Gains, swapping: bool) -> None:
        terms = SisoTerms.of(gains, self._order)
        install_adaptation(gains, {'adaptation_gain': self._weights})
        self._gains, self._terms = gains, terms
        self._kv, self._filter_row, self._feedforward_row = (
            gains.kv, terms.filter_row, terms.feedforward_row)
        self._effort_min, self._effort_max = terms.effort_min, terms.effort_max
        self._leaky = gains.robust_modification != 'none'

    @property
    def weights(self) -> np.ndarray:
        """W, shape (N,) (a copy)."""
        return self._weights.weights

    weights_f = weights

    @property
    def network(self) -> RBFNetwork:
        """Return the network of f^."""
        return self._network

    @property
    def order(self) -> int:
        """Relative degree n; the reference needs columns y_d^(0..n)."""
        return self._order

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute u of (3) for this period, then take the forward Euler step of (12) over dt.

        As `Controller.step`, with ``state`` x = (x1, ..., xn) of plant (1) and ``reference``
        (1, >= n + 1) holding y_d^(0..n); the effort (1,) is clipped into the limits. Also
        refused (`NonFiniteInput`, the weights unchanged): g(x) zero or not finite.
        """
        dt = check_dt(dt)
        n = self._order
        x, ref, e = tracking_errors(state, reference, n)
        r = sum(map(operator.mul, self._filter_row, e))
        weights = self._weights
        products = weights.evaluate(x)  # f^ = W^T phi, |phi|^2
        f_hat = products[0]
        g = _known_gain(self._input_gain(x))
        u = (-f_hat + self._kv * r + sum(map(operator.mul, self._feedforward_row, e))
             + ref[n]) / g
        if not math.isfinite(u):
            raise NonFiniteInput(f'effort u = {u} is not finite (f_hat = {f_hat}, g = {g})')
        if self._leaky:
            leak = leakage(self._gains.robust_modification, self._gains.sigma, abs(r))
        else:
            leak = 0.0
        weight_norm = weights.update(r, leak, dt, products)  # (12)
        self._effort[0] = min(max(u, self._effort_min), self._effort_max)
        return StepResult(self._effort, (*e, r, u, 0.0, f_hat, g, weight_norm, 0.0))


def _known_gain(value: object) -> float:
    if type(value) is float:
        g = value  # the plants' input_gain: no conversion needed
    else:
        try:
            array = np.asarray(value, dtype=float)
            if array.size != 1:
                raise ValueError
            g = float(array.reshape(-1)[0])
        except (TypeError, ValueError):
            raise ValueError(f'input_gain g(x) must return one number (got {value!r})') \
                from None
    if not math.isfinite(g) or g == 0.0:
        raise NonFiniteInput(f'input_gain g(x) = {g} must be finite and nonzero')
    return g
