"""Built-in shapes, made in code: a sphere, an ellipsoid, a torus and a smooth bumpy blob.

Each builder returns ``(vertices (V, 3) float64, faces (F, 3) int64)`` with outward
normals. :func:`builtin` looks one up by name, as the command line's ``builtin:NAME``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh.creation

from .errors import InvalidParameterError
from .validation import int_parameter, real_parameter

__all__ = ["sphere", "ellipsoid", "torus", "blob", "builtin", "BUILTIN_SHAPES"]

Mesh = tuple[np.ndarray, np.ndarray]


def sphere(subdivisions: int = 4) -> Mesh:
    """The unit icosphere: ``10 * 4**subdivisions + 2`` vertices (2562 for 4)."""
    subdivisions = int_parameter(subdivisions, "subdivisions", low=0, high=7)
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def ellipsoid(axes: tuple[float, float, float] = (1.2, 0.9, 0.6), subdivisions: int = 4) -> Mesh:
    """An axis-aligned ellipsoid with semi-axes ``axes``, a scaled icosphere."""
    a = np.array([real_parameter(x, "axes", low=0.0, low_open=True) for x in axes])
    if a.shape != (3,):
        raise InvalidParameterError(f"axes must be three semi-axis lengths, got {axes!r}")
    v, f = sphere(subdivisions)
    return v * a, f


def torus(major_radius: float = 1.0, minor_radius: float = 0.4, sections: int = 48) -> Mesh:
    """A torus around the z axis (genus 1)."""
    R = real_parameter(major_radius, "major_radius", low=0.0, low_open=True)
    r = real_parameter(minor_radius, "minor_radius", low=0.0, high=R, low_open=True, high_open=True)
    n = int_parameter(sections, "sections", low=3)
    mesh = trimesh.creation.torus(R, r, major_sections=n, minor_sections=max(n // 2, 3))
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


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
