"""Fixed test inputs shared by the checks: points, shapes and grids."""

from __future__ import annotations

import numpy as np

from ..shapes import blob, ellipsoid, sphere


def random_unit_points(n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniform on the sphere, from a fixed seed."""
    p = np.random.default_rng(seed).standard_normal((n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def small_shapes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Small closed genus-0 star-shaped meshes (642 vertices each)."""
    return {"sphere": sphere(3), "ellipsoid": ellipsoid(subdivisions=3), "blob": blob(subdivisions=3)}


def domain_mesh() -> tuple[np.ndarray, np.ndarray]:
    """The mesh a basis on the domain ``"mesh"`` is bound to in the checks: the 642-vertex blob."""
    return blob(subdivisions=3)


def random_domain_points(basis, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points of a basis' domain: uniform on the sphere, or on the surface of the mesh it is bound to.

    On a mesh: a random point (uniform barycentric coordinates) of a random triangle each.
    """
    if basis.domain == "sphere":
        return random_unit_points(n, seed)
    v, f = basis.quadrature()[0], domain_mesh()[1]
    rng = np.random.default_rng(seed)
    tri = v[f[rng.integers(0, len(f), n)]]
    a, b = rng.random((2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    return tri[:, 0] + a * (tri[:, 1] - tri[:, 0]) + b * (tri[:, 2] - tri[:, 0])


def rigid_motion(vertices: np.ndarray, scale: float = 2.5, seed: int = 1) -> np.ndarray:
    """The vertices rotated, scaled and translated by a fixed random similarity."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return scale * vertices @ q.T + rng.standard_normal(3)


def holed_sphere(holes: int = 1, subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The icosphere with ``holes`` round holes cut in it (an open genus-0 surface), made in code.

    The holes are caps of angular radius 0.3 around the first ``holes`` of the six
    directions ``+-x, +-y, +-z``; their faces are removed and the vertices only they used
    are dropped, so the mesh has ``holes`` boundary loops and no unreferenced vertex.
    """
    if not 1 <= holes <= 6:
        raise ValueError(f"holes must lie in [1, 6], got {holes}")
    v, f = sphere(subdivisions)
    axes = np.vstack([np.eye(3), -np.eye(3)])[[2, 5, 0, 3, 1, 4]][:holes]
    centres = v[f].mean(axis=1)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    cut = (centres @ axes.T > np.cos(0.3)).any(axis=1)
    f = f[~cut]
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    renumber = np.cumsum(used) - 1
    return v[used], renumber[f]
