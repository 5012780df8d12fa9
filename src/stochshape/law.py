"""The Gaussian law of a coefficient process, in the form fitting, conditioning and trees use.

A :class:`~stochshape.Process` with a Gaussian law states it through its interface
(:meth:`~stochshape.Process.law`, :meth:`~stochshape.Process.time_covariance`,
:meth:`~stochshape.Process.path_statistics`); this module holds the values that
interface returns and the generic computations built on them, so that nothing outside a
process's own plugin repeats its formulas.

The model: every coordinate of coefficient ``k`` of every observed path is an independent
real Gaussian series whose covariance in time is ``a^2 lambda_k S_k``, with ``lambda_k``
the covariance's eigenvalue, ``a`` the process's amplitude parameter (``1`` without one)
and ``S_k`` a *unit* covariance in time that depends on the other process parameters
only (the same for every ``k`` for the built-in processes). The log-likelihood of the
paths is then a sum over coefficients of

    -1/2 [ n log(2 pi a^2 lambda_k) + log det S_k + q_k / (a^2 lambda_k) ],

with ``n`` scalars per coefficient and ``q_k`` the quadratic form of the residuals in
``S_k^{-1}``, summed over paths and coordinates. :class:`PathStatistics` holds
``(q_k, log det, n)``: a fit profiles a multiplicative scale in closed form and computes
the time structure once for every coefficient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .errors import InvalidParameterError, NumericalError

__all__ = [
    "GaussianLaw",
    "Transition",
    "transitions_from_law",
    "Estimable",
    "PathStatistics",
    "TRANSFORMS",
    "gaussian_statistics",
    "increment_moments",
]

#: The scales on which an estimable parameter can be searched: ``log`` (positive),
#: ``logit`` (inside an open interval, :attr:`Estimable.domain`), ``identity``.
TRANSFORMS: tuple[str, ...] = ("log", "logit", "identity")


@dataclass(frozen=True)
class GaussianLaw:
    """The exact law of a Gaussian coefficient process on a time grid.

    Coefficients and coordinates are independent; coefficient ``k`` has the same law in
    each of its three coordinates.

    Attributes
    ----------
    mean : (T+1, K, 3) mean of ``x_k(t_i)``.
    covariance : (K, T+1, T+1) covariance ``Cov(x_k(t_i), x_k(t_j))`` of each coordinate.
    """

    mean: np.ndarray
    covariance: np.ndarray


@dataclass(frozen=True)
class Transition:
    """The Gaussian transitions of a Markov coefficient process over a set of intervals.

    Over interval ``e``, from time ``start[e]`` to ``end[e]``, each coordinate of
    coefficient ``k`` moves as ``x_k(end) = offset[e, k] + gain[e, k] x_k(start) +
    sqrt(variance[e, k]) z``, with ``z`` standard normal and independent of the path up to
    ``start`` (:meth:`~stochshape.Process.transition`; the branches of a tree).

    Attributes
    ----------
    offset : (E, K, 3).
    gain : (E, K).
    variance : (E, K), non-negative.
    """

    offset: np.ndarray
    gain: np.ndarray
    variance: np.ndarray


#: Numbers of one law evaluation in :func:`transitions_from_law` (coefficients x grid times squared).
LAW_BUDGET = 200_000


def transitions_from_law(
    process: Any, x0: np.ndarray, start: np.ndarray, end: np.ndarray, eigenvalues: np.ndarray
) -> tuple[Transition, np.ndarray] | None:
    """The transitions of a Markov Gaussian process read off its :meth:`~stochshape.Process.law`.

    The conditional law of ``x(end)`` given ``x(start)`` from the joint law at the two
    times, for a process started at ``x0 (K, 3)`` at time 0: the gain
    ``C(start, end) / C(start, start)``, the offset ``mu(end) - gain mu(start)`` and the
    variance ``C(end, end) - gain C(start, end)``. Where ``x(start)`` has no variance (a
    known start), the gain is the slope of ``mu(end)`` in the start, from the law started
    at ``x0 + 1``. The intervals go in chunks, each chunk's times on one grid from 0, so
    that a law evaluation holds at most about :data:`LAW_BUDGET` numbers.

    Parameters
    ----------
    process : a bound process (the Markov property is the caller's to check).
    x0 : (K, 3); start, end : (E,) times with ``0 <= start <= end``; eigenvalues : (K,).

    Returns
    -------
    The transitions and the offsets ``(E, K, 3)`` of the process started at ``x0 + 1``
    (with the same gains: they show whether the offsets depend on the start), or ``None``
    when the process declares no law.
    """
    start, end = (np.asarray(t, dtype=np.float64) for t in (start, end))
    lam = np.asarray(eigenvalues, dtype=np.float64)
    E, K = len(start), lam.size
    first = process.law(x0, np.array([0.0, float(end.max())]), lam)
    if first is None:
        return None
    tiny = 1e-12 * max(float(np.max(first.covariance)), 1e-300)
    offset, shifted_offset = np.zeros((E, K, 3)), np.zeros((E, K, 3))
    gain, variance = np.zeros((E, K)), np.zeros((E, K))
    per_chunk = max(1, int(math.sqrt(LAW_BUDGET / K) / 2))
    for e0 in range(0, E, per_chunk):
        c = slice(e0, e0 + per_chunk)
        grid = np.unique(np.concatenate([[0.0], start[c], end[c]]))
        ip, ic = np.searchsorted(grid, start[c]), np.searchsorted(grid, end[c])
        law = process.law(x0, grid, lam)
        moved = process.law(x0 + 1.0, grid, lam).mean
        cov, mean = np.asarray(law.covariance), np.asarray(law.mean)
        C11, C12, C22 = cov[:, ip, ip].T, cov[:, ip, ic].T, cov[:, ic, ic].T  # (chunk, K)
        random = C11 > tiny
        slope = (moved[ic] - mean[ic])[:, :, 0]  # a start without variance: the slope of the mean in x0
        b = np.where(random, C12 / np.where(random, C11, 1.0), slope)
        offset[c] = mean[ic] - b[..., None] * mean[ip]
        shifted_offset[c] = moved[ic] - b[..., None] * moved[ip]
        gain[c] = b
        variance[c] = np.maximum(C22 - b * C12, 0.0)
    return Transition(offset, gain, variance), shifted_offset


@dataclass(frozen=True)
class Estimable:
    """A parameter of a process's law that a fit may estimate.

    Attributes
    ----------
    name : the constructor parameter (``"theta"``, ``"hurst"``).
    transform : one of :data:`TRANSFORMS`: the scale the optimiser and the
        finite-difference Hessian work on.
    lower, upper : the search interval (natural scale); an estimate at its edge is reported
        as on the boundary, without a standard error.
    domain : the open interval a ``logit`` maps onto (ignored by the other transforms).
    note : what an estimate at the lower edge means, added to the fit's notes (optional).
    """

    name: str
    transform: str
    lower: float
    upper: float
    domain: tuple[float, float] = (0.0, 1.0)
    note: str = ""

    def __post_init__(self) -> None:
        if self.transform not in TRANSFORMS:
            raise InvalidParameterError(
                f"estimable parameter {self.name!r} has transform {self.transform!r}; "
                f"use one of {', '.join(TRANSFORMS)}"
            )
        if not self.lower < self.upper:
            raise InvalidParameterError(
                f"estimable parameter {self.name!r} has the empty search interval ({self.lower}, {self.upper}): "
                "give lower < upper"
            )


@dataclass(frozen=True)
class PathStatistics:
    """Sufficient statistics of observed paths for unit eigenvalues and unit amplitude.

    Attributes
    ----------
    quad : (K,) ``q_k``: residual quadratic forms ``r^T S_k^{-1} r`` of coefficient ``k``,
        summed over paths and coordinates (``inf`` where an observation the law fixes
        differs from its value: the likelihood is zero).
    logdet : ``log det S_k`` summed over the ``3 P`` series of one coefficient: a float
        (the same for every coefficient) or ``(K,)``.
    count : scalar observations per coefficient in the likelihood (``3 P T`` when the start
        is given and every other time is random).
    mean : (K, 3) a mean profiled out in closed form (generalised least squares), else ``None``.
    mean_information : (K,) ``Var(mean[k, c]) = a^2 lambda_k / mean_information[k]``; with ``mean``.
    mean_parameters : scalar mean parameters profiled per coefficient (counted in AIC/BIC).
    method : how the statistics were computed, for reports (``"exact"``, ``"durbin-levinson"``, ...).
    """

    quad: np.ndarray
    logdet: float | np.ndarray
    count: int
    mean: np.ndarray | None = None
    mean_information: np.ndarray | None = None
    mean_parameters: int = 0
    method: str = "exact"

    def select(self, index: np.ndarray) -> PathStatistics:
        """The statistics of the coefficients ``index`` only."""
        logdet = self.logdet if np.ndim(self.logdet) == 0 else np.asarray(self.logdet)[index]
        return replace(
            self,
            quad=self.quad[index],
            logdet=logdet,
            mean=None if self.mean is None else self.mean[index],
            mean_information=None if self.mean_information is None else self.mean_information[index],
        )

    def log_likelihood(self, variances: np.ndarray, active: np.ndarray | None = None) -> float:
        """The log-likelihood for per-coefficient scales ``variances = a^2 lambda (K,)``.

        Parameters
        ----------
        variances : (K,) the factor of ``S_k`` for each coefficient.
        active : (K,) bool, the coefficients in the likelihood (default: all).

        Returns
        -------
        float
            ``-inf`` when an active coefficient has a non-positive or non-finite variance.
        """
        lam = np.asarray(variances, dtype=np.float64)
        quad = self.quad
        logdet = self.logdet
        if active is not None:
            lam, quad = lam[active], quad[active]
            if np.ndim(logdet):
                logdet = np.asarray(logdet)[active]
        if not lam.size:
            return 0.0  # no coefficient in the likelihood
        if not lam.min() > 0 or not math.isfinite(lam.max()):
            return -math.inf
        n = self.count
        total_logdet = lam.size * float(logdet) if np.ndim(logdet) == 0 else float(np.sum(logdet))
        return -0.5 * float(
            n * lam.size * math.log(2.0 * math.pi) + n * np.log(lam).sum() + total_logdet + (quad / lam).sum()
        )


def gaussian_statistics(means: np.ndarray, covariance: np.ndarray, paths: np.ndarray) -> PathStatistics:
    """Path statistics from a dense Gaussian law: the fallback for any process that has one.

    Time points whose variance is zero (a given start, the pinned end of a bridge) are
    fixed by the law: they leave the likelihood when the observations equal the law's
    mean there (to ``1e-9`` of the data's size), and make it zero (``quad = inf``)
    otherwise. The others are one Gaussian vector per series, factored by Cholesky:
    ``O(T^3)`` per distinct covariance and ``O(T^2)`` per series, all series of one
    covariance in one solve.

    Parameters
    ----------
    means : (P, T+1, K, 3) the law's mean for each path (its start given).
    covariance : (K, T+1, T+1) unit covariance in time of each coefficient.
    paths : (P, T+1, K, 3) observations.

    Raises
    ------
    NumericalError
        If a covariance is not positive definite on the random time points.
    """
    P, n_times, K, _ = paths.shape
    resid = np.asarray(paths, dtype=np.float64) - means
    size = max(float(np.max(np.abs(paths))), np.finfo(float).tiny)
    same = bool(np.all(covariance == covariance[:1]))
    groups = [np.arange(K)] if same else [np.array([k]) for k in range(K)]
    quad = np.empty(K)
    logdet = np.empty(K)
    counts = set()
    for ks in groups:
        cov = covariance[ks[0]]
        var = np.diag(cov)
        free = var > 1e-12 * max(float(var.max()), np.finfo(float).tiny)
        n_free = int(free.sum())
        counts.add(n_free)
        try:
            chol = np.linalg.cholesky(cov[np.ix_(free, free)])
        except np.linalg.LinAlgError as exc:
            raise NumericalError(
                f"the law's covariance in time of coefficient {int(ks[0])} is not positive definite on its random "
                f"times: {exc}; check the process's law"
            ) from None
        # every series of these coefficients in one triangular solve: (n_free, P * |ks| * 3)
        series = resid[:, free][:, :, ks].transpose(1, 0, 2, 3).reshape(n_free, -1)
        z = np.linalg.solve(chol, series)  # numpy's LAPACK: no second thread pool beside numpy's own
        quad[ks] = np.einsum("ij,ij->j", z, z).reshape(P, ks.size, 3).sum(axis=(0, 2))
        gap = np.abs(resid[:, ~free][:, :, ks]).max(axis=(0, 1, 3), initial=0.0)  # (|ks|,)
        quad[ks[gap > 1e-9 * size]] = math.inf
        logdet[ks] = 3 * P * 2.0 * float(np.sum(np.log(np.diag(chol))))
    if len(counts) != 1:
        raise NumericalError(
            "the law fixes different time points for different coefficients; a fit needs the same observed "
            "times for each: check the process's law"
        )
    count = 3 * P * counts.pop()
    return PathStatistics(
        quad=quad, logdet=float(logdet[0]) if same else logdet, count=count, method="dense-gaussian"
    )


def increment_moments(covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Variances and lag-1 covariances of the increments of a series with covariance ``S``.

    Parameters
    ----------
    covariance : (T+1, T+1) covariance in time ``S``.

    Returns
    -------
    variance : (T,) ``Var(x_{i+1} - x_i)``.
    lag : (T-1,) ``Cov(x_{i+1} - x_i, x_{i+2} - x_{i+1})``.
    """
    S = np.asarray(covariance, dtype=np.float64)
    d = np.diag(S)
    off = np.diag(S, 1)
    variance = d[1:] + d[:-1] - 2.0 * off
    skip = np.diag(S, 2)
    lag = off[1:] - d[1:-1] - skip + off[:-1]
    return variance, lag
