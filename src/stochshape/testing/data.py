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


def rigid_motion(vertices: np.ndarray, scale: float = 2.5, seed: int = 1) -> np.ndarray:
    """The vertices rotated, scaled and translated by a fixed random similarity."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return scale * vertices @ q.T + rng.standard_normal(3)
