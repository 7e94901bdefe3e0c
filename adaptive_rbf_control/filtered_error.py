"""
Tracking errors and the filtered error r of the paper, for any relative degree n >= 2.

SISO (2): r = e^(n-1) + l1 e^(n-2) + ... + l_(n-1) e, with e = y_d - y.
MIMO (Section 3): r = e' + Lambda e with Lambda diagonal positive.
"""

import math
from typing import Sequence

import numpy as np


def _routh_hurwitz(coefficients: Sequence[float]) -> bool:
    """Return True iff the monic polynomial (highest power first) is strictly Hurwitz."""
    upper = list(coefficients[0::2])
    lower = list(coefficients[1::2])
    while lower:
        if not lower[0] > 0.0:
            return False
        pivot = lower[0]
        following = [upper[i + 1] - upper[0] * (lower[i + 1] if i + 1 < len(lower) else 0.0)
                     / pivot for i in range(len(upper) - 1)]
        upper, lower = lower, following
    return True


def _polynomial_text(lambdas: Sequence[float]) -> str:
    degree = len(lambdas)
    terms = [f's^{degree}' if degree > 1 else 's']
    for k, value in enumerate(lambdas, start=1):
        power = degree - k
        monomial = '' if power == 0 else (' s' if power == 1 else f' s^{power}')
        terms.append(f'{"-" if value < 0 else "+"} {abs(value):g}{monomial}')
    return ' '.join(terms)


def _hurwitz_condition(n: int) -> str:
    conditions = {
        2: 'l1 > 0',
        3: 'l1 > 0 and l2 > 0',
        4: 'l1, l2, l3 > 0 and l1 l2 > l3',
    }
    return conditions.get(n, 'the Routh-Hurwitz conditions')


def check_hurwitz(lambdas: Sequence[float]) -> np.ndarray:
    """
    Check that the lambdas of the filtered error (2) make its polynomial Hurwitz.

    Parameters
    ----------
    lambdas : sequence of float
        (l1, ..., l_(n-1)) for relative degree n = len(lambdas) + 1 >= 2.

    Returns
    -------
    numpy.ndarray
        The roots of s^(n-1) + l1 s^(n-2) + ... + l_(n-1) (all with negative real part).

    Raises
    ------
    ValueError
        If the lambdas are not finite numbers, or a root is not in the open left half plane;
        the message gives the roots and the condition that is required.

    Notes
    -----
    The decision uses the Routh-Hurwitz test (exact for the boundary cases, where numerical
    roots land on either side of the imaginary axis); the roots are for the message. For
    n = 2 the condition is l1 > 0; for n = 3, l1 > 0 and l2 > 0; for n = 4,
    l1, l2, l3 > 0 and l1 l2 > l3.

    """
    try:
        values = [float(v) for v in lambdas]
    except (TypeError, ValueError):
        raise ValueError(f'lambdas must be a sequence of n - 1 >= 1 finite numbers (relative '
                         f'degree n >= 2) (got {lambdas!r})') from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f'lambdas must be a sequence of n - 1 >= 1 finite numbers (relative '
                         f'degree n >= 2) (got {lambdas!r})')
    roots = np.roots([1.0] + values)
    if not _routh_hurwitz([1.0] + values):
        n = len(values) + 1
        raise ValueError(
            f'lambdas {tuple(values)} are not Hurwitz: {_polynomial_text(values)} has roots '
            f'{np.array2string(roots, precision=4)}; for relative degree n = {n} all roots of '
            's^(n-1) + l1 s^(n-2) + ... + l_(n-1) must lie in the open left half plane '
            f'(here: {_hurwitz_condition(n)})')
    return roots


