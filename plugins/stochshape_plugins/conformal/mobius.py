"""Möbius balancing and rotational alignment of a spherical map.

A conformal map of a genus-0 surface onto the sphere is unique only up to the Möbius
transformations of the sphere (a 6-dimensional group: 3 rotations and 3 "boosts").
:func:`balance` removes the boosts as Baden, Crane & Kazhdan (2018) do: it moves the
map by the boost that puts the area-weighted centroid of the image at the origin.
:func:`align` then fixes the remaining rotation so that the sphere is turned like the
mesh, which makes the map equivariant under rotations of the mesh.

References
----------
A. Baden, K. Crane, M. Kazhdan, "Möbius registration", Computer Graphics Forum 37(5)
(SGP 2018), 211-220.
"""

from __future__ import annotations

import numpy as np

__all__ = ["boost", "balance", "align"]

#: The longest Gauss-Newton step ``|c|`` of :func:`balance` (a boost with ``|c| -> 1``
#: collapses the sphere onto a point).
MAX_STEP = 0.7


def boost(points: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The Möbius map ``x -> c + (1 - |c|^2) (x + c) / |x + c|^2`` of the unit sphere to itself.

    ``c`` is a point of the open unit ball; ``c = 0`` is the identity. To first order it
    moves ``x`` by ``2 (I - x x^T) c``.
    """
    y = points + c
    return c + (1.0 - c @ c) * y / np.einsum("ij,ij->i", y, y)[:, None]


def _face_centroids(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = points[faces[:, 0]] + points[faces[:, 1]] + points[faces[:, 2]]
    return p / np.sqrt(np.einsum("ij,ij->i", p, p))[:, None]


def balance(
    points: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iterations: int = 50,
) -> tuple[np.ndarray, int]:
    """Centre a spherical map by Möbius boosts (Baden, Crane & Kazhdan 2018).

    Gauss-Newton on ``c(x) = sum_T m_T p_T`` with ``p_T`` the normalised centroid of the
    image of face ``T`` and ``m_T`` its weight: the step ``c <- -(D^T D)^-1 D^T c`` with the
    Jacobian ``D = 2 sum_T m_T (I - p_T p_T^T)``, applied as :func:`boost`, repeated until
    ``|c| < tol``. Steps are capped at :data:`MAX_STEP` and halved until the centroid moves
    closer to the origin, so every iteration makes progress.

    Parameters
    ----------
    points : (V, 3) unit vectors; faces : (F, 3).
    weights : (F,) non-negative face weights (the mesh's face areas); normalised here.

    Returns
    -------
    points : (V, 3) balanced unit vectors.
    iterations : the number of boosts applied.
    """
    m = np.asarray(weights, dtype=np.float64)
    m = m / m.sum()
    x = np.asarray(points, dtype=np.float64)
    p = _face_centroids(x, faces)
    c = m @ p
    for it in range(max_iterations):
        size = np.linalg.norm(c)
        if size < tol:
            return x, it
        D = 2.0 * (np.eye(3) - (p * m[:, None]).T @ p)
        step = -np.linalg.lstsq(D, c, rcond=None)[0]  # D is symmetric: (D^T D)^-1 D^T c
        norm = np.linalg.norm(step)
        if norm > MAX_STEP:
            step *= MAX_STEP / norm
        for _ in range(40):  # backtrack until the centroid moves closer to the origin
            y = boost(x, step)
            y /= np.linalg.norm(y, axis=1, keepdims=True)
            q = _face_centroids(y, faces)
            c_new = m @ q
            if np.linalg.norm(c_new) < size:
                break
            step *= 0.5
        else:
            return x, it
        x, p, c = y, q, c_new
    return x, max_iterations


def align(points: np.ndarray, vertices: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rotate the sphere so that its points line up with the mesh's directions.

    Finds the rotation ``R`` (``det R = +1``) maximising ``sum_i w_i (R omega_i) . (v_i - c)``
    with ``c`` the weighted centroid (orthogonal Procrustes, Kabsch's solution), and returns
    ``omega_i R^T``. A rotation of the sphere keeps every measure of the map's quality; this
    one makes the map equivariant under rigid motions of the mesh.

    Parameters
    ----------
    points : (V, 3) unit vectors; vertices : (V, 3); weights : (V,) vertex areas.
    """
    w = np.asarray(weights, dtype=np.float64)
    centred = vertices - (w @ vertices) / w.sum()
    H = (points * w[:, None]).T @ centred  # sum_i w_i omega_i (v_i - c)^T
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return points @ R.T
