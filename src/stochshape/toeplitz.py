"""Symmetric positive-definite Toeplitz systems by the Durbin–Levinson recursion, ``O(n^2)``.

A stationary Gaussian sequence ``d_0, ..., d_{n-1}`` with autocovariance ``gamma(0), ...,
gamma(n-1)`` has the Toeplitz covariance ``R[i, j] = gamma(|i - j|)``. The Durbin–Levinson
recursion (Levinson 1947; Durbin 1960; Brockwell & Davis 1991, section 5.2) computes, for
``t = 0, ..., n-1``, the coefficients ``phi_{t,1..t}`` of the best linear predictor of
``d_t`` from ``d_{t-1}, ..., d_0`` and its mean squared error ``v_t``::

    v_0 = gamma(0)
    phi_{t,t} = (gamma(t) - sum_{j<t} phi_{t-1,j} gamma(t-j)) / v_{t-1}
    phi_{t,j} = phi_{t-1,j} - phi_{t,t} phi_{t-1,t-j}          (j = 1..t-1)
    v_t = v_{t-1} (1 - phi_{t,t}^2)

in ``O(n^2)`` operations. With ``A`` the strictly lower-triangular matrix of those
coefficients (``A[t, t-j] = phi_{t,j}``) and ``D = diag(v)``, the prediction errors
``e = (I - A) d`` are independent with variances ``v``, so

    R^{-1} = (I - A)^T D^{-1} (I - A),    log det R = sum_t log v_t,

the modified Cholesky factorisation of ``R^{-1}``. One recursion serves every series
with the same autocovariance: the prediction errors of many series are one matrix
product, and the Gaussian log-density of each series follows from them (Brockwell &
Davis 1991, chapter 8: the likelihood in terms of one-step prediction errors).

References
----------
N. Levinson, "The Wiener RMS (root mean square) error criterion in filter design and
prediction", J. Mathematics and Physics 25, 261-278, 1947.
J. Durbin, "The fitting of time-series models", Revue de l'Institut International de
Statistique 28(3), 233-244, 1960.
P. J. Brockwell and R. A. Davis, *Time Series: Theory and Methods*, 2nd ed., Springer, 1991.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError, NumericalError

__all__ = ["ToeplitzFactor", "durbin_levinson", "toeplitz_solve", "toeplitz_logdet"]


@dataclass(frozen=True)
class ToeplitzFactor:
    """The Durbin–Levinson factorisation of a Toeplitz covariance ``R`` of size ``n``.

    Attributes
    ----------
    predictor : (n, n) strictly lower-triangular ``A``: row ``t`` holds the coefficients of
        the best linear predictor of entry ``t`` from entries ``0..t-1``
        (``A[t, t - j] = phi_{t,j}``, the weight of entry ``t - j``).
    variances : (n,) one-step prediction error variances ``v_t > 0``.
    """

    predictor: np.ndarray
    variances: np.ndarray

    @property
    def size(self) -> int:
        return self.variances.size

    @property
    def logdet(self) -> float:
        """``log det R = sum_t log v_t``."""
        return float(np.sum(np.log(self.variances)))

    def innovations(self, x: np.ndarray) -> np.ndarray:
        """Prediction errors ``(I - A) x`` of every column of ``x (n, m)`` (or of ``x (n,)``)."""
        return x - self.predictor @ x

    def quadratic_forms(self, x: np.ndarray) -> np.ndarray:
        """``x_j^T R^{-1} x_j`` for every column ``x_j`` of ``x (n, m)``: ``(m,)`` (a scalar for ``(n,)``)."""
        e = self.innovations(x)
        w = 1.0 / self.variances
        return w @ (e * e) if e.ndim == 2 else float(w @ (e * e))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``R^{-1} b`` for ``b (n,)`` or ``(n, m)``: ``(I - A)^T D^{-1} (I - A) b``."""
        e = self.innovations(b)
        scaled = e / (self.variances if e.ndim == 1 else self.variances[:, None])
        return scaled - self.predictor.T @ scaled


def durbin_levinson(gamma: np.ndarray) -> ToeplitzFactor:
    """Factor the Toeplitz matrix ``R[i, j] = gamma[|i - j|]`` by the Durbin–Levinson recursion.

    Parameters
    ----------
    gamma : (n,) autocovariance ``gamma(0), ..., gamma(n-1)`` of a stationary sequence,
        ``gamma(0) > 0``.

    Returns
    -------
    ToeplitzFactor
        The predictor coefficients and prediction error variances; ``O(n^2)`` time and memory.

    Raises
    ------
    InputError
        If ``gamma`` is not a finite, non-empty 1-d array with ``gamma[0] > 0``.
    NumericalError
        If ``R`` is not numerically positive definite (a prediction error variance is not
        positive): the sequence is (nearly) deterministic.
    """
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 1 or g.size == 0 or not np.all(np.isfinite(g)) or not g[0] > 0:
        raise InputError(f"gamma must be a finite 1-d autocovariance with gamma[0] > 0, got shape {g.shape}")
    n = g.size
    A = np.zeros((n, n))
    v = np.empty(n)
    v[0] = var = float(g[0])
    work = np.empty(n)
    for t in range(1, n):
        # Row t - 1 of A holds phi_{t-1, j} at column t - 1 - j; the numerator of phi_{t,t} is
        # gamma(t) - sum_j phi_{t-1, j} gamma(t - j) = gamma(t) - A[t-1, :t-1] @ gamma(1..t-1).
        prev = A[t - 1]
        k = (float(g[t]) - float(prev[: t - 1] @ g[1:t])) / var
        # phi_{t, j} = phi_{t-1, j} - k phi_{t-1, t-j}, stored at column t - j; phi_{t,t} at column 0.
        np.multiply(prev[t - 2 :: -1] if t > 1 else prev[:0], k, out=work[: t - 1])
        np.subtract(prev[: t - 1], work[: t - 1], out=A[t, 1:t])
        A[t, 0] = k
        var *= 1.0 - k * k
        if not var > 0:
            raise NumericalError(
                f"the Toeplitz covariance is not positive definite: prediction error variance {var!r} at lag {t} "
                f"(reflection coefficient {k!r}); the autocovariance describes a (nearly) deterministic sequence"
            )
        v[t] = var
    return ToeplitzFactor(predictor=A, variances=v)


def toeplitz_solve(gamma: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``R^{-1} b`` for the Toeplitz ``R[i, j] = gamma[|i - j|]``, in ``O(n^2)`` per column."""
    return durbin_levinson(gamma).solve(np.asarray(b, dtype=np.float64))


def toeplitz_logdet(gamma: np.ndarray) -> float:
    """``log det R`` for the Toeplitz ``R[i, j] = gamma[|i - j|]``, in ``O(n^2)``."""
    return durbin_levinson(gamma).logdet
