"""Local untangling of the few folded triangles of a spherical map, verified.

A conformal map built with cotangent weights can fold a handful of triangles where the
weights turn negative (near-degenerate triangles). :func:`untangle` re-embeds a small
neighbourhood of those triangles and leaves every other vertex where it is:

1. the *patch* is every vertex within ``r`` edges of a folded triangle; each connected
   part of it is handled alone, with the ring of vertices around it held fixed;
2. the part and its ring are put in the gnomonic chart of the sphere at their mean
   direction (central projection onto the tangent plane). Gnomonic projection maps great
   circles to straight lines, so a chord triangle is positively oriented on the sphere
   exactly when its image is counter-clockwise in the chart;
3. the part's vertices are placed by the discrete harmonic map with positive edge weights
   (:func:`.laplacian.positive_stiffness`) and the ring's chart positions as boundary
   values. With positive weights and a convex boundary that map cannot fold a triangle
   (Floater 2003); the ring is only nearly convex, so the result is checked;
4. back on the sphere, every triangle of the mesh is tested; the repair is accepted only if
   none folds, otherwise the patch is doubled (``r = 1, 2, 4, ...``) up to a limit.

The guarantee is the verification: a map returned by :func:`untangle` has no folded
triangle by the same test as the quality report. Folds among triangles too small to orient
(crowding, :mod:`.folds`) are not what this repairs.

Reference: M. S. Floater, "One-to-one piecewise linear mappings over triangulations",
Math. Comp. 72 (2003) 685-696.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from stochshape.errors import NumericalError
from stochshape.geometry import solid_angles

from .laplacian import dirichlet_solve

__all__ = ["untangle", "vertex_adjacency"]


def vertex_adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """The symmetric ``(V, V)`` 0/1 adjacency matrix of the mesh's edges (int32, so products count)."""
    i = faces.ravel()
    j = faces[:, [1, 2, 0]].ravel()
    A = sp.coo_matrix((np.ones(len(i), dtype=np.int32), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    return ((A + A.T) > 0).astype(np.int32).tocsr()


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing the unit vector ``n`` to a right-handed orthonormal frame."""
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    e1 = np.cross(n, axis)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _re_embed(points: np.ndarray, free: np.ndarray, ring: np.ndarray, stiffness: sp.csr_matrix,
              min_cos: float) -> np.ndarray | None:
    """New positions of ``free`` (harmonic in the gnomonic chart, ``ring`` fixed), or ``None``."""
    local = np.r_[free, ring]
    n = points[local].sum(axis=0)
    n /= np.linalg.norm(n)
    if (points[local] @ n).min() < min_cos:  # the patch spans too much of the sphere for one chart
        return None
    e1, e2 = _tangent_basis(n)
    rp = points[ring]
    chart = np.c_[rp @ e1, rp @ e2] / (rp @ n)[:, None]
    try:
        uv = dirichlet_solve(stiffness[local][:, local], np.arange(len(free), len(local)), chart)
    except NumericalError:
        return None
    q = n + uv[: len(free), :1] * e1 + uv[: len(free), 1:] * e2
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def untangle(
    points: np.ndarray,
    faces: np.ndarray,
    stiffness: sp.csr_matrix,
    *,
    max_rings: int = 8,
    max_fraction: float = 0.2,
    min_cos: float = 0.05,
) -> tuple[np.ndarray, int] | None:
    """Re-embed the neighbourhoods of the folded triangles of a spherical map (see the module docstring).

    Parameters
    ----------
    points : (V, 3) unit vectors.
    faces : (F, 3) outward-facing triangles; a triangle folds when its solid angle is ``<= 0``.
    stiffness : (V, V) stiffness matrix with positive edge weights
        (:func:`.laplacian.positive_stiffness`).
    max_rings : the widest patch tried, in edges from a folded triangle.
    max_fraction : give up when the patch holds more than this fraction of the vertices.
    min_cos : give up when a patch reaches further than ``arccos(min_cos)`` from its centre.

    Returns
    -------
    ``(points, rings)``: the repaired map, with no folded triangle, and the patch width that
    achieved it; or ``None`` when no patch up to the limits does (the input is unchanged).
    """
    n_vertices = len(points)
    folded = solid_angles(points, faces) <= 0
    if not folded.any():
        return points, 0
    adjacency = vertex_adjacency(faces, n_vertices)
    stiffness = sp.csr_matrix(stiffness)
    seed = np.zeros(n_vertices, dtype=bool)
    seed[faces[folded].ravel()] = True
    region = seed
    rings, grown = 1, 0
    while rings <= max_rings:
        for _ in range(rings - grown):
            region = region | (adjacency @ region.astype(np.int32) > 0)
        grown = rings
        if region.sum() > max_fraction * n_vertices:
            return None
        members = np.flatnonzero(region)
        n_parts, part = connected_components(adjacency[members][:, members], directed=False)
        out = points.copy()
        for k in range(n_parts):
            free = members[part == k]
            touching = np.asarray(adjacency[free].sum(axis=0)).ravel() > 0
            ring = np.flatnonzero(touching & ~region)
            moved = _re_embed(points, free, ring, stiffness, min_cos) if len(ring) >= 3 else None
            if moved is None:
                return None
            out[free] = moved
        if not np.any(solid_angles(out, faces) <= 0):
            return out, rings
        rings *= 2
    return None
