"""Fractional Brownian motion on the coefficients, exact, by circulant embedding.

Fractional Brownian motion ``B_H`` with Hurst index ``H in (0, 1)`` is the centred
Gaussian process with ``Cov(B_H(s), B_H(t)) = (s^{2H} + t^{2H} - |t - s|^{2H}) / 2``. On
an even grid of step ``h`` its increments, divided by ``h^H``, are fractional Gaussian
noise (fGn): a stationary sequence with autocovariance

``gamma(k) = (|k + 1|^{2H} - 2 |k|^{2H} + |k - 1|^{2H}) / 2``.

The method of Davies & Harte (1987), in the general form of Wood & Chan (1994) and as
reviewed by Coeurjolly (2000), embeds the ``n x n`` Toeplitz covariance of ``n`` fGn
values in a circulant matrix of size ``m = 2n`` whose first row is
``c = (gamma(0), ..., gamma(n), gamma(n-1), ..., gamma(1))``. A circulant matrix is
diagonalised by the discrete Fourier transform, with eigenvalues ``Lambda = DFT(c)``;
when they are all non-negative, ``sqrt(m) * IDFT(sqrt(Lambda) * W)`` with a Hermitian
complex normal vector ``W`` (built from ``m`` real standard normals) is exactly a
Gaussian vector with covariance ``circulant(c)``, and its first ``n`` entries are exactly
fGn. Cost: ``O(m log m)`` per path, with the ``m``-point eigenvalues computed once per
``(n, H)``.

References
----------
R. B. Davies and D. S. Harte, "Tests for Hurst effect", Biometrika 74(1), 95-101, 1987.
A. T. A. Wood and G. Chan, "Simulation of stationary Gaussian processes in [0, 1]^d",
J. Computational and Graphical Statistics 3(4), 409-432, 1994.
J.-F. Coeurjolly, "Simulation and identification of the fractional Brownian motion: a
bibliographical and comparative study", J. Statistical Software 5(7), 2000.
J. Beran, *Statistics for Long-Memory Processes*, Chapman & Hall, 1994 (exact Gaussian
likelihood of fractional Gaussian noise).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.linalg

from stochshape import GaussianLaw, Process, hookimpl
from stochshape.errors import InputError, NumericalError
from stochshape.law import Estimable, PathStatistics
from stochshape.toeplitz import durbin_levinson
from stochshape.validation import choice_parameter, real_parameter

__all__ = [
    "FractionalBrownianMotion",
    "fgn_autocovariance",
    "circulant_eigenvalues",
    "embedding_is_valid",
    "davies_harte",
    "cholesky_fgn",
    "EIGENVALUE_RTOL",
    "GRID_RTOL",
    "HURST_RANGE",
    "MAX_CHOLESKY_TIMES",
]

#: Embedding eigenvalues down to ``-EIGENVALUE_RTOL * max(Lambda)`` are rounding errors
#: and are set to zero (a relative change of the covariance of that size); a more
#: negative one means the embedding is not a covariance and the exact Cholesky method is
#: used instead.
EIGENVALUE_RTOL = 1e-12

#: Relative tolerance on the steps of an even grid (``linspace`` grids pass).
GRID_RTOL = 1e-9

#: The search interval of the Hurst index in a fit (an estimate at its edge is on the boundary).
HURST_RANGE = (0.005, 0.995)

#: The largest number of time points for which the likelihood on an uneven grid (dense
#: Cholesky, ``O(T^3)`` per evaluation) is computed.
MAX_CHOLESKY_TIMES = 2001


def fgn_autocovariance(n: int, hurst: float) -> np.ndarray:
    """Autocovariance ``gamma(0), ..., gamma(n)`` of unit-step fGn, ``(n + 1,)``."""
    k = np.arange(n + 1, dtype=np.float64)
    two_h = 2.0 * float(hurst)
    return 0.5 * ((k + 1.0) ** two_h - 2.0 * k**two_h + np.abs(k - 1.0) ** two_h)


@functools.lru_cache(maxsize=32)
def circulant_eigenvalues(n: int, hurst: float) -> np.ndarray:
    """Eigenvalues ``Lambda_0, ..., Lambda_n`` of the size-``2n`` circulant embedding, ``(n + 1,)``.

    The other half is symmetric, ``Lambda_{2n - j} = Lambda_j``. The returned array is
    read-only (it is cached) and not clipped: negative entries are left as computed.
    """
    gamma = fgn_autocovariance(n, hurst)
    row = np.concatenate([gamma, gamma[-2:0:-1]])  # (2n,)
    lam = np.fft.rfft(row).real
    lam.setflags(write=False)
    return lam


def embedding_is_valid(lam: np.ndarray) -> bool:
    """Whether embedding eigenvalues are non-negative up to :data:`EIGENVALUE_RTOL`."""
    return bool(lam.min() >= -EIGENVALUE_RTOL * lam.max())


def davies_harte(noise: np.ndarray, hurst: float, axis: int = 1) -> np.ndarray:
    """Exact unit-step fGn from standard normals, by circulant embedding.

    Parameters
    ----------
    noise : array with ``2n`` standard normals along ``axis`` per sample (any other axes
        are a batch, all transformed by one real inverse FFT).
    hurst : Hurst index in ``(0, 1)``.
    axis : the time axis of ``noise``.

    Returns
    -------
    fgn : the same shape as ``noise`` with ``n`` instead of ``2n`` along ``axis``:
        each 1-d slice is fGn of length ``n`` (variance 1).

    Raises
    ------
    NumericalError
        If the embedding has negative eigenvalues (use :func:`cholesky_fgn`).
    """
    z = np.moveaxis(noise, axis, -1)  # time last: the FFT runs over contiguous rows
    m = z.shape[-1]
    if m % 2 or m == 0:
        raise InputError(f"davies_harte needs an even, positive number of normals along axis {axis}, got {m}")
    n = m // 2
    lam = circulant_eigenvalues(n, float(hurst))
    if not embedding_is_valid(lam):
        raise NumericalError(
            f"the circulant embedding of fGn (H={hurst}, n={n}) has a negative eigenvalue "
            f"{lam.min():.3g}; use the Cholesky method"
        )
    amp = np.sqrt(m * np.clip(lam, 0.0, None))  # (n + 1,), with the sqrt(m) of the transform
    spec = np.empty((*z.shape[:-1], n + 1), dtype=np.complex128)
    spec[..., 0] = amp[0] * z[..., 0]
    spec[..., n] = amp[n] * z[..., 1]
    half = amp[1:n] * np.sqrt(0.5)
    spec[..., 1:n].real = half * z[..., 2 : n + 1]
    spec[..., 1:n].imag = half * z[..., n + 1 :]
    fgn = np.fft.irfft(spec, n=m, axis=-1)[..., :n]
    return np.moveaxis(fgn, -1, axis)


@functools.lru_cache(maxsize=8)
def _fgn_cholesky_factor(n: int, hurst: float) -> np.ndarray:
    gamma = fgn_autocovariance(n - 1, hurst)
    try:
        factor = scipy.linalg.cholesky(scipy.linalg.toeplitz(gamma), lower=True)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"the fGn covariance (H={hurst}, n={n}) is not positive definite: {exc}") from None
    factor.setflags(write=False)
    return factor


def cholesky_fgn(noise: np.ndarray, hurst: float) -> np.ndarray:
    """Exact unit-step fGn from standard normals by the Cholesky factor of its covariance.

    Parameters
    ----------
    noise : (P, n, ...) standard normals, ``n`` per sample along axis 1.
    hurst : Hurst index in ``(0, 1)``.

    Returns
    -------
    fgn : (P, n, ...), ``L @ z`` for each sample with ``L L^T`` the Toeplitz covariance.

    Cost ``O(n^3)`` once per ``(n, H)`` and ``O(n^2)`` per sample. Each sample is its
    own matrix product of the same shape, so it does not depend on the batch.
    """
    P, n = noise.shape[:2]
    factor = _fgn_cholesky_factor(n, float(hurst))
    flat = noise.reshape(P, n, -1)
    return np.matmul(factor, flat).reshape(noise.shape)


class FractionalBrownianMotion(Process):
    """The fractional Q-Wiener process ``X_t = sum_k sqrt(lambda_k) B_H^k(t - t_0) e_k``.

    Each coordinate of coefficient ``k`` is ``x_k(t) = x0_k + sqrt(lambda_k) B_H(t - t_0)``
    with independent fractional Brownian motions of Hurst index ``H``, so
    ``Var x_k(t) = lambda_k (t - t_0)^{2H}`` and

    ``Cov(x_k(s), x_k(t)) = lambda_k (s^{2H} + t^{2H} - |t - s|^{2H}) / 2`` (times from ``t_0``).

    Increments are negatively correlated for ``H < 1/2`` (rough paths), independent for
    ``H = 1/2`` (Brownian motion, in law) and positively correlated for ``H > 1/2``
    (smooth, persistent paths); lag-1 correlation ``2^{2H - 1} - 1``.

    Sampling is exact on an **even** time grid: the increments are fGn scaled by
    ``h^H`` (``h`` the step), generated for all ``P x 3K`` coefficient paths by one
    batched inverse FFT (:func:`davies_harte`), then summed. If the embedding's
    eigenvalues are negative (they are not for fGn in exact arithmetic, but they are
    checked), the exact Cholesky method (:func:`cholesky_fgn`) is used instead.

    Parameters
    ----------
    hurst : float in (0, 1)
        The Hurst index ``H``.
    method : {"auto", "davies-harte", "cholesky"}
        ``"auto"`` (default): Davies–Harte, falling back to Cholesky when the embedding
        is not non-negative; ``"davies-harte"``: raise
        :class:`~stochshape.errors.NumericalError` instead of falling back;
        ``"cholesky"``: always Cholesky (``O(T^3)`` once, ``O(T^2)`` per path).

    Notes
    -----
    Likelihood (:meth:`path_statistics`): on an even grid of step ``h`` the increments
    are ``h^H sqrt(lambda_k)`` times fGn, a stationary sequence with a Toeplitz
    covariance, factored by one Durbin–Levinson recursion per ``H``
    (:func:`stochshape.toeplitz.durbin_levinson`, ``O(T^2)``) shared by every coefficient,
    with the prediction errors of all series as one matrix product (Beran 1994). On an
    uneven grid the dense covariance of the path from its start is factored by Cholesky
    instead, ``O(T^3)`` per ``H``, refused above :data:`MAX_CHOLESKY_TIMES` time points.
    The estimable parameter is ``hurst`` (logit scale, searched in :data:`HURST_RANGE`).

    Davies–Harte draws ``2T`` standard normals per coefficient and coordinate (twice the
    Brownian process), Cholesky ``T``. Cost ``O(P K T log T)``; most of it is drawing the
    normals. References: Davies & Harte (1987), Wood & Chan (1994), Coeurjolly (2000);
    see :mod:`stochshape_plugins.fbm`.
    """

    name = "fbm"
    state_independent = True
    check_params = tuple({"hurst": h} for h in (0.1, 0.3, 0.5, 0.7, 0.95)) + (
        {"hurst": 0.7, "method": "cholesky"},
    )
    invalid_params = (
        {"hurst": 0.0},
        {"hurst": 1.0},
        {"hurst": -0.2},
        {"hurst": 1.5},
        {"hurst": float("nan")},
        {"hurst": "0.5"},
        {"method": "hosking"},
    )

    METHODS = ("auto", "davies-harte", "cholesky")

    def __init__(self, *, hurst: float = 0.5, method: str = "auto") -> None:
        real_parameter(hurst, "hurst", low=0.0, high=1.0, low_open=True, high_open=True)
        choice_parameter(method, "method", self.METHODS)
        self.hurst = hurst
        self.method = method

    # -- grid and method -----------------------------------------------------------------

    def check_times(self, times):
        steps = np.diff(times)
        h = (times[-1] - times[0]) / len(steps)
        worst = float(np.max(np.abs(steps - h)))
        rounding = 8.0 * np.finfo(np.float64).eps * float(np.max(np.abs(times)))  # of the times themselves
        if worst > GRID_RTOL * h + rounding:
            i = int(np.argmax(np.abs(steps - h)))
            raise InputError(
                "fractional Brownian motion is sampled on an even time grid only (circulant embedding of "
                f"stationary increments); step {i} is {steps[i]!r} but the mean step is {h!r}. "
                "Use numpy.linspace(t0, t_end, steps + 1), or the simulator's steps and t_end"
            )

    def sampler(self, n_steps: int) -> str:
        """The method used for ``n_steps`` steps: ``"davies-harte"`` or ``"cholesky"``.

        Raises :class:`~stochshape.errors.NumericalError` if ``method="davies-harte"``
        was asked for and the embedding has negative eigenvalues.
        """
        if self.method == "cholesky":
            return "cholesky"
        lam = circulant_eigenvalues(int(n_steps), float(self.hurst))
        if embedding_is_valid(lam):
            return "davies-harte"
        if self.method == "davies-harte":
            raise NumericalError(
                f"the circulant embedding for H={self.hurst} and {n_steps} steps has a negative eigenvalue "
                f"{lam.min():.3g}; use method='auto' or 'cholesky'"
            )
        return "cholesky"

    def noise_shape(self, times, size):
        n = len(times) - 1
        return ((2 * n) if self.sampler(n) == "davies-harte" else n, size, 3)

    # -- sampling and law ----------------------------------------------------------------

    def drive(self, x0, times, eigenvalues, noise):
        n = len(times) - 1
        hurst = float(self.hurst)
        if self.sampler(n) == "davies-harte":
            fgn = davies_harte(noise, hurst, axis=1)  # (P, n, K, 3)
        else:
            fgn = cholesky_fgn(noise, hurst)
        h = (times[-1] - times[0]) / n
        fgn *= (h**hurst) * np.sqrt(eigenvalues)[:, None]
        paths = np.empty((noise.shape[0], n + 1, *x0.shape))
        paths[:, 0] = x0
        np.cumsum(fgn, axis=1, out=paths[:, 1:])
        paths[:, 1:] += x0
        return paths

    def time_covariance(self, times):
        two_h = 2.0 * float(self.hurst)
        tau = np.asarray(times, dtype=np.float64) - times[0]
        return 0.5 * (tau[:, None] ** two_h + tau[None, :] ** two_h - np.abs(tau[:, None] - tau[None, :]) ** two_h)

    def law(self, x0, times, eigenvalues):
        x0 = np.asarray(x0, dtype=np.float64)
        mean = np.broadcast_to(x0, (len(times), *x0.shape)).copy()
        cov_t = self.time_covariance(times)
        return GaussianLaw(mean=mean, covariance=np.asarray(eigenvalues, dtype=np.float64)[:, None, None] * cov_t[None])

    # -- likelihood ----------------------------------------------------------------------

    def estimable(self, times):
        return (Estimable("hurst", "logit", *HURST_RANGE, domain=(0.0, 1.0)),)

    @staticmethod
    def _even(times: np.ndarray) -> bool:
        steps = np.diff(times)
        h = (times[-1] - times[0]) / steps.size
        return bool(np.max(np.abs(steps - h)) <= GRID_RTOL * h)

    def path_statistics(self, paths, times):
        H = float(self.hurst)
        P, n_times, K, _ = paths.shape
        T = n_times - 1
        even = self._even(times)
        if not even and n_times > MAX_CHOLESKY_TIMES:
            raise InputError(
                f"the fbm likelihood on an uneven grid uses a dense Cholesky factor, O(T^3) per evaluation; "
                f"{n_times} time points exceed the limit of {MAX_CHOLESKY_TIMES}: resample the frames to an even grid"
            )
        if even:
            h = float((times[-1] - times[0]) / T)
            series = np.diff(paths, axis=1)  # (P, T, K, 3): fGn times h^H sqrt(lambda)
        else:
            series = paths[:, 1:] - paths[:, :1]  # values from the start
        series = np.ascontiguousarray(series.transpose(1, 0, 2, 3).reshape(T, -1))  # (T, P K 3)
        if even:
            factor = durbin_levinson(fgn_autocovariance(T - 1, H))
            per_series = factor.quadratic_forms(series) / h ** (2.0 * H)
            logdet = factor.logdet + 2.0 * H * T * math.log(h)
        else:
            cov = self.time_covariance(times)[1:, 1:]
            try:
                chol = np.linalg.cholesky(cov)
            except np.linalg.LinAlgError as exc:
                raise NumericalError(
                    f"the fBM covariance (H={H}) on this grid is not positive definite: {exc}"
                ) from None
            z = np.linalg.solve(chol, series)  # numpy's LAPACK, as the rest of the evaluation
            per_series = np.einsum("ij,ij->j", z, z)
            logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
        quad = per_series.reshape(P, K, 3).sum(axis=(0, 2))
        return PathStatistics(quad, 3 * P * logdet, 3 * P * T, method="durbin-levinson" if even else "cholesky")


@hookimpl
def register_processes():
    return [FractionalBrownianMotion]
