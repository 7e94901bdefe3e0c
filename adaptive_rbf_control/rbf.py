"""
Gaussian radial basis function networks, the approximators f^ = W^T phi and g^ = P^T psi.

The paper (Fig. 1, Fig. 2) uses RBF networks without giving their form or widths; this module
uses Gaussians with isotropic, per-neuron or per-dimension widths, optionally normalised.
"""

import operator

import numpy as np

# Normalised basis: below this sum of the exponentials the shifted form is used (see Notes).
_SMALLEST_TOTAL = 1e-200


class RBFNetwork:
    """
    A Gaussian RBF network phi: R^d -> R^N and its linear output W^T phi(x).

    Parameters
    ----------
    centres : array_like, shape (N, d)
        Centres c_i, one row per neuron.
    widths : float or array_like
        Widths sigma (> 0): a scalar (isotropic); shape (N,) or (N, 1) (one per neuron); or
        shape (d,) or (1, d) (one per input dimension). When N == d a 1-D array is ambiguous
        and must be given as (N, 1) or (1, d).
    normalised : bool
        If True, phi is divided by its sum (a partition of unity).

    Notes
    -----
    phi_i(x) = exp(-sum_k (x_k - c_ik)^2 / (2 sigma_ik^2)), with sigma_ik = sigma, sigma_i or
    sigma_k. With a_i = -1 / (2 sigma_i^2) (per-dimension widths: a_i = -1/2 in the coordinates
    x_k / sigma_k), the exponent is a_i (|x|^2 - 2 c_i.x + |c_i|^2), and it is computed as one
    matrix-vector product of the precomputed rows (-2 a_i c_i, a_i, a_i |c_i|^2) with
    (x, |x|^2, 1): one product, one clip and one exp per call (numpy's per-call overhead, about
    0.5 us here, dominates for tens of neurons; benchmarks/core.py measures it), and no loop
    over neurons. Rounding can make the exponent slightly positive (a negative squared
    distance); it is clipped at 0. The normalised form divides by the sum, taken as a product
    with ones (a numpy reduction costs twice a product); rounding above 0 is harmless there.
    Far from every centre, where the exponentials' sum falls below 1e-200 and all phi_i would
    underflow, it subtracts the largest exponent before exp, so phi stays defined (a partition
    of unity) everywhere.

    """

    def __init__(self, centres: np.ndarray, widths: float | np.ndarray,
                 normalised: bool = False) -> None:
        centres = np.array(centres, dtype=float)
        if centres.ndim != 2 or centres.shape[0] == 0 or centres.shape[1] == 0:
            raise ValueError('centres must be a 2-D array of shape (N, d) with N, d >= 1 '
                             f'(got shape {centres.shape})')
        if not np.isfinite(centres).all():
            raise ValueError('centres must be finite')
        n_neurons, n_inputs = centres.shape
        widths_array = np.array(widths, dtype=float)
        if not (np.isfinite(widths_array).all() and (widths_array > 0).all()
                and widths_array.size > 0):
            raise ValueError(f'widths must be finite numbers > 0 (got {widths!r})')
        shape = widths_array.shape
        if shape not in {(), (1,), (1, 1), (n_neurons,), (n_neurons, 1), (n_inputs,),
                         (1, n_inputs)}:
            raise ValueError(f'widths must be a scalar, shape ({n_neurons},) or ({n_neurons}, 1)'
                             f' per neuron, or ({n_inputs},) or (1, {n_inputs}) per dimension '
                             f'(got shape {shape})')
        widths_array = widths_array.reshape(-1)
        if (widths_array == widths_array[0]).all():
            # One value, or all equal: isotropic whatever the shape (no ambiguity if N == d).
            per = 'neuron'
            widths_array = np.full(n_neurons, widths_array[0])
        elif shape == (n_neurons, 1) or (shape == (n_neurons,) and n_neurons != n_inputs):
            per = 'neuron'
        elif shape == (1, n_inputs) or (shape == (n_inputs,) and n_neurons != n_inputs):
            per = 'dimension'
        else:
            raise ValueError(f'widths of shape {shape} are ambiguous with N = d = {n_neurons}: '
                             'give shape (N, 1) for one width per neuron or (1, d) for one per '
                             'input dimension')
        self._centres = centres
        self._widths = widths_array.copy()
        self._normalised = bool(normalised)
        if per == 'dimension':
            # In the coordinates x_k / sigma_k the widths are 1: a_i = -1/2.
            scale = 1.0 / widths_array
            coefficient = np.full(n_neurons, -0.5)
        else:
            scale = np.ones(n_inputs)
            coefficient = -0.5 / widths_array ** 2
        scaled_centres = centres * scale
        centre_norms = np.einsum('ij,ij->i', scaled_centres, scaled_centres)
        # Rows (-2 a_i c_i, a_i, a_i |c_i|^2) in the scaled coordinates, the scale folded into
        # the first block so that x itself multiplies it.
        self._rows = np.empty((n_neurons, n_inputs + 2))
        self._rows[:, :n_inputs] = -2.0 * coefficient[:, np.newaxis] * scaled_centres * scale
        self._rows[:, n_inputs] = coefficient
        self._rows[:, n_inputs + 1] = coefficient * centre_norms
        self._scale_list = scale.tolist()
        self._unit_scale = bool((scale == 1.0).all())
        self._scale_squared = (scale * scale).tolist()
        # (x, |x / sigma|^2, 1), its head a view that receives x.
        self._augmented = np.ones(n_inputs + 2)
        self._head = self._augmented[:n_inputs]
        self._phi = np.empty(n_neurons)
        # The clip's bound and the normalisation's factor: arrays are quicker than floats.
        self._zeros = np.zeros(n_neurons)
        self._ones = np.ones(n_neurons)
        self._factor = np.zeros(())
        self._shape = (n_inputs,)

    @classmethod
    def random(cls, n_neurons: int, low: float | np.ndarray, high: float | np.ndarray,
               width: float | np.ndarray, seed: int | None = None, normalised: bool = False,
               n_inputs: int | None = None) -> 'RBFNetwork':
        """
        Build a network with centres drawn uniformly in the box [low, high].

        Parameters
        ----------
        n_neurons : int
            Number of neurons N (>= 1).
        low, high : float or array_like, shape (d,)
            Corners of the box (low < high per dimension). Scalars need ``n_inputs``.
        width : float or array_like
            Widths, as for the constructor.
        seed : int or None
            Seed of ``numpy.random.default_rng`` (the same seed gives the same centres).
        normalised : bool
            See the constructor.
        n_inputs : int or None
            Input dimension d when ``low`` and ``high`` are both scalars.

        Returns
        -------
        RBFNetwork
            The network.

        Notes
        -----
        Example 1 of the paper: 30 neurons with centres random in [0, 1].

        """
        if isinstance(n_neurons, bool) or not isinstance(n_neurons, (int, np.integer)) \
                or n_neurons < 1:
            raise ValueError(f'n_neurons must be an integer >= 1 (got {n_neurons!r})')
        low_array = np.asarray(low, dtype=float)
        high_array = np.asarray(high, dtype=float)
        if low_array.ndim > 1 or high_array.ndim > 1:
            raise ValueError('low and high must be scalars or 1-D sequences')
        if low_array.ndim == 0 and high_array.ndim == 0:
            if n_inputs is None:
                raise ValueError('low and high are scalars: pass n_inputs (the input dimension '
                                 'd) or give low and high as sequences of length d')
            dimension = n_inputs
        else:
            dimension = max(low_array.size, high_array.size)
            if n_inputs is not None and n_inputs != dimension:
                raise ValueError(f'n_inputs = {n_inputs} but low/high have {dimension} entries')
        if isinstance(dimension, bool) or not isinstance(dimension, (int, np.integer)) \
                or dimension < 1:
            raise ValueError(f'n_inputs must be an integer >= 1 (got {dimension!r})')
        try:
            low_array = np.broadcast_to(low_array, (dimension,))
            high_array = np.broadcast_to(high_array, (dimension,))
        except ValueError:
            raise ValueError(f'low and high must have the same length (got {low!r} and '
                             f'{high!r})') from None
        if not (np.isfinite(low_array).all() and np.isfinite(high_array).all()
                and (low_array < high_array).all()):
            raise ValueError(f'low and high must be finite with low < high in every dimension '
                             f'(got {low!r} and {high!r})')
        rng = np.random.default_rng(seed)
        centres = rng.uniform(low_array, high_array, size=(int(n_neurons), int(dimension)))
        return cls(centres, width, normalised=normalised)

    @property
    def n_neurons(self) -> int:
        """Return the number of neurons N."""
        return self._centres.shape[0]

    @property
    def n_inputs(self) -> int:
        """Return the input dimension d."""
        return self._centres.shape[1]

    @property
    def centres(self) -> np.ndarray:
        """Centres, shape (N, d) (a copy)."""
        return self._centres.copy()

    @property
    def widths(self) -> np.ndarray:
        """Widths, shape (N,) per neuron or (d,) per dimension (a copy)."""
        return self._widths.copy()

    @property
    def exponent_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the exponents' rows (-2 a s^2 c, a, a |s c|^2) (N, n + 2) and s^2 (n,) (copies).

        Row i times (x, |s x|^2, 1) is neuron i's exponent, with s the inputs' scale (1 /
        sigma per input, or 1) and a_i = -1/2 (per input) or -1 / (2 sigma_i^2) (per neuron):
        what `basis` evaluates, for batch forms that evaluate it over many rows at once.
        """
        return self._rows.copy(), np.array(self._scale_squared)

    @property
    def normalised(self) -> bool:
        """Whether phi is normalised to sum 1."""
        return self._normalised

    def basis(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """
        Evaluate the basis phi(x).

        Parameters
        ----------
        x : array_like, shape (d,) or (B, d)
            One input, or a batch of B inputs.
        out : numpy.ndarray, optional
            Array of shape (N,) to write phi into (single input only).

        Returns
        -------
        numpy.ndarray
            phi, shape (N,), or (B, N) for a batch. For a single input without ``out`` this is
            an internal buffer, overwritten by the next call: copy it to keep it.

        """
        x = np.asarray(x, dtype=float)
        if x.shape != self._shape:
            if x.ndim == 2 and x.shape[1] == self.n_inputs:
                return self._basis_batch(x)
            raise ValueError(f'x must have shape ({self.n_inputs},) or (B, {self.n_inputs}) '
                             f'(got {x.shape})')
        phi = self._phi if out is None else out
        values = x.tolist()
        self._head[...] = x
        if self._unit_scale:
            self._augmented[-2] = sum(map(operator.mul, values, values))
        else:
            self._augmented[-2] = sum(map(operator.mul, map(operator.mul, values, values),
                                          self._scale_squared))
        # The ndarray method: numpy.dot pays a dispatch on top.
        self._rows.dot(self._augmented, out=phi)
        if self._normalised:
            np.exp(phi, out=phi)
            total = phi.dot(self._ones)
            if total > _SMALLEST_TOTAL:
                self._factor[()] = 1.0 / total
                np.multiply(phi, self._factor, out=phi)
                return phi
            # Far from every centre all phi_i underflow: shift by the largest exponent.
            self._rows.dot(self._augmented, out=phi)
            np.subtract(phi, np.maximum.reduce(phi), out=phi)
            np.exp(phi, out=phi)
            np.divide(phi, np.add.reduce(phi), out=phi)
        else:
            np.minimum(phi, self._zeros, out=phi)
            np.exp(phi, out=phi)
        return phi

    def _basis_batch(self, x: np.ndarray) -> np.ndarray:
        augmented = np.ones((x.shape[0], self.n_inputs + 2))
        augmented[:, :-2] = x
        augmented[:, -2] = np.einsum('ij,ij->i', x * self._scale_list, x * self._scale_list)
        exponent = augmented @ self._rows.T
        np.minimum(exponent, 0.0, out=exponent)
        if self._normalised:
            exponent -= exponent.max(axis=1, keepdims=True)
            np.exp(exponent, out=exponent)
            exponent /= exponent.sum(axis=1, keepdims=True)
        else:
            np.exp(exponent, out=exponent)
        return exponent

    def output(self, weights: np.ndarray, x: np.ndarray) -> float | np.ndarray:
        """
        Evaluate the network output W^T phi(x).

        Parameters
        ----------
        weights : array_like, shape (N,) or (N, m)
            Output weights, one column per output.
        x : array_like, shape (d,) or (B, d)
            One input or a batch.

        Returns
        -------
        float or numpy.ndarray
            A float for weights (N,) and one x; shape (m,) for weights (N, m) and one x;
            shape (B,) or (B, m) for a batch.

        """
        weights = np.asarray(weights, dtype=float)
        if weights.ndim not in (1, 2) or weights.shape[0] != self.n_neurons:
            raise ValueError(f'weights must have shape ({self.n_neurons},) or '
                             f'({self.n_neurons}, m) (got {weights.shape})')
        phi = self.basis(x)
        value = phi @ weights
        return float(value) if np.ndim(value) == 0 else value
