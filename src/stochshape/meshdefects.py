"""The defects no mesh may have: the checks every :class:`~stochshape.mesh.Mesh` passes, and their repair.

A mesh read from a file and one made from arrays pass the same checks, here: finite
coordinates (:class:`NonFiniteVertexError`), faces indexing existing vertices
(:class:`FaceIndexError`), no degenerate or repeated faces and no unused vertices
(:class:`DegenerateMeshError`), and no two vertices at one position
(:class:`DuplicateVertexError`). :func:`repair_mesh` fixes each of them. Topology
(holes, genus, manifoldness) is measured by :mod:`stochshape.meshcheck`, for the methods
that need it.

The checks need numpy only (scipy is loaded when duplicate vertices are merged), so a mesh
is checked in a few milliseconds at scan size and a built-in shape loads no other library.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InputError, MeshError
from .geometry import unit_scale
from .validation import as_faces, as_vertices

__all__ = [
    "NonFiniteVertexError",
    "FaceIndexError",
    "DegenerateMeshError",
    "DuplicateVertexError",
    "checked_arrays",
    "require_no_defects",
    "repair_mesh",
]


class NonFiniteVertexError(MeshError):
    """A vertex coordinate is NaN or infinite."""


class FaceIndexError(MeshError):
    """The faces array is malformed or indexes vertices that do not exist."""


class DegenerateMeshError(MeshError):
    """Faces with a repeated vertex or zero area, or vertices used by no face."""


class DuplicateVertexError(MeshError):
    """Distinct vertices at the same position (a seam that was never merged)."""


def _repeated_index(f: np.ndarray) -> np.ndarray:
    """``(F,)`` faces that use one vertex twice."""
    return (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])


def _degenerate(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``(F,)`` faces with a repeated vertex, or twice the area at most ``1e-12`` times the squared longest edge.

    Column by column (coordinates gathered once each, no ``(F, 3)`` temporaries): a seventh of
    the time of ``numpy.cross`` and ``numpy.linalg.norm`` on a 35k-vertex mesh.
    """
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    i, j, k = f[:, 0], f[:, 1], f[:, 2]
    ux, uy, uz = x[j] - x[i], y[j] - y[i], z[j] - z[i]
    wx, wy, wz = x[k] - x[i], y[k] - y[i], z[k] - z[i]
    cx, cy, cz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    double_area = np.sqrt(cx * cx + cy * cy + cz * cz)
    ex, ey, ez = wx - ux, wy - uy, wz - uz
    longest2 = np.maximum(np.maximum(ux * ux + uy * uy + uz * uz, wx * wx + wy * wy + wz * wz),
                          ex * ex + ey * ey + ez * ez)
    return _repeated_index(f) | (double_area <= 1e-12 * longest2)


def _duplicate_face_mask(f: np.ndarray) -> np.ndarray:
    """``(F,)`` faces over the same three vertices as an earlier face."""
    mask = np.zeros(len(f), dtype=bool)
    if len(f) < 2:
        return mask
    s = np.sort(f, axis=1)
    n = int(s[:, 2].max()) + 1
    if n < 2_000_000:  # n**3 fits in int64: one integer key per face, sorted stably (earlier faces first)
        keys = (s[:, 0] * n + s[:, 1]) * n + s[:, 2]
        order = np.argsort(keys, kind="stable")
        sk = keys[order]
        mask[order[1:][sk[1:] == sk[:-1]]] = True
        return mask
    _, first = np.unique(s, axis=0, return_index=True)
    mask[:] = True
    mask[first] = False
    return mask


