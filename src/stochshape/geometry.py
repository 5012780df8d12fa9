"""Small geometric helpers on triangle meshes and the sphere (formulas; compiled loops in :mod:`stochshape.speed`)."""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = [
    "row_norms",
    "bounds",
    "face_normals",
    "area_centroid",
    "normalised_copy",
    "face_areas",
    "vertex_areas",
    "spread_to_vertices",
    "corner_angles",
    "local_frames",
    "solid_angles",
    "triple_products",
    "count_folded",
    "signed_volume",
    "to_angles",
    "from_angles",
    "gauss_legendre_grid",
    "is_closed",
    "unit_scale",
]


def _corner_columns(points: np.ndarray, faces: np.ndarray) -> tuple[tuple[np.ndarray, ...], ...]:
    """The three corners of every triangle as coordinate columns: ``((ax, ay, az), (bx, ...), (cx, ...))``.

    Gathering and combining ``(F,)`` columns is several times faster than ``(F, 3)`` rows
    with ``numpy.cross`` on large meshes.
    """
    cols = [np.ascontiguousarray(points[:, k]) for k in range(3)]
    corners = np.ascontiguousarray(faces.T)
    return tuple(tuple(col.take(corner) for col in cols) for corner in corners)


def _cross(u: tuple[np.ndarray, ...], v: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _dot(u: tuple[np.ndarray, ...], v: tuple[np.ndarray, ...]) -> np.ndarray:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _triple(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...], c: tuple[np.ndarray, ...]) -> np.ndarray:
    """``a . (b x c)`` of coordinate columns, in place: the bits of ``_dot(a, _cross(b, c))``, in fewer passes."""
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = a, b, c
    det = by * cz
    det -= bz * cy
    det *= ax
    term = bz * cx
    term -= bx * cz
    term *= ay
    det += term
    np.multiply(bx, cy, out=term)
    term -= by * cx
    term *= az
    det += term
    return det


