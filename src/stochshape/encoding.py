"""Encoding a mesh in a basis and decoding it back.

A mesh mapped to the sphere (``points[i] = omega_i`` for vertex ``v_i``) defines a shape
function ``s`` with ``s(omega_i) = v_i``. Its coefficients in an orthonormal basis
``{e_k}`` of ``L^2(S^2)`` are found by weighted least squares over the vertices
(:mod:`stochshape.leastsquares`),

    c = argmin_c sum_i w_i |sum_k E[i, k] c_k - v_i|^2,   E[i, k] = e_k(omega_i).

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

How far a decoded mesh lies from the original is measured by :mod:`stochshape.metrics`.
"""

from __future__ import annotations

import math

import numpy as np

from .basis import Basis
from .errors import InputError
from .geometry import face_areas, solid_angles, spread_to_vertices
from .leastsquares import fit_coefficients
from .validation import as_array, as_faces, as_points

__all__ = ["WEIGHTINGS", "vertex_weights", "lumped_weights", "encode_mesh", "decode"]

#: The named weightings of :func:`vertex_weights`.
WEIGHTINGS: tuple[str, ...] = ("sphere", "mesh", "uniform")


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
    return lumped_weights(f, area, len(pts))


def lumped_weights(faces: np.ndarray, face_areas: np.ndarray, n_vertices: int) -> np.ndarray:
    """A third of the ``face_areas (F,)`` around each vertex, normalised to a total of ``4 pi``.

    The last step of :func:`vertex_weights`, for arrays checked already (``faces (F, 3)``
    int64 indices below ``n_vertices``), such as a
    :class:`~stochshape.parameterisation.SphericalMap`'s cached solid angles.
    """
    w = spread_to_vertices(faces, face_areas, n_vertices)
    total = w.sum()
    if not total > 0:
        raise InputError("the triangles have zero total area; the weights cannot be normalised")
    return w * (4.0 * math.pi / total)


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
    prior, noise, prior_mean, ridge, basis_values : as in
        :func:`stochshape.leastsquares.fit_coefficients`.

    Returns
    -------
    (K, 3) coefficients, one column per coordinate.
    """
    v = as_points(vertices, "vertices")
    pts = basis._points(points)  # unit vectors, or points of the mesh for a basis on it
    if len(pts) != len(v):
        raise InputError(f"points must hold one unit vector per vertex ({len(v)}), got {len(pts)}")
    f = as_faces(faces, len(v))
    w = vertex_weights(pts, f, weights, v) if isinstance(weights, str) else weights
    return fit_coefficients(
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
    pts = basis._points(points)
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
    if basis_values is None:
        E = np.asarray(basis.evaluate(pts), dtype=np.float64)
    else:
        E = as_array(basis_values, "basis_values", shape=(len(pts), K))
    return E[:, :keep] @ c[:keep]


# -- helpers --------------------------------------------------------------------------------


def _int_input(value, name: str, low: int, high: int | None) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        raise InputError(f"{name} must lie in [{low}, {'inf' if high is None else high}], got {value!r}")
    return int(value)