def _near_pairs(points: np.ndarray, radius: float) -> np.ndarray:
    """``(P, 2)`` index pairs ``i < j`` of points at most ``radius`` apart, with numpy only.

    The points are sorted along one generic direction, along which two points within
    ``radius`` are within ``radius`` too (plus a rounding allowance): only the points in
    that window are compared, so the cost is one sort for a mesh without duplicates.
    """
    n = len(points)
    if n < 2:
        return np.empty((0, 2), dtype=np.int64)
    centred = points - 0.5 * (points.max(axis=0) + points.min(axis=0))
    direction = np.array([1.0, 2.0**0.5, 3.0**0.5]) / 6.0**0.5  # no mesh's grid lies along it
    along = centred @ direction
    order = np.argsort(along, kind="stable")
    s = along[order]
    window = radius + 1e-14 * float(np.abs(centred).max())  # the rounding of the centring and the projection
    ends = np.searchsorted(s, s + window, side="right")
    counts = ends - np.arange(n) - 1
    total = int(counts.sum())
    if total == 0:
        return np.empty((0, 2), dtype=np.int64)
    if total > 16 * n + 1_000_000:  # a crowd of coincident points: let a k-d tree list them
        from scipy.spatial import cKDTree

        return cKDTree(points).query_pairs(radius, output_type="ndarray").astype(np.int64)
    first = np.repeat(np.arange(n), counts)
    offset = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    i, j = order[first], order[first + offset + 1]
    d = points[i] - points[j]
    close = np.einsum("ij,ij->i", d, d) <= radius * radius
    pairs = np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1)[close]
    return pairs


def _duplicate_representatives(points: np.ndarray, tolerance: float) -> np.ndarray:
    """``(n,)`` for each point the smallest index within ``tolerance`` times the bounding-box diagonal (chained)."""
    rep = np.arange(len(points))
    if len(points) < 2:
        return rep
    diag = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    pairs = _near_pairs(points, max(tolerance, 0.0) * diag)
    if len(pairs) == 0:
        return rep
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    graph = sp.coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    _, label = connected_components(graph, directed=False)
    smallest = np.full(label.max() + 1, len(points))
    np.minimum.at(smallest, label, rep)
    return smallest[label]


def _count_duplicates(points: np.ndarray, tolerance: float) -> int:
    """How many points a merge within ``tolerance`` times the bounding-box diagonal would remove."""
    return int(np.count_nonzero(_duplicate_representatives(points, tolerance) != np.arange(len(points))))


def _faces(faces: Any, n_vertices: int) -> np.ndarray:
    try:
        return as_faces(faces, n_vertices)
    except InputError as exc:
        raise FaceIndexError(f"{exc}; drop those faces or fix the indexing (0-based)") from None


def checked_arrays(vertices: Any, faces: Any, source: str, fix: str) -> tuple[np.ndarray, np.ndarray]:
    """``(V, 3)`` float64 vertices and ``(F, 3)`` faces, NaN coordinates and bad indices refused naming ``fix``."""
    v = np.asarray(vertices)
    if v.ndim == 2 and v.shape[1] == 3 and np.issubdtype(v.dtype, np.floating):  # others: as_vertices names them
        finite = np.isfinite(v).all(axis=1)
        if not finite.all():
            bad = np.flatnonzero(~finite)
            raise NonFiniteVertexError(
                f"{source}: {bad.size} vertex/vertices have NaN or infinite coordinates (first: vertex "
                f"{int(bad[0])}, {v[bad[0]].tolist()}); {fix}, which drops them with their faces"
            )
    v = as_vertices(v)
    return v, _faces(faces, len(v))


