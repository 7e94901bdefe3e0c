"""
A MIMO law that needs no model of the robot: the filtered-error neural network controller.

Beyond the paper (whose MIMO law, Theorem 3, takes g = M(q)^-1 as known): the controller of
Lewis, Yesildirek and Liu (1996) for a robot M(q) q'' + V_m(q, q') q' + G(q) = tau, with the
RBF regressor of Ge, Lee and Harris (1998). Built from its gains and the regressor of two RBF
networks::

    controller = ModelFreeController(ModelFreeGains(kv=30.0, lambdas=20.0,
                                                    adaptation_gain=20.0, kappa=0.1),
                                     RobotRegressor(network_q, network_z))
    result = controller.step(t, dt, z, reference)      # z = (q, q'), reference (n, 3)

The derivation and the proof's steps are in docs/DESIGN.md, "A MIMO law without a model".
"""

from dataclasses import dataclass
import math
from typing import Sequence

from adaptive_rbf_control.laws.common import (
    all_finite, checked_weights, clip_effort, finite_number, leakage, NetworkWeights,
    NonFiniteInput, norm, StepResult)
from adaptive_rbf_control.laws.protocol import MimoController, MimoGains
from adaptive_rbf_control.rbf import RBFNetwork
import numpy as np


@dataclass(frozen=True)
class ModelFreeGains(MimoGains):
    """
    Gains of the model-free controller (validated on construction).

    Parameters
    ----------
    kv : float or sequence of float
        Diagonal of K_v (a scalar or one entry: K_v = kv I), entries > 0.
    lambdas : float or sequence of float
        Diagonal of Lambda in r = e' + Lambda e, entries > 0.
    adaptation_gain : float or sequence of float
        F of the weight update: a scalar or one entry per regressor entry, > 0.
    kappa : float
        Gain of the e-modification, kappa >= 0 (0: the plain gradient law, no bound on W).
    kz : float
        Gain of the robust term v = -kz (|W|_F + weight_bound) r, kz >= 0 (0: none).
    weight_bound : float
        Z_B, a bound on the ideal weights' norm used by the robust term, >= 0.
    effort_min, effort_max : float or sequence of float
        Effort limits per input, effort_min < effort_max; +-inf allowed.

    Notes
    -----
    With psi the regressor (`RobotRegressor`) and |r| the Euclidean norm:

        W' = F psi r^T - kappa F |r| (W - W(0))     (Lewis et al. 1996, e-modification)

    (Lewis et al. leak towards 0; W(0) is zero by default, and a non-zero W(0) is the prior
    the weights leak towards.)

    """

    kv: float | Sequence[float]
    lambdas: float | Sequence[float]
    adaptation_gain: float | Sequence[float]
    kappa: float = 0.1
    kz: float = 0.0
    weight_bound: float = 0.0
    effort_min: float | Sequence[float] = -math.inf
    effort_max: float | Sequence[float] = math.inf

    def validated(self) -> dict:
        """Return the fields checked: kv, lambdas, F, kappa, kz, Z_B, the limits."""
        fields = self.filtered_error()
        fields.update({name: finite_number(name, getattr(self, name), 0.0)
                       for name in ('kappa', 'kz', 'weight_bound')})
        return {**fields, **self.limits()}


