"""The least-squares solver behind every fit of coefficients to scattered values.

Coefficients ``c (K, m)`` of functions on the sphere from their values ``v (n, m)`` at
points ``omega_i`` with weights ``w_i`` minimise

    sum_i w_i |sum_k E[i, k] c_k - v_i|^2 + ridge |c|^2,   E[i, k] = e_k(omega_i),

through the ``K x K`` Gram matrix ``E^T W E``, whose Cholesky factor first checks that
it is positive definite and well conditioned. :meth:`stochshape.Basis.fit`, the
simulator's encoding of a mesh (:func:`stochshape.encoding.encode_mesh`) and the
reconstruction comparison (:mod:`stochshape.compare`) all solve through this module, so
they compute the same estimator; meshes are encoded with the one ridge :data:`RIDGE`.

Regularisation. With a Gaussian prior ``c_k ~ N(m_k, lambda_k)`` (for example a
covariance's eigenvalues) and residuals of variance ``sigma^2`` per unit spherical area,
the posterior mean is

    c = m + (E^T W E + sigma^2 diag(1 / lambda))^-1 E^T W (v - E m);

a coefficient with ``lambda_k = 0`` has no prior variance and stays at ``m_k``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .errors import InputError, NumericalError
from .validation import as_array, as_eigenvalues, real_parameter


class Basis(Protocol):
    """What a fit needs of a :class:`stochshape.Basis` (named structurally: ``basis`` imports this module)."""

    @property
    def size(self) -> int: ...

    def evaluate(self, points: np.ndarray) -> np.ndarray: ...

    def describe(self) -> str: ...

__all__ = ["RIDGE", "GRAM_RCOND", "fit_coefficients", "normal_equations", "solve_normal_equations"]

#: Tikhonov weight of every mesh encoding, relative to a spherical area of ``4 pi`` (a
#: Gram matrix with unit diagonal on average): coefficients that no mapped vertex
#: constrains (a cell of a piecewise-constant basis where a map leaves the sphere empty,
#: or a mesh with fewer vertices than coefficients) get zero instead of making the normal
#: equations singular, and the others change by about ``RIDGE`` relative.
RIDGE = 1e-9

#: Reciprocal condition (estimated from the Cholesky factor) below which the Gram matrix
#: is treated as singular.
GRAM_RCOND = 1e-12


def normal_equations(
    basis_values: np.ndarray, weights: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The Gram matrix ``E^T W E`` ``(K, K)`` and right-hand side ``E^T W v`` ``(K, m)``.

    Inputs are trusted (shapes and finiteness checked by the caller): ``basis_values``
    ``(n, K)``, ``weights`` ``(n,)`` non-negative, ``values`` ``(n, m)``.
    """
    root = basis_values * np.sqrt(weights)[:, None]
    gram = root.T @ root  # a symmetric rank-n update
    return gram, basis_values.T @ (weights[:, None] * values)


def solve_normal_equations(gram: np.ndarray, rhs: np.ndarray, *, what: str) -> np.ndarray:
    """Solve ``gram @ c = rhs``, raising :class:`NumericalError` with the fixes if singular.

    ``what`` says what is underdetermined, for the message (for example ``"2930 points do
    not determine the 256 coefficients of basis 'spherical-harmonics'"``).

    The Cholesky factor (numpy's) decides whether the Gram matrix is positive definite
    and well conditioned; the solve is numpy's too. scipy's LAPACK runs on a second
    OpenBLAS whose threads, right after a product in numpy's, can stall for tens of
    milliseconds on a machine with few cores.
    """
    fix = f"{what}: use fewer coefficients, a finer mesh, a prior (prior=eigenvalues, noise=sigma^2), or ridge > 0"
    try:
        factor = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        raise NumericalError(f"the Gram matrix is singular; {fix}") from None
    d = np.abs(np.diag(factor))
    if not np.all(np.isfinite(d)) or (d.min() / d.max()) ** 2 < GRAM_RCOND:
        raise NumericalError(f"the Gram matrix is numerically singular; {fix}")
    return np.linalg.solve(gram, rhs)


