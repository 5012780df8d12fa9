"""Built-in shapes, made in code: a sphere, an ellipsoid, a torus and a smooth bumpy blob.

Each builder returns ``(vertices (V, 3) float64, faces (F, 3) int64)`` with outward
normals. :func:`builtin` looks one up by name, as the command line's ``builtin:NAME``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .errors import InvalidParameterError
from .validation import int_parameter, real_parameter

__all__ = ["sphere", "ellipsoid", "torus", "blob", "builtin", "BUILTIN_SHAPES"]

Mesh = tuple[np.ndarray, np.ndarray]


#: The regular icosahedron: 12 vertices on the axes' golden rectangles, 20 outward faces.
_PHI = (1.0 + 5.0**0.5) / 2.0
_ICOSAHEDRON_VERTICES = np.array(
    [[-1, _PHI, 0], [1, _PHI, 0], [-1, -_PHI, 0], [1, -_PHI, 0], [0, -1, _PHI], [0, 1, _PHI],
     [0, -1, -_PHI], [0, 1, -_PHI], [_PHI, 0, -1], [_PHI, 0, 1], [-_PHI, 0, -1], [-_PHI, 0, 1]]
)
_ICOSAHEDRON_FACES = np.array(
    [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
     [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
     [8, 6, 7], [9, 8, 1]]
)


def _subdivide(vertices: np.ndarray, faces: np.ndarray) -> Mesh:
    """Split each triangle into four at its edge midpoints, pushed onto the unit sphere."""
    F = len(faces)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = vertices[unique].sum(axis=1)
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    m01, m12, m20 = (len(vertices) + inverse.reshape(3, F)).reshape(3, F)
    a, b, c = faces.T
    new = np.concatenate([np.stack(t, axis=1) for t in ((a, m01, m20), (b, m12, m01), (c, m20, m12), (m01, m12, m20))])
    return np.vstack([vertices, mid]), new


def sphere(subdivisions: int = 4) -> Mesh:
    """The unit icosphere: ``10 * 4**subdivisions + 2`` vertices (2562 for 4), outward faces."""
    subdivisions = int_parameter(subdivisions, "subdivisions", low=0, high=7)
    v = _ICOSAHEDRON_VERTICES / np.linalg.norm(_ICOSAHEDRON_VERTICES, axis=1, keepdims=True)
    f = _ICOSAHEDRON_FACES.astype(np.int64)
    for _ in range(subdivisions):
        v, f = _subdivide(v, f)
    return np.ascontiguousarray(v, dtype=np.float64), f.astype(np.int64)


def ellipsoid(axes: tuple[float, float, float] = (1.2, 0.9, 0.6), subdivisions: int = 4) -> Mesh:
    """An axis-aligned ellipsoid with semi-axes ``axes``, a scaled icosphere."""
    if isinstance(axes, (str, bytes)) or np.ndim(axes) != 1 or len(axes) != 3:
        raise InvalidParameterError(
            f"axes must be three semi-axis lengths, e.g. (1.2, 0.9, 0.6), got {axes!r}"
            + (" (the subdivisions are the second argument: ellipsoid(subdivisions=...))" if np.ndim(axes) == 0 else "")
        )
    a = np.array([real_parameter(x, "axes", low=0.0, low_open=True) for x in axes])
    v, f = sphere(subdivisions)
    return v * a, f


def torus(major_radius: float = 1.0, minor_radius: float = 0.4, sections: int = 48) -> Mesh:
    """A torus around the z axis (genus 1)."""
    R = real_parameter(major_radius, "major_radius", low=0.0, low_open=True)
    r = real_parameter(minor_radius, "minor_radius", low=0.0, high=R, low_open=True, high_open=True)
    n = int_parameter(sections, "sections", low=3)
    m = max(n // 2, 3)
    u = 2.0 * np.pi * np.arange(n) / n  # around the z axis
    w = 2.0 * np.pi * np.arange(m) / m  # around the tube
    ring = R + r * np.cos(w)
    v = np.stack(
        [np.outer(np.cos(u), ring), np.outer(np.sin(u), ring), np.broadcast_to(r * np.sin(w), (n, m))], axis=-1
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, ((i + 1) % n) * m + j  # a quad (a, b, c, d), counter-clockwise seen from outside
    c, d = ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.ascontiguousarray(v), f.astype(np.int64)


def blob(subdivisions: int = 4, amplitude: float = 0.15) -> Mesh:
    """A smooth, star-shaped bumpy blob: the icosphere with radius ``1 + amplitude * h(omega)``.

    ``h`` is a fixed combination of a few low-degree harmonic-like polynomials, so the
    surface is smooth and its radial projection is bijective.
    """
    amp = real_parameter(amplitude, "amplitude", low=0.0, high=0.5)
    v, f = sphere(subdivisions)
    x, y, z = v.T
    h = 0.9 * x * y + 0.7 * (3 * z**2 - 1) / 2 + 0.6 * x * (5 * z**2 - 1) + 0.5 * (x**2 - y**2) * z * 3
    return v * (1.0 + amp * h)[:, None], f


#: Builders by name.
BUILTIN_SHAPES: dict[str, Callable[[], Mesh]] = {
    "sphere": sphere,
    "ellipsoid": ellipsoid,
    "torus": torus,
    "blob": blob,
}


def builtin(name: str) -> Mesh:
    """The built-in shape ``name`` with its default parameters."""
    if name not in BUILTIN_SHAPES:
        raise InvalidParameterError(
            f"no built-in shape named {name!r}; available: {', '.join(sorted(BUILTIN_SHAPES))}"
        )
    return BUILTIN_SHAPES[name]()
