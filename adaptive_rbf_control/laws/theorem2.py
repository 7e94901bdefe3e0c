"""Theorem 2: SISO plant (1), f and g unknown (two RBF networks); (16), (17), (24), (26)."""

from dataclasses import dataclass
import math
import operator
from typing import Sequence

from adaptive_rbf_control.choices import PROJECTIONS
from adaptive_rbf_control.laws.common import (
    check_dt, checked_weights, choice, error_names, leakage, NetworkWeights, NonFiniteInput,
    positive_number, scalar_or_vector, SisoTerms, sliding_switch, StepResult, tracking_errors,
    validate_switch)
from adaptive_rbf_control.laws.protocol import GainedController, install_adaptation, SisoGains
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np

# The reduction itself: ndarray.min() goes through a Python wrapper first.
_smallest = np.minimum.reduce


@dataclass(frozen=True)
class Theorem2Gains(SisoGains):
    """
    Gains of the Theorem 2 controller (validated on construction).

    Parameters
    ----------
    kv : float
        Feedback gain k_v > 0 of (17).
    lambdas : sequence of float
        (l1, ..., l_(n-1)) of the filtered error (2), Hurwitz.
    adaptation_gain_f : float or sequence of float
        F of (24) (scalar or N_f diagonal entries, > 0).
    adaptation_gain_g : float or sequence of float
        G of (25)/(26) (scalar or N_g diagonal entries, > 0).
    g_lower : float
        g_l > 0, the known lower bound of g(x).
    sliding_switch : {'sign', 'saturation', 'tanh'}
        Switching function of u2: the paper's sgn(r), or sat(r / boundary_layer) or
        tanh(r / boundary_layer).
    boundary_layer : float
        Boundary layer width, > 0 for 'saturation' and 'tanh'.
    projection : {'discrete_safe', 'paper'}
        'paper' is (26) exactly; 'discrete_safe' adds the minimum-norm correction of P that
        keeps g^(x_k) >= g_l (see `Theorem2Controller`).
    effort_min, effort_max : float or sequence of float
        Effort limits, effort_min < effort_max; +-inf allowed.
    robust_modification : {'none', 'sigma', 'e_modification'}
        Leakage added to both updates; 'none' is the paper's law.
    sigma : float
        Leakage gain (>= 0).

    Notes
    -----
    With W0, P0 the initial weights and c = 0 ('none'), sigma ('sigma') or sigma |r|
    ('e_modification'):

        W' = -F (phi r + c (W - W0))                                        (24)
        P' = -G (psi u1 r + c (P - P0)), or 0 under the projection          (25), (26)

    """

    kv: float
    lambdas: Sequence[float]
    adaptation_gain_f: float | Sequence[float]
    adaptation_gain_g: float | Sequence[float]
    g_lower: float
    sliding_switch: str = 'sign'
    boundary_layer: float = 0.0
    projection: str = 'discrete_safe'
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf
    robust_modification: str = 'none'
    sigma: float = 0.0

    def validated(self) -> dict:
        """Return the fields checked: kv, lambdas, F, G, g_l, the switch, the limits, ..."""
        fields = self.filtered_error()
        for name in ('adaptation_gain_f', 'adaptation_gain_g'):
            fields[name] = scalar_or_vector(name, getattr(self, name))
        fields['g_lower'] = positive_number('g_lower', self.g_lower)
        _, fields['boundary_layer'] = validate_switch(self.sliding_switch, self.boundary_layer)
        choice('projection', self.projection, PROJECTIONS)
        return {**fields, **self.limits(), **self.robust()}