def fit_coefficients(
    basis: Basis,
    points: np.ndarray,
    values: np.ndarray,
    weights: np.ndarray,
    *,
    prior: np.ndarray | None = None,
    noise: float | None = None,
    prior_mean: np.ndarray | None = None,
    ridge: float = 0.0,
    basis_values: np.ndarray | None = None,
) -> np.ndarray:
    """Coefficients of a function on the sphere from its values at scattered points.

    Weighted least squares, or the Gaussian posterior mean when ``prior`` is given (see
    the module docstring).

    Parameters
    ----------
    basis : the basis, ``K`` elements.
    points : (n, 3) unit vectors.
    values : (n,) or (n, m) values at the points (``m = 3`` for a shape).
    weights : (n,) non-negative quadrature weights
        (:func:`stochshape.encoding.vertex_weights`), best normalised to ``4 pi`` so that
        the Gram matrix is near the identity.
    prior : (K,) prior variances ``lambda_k >= 0`` (a covariance's eigenvalues).
    noise : residual variance ``sigma^2`` per unit spherical area; required with ``prior``.
        The prior adds ``sigma^2 / lambda_k`` to the Gram matrix's (near-unit) diagonal.
    prior_mean : (K,) or (K, m) prior mean ``m`` (zero when omitted).
    ridge : non-negative Tikhonov weight added to the Gram diagonal (on top of the prior's
        terms when there is one).
    basis_values : (n, K) precomputed ``basis.evaluate(points)``.

    Returns
    -------
    (K,) or (K, m) coefficients, matching ``values``.

    Raises
    ------
    InputError
        On shapes that do not match, negative weights or variances, or ``prior`` without
        ``noise``.
    NumericalError
        If the Gram matrix is singular (too few points, or points that do not determine
        the coefficients); the message gives the fixes.
    """
    pts = basis._points(points)  # as the basis validates points of its domain
    n, K = len(pts), basis.size
    v = as_array(values, "values")
    if v.ndim not in (1, 2) or v.shape[0] != n:
        raise InputError(f"values must have one row per point ({n}), shape (n,) or (n, m); got {v.shape}")
    w = as_array(weights, "weights", shape=(n,))
    if np.any(w < 0):
        raise InputError(f"weights must be non-negative; the smallest is {w.min()!r}")
    if basis_values is None:
        E = np.asarray(basis.evaluate(pts), dtype=np.float64)
    else:
        E = as_array(basis_values, "basis_values", shape=(n, K))
    flat = v.ndim == 1
    V = v[:, None] if flat else v
    ridge = real_parameter(ridge, "ridge", low=0.0)

    mean = np.zeros((K, V.shape[1]))
    if prior_mean is not None:
        pm = as_array(prior_mean, "prior_mean")
        pm = pm[:, None] if pm.ndim == 1 else pm
        if pm.shape[0] != K or pm.shape[1] not in (1, V.shape[1]):
            raise InputError(
                f"prior_mean must have shape ({K},) or ({K}, {V.shape[1]}), got {np.shape(prior_mean)}"
            )
        mean = np.broadcast_to(pm, mean.shape).copy()

    active = np.ones(K, dtype=bool)
    penalty = np.full(K, ridge)
    if prior is not None:
        lam = as_eigenvalues(prior, K, "prior")
        if noise is None:
            raise InputError("give noise (the residual variance sigma^2) together with prior")
        sigma2 = real_parameter(noise, "noise", low=0.0)
        active = lam > 0
        penalty = penalty + np.divide(sigma2, lam, out=np.zeros(K), where=active)
    elif noise is not None:
        raise InputError("noise only has a meaning with prior (the prior variances)")

    Ea = E if active.all() else E[:, active]
    resid = V if prior_mean is None else V - E @ mean
    gram, rhs = normal_equations(Ea, w, resid)
    gram[np.diag_indices_from(gram)] += penalty[active]
    coef = mean.copy()
    if Ea.shape[1]:
        what = f"{n} points do not determine the {K} coefficients of {basis.describe()}"
        coef[active] += solve_normal_equations(gram, rhs, what=what)
    return coef[:, 0] if flat else coef
