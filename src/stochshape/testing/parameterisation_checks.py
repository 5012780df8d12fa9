"""Contract checks of :class:`~stochshape.parameterisation.Parameterisation` implementations."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..mesh import Mesh
from ..parameterisation import UPDATE_RULES, SphericalMap
from ..quality import MapQuality
from .data import rigid_motion, small_shapes


def check_map_points(cls, params) -> None:
    """One unit vector per vertex, a quality report and a known update rule, on each small shape."""
    p = cls(**params)
    for name, (v, f) in small_shapes().items():
        m = p.fit(v, f)
        assert isinstance(m, SphericalMap), f"fit() must return a SphericalMap, got {type(m).__name__}"
        assert m.points.shape == v.shape, f"{name}: {m.points.shape[0]} points for {len(v)} vertices"
        assert m.domain == p.domain, f"{name}: the map's domain {m.domain!r} is not the parameterisation's {p.domain!r}"
        if p.domain == "mesh":  # the map of the mesh onto itself
            assert np.array_equal(m.points, v), f"{name}: a map of domain 'mesh' must keep the vertices as points"
            assert m.folding is None and m.update == "additive", f"{name}: the map of a mesh onto itself never folds"
        else:
            err = np.abs(np.linalg.norm(m.points, axis=1) - 1).max()
            assert err < 1e-12, f"{name}: points are off the unit sphere by {err:.3g}"
        assert isinstance(m.quality, MapQuality), f"quality must be a MapQuality, got {type(m.quality).__name__}"
        assert m.quality.n_faces == len(f), f"{name}: the quality report counts {m.quality.n_faces} faces of {len(f)}"
        assert m.update in UPDATE_RULES, f"unknown update rule {m.update!r}"
        if m.update == "radial":
            assert m.centre is not None and m.centre.shape == (3,), "the radial rule needs a (3,) centre"


def check_map_bijective_on_star_shapes(cls, params) -> None:
    """Closed genus-0 star-shaped meshes map bijectively (no flip, total solid angle 4 pi)."""
    p = cls(**params)
    for name, (v, f) in small_shapes().items():
        q = p.fit(v, f).quality
        assert q.bijective, f"{name}: map is not bijective ({q.n_flipped} flips, solid angle {q.solid_angle:.6f})"


def check_map_quality_invariance(cls, params) -> None:
    """The quality report does not change under a rigid motion and a scaling of the mesh."""
    p = cls(**params)
    v, f = small_shapes()["blob"]
    a = p.fit(v, f).quality.as_dict()
    b = p.fit(rigid_motion(v), f).quality.as_dict()
    for key, x in a.items():
        y = b[key]
        if isinstance(x, float) and math.isfinite(x):
            assert abs(x - y) <= 1e-6 * (1 + abs(x)), f"quality {key!r} changed from {x!r} to {y!r}"
        elif isinstance(x, float) and math.isnan(x):  # not measured (a map of the mesh onto itself)
            assert isinstance(y, float) and math.isnan(y), f"quality {key!r} changed from {x!r} to {y!r}"
        else:
            assert x == y, f"quality {key!r} changed from {x!r} to {y!r}"


def check_map_deterministic(cls, params) -> None:
    """Two fits of the same mesh give the same points."""
    p = cls(**params)
    v, f = small_shapes()["ellipsoid"]
    assert np.array_equal(p.fit(v, f).points, p.fit(v.copy(), f.copy()).points), "fit() is not deterministic"


def check_map_takes_a_mesh(cls, params) -> None:
    """``fit(mesh)`` with a :class:`~stochshape.mesh.Mesh` equals ``fit(vertices, faces)`` with its arrays."""
    p = cls(**params)
    mesh = Mesh(*small_shapes()["ellipsoid"])
    a, b = p.fit(mesh), p.fit(mesh.vertices, mesh.faces)
    assert np.array_equal(a.points, b.points), "fit(mesh) and fit(mesh.vertices, mesh.faces) give different points"


def check_map_bad_input(cls, params) -> None:
    """NaN vertices, wrongly shaped arrays and out-of-range faces raise InputError."""
    p = cls(**params)
    v, f = small_shapes()["sphere"]
    nan = v.copy()
    nan[7] = np.nan
    bad_faces = f.copy()
    bad_faces[0, 0] = len(v) + 5
    for args, what in [
        ((nan, f), "a NaN vertex"),
        ((v[:, :2], f), "(V, 2) vertices"),
        ((v, f[:, :2]), "(F, 2) faces"),
        ((v, bad_faces), "a face index out of range"),
    ]:
        try:
            p.fit(*args)
        except InputError as exc:
            assert str(exc)
        else:
            raise AssertionError(f"fit() with {what} did not raise InputError")


CHECKS = (
    check_map_points,
    check_map_bijective_on_star_shapes,
    check_map_quality_invariance,
    check_map_deterministic,
    check_map_takes_a_mesh,
    check_map_bad_input,
)
