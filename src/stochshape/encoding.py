"""Encoding a mesh in a basis, decoding it back, and measuring the reconstruction.

A mesh mapped to the sphere (``points[i] = omega_i`` for vertex ``v_i``) defines a shape
function ``s`` with ``s(omega_i) = v_i``. Its coefficients in an orthonormal basis
``{e_k}`` of ``L^2(S^2)`` are found by weighted least squares over the vertices,

    c = argmin_c sum_i w_i |sum_k E[i, k] c_k - v_i|^2,   E[i, k] = e_k(omega_i),

solved through the ``K x K`` Gram matrix ``E^T W E``, whose Cholesky factor first checks
that it is positive definite and well conditioned.

Weights. The ``w_i`` are the lumped (diagonal) mass matrix: a third of the area of the
triangles around each vertex. The inner product of ``L^2(S^2)`` integrates over the
sphere, so the natural masses are those of the *spherical image* of the mesh (here the
exact spherical areas, the solid angles of the image triangles): then
``sum_i w_i f(omega_i) g(omega_i)`` is a quadrature of ``<f, g>`` and ``E^T W E`` tends to
the identity. The masses of the original mesh weigh each vertex by the surface area it
stands for instead, which a conformal map distorts by factors of up to ``1e4`` to
``1e10`` (thin parts shrink on the sphere): the fit then approximates the projection in
a different, mesh-dependent inner product, and its Gram matrix is far from the
identity. ``docs/parameterisations.md`` gives the measurements; ``"sphere"`` is the
default, ``"mesh"`` and ``"uniform"`` are available for comparison.

Regularisation. With a Gaussian prior ``c_k ~ N(m_k, lambda_k)`` (for example a
covariance's eigenvalues) and residuals of variance ``sigma^2`` per unit spherical area,
the posterior mean is

    c = m + (E^T W E + sigma^2 diag(1 / lambda))^-1 E^T W (v - E m);

a coefficient with ``lambda_k = 0`` has no prior variance and stays at ``m_k``.

Reconstruction errors are relative to the bounding-box diagonal of the original mesh:
the RMS distance between corresponding vertices, and symmetric surface distances from
area-uniform samples of each surface to the other surface (exact point-to-triangle
distances, so identical surfaces score 0 rather than the sampling spacing).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .basis import Basis
from .errors import InputError, NumericalError
from .geometry import face_areas, solid_angles
from .validation import as_array, as_eigenvalues, as_faces, as_points, as_unit_points, real_parameter

__all__ = [
    "WEIGHTINGS",
    "vertex_weights",
    "encode",
    "encode_mesh",
    "decode",
    "sample_surface",
    "ReconstructionError",
    "reconstruction_error",
]

#: The named weightings of :func:`vertex_weights`.
WEIGHTINGS: tuple[str, ...] = ("sphere", "mesh", "uniform")

#: Reciprocal condition (estimated from the Cholesky factor) below which the Gram matrix
#: is treated as singular.
GRAM_RCOND = 1e-12


def vertex_weights(
    points: np.ndarray,
    faces: np.ndarray,
    kind: str = "sphere",
    vertices: np.ndarray | None = None,
) -> np.ndarray:
    """Lumped mass of each vertex, normalised to a total of ``4 pi`` (the sphere's area).

    Parameters
    ----------
    points : (V, 3) unit vectors, the spherical image of the vertices.
    faces : (F, 3) triangles.
    kind : ``"sphere"``: a third of the spherical area (solid angle) of the image triangles
        around each vertex; ``"mesh"``: a third of the area of the mesh triangles around
        each vertex (needs ``vertices``); ``"uniform"``: equal weights.
    vertices : (V, 3) mesh positions, for ``kind="mesh"``.

    Returns
    -------
    (V,) non-negative weights summing to ``4 pi``.
    """
    pts = as_points(points)
    f = as_faces(faces, len(pts))
    if kind == "sphere":
        area = np.abs(solid_angles(pts, f))
    elif kind == "mesh":
        if vertices is None:
            raise InputError('vertex_weights(kind="mesh") needs the mesh vertices')
        area = face_areas(as_array(vertices, "vertices", shape=(len(pts), 3)), f)
    elif kind == "uniform":
        return np.full(len(pts), 4.0 * math.pi / len(pts))
    else:
        raise InputError(f"kind must be one of {', '.join(map(repr, WEIGHTINGS))}; got {kind!r}")
    w = np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(pts))
    total = w.sum()
    if not total > 0:
        raise InputError("the triangles have zero total area; the weights cannot be normalised")
    return w * (4.0 * math.pi / total)


def encode(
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
    the module docstring), solved through the Gram matrix (checked by its Cholesky factor).

    Parameters
    ----------
    basis : the basis, ``K`` elements.
    points : (n, 3) unit vectors.
    values : (n,) or (n, m) values at the points (``m = 3`` for a shape).
    weights : (n,) non-negative quadrature weights (:func:`vertex_weights`), best
        normalised to ``4 pi`` so that the Gram matrix is near the identity.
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
    pts = as_unit_points(points)
    n, K = len(pts), basis.size
    v = as_array(values, "values")
    if v.ndim not in (1, 2) or v.shape[0] != n:
        raise InputError(f"values must have one row per point ({n}), shape (n,) or (n, m); got {v.shape}")
    w = as_array(weights, "weights", shape=(n,))
    if np.any(w < 0):
        raise InputError(f"weights must be non-negative; the smallest is {w.min()!r}")
    E = _basis_values(basis, pts, basis_values)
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
    root = Ea * np.sqrt(w)[:, None]
    gram = root.T @ root  # a symmetric rank-n update
    gram[np.diag_indices_from(gram)] += penalty[active]
    rhs = Ea.T @ (w[:, None] * resid)
    coef = mean.copy()
    if Ea.shape[1]:
        coef[active] += _cholesky_solve(gram, rhs, basis, n)
    return coef[:, 0] if flat else coef


def encode_mesh(
    basis: Basis,
    vertices: np.ndarray,
    faces: np.ndarray,
    points: np.ndarray,
    *,
    weights: str | np.ndarray = "sphere",
    prior: np.ndarray | None = None,
    noise: float | None = None,
    prior_mean: np.ndarray | None = None,
    ridge: float = 0.0,
    basis_values: np.ndarray | None = None,
) -> np.ndarray:
    """Coefficients ``(K, 3)`` of a mesh's shape function ``s(omega_i) = v_i``.

    Parameters
    ----------
    basis : the basis.
    vertices : (V, 3) mesh positions; faces : (F, 3).
    points : (V, 3) unit vectors, the map of each vertex (``SphericalMap.points``).
    weights : ``"sphere"`` (default), ``"mesh"``, ``"uniform"`` (:func:`vertex_weights`),
        or a (V,) array.
    prior, noise, prior_mean, ridge, basis_values : as in :func:`encode`.

    Returns
    -------
    (K, 3) coefficients, one column per coordinate.
    """
    v = as_points(vertices, "vertices")
    pts = as_unit_points(points)
    if len(pts) != len(v):
        raise InputError(f"points must hold one unit vector per vertex ({len(v)}), got {len(pts)}")
    f = as_faces(faces, len(v))
    w = vertex_weights(pts, f, weights, v) if isinstance(weights, str) else weights
    return encode(
        basis, pts, v, w, prior=prior, noise=noise, prior_mean=prior_mean, ridge=ridge, basis_values=basis_values
    )


def decode(
    basis: Basis,
    points: np.ndarray,
    coefficients: np.ndarray,
    *,
    size: int | None = None,
    max_level: int | None = None,
    basis_values: np.ndarray | None = None,
) -> np.ndarray:
    """Values ``sum_{k < K'} c_k e_k(omega_i)`` at the points: the decoded mesh's vertices.

    Parameters
    ----------
    basis : the basis the coefficients are in, ``K`` elements.
    points : (V, 3) unit vectors (the map of the vertices; the faces stay the same).
    coefficients : (K,) or (K, m).
    size : keep the first ``K' <= K`` elements (the basis orders them by level, so they
        span a coarser basis); all by default.
    max_level : keep the elements of level at most this (a whole number of degrees, which
        keeps the truncation rotation-invariant for spherical harmonics); not with ``size``.
    basis_values : (V, K) precomputed ``basis.evaluate(points)``.

    Returns
    -------
    (V,) or (V, m) values.

    Notes
    -----
    Truncating coefficients fitted with ``K`` elements equals fitting with ``K'`` only
    when the Gram matrix is diagonal (exact quadrature); with spherical weights it is
    close to the identity, so the two agree to the quadrature error.
    """
    pts = as_unit_points(points)
    K = basis.size
    c = as_array(coefficients, "coefficients")
    if c.ndim not in (1, 2) or c.shape[0] != K:
        raise InputError(
            f"coefficients must have {K} rows for {basis.describe()} (shape (K,) or (K, m)), got {c.shape}"
        )
    if size is not None and max_level is not None:
        raise InputError("give size or max_level, not both")
    keep = K
    if size is not None:
        keep = _int_input(size, "size", 1, K)
    elif max_level is not None:
        lv = _int_input(max_level, "max_level", 0, None)
        keep = int(np.count_nonzero(np.asarray(basis.levels) <= lv))
        if keep == 0:
            raise InputError(f"no element of {basis.describe()} has level <= {lv}")
    E = _basis_values(basis, pts, basis_values)
    return E[:, :keep] @ c[:keep]


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed over the area of a triangle mesh, ``(n, 3)``.

    A face is drawn with probability proportional to its area, then a uniform point of it
    (barycentric coordinates ``(1 - sqrt(r1), sqrt(r1) (1 - r2), sqrt(r1) r2)``), from
    ``numpy.random.default_rng(seed)``.
    """
    v = as_points(vertices, "vertices")
    f = as_faces(faces, len(v))
    n = _int_input(n, "n", 1, None)
    rng = np.random.default_rng(seed)
    area = face_areas(v, f)
    cdf = np.cumsum(area)
    if not cdf[-1] > 0:
        raise InputError("the mesh has zero area; it cannot be sampled")
    idx = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(f) - 1)
    r1 = np.sqrt(rng.random(n))
    r2 = rng.random(n)
    a, b, c = (v[f[idx, i]] for i in range(3))
    return (1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b + (r1 * r2)[:, None] * c


@dataclass(frozen=True)
class ReconstructionError:
    """How far a reconstructed mesh is from the original, relative to its bounding-box diagonal.

    Attributes
    ----------
    rms : root-mean-square distance between corresponding vertices.
    chamfer : symmetric mean surface distance, ``(d(A -> B) + d(B -> A)) / 2``, each the
        mean over area-uniform samples of one surface of the distance to the other.
    hausdorff : the largest sampled distance in either direction.
    diagonal : the bounding-box diagonal of the original mesh (the unit of the others).
    """

    rms: float
    chamfer: float
    hausdorff: float
    diagonal: float

    def as_dict(self) -> dict:
        """The errors as a plain dict."""
        return asdict(self)


def reconstruction_error(
    vertices: np.ndarray,
    faces: np.ndarray,
    reconstructed: np.ndarray,
    *,
    n_samples: int = 20000,
    seed: int = 0,
) -> ReconstructionError:
    """Compare a reconstructed mesh (same faces) with the original.

    Parameters
    ----------
    vertices : (V, 3) original positions; faces : (F, 3).
    reconstructed : (V, 3) decoded positions of the same vertices.
    n_samples : area-uniform samples drawn on each surface (:func:`sample_surface`).
    seed : seed of the samples (``seed`` on the original, ``seed + 1`` on the reconstruction).

    Returns
    -------
    ReconstructionError, every distance divided by the original's bounding-box diagonal.
    """
    import igl

    v = as_points(vertices, "vertices")
    f = as_faces(faces, len(v))
    r = as_array(reconstructed, "reconstructed", shape=v.shape)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if not diag > 0:
        raise InputError("the original mesh has a zero bounding box; relative errors are undefined")
    rms = float(np.sqrt(np.mean(np.sum((v - r) ** 2, axis=1))))
    fc = np.ascontiguousarray(f)
    d_ab = np.sqrt(igl.point_mesh_squared_distance(sample_surface(v, f, n_samples, seed), r, fc)[0])
    # A reconstruction collapsed to zero area (degree 0 alone) is measured by its vertices.
    samples_r = sample_surface(r, f, n_samples, seed + 1) if face_areas(r, f).sum() > 0 else r
    d_ba = np.sqrt(igl.point_mesh_squared_distance(samples_r, v, fc)[0])
    return ReconstructionError(
        rms=rms / diag,
        chamfer=float(0.5 * (d_ab.mean() + d_ba.mean())) / diag,
        hausdorff=float(max(d_ab.max(), d_ba.max())) / diag,
        diagonal=diag,
    )


# -- helpers --------------------------------------------------------------------------------


def _basis_values(basis: Basis, points: np.ndarray, basis_values: np.ndarray | None) -> np.ndarray:
    if basis_values is None:
        return np.asarray(basis.evaluate(points), dtype=np.float64)
    return as_array(basis_values, "basis_values", shape=(len(points), basis.size))


def _int_input(value, name: str, low: int, high: int | None) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        raise InputError(f"{name} must lie in [{low}, {'inf' if high is None else high}], got {value!r}")
    return int(value)


def _cholesky_solve(gram: np.ndarray, rhs: np.ndarray, basis: Basis, n: int) -> np.ndarray:
    """Solve the normal equations, raising :class:`NumericalError` with the fixes if singular.

    The Cholesky factor (numpy's) decides whether the Gram matrix is positive definite
    and well conditioned; the solve is numpy's too. scipy's LAPACK runs on a second
    OpenBLAS whose threads, right after a product in numpy's, can stall for tens of
    milliseconds on a machine with few cores.
    """
    fix = (
        f"{n} points do not determine the {gram.shape[0]} coefficients of {basis.describe()}: use fewer "
        "coefficients, a finer mesh, a prior (prior=eigenvalues, noise=sigma^2), or ridge > 0"
    )
    try:
        factor = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        raise NumericalError(f"the Gram matrix is singular; {fix}") from None
    d = np.abs(np.diag(factor))
    if not np.all(np.isfinite(d)) or (d.min() / d.max()) ** 2 < GRAM_RCOND:
        raise NumericalError(f"the Gram matrix is numerically singular; {fix}")
    return np.linalg.solve(gram, rhs)