def row_norms(x: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row of ``x (n, 3)``, shape ``(n,)``.

    ``numpy.linalg.norm(x, axis=1)`` to rounding, several times faster on long arrays.
    """
    cols = (x[:, 0], x[:, 1], x[:, 2])
    return np.sqrt(_dot(cols, cols))


def bounds(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest coordinates of the rows of ``x (n, d)``: two ``(d,)`` arrays.

    ``numpy`` reduces a long ``(n, 3)`` array over its first axis about ten times more
    slowly than its contiguous columns, so the columns are reduced.
    """
    cols = np.ascontiguousarray(x.T)
    return cols.min(axis=1), cols.max(axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Un-normalised face normals ``(b - a) x (c - a)``, shape ``(F, 3)``; their norm is twice the area."""
    a, b, c = _corner_columns(vertices, faces)
    return np.stack(_cross([bb - aa for aa, bb in zip(a, b)], [cc - aa for aa, cc in zip(a, c)]), axis=1)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle of a mesh in space (``vertices (V, 3)``), shape ``(F,)``: ``|(b - a) x (c - a)| / 2``.

    Computed by a compiled loop (:func:`stochshape.speed.double_areas`).
    """
    from .speed import double_areas

    return 0.5 * double_areas(vertices, faces)


def area_centroid(
    vertices: np.ndarray, faces: np.ndarray, *, mass: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Area-weighted centroid ``(3,)`` of the surface and its total area.

    ``sum_f A_f (a + b + c) / 3 / sum_f A_f``: the vertices weighted by their lumped mass
    (:func:`vertex_areas`, or ``mass (V,)`` when it is known, e.g.
    :attr:`Mesh.vertex_areas <stochshape.mesh.Mesh.vertex_areas>`). The centroid is
    ``nan`` for a surface of zero area.
    """
    mass = vertex_areas(vertices, faces) if mass is None else mass
    total = float(mass.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        return mass @ vertices / total, total


def normalised_copy(
    vertices: np.ndarray, faces: np.ndarray, *, face_area: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh centred on its area-weighted centroid and scaled to unit area, safely for any scale.

    The vertices are first scaled by the power of two that brings the largest coordinate
    into ``[0.5, 1)`` (:func:`unit_scale`), which is exact (it changes no bit of the result)
    and keeps areas from overflowing or underflowing for coordinates anywhere in double range.

    ``face_area``, if given, is that of the scaled copy, known already
    (:attr:`Mesh.unit_face_areas <stochshape.mesh.Mesh.unit_face_areas>`).

    Returns
    -------
    x : (V, 3) the normalised vertices; face_area : (F,) the face areas of the scaled
    copy (proportional to the mesh's); vertex_area : (V,) its lumped vertex areas.
    """
    v = unit_scale(np.asarray(vertices, dtype=np.float64))
    face_area = face_areas(v, faces) if face_area is None else face_area
    vertex_area = spread_to_vertices(faces, face_area, len(v))
    x = (v - vertex_area @ v / vertex_area.sum()) / math.sqrt(face_area.sum())
    return x, face_area, vertex_area


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Lumped (barycentric) mass: a third of the area of the triangles around each vertex, ``(V,)``."""
    return spread_to_vertices(faces, face_areas(vertices, faces), len(vertices))


def spread_to_vertices(faces: np.ndarray, face_values: np.ndarray, n_vertices: int) -> np.ndarray:
    """A third of each face's value added to each of its corners: ``(n_vertices,)``.

    With face areas this is the lumped mass matrix; with solid angles, the spherical area
    each vertex of a spherical map stands for.
    """
    third = face_values / 3.0
    return sum(np.bincount(faces[:, i], weights=third, minlength=n_vertices) for i in range(3))


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle (radians) at each corner of each triangle, shape ``(F, 3)``."""
    p = vertices[faces]  # (F, 3 corners, 3 coords)
    out = np.empty(faces.shape, dtype=np.float64)
    for i in range(3):
        u = p[:, (i + 1) % 3] - p[:, i]
        v = p[:, (i + 2) % 3] - p[:, i]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        out[:, i] = np.arctan2(cross, np.einsum("ij,ij->i", u, v))
    return out


def local_frames(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each triangle in an isometric chart of its own plane: ``(F, 2, 2)``, columns ``b - a``, ``c - a``.

    The chart's x axis runs along ``b - a`` and its y axis is ``n x x`` for the face normal
    ``n``, so every non-degenerate triangle is counter-clockwise in it.
    """
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    e1, e2 = b - a, c - a
    n = face_normals(vertices, faces)
    x = e1 / np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
    y = np.cross(n, x)
    y /= np.maximum(np.linalg.norm(y, axis=1, keepdims=True), 1e-300)
    m = np.empty((len(faces), 2, 2))
    m[:, 0, 0] = np.einsum("ij,ij->i", e1, x)
    m[:, 1, 0] = np.einsum("ij,ij->i", e1, y)
    m[:, 0, 1] = np.einsum("ij,ij->i", e2, x)
    m[:, 1, 1] = np.einsum("ij,ij->i", e2, y)
    return m


def solid_angles(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed solid angle of each spherical triangle with vertices ``points[faces]`` (unit vectors).

    Van Oosterom & Strackee (1983): ``tan(Omega / 2) = det[a, b, c] / (1 + a.b + b.c + c.a)``;
    positive for counter-clockwise triangles seen from outside.
    """
    a, b, c = _corner_columns(points, faces)
    den = 1.0 + _dot(a, b) + _dot(b, c) + _dot(c, a)
    return 2.0 * np.arctan2(_triple(a, b, c), den)


#: How far :func:`triple_products` may lie from the ``det`` of :func:`solid_angles` for unit
#: vectors: both are within a few rounding errors (``2e-16`` each) of the exact value.
TRIPLE_PRODUCT_ERROR = 1e-14


def triple_products(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``det[a, b, c] = a . (b x c)`` of each triangle's corners ``points[faces]``, ``(F,)``.

    Six times the signed volume of the tetrahedron the triangle makes with the origin,
    computed by a compiled loop (:func:`stochshape.speed.six_volumes`); for unit vectors
    within :data:`TRIPLE_PRODUCT_ERROR` of the numerator of :func:`solid_angles`, whose sign
    is the triangle's orientation.
    """
    from .speed import six_volumes

    return six_volumes(points, faces)


def count_folded(points: np.ndarray, faces: np.ndarray) -> int:
    """How many spherical triangles ``points[faces]`` are reversed or degenerate (solid angle <= 0)."""
    return int(np.count_nonzero(solid_angles(points, faces) <= 0))


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by a closed mesh (positive for outward-facing normals)."""
    corners = _corner_columns(vertices - np.ascontiguousarray(vertices.T).mean(axis=1), faces)
    return float(_triple(*corners).sum() / 6.0)


def to_angles(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle ``theta in [0, pi]`` and azimuth ``phi in [0, 2 pi)`` of unit vectors ``(n, 3)``."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    theta = np.arctan2(np.hypot(x, y), z)
    phi = np.mod(np.arctan2(y, x), 2.0 * np.pi)
    return theta, phi


def from_angles(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` from polar angle ``theta`` and azimuth ``phi``."""
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)


@functools.lru_cache(maxsize=16)
def gauss_legendre_grid(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(Q, 3)`` and weights ``(Q,)`` exact for polynomials of degree ``2 degree + 1`` on the sphere.

    ``degree + 1`` Gauss–Legendre nodes in ``z = cos theta`` times ``2 degree + 2``
    equispaced azimuths; the weights sum to ``4 pi``. Products of two spherical harmonics
    of degree at most ``degree`` integrate exactly. The arrays are read-only, computed
    once per degree (the last few are kept).
    """
    z, wz = np.polynomial.legendre.leggauss(degree + 1)
    n_phi = 2 * degree + 2
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    s = np.sqrt(1.0 - z * z)
    pts = np.stack(
        [np.outer(s, np.cos(phi)), np.outer(s, np.sin(phi)), np.repeat(z[:, None], n_phi, axis=1)], axis=-1
    ).reshape(-1, 3)
    weights = np.repeat(wz * (2.0 * np.pi / n_phi), n_phi)
    pts.setflags(write=False)
    weights.setflags(write=False)
    return pts, weights


def is_closed(faces: np.ndarray, n_vertices: int) -> bool:
    """Every edge of the triangles is shared by exactly two of them (a surface without boundary)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges[:, 0] * n_vertices + edges[:, 1], return_counts=True)
    return bool(np.all(counts == 2))


def unit_scale(vertices: np.ndarray) -> np.ndarray:
    """``vertices`` scaled by the power of two that brings the largest coordinate into ``[0.5, 1)``.

    A power-of-two scaling is exact (it changes no bit of a coordinate's mantissa), so any
    measure relative to the mesh's size is the same on the copy, and there squared lengths
    and cross products neither overflow (coordinates near ``1e150``) nor underflow (near
    ``1e-150``).
    """
    largest = float(np.abs(vertices).max()) if vertices.size else 0.0
    if largest == 0.0 or not math.isfinite(largest):
        return vertices
    return np.ldexp(vertices, -math.frexp(largest)[1])