class Theorem2Controller(GainedController):
    """
    Direct adaptive controller of Theorem 2 (f and g unknown), any relative degree n >= 2.

    Parameters
    ----------
    gains : Theorem2Gains
        Gains; they fix the order n.
    network_f, network_g : RBFNetwork
        Networks of f^(x) = W^T phi(x) and g^(x) = P^T psi(x), each with n inputs (may be the
        same object).
    initial_weights_f : array_like, shape (N_f,), optional
        W(0); zeros by default.
    initial_weights_g : array_like, shape (N_g,), optional
        P(0); by default built from ``initial_input_gain``.
    initial_input_gain : float, optional
        When ``initial_weights_g`` is None: P(0) = initial_input_gain / S * (1, ..., 1) with S
        the mean over the centres c_i of sum_j psi_j(c_i) (S = 1 for a normalised network, so
        g^ = initial_input_gain everywhere); must be > g_lower; default 2 g_lower.

    Notes
    -----
    Each `step`, at the state x_k, computes with the current weights

        u1 = (1 / g^(x)) [-f^(x) + kv r + l1 e^(n-1) + ... + l_(n-1) e^(1) + y_d^(n)]     (17)
        u2 = (|g^(x)| / g_l) |u1| s(r)                                    (16), s = sgn (paper)
        u = u1 + u2                                                                       (16)

    and then integrates (24) and (25) with forward Euler over dt, P' being set to 0 when
    g^(x) < g_l and the update would lower g^(x) (that is psi u1 r > 0 for the paper's law),
    which is the projection (26). The effort is u clipped into the limits; the updates use u1.

    Discrete time: (26) freezes P, not g^(x). Between two samples x moves, so g^(x_(k+1))
    differs from g^(x_k); and one Euler step of (25) taken while g^ >= g_l can carry g^(x_k)
    below g_l, even through zero, when G, |psi u1 r| or dt is large, after which u1 is huge or
    has the wrong sign. projection='discrete_safe' keeps (26) and in addition, whenever
    g^(x_k) = P . psi(x_k) < g_l, replaces P by the nearest P (Euclidean norm) with
    P . psi(x_k) = g_l:

        P <- P + (g_l - P . psi) psi / |psi|^2

    both before u1 is computed (the state moved since the last update) and after the update
    (aiming a few rounding errors of P . psi above g_l, so that the computed value is >= g_l).
    So g^(x_k) >= g_l for every u1 computed and at the current state after every step; the
    change is along psi(x_k) only, so g^ elsewhere moves only where psi overlaps psi(x_k).
    If |psi(x_k)| vanishes (state far from every centre of an unnormalised network) g^ cannot
    be held and the step raises `NonFiniteInput`; a normalised network never vanishes.

    With a normalised network_g (sum psi = 1), g^(x) is a convex combination of the entries of
    P, so discrete_safe first projects P onto the box P_i >= g_l after the update, which holds
    g^(x) >= g_l at every x, not only at x_k, and keeps P bounded: the minimum-norm step along
    a small psi(x_k) can grow |P| by (g_l - g^) / |psi|, so far from the centres of an
    unnormalised network it inflates P and g^ elsewhere (measured on Example 1: g^ up to 7e8).
    The minimum-norm step then only mops up rounding.
    projection='paper' is (26) alone, as printed.

    Internals: e, e_dot, ..., r, u1, u2, f_hat, g_hat (the g^ used in u1), weight_norm_f,
    weight_norm_g (norms after the update), projection_active (1 when (26) froze P or the
    discrete-safe correction changed it in this step, else 0).

    """

    gains_type = Theorem2Gains
    #: Effort entries (one input) and reference rows (one output).
    n_inputs = 1
    n_outputs = 1

    def __init__(self, gains: Theorem2Gains, network_f: RBFNetwork, network_g: RBFNetwork,
                 initial_weights_f: np.ndarray | None = None,
                 initial_weights_g: np.ndarray | None = None,
                 initial_input_gain: float | None = None) -> None:
        self._checked(gains)
        self._order = gains.order
        for name, network in (('network_f', network_f), ('network_g', network_g)):
            if network.n_inputs != self._order:
                raise ValueError(f'{name} has {network.n_inputs} inputs but the state x of a '
                                 f'relative degree {self._order} plant has {self._order}')
        self._network_f = network_f
        self._network_g = network_g
        size_f, size_g = network_f.n_neurons, network_g.n_neurons
        self._initial_f = checked_weights('initial_weights_f', initial_weights_f, (size_f,))
        if initial_weights_g is not None:
            if initial_input_gain is not None:
                raise ValueError('give initial_weights_g or initial_input_gain, not both')
            self._initial_g = checked_weights('initial_weights_g', initial_weights_g,
                                              (size_g,))
        else:
            value = 2.0 * gains.g_lower if initial_input_gain is None else positive_number(
                'initial_input_gain', initial_input_gain)
            if not value > gains.g_lower:
                raise ValueError(f'initial_input_gain must be > g_lower = {gains.g_lower} '
                                 f'(the paper needs g^(0) > g_l) (got {value})')
            coverage = float(network_g.basis(network_g.centres).sum(axis=1).mean())
            self._initial_g = np.full(size_g, value / coverage)
        self._weights_f = NetworkWeights(network_f, self._initial_f)
        self._weights_g = NetworkWeights(network_g, self._initial_g)
        # P before a correction that a later failure of the same step must undo.
        self._saved_g = np.empty(size_g)
        self._scratch_g = np.empty(size_g)
        self._effort = np.empty(1)
        self.internal_names = error_names(self._order) + (
            'r', 'u1', 'u2', 'f_hat', 'g_hat', 'weight_norm_f', 'weight_norm_g',
            'projection_active')
        self._adaptive = (self._weights_f, self._weights_g)
        self._adopt(gains)

    def _install(self, gains: Theorem2Gains, swapping: bool) -> None:
        terms = SisoTerms.of(gains, self._order)
        install_adaptation(gains, {'adaptation_gain_f': self._weights_f,
                                   'adaptation_gain_g': self._weights_g})
        self._gains, self._terms = gains, terms

    @property
    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(W, P) (copies)."""
        return self._weights_f.weights, self._weights_g.weights

    @property
    def weights_f(self) -> np.ndarray:
        """W, shape (N_f,) (a copy)."""
        return self._weights_f.weights

    @property
    def weights_g(self) -> np.ndarray:
        """P, shape (N_g,) (a copy)."""
        return self._weights_g.weights

    @property
    def network_f(self) -> RBFNetwork:
        """Return the network of f^."""
        return self._network_f

    @property
    def network_g(self) -> RBFNetwork:
        """Return the network of g^."""
        return self._network_g

    @property
    def order(self) -> int:
        """Relative degree n; the reference needs columns y_d^(0..n)."""
        return self._order

    def input_gain_estimate(self, x: np.ndarray) -> float:
        """Return g^(x) = P^T psi(x) with the current weights."""
        return float(self._network_g.output(self._weights_g.weights, x))

    def _raise_to_floor(self, p: np.ndarray, psi: np.ndarray, g_lower: float) -> float:
        """Move ``p`` (in place) by the minimum-norm step to p . psi >= g_l; return p . psi."""
        psi_squared = float(np.dot(psi, psi))
        if not psi_squared > 0.0:
            raise NonFiniteInput('psi(x) vanishes at this state, so g^(x) cannot be held >= '
                                 'g_lower; widen network_g, normalise it, or keep the state '
                                 'near its centres')
        g_hat = float(np.dot(p, psi))
        # Rounding can leave the computed p . psi below g_l, by up to about N eps |p| . |psi|;
        # retry aiming above g_l by a margin of that size, doubling it each time.
        for attempt in range(6):
            deficit = g_lower - g_hat
            if not deficit > 0.0:
                break
            if attempt:
                np.abs(p, out=self._scratch_g)
                size = float(np.dot(self._scratch_g, psi)) + g_lower
                deficit += 2.0 ** attempt * p.size * np.finfo(float).eps * size
            np.multiply(psi, deficit / psi_squared, out=self._scratch_g)
            p += self._scratch_g
            g_hat = float(np.dot(p, psi))
        if not (math.isfinite(g_hat) and g_hat >= g_lower):
            raise NonFiniteInput(f'cannot hold g^(x) >= g_lower = {g_lower} at this state '
                                 f'(psi(x) too small: |psi|^2 = {psi_squared:g})')
        return g_hat

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute u = u1 + u2 of (16), (17) for this period, then integrate (24), (25) over dt.

        As `Controller.step`, with ``state`` x = (x1, ..., xn) of plant (1) and ``reference``
        (1, >= n + 1) holding y_d^(0..n); the effort (1,) is clipped into the limits. Also
        refused (`NonFiniteInput`, the weights unchanged): g^(x) = 0, or (discrete_safe) a
        vanishing psi(x).
        """
        dt = check_dt(dt)
        n = self._order
        x, ref, e = tracking_errors(state, reference, n)
        gains = self._gains
        g_lower = gains.g_lower
        safe = gains.projection == 'discrete_safe'
        terms = self._terms
        r = sum(map(operator.mul, terms.filter_row, e))
        weights_f, weights_g = self._weights_f, self._weights_g
        products_f = weights_f.evaluate(x)  # f^ = W^T phi, |phi|^2
        products_g = weights_g.evaluate(x)  # g^ = P^T psi, |psi|^2
        f_hat, g_hat = products_f[0], products_g[0]
        p, psi = weights_g.rows[0], weights_g.basis
        # P is saved before it changes and restored if the step then fails, so a refused
        # step leaves it as it was; W changes last, once nothing can fail.
        saved = active = False
        try:
            if safe:
                self._saved_g[...] = p
                saved = True
                if g_hat < g_lower:
                    products_g[0] = g_hat = self._raise_to_floor(p, psi, g_lower)
                    weights_g.changed()
                    active = True
            if g_hat == 0.0 or not math.isfinite(g_hat):
                raise NonFiniteInput(f'g^(x) = {g_hat}: u1 of (17) is undefined')
            u1 = (-f_hat + gains.kv * r + sum(map(operator.mul, terms.feedforward_row, e))
                  + ref[n]) / g_hat
            u2 = abs(g_hat) / g_lower * abs(u1) * sliding_switch(r, gains.sliding_switch,
                                                                 gains.boundary_layer)
            u = u1 + u2
            if not math.isfinite(u):
                raise NonFiniteInput(f'effort u = u1 + u2 = {u1} + {u2} is not finite '
                                     f'(f_hat = {f_hat}, g_hat = {g_hat})')
            leak = leakage(gains.robust_modification, gains.sigma, abs(r))
            norm_f = weights_f.propose(r, leak, dt, products_f)  # (24)
            norm_g = weights_g.propose(u1 * r, leak, dt, products_g)  # (25)
            if g_hat < g_lower and weights_g.output_change() < 0.0:
                norm_g = weights_g.norm  # (26): P' = 0 while g^ < g_l and it would lower g^
                active = True
            else:
                weights_g.commit()
            if safe and self._project(p, psi, g_lower):
                weights_g.changed()
                norm_g = weights_g.norm
                active = True
        except NonFiniteInput:
            if saved:
                p[...] = self._saved_g
                weights_g.changed()
            raise
        weights_f.commit()
        self._effort[0] = min(max(u, terms.effort_min), terms.effort_max)
        e += (r, u1, u2, f_hat, g_hat, norm_f, norm_g, float(active))
        return StepResult(self._effort, tuple(e))

    def _project(self, p: np.ndarray, psi: np.ndarray, g_lower: float) -> bool:
        """Hold g^ >= g_l after the update (discrete_safe); return whether P changed."""
        changed = False
        if self._network_g.normalised and float(_smallest(p)) < g_lower:
            # g^(x) is a convex combination of P here, so P >= g_l holds g^ >= g_l everywhere.
            np.maximum(p, g_lower, out=p)
            changed = True
        if float(p.dot(psi)) < g_lower:
            self._raise_to_floor(p, psi, g_lower)
            changed = True
        return changed