class FilteredError:
    """
    Errors e^(0..n-1) from the full state, and the filtered error r of (2), SISO.

    Parameters
    ----------
    lambdas : sequence of float
        (l1, ..., l_(n-1)), Hurwitz (see `check_hurwitz`).

    Notes
    -----
    With full state feedback x = (x1, ..., xn) = (y, y', ..., y^(n-1)) of plant (1),
    e^(k) = y_d^(k) - x_(k+1) for k = 0..n-1, and

        r = e^(n-1) + l1 e^(n-2) + ... + l_(n-1) e                        (2)
        r' = e^(n) + l1 e^(n-1) + ... + l_(n-1) e^(1)                     (6)

    so the control laws (3) and (17) contain the `feedforward` term
    l1 e^(n-1) + ... + l_(n-1) e^(1), which is r' - e^(n).

    """

    def __init__(self, lambdas: Sequence[float]) -> None:
        check_hurwitz(lambdas)
        self._lambdas = tuple(float(v) for v in lambdas)
        n = len(self._lambdas) + 1
        # r = c . e with c_k the coefficient of e^(k): c_(n-1) = 1, c_(n-1-j) = l_j.
        self._filter = np.array(self._lambdas[::-1] + (1.0,))
        # feedforward = d . e with d_k = c_(k-1) for k >= 1 and d_0 = 0 (shift of (2), see (6)).
        self._feedforward = np.concatenate(([0.0], self._filter[:-1]))
        self._e = np.empty(n)

    @property
    def order(self) -> int:
        """Relative degree n = len(lambdas) + 1."""
        return len(self._lambdas) + 1

    @property
    def lambdas(self) -> tuple[float, ...]:
        """(l1, ..., l_(n-1))."""
        return self._lambdas

    def errors(self, x: np.ndarray, ref_row: np.ndarray, out: np.ndarray | None = None
               ) -> np.ndarray:
        """
        Return e^(k) = y_d^(k) - x_(k+1), k = 0..n-1.

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            State of plant (1).
        ref_row : numpy.ndarray, shape (>= n,)
            y_d and its derivatives (one row of a reference array); entries past n-1 are
            ignored.
        out : numpy.ndarray, optional
            Array of shape (n,) to write into; by default an internal buffer that the next
            call overwrites.

        Returns
        -------
        numpy.ndarray
            e^(0..n-1), shape (n,).

        """
        n = self.order
        e = self._e if out is None else out
        np.subtract(ref_row[:n], x, out=e)
        return e

    def filtered(self, e: np.ndarray) -> float:
        """Return r = e^(n-1) + l1 e^(n-2) + ... + l_(n-1) e, (2)."""
        return float(np.dot(self._filter, e))

    def feedforward(self, e: np.ndarray) -> float:
        """Return l1 e^(n-1) + ... + l_(n-1) e^(1), the lambda term of (3) and (17)."""
        return float(np.dot(self._feedforward, e))


class MimoFilteredError:
    """
    Errors e, e' and the filtered error r = e' + Lambda e of the MIMO plant (30).

    Parameters
    ----------
    lambdas : float or sequence of float
        Diagonal of Lambda (every entry finite and > 0), one per output.
    n_outputs : int, optional
        Number of outputs n; required when ``lambdas`` is a scalar.

    Notes
    -----
    z = (z1, z2), e = z1d - z1, e' = z1d' - z2, r = e' + Lambda e (Section 3), and the law
    (31) contains Lambda e' (the text's "L1 e" lost its dot in the extraction).

    """

    def __init__(self, lambdas: float | Sequence[float], n_outputs: int | None = None) -> None:
        array = np.array(lambdas, dtype=float)
        if array.ndim == 0:
            if n_outputs is None:
                raise ValueError('lambdas is a scalar: pass n_outputs')
            array = np.full(int(n_outputs), float(array))
        if array.ndim != 1 or array.size == 0:
            raise ValueError(f'lambdas must be a number or a 1-D sequence (got {lambdas!r})')
        if n_outputs is not None and array.size != n_outputs:
            raise ValueError(f'lambdas has {array.size} entries but n_outputs = {n_outputs}')
        if not (np.isfinite(array).all() and (array > 0).all()):
            raise ValueError(f'every MIMO lambda must be a finite number > 0 (Lambda diagonal '
                             f'positive, so each s + lambda_i is Hurwitz) (got {lambdas!r})')
        self._lambdas = array
        self._errors = np.empty((2, array.size))
        self._r = np.empty(array.size)
        self._feedforward = np.empty(array.size)

    @property
    def n_outputs(self) -> int:
        """Return the number of outputs n."""
        return self._lambdas.size

    @property
    def lambdas(self) -> np.ndarray:
        """Diagonal of Lambda (a copy)."""
        return self._lambdas.copy()

    def errors(self, z: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (e, e') = (z1d - z1, z1d' - z2).

        Parameters
        ----------
        z : numpy.ndarray, shape (2n,)
            (z1, z2).
        reference : numpy.ndarray, shape (n, >= 2)
            Row i: output i's z1d, z1d', ...

        Returns
        -------
        tuple of numpy.ndarray
            e and e', each (n,): views of an internal buffer overwritten by the next call.

        """
        n = self.n_outputs
        np.subtract(reference[:, 0], z[:n], out=self._errors[0])
        np.subtract(reference[:, 1], z[n:2 * n], out=self._errors[1])
        return self._errors[0], self._errors[1]

    def filtered(self, e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
        """Return r = e' + Lambda e (internal buffer)."""
        np.multiply(self._lambdas, e, out=self._r)
        self._r += e_dot
        return self._r

    def feedforward(self, e_dot: np.ndarray) -> np.ndarray:
        """Return Lambda e', the lambda term of (31) (internal buffer)."""
        return np.multiply(self._lambdas, e_dot, out=self._feedforward)