class RobotRegressor:
    """
    The regressor psi(x) of f(x) = M(q) a + V_m(q, q') v + G(q), linear in RBF weights.

    Parameters
    ----------
    network_q : RBFNetwork
        phi_q(q), the basis of the entries of M and G (n inputs).
    network_z : RBFNetwork
        phi_z(q, q'), the basis of the entries of V_m (2n inputs).

    Notes
    -----
    Ge, Lee and Harris write each entry as a network: M_ij(q) = W_Mij^T phi_q(q),
    V_ij(q, q') = W_Vij^T phi_z(z), G_i(q) = W_Gi^T phi_q(q). Then

        f_i = sum_j W_Mij^T phi_q a_j + sum_j W_Vij^T phi_z v_j + W_Gi^T phi_q = W_i^T psi,
        psi = (phi_q a_1, ..., phi_q a_n, phi_z v_1, ..., phi_z v_n, phi_q),

    one linear-in-the-weights network of (2n + 1) N entries whose output i is f_i. Its input
    x = (q, q', a, v) (4n). The class has the network interface `NetworkWeights` uses
    (``n_neurons``, ``basis``).

    """

    def __init__(self, network_q: RBFNetwork, network_z: RBFNetwork) -> None:
        n = network_q.n_inputs
        if network_z.n_inputs != 2 * n:
            raise ValueError(f"network_z must have 2n = {2 * n} inputs (q, q'), as network_q "
                             f'has n = {n} (got {network_z.n_inputs})')
        self._q, self._z, self._n = network_q, network_z, n
        self._nq, self._nz = network_q.n_neurons, network_z.n_neurons
        self._phi_q = np.empty(self._nq)
        self._phi_z = np.empty(self._nz)

    @property
    def n_neurons(self) -> int:
        """Return the length of psi, (2n + 1) N for N neurons per network."""
        return (self._n + 1) * self._nq + self._n * self._nz

    @property
    def n_inputs(self) -> int:
        """Return the length of x = (q, q', a, v): 4n."""
        return 4 * self._n

    def basis(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Return psi(x) for x = (q, q', a, v), into ``out`` if given."""
        n, nq, nz = self._n, self._nq, self._nz
        out = np.empty(self.n_neurons) if out is None else out
        phi_q = self._q.basis(x[:n], out=self._phi_q)
        phi_z = self._z.basis(x[:2 * n], out=self._phi_z)
        a, v = x[2 * n:3 * n], x[3 * n:4 * n]
        np.multiply.outer(a, phi_q, out=out[:n * nq].reshape(n, nq))
        np.multiply.outer(v, phi_z, out=out[n * nq:n * (nq + nz)].reshape(n, nz))
        out[n * (nq + nz):] = phi_q
        return out


class ModelFreeController(MimoController):
    """
    The filtered-error RBF controller for an n-link robot with M, V_m and G unknown.

    Parameters
    ----------
    gains : ModelFreeGains
        Gains.
    regressor : RobotRegressor
        psi, from its bases on q (n inputs) and on (q, q') (2n).
    initial_weights : array_like, shape ((2n + 1) N, n), optional
        W(0); zeros by default.

    Notes
    -----
    With e = q_d - q, r = e' + Lambda e, a = q_d'' + Lambda e', v = q_d' + Lambda e, the
    robot's error dynamics are M r' = -V_m r - tau + f(x), f = M a + V_m v + G, and each
    `step` computes

        tau = W^T psi(x) + K_v r - v_r,    v_r = -kz (|W|_F + Z_B) r,

    with the current weights, then integrates W' = F psi r^T - kappa F |r| (W - W(0)) with
    forward Euler over dt. Nothing of the robot's model is used: the state is z = (q, q') and the
    reference (q_d, q_d', q_d''), as for Theorem 3.

    Internals: e_1..e_n, r_1..r_n, f_hat_1..f_hat_n, weight_norm_f (Frobenius norm of W after
    the update), as Theorem 3's.

    """

    gains_type = ModelFreeGains
    #: Order of the reference the law needs: columns q_d, q_d', q_d''.
    order = 2

    def __init__(self, gains: ModelFreeGains, regressor: RobotRegressor,
                 initial_weights: np.ndarray | None = None) -> None:
        self._checked(gains)
        self._regressor = regressor
        n = self._n = self._m = regressor.n_inputs // 4
        self._weights = NetworkWeights(regressor, checked_weights(
            'initial_weights', initial_weights, (regressor.n_neurons, n)))
        self._x = np.empty(4 * n)
        self._effort = np.empty(n)
        self._adopt_mimo(gains)

    def _install(self, gains: ModelFreeGains, swapping: bool) -> None:
        kv, lambdas, error, low, high = self._mimo_terms(gains, swapping)
        self._gains, self._kv, self._lambdas, self._error, self._low, self._high = (
            gains, kv, lambdas, error, low, high)

    @property
    def regressor(self) -> RobotRegressor:
        """Return the regressor psi (W is ((2n + 1) N, n))."""
        return self._regressor

    def step(self, t: float, dt: float, state: np.ndarray, reference: np.ndarray
             ) -> StepResult:
        """
        Compute tau for this period, then take the forward Euler step of the weights over dt.

        As `Controller.step`, with ``state`` z = (q, q') (2n,) and ``reference`` (n, >= 3),
        row i q_d_i, q_d_i', q_d_i''; the effort (n,) is clipped into the limits.
        """
        n = self._n
        dt, z, ref, e, e_dot, r = self._tracking(dt, state, reference)
        x = self._x
        x[:2 * n] = z
        np.multiply(self._lambdas, e_dot, out=x[2 * n:3 * n])
        x[2 * n:3 * n] += ref[:, 2]
        np.multiply(self._lambdas, e, out=x[3 * n:])
        x[3 * n:] += ref[:, 1]
        products = self._weights.evaluate(x)  # f^ = W^T psi (n entries), |psi|^2
        f_hat = products[:n]
        gains = self._gains
        effort = self._effort
        np.multiply(self._kv, r, out=effort)
        effort += f_hat
        r_norm = norm(r)
        if gains.kz:
            effort += gains.kz * (self._weights.norm + gains.weight_bound) * r
        if not all_finite(effort):
            raise NonFiniteInput(f'effort tau = {effort} is not finite')
        leak = leakage('e_modification', gains.kappa, r_norm)
        # NetworkWeights integrates W' = -F (psi s^T + c (W - W0)): s = -r is F psi r^T.
        weight_norm = self._weights.update((-r).tolist(), leak, dt, products)
        clip_effort(effort, self._low, self._high, effort)
        return StepResult(effort, tuple(e.tolist() + r.tolist() + f_hat) + (weight_norm,))