def repair_mesh(
    vertices: np.ndarray, faces: np.ndarray, *, duplicate_tolerance: float = 1e-12
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Fix the defects :func:`describe_defects` refuses, and say what changed.

    In order: drop vertices with NaN or infinite coordinates and the faces that use them;
    merge vertices within ``duplicate_tolerance`` times the bounding-box diagonal of each
    other (onto the one of smallest index); drop degenerate faces, then faces repeating
    an earlier face's vertices; drop vertices no face uses. The remaining vertices keep
    their order.

    Returns
    -------
    vertices : (V', 3); faces : (F', 3), renumbered.
    changes : one line per step that changed something.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = _faces(faces, len(v))
    changes: list[str] = []
    finite = np.isfinite(v).all(axis=1)
    if not finite.all():
        keep = finite[f].all(axis=1)
        changes.append(
            f"dropped {int((~finite).sum())} vertex/vertices with NaN or infinite coordinates and the "
            f"{int((~keep).sum())} face(s) using them"
        )
        f = f[keep]
    rep = np.arange(len(v))
    rep[finite] = np.flatnonzero(finite)[_duplicate_representatives(v[finite], duplicate_tolerance)]
    merged = int(np.count_nonzero(rep != np.arange(len(v))))
    if merged:
        changes.append(
            f"merged {merged} duplicate vertex/vertices (within {duplicate_tolerance:g} of the bounding-box diagonal)"
        )
        f = rep[f]
    degenerate = _degenerate(v, f)
    if degenerate.any():
        changes.append(f"dropped {int(degenerate.sum())} degenerate face(s) (a repeated vertex or zero area)")
        f = f[~degenerate]
    duplicate = _duplicate_face_mask(f)
    if duplicate.any():
        changes.append(f"dropped {int(duplicate.sum())} face(s) repeating an earlier face's vertices")
        f = f[~duplicate]
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    dropped = int(np.count_nonzero(~used & finite & (rep == np.arange(len(v)))))
    if dropped:
        changes.append(f"dropped {dropped} vertex/vertices used by no face")
    if not used.all():
        renumber = np.cumsum(used) - 1
        v, f = v[used], renumber[f]
    if len(f) == 0:
        raise MeshError("nothing is left of the mesh after the repairs: every face was degenerate or duplicated")
    return np.ascontiguousarray(v), f, changes


def require_no_defects(
    vertices: np.ndarray, faces: np.ndarray, *, source: str, fix: str, duplicate_tolerance: float = 1e-12
) -> None:
    """Raise on the first defect of finite ``(V, 3)`` vertices and in-range ``(F, 3)`` faces.

    The checks every :class:`~stochshape.mesh.Mesh` passes when it is made (and so every
    mesh file loaded without repairs), in order: degenerate faces and faces repeating an
    earlier face's three vertices (:class:`DegenerateMeshError`), vertices used by no face
    (:class:`DegenerateMeshError`), and distinct vertices within ``duplicate_tolerance``
    times the bounding-box diagonal of each other (:class:`DuplicateVertexError`). Each
    message names ``source``, how many there are, the first one, and ``fix``.

    Cost is a sort of one integer key per face and a k-d tree over the vertices: about 5 ms
    for 3 000 vertices on a 2-core machine, a few times less than :func:`check_mesh`.
    """
    v, f = unit_scale(vertices), faces  # areas at a power-of-two scale: no underflow at 1e-150
    bad = np.flatnonzero(_degenerate(v, f))
    if bad.size:
        raise DegenerateMeshError(
            f"{source}: {bad.size} degenerate face(s), with a repeated vertex or zero area (first: face {int(bad[0])}, "
            f"vertices {f[bad[0]].tolist()}); {fix}, which drops them"
        )
    bad = np.flatnonzero(_duplicate_face_mask(f))
    if bad.size:
        raise DegenerateMeshError(
            f"{source}: {bad.size} face(s) repeat the three vertices of an earlier face (first: face {int(bad[0])}, "
            f"vertices {f[bad[0]].tolist()}); {fix}, which drops them"
        )
    bad = np.flatnonzero(np.bincount(f.ravel(), minlength=len(v)) == 0)
    if bad.size:
        raise DegenerateMeshError(
            f"{source}: {bad.size} vertex/vertices are used by no face (first: vertex {int(bad[0])}); {fix}, "
            "which drops them"
        )
    rep = _duplicate_representatives(v, duplicate_tolerance)
    bad = np.flatnonzero(rep != np.arange(len(v)))
    if bad.size:
        raise DuplicateVertexError(
            f"{source}: {bad.size} vertex/vertices lie at the position of another, within {duplicate_tolerance:g} of "
            f"the bounding-box diagonal (first: vertex {int(bad[0])} at vertex {int(rep[bad[0]])}); {fix}, which "
            "merges them"
        )
