"""Regions on the sphere for localised noise, and regions of a mesh turned into parameters.

:func:`region_weight` is the weight of :class:`~stochshape_plugins.local_covariances.Localised`
given by centres on the sphere, with a smooth fall-off (:func:`smooth_step`);
:func:`region_from_vertices` covers the mapped points of some mesh vertices by such
centres; :class:`VertexFieldWeight` turns one value per vertex into a weight function;
:func:`northern_cap` is an example weight for configs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from stochshape import SphericalMap
from stochshape.errors import InputError
from stochshape.validation import as_array, as_unit_points, real_parameter

__all__ = ["smooth_step", "region_weight", "region_from_vertices", "VertexFieldWeight", "northern_cap"]


def smooth_step(t: np.ndarray) -> np.ndarray:
    """A ``C^infinity`` step: 1 for ``t <= 0``, 0 for ``t >= 1``, and between them
    ``s(t) = g(1 - t) / (g(1 - t) + g(t))`` with ``g(x) = exp(-1 / x)``; ``s(t) + s(1 - t) = 1``.
    """
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        g1 = np.where(t < 1.0, np.exp(-1.0 / np.where(t < 1.0, 1.0 - t, 1.0)), 0.0)
        g0 = np.where(t > 0.0, np.exp(-1.0 / np.where(t > 0.0, t, 1.0)), 0.0)
    return g1 / (g1 + g0)


def region_weight(
    points: np.ndarray,
    centres: np.ndarray,
    *,
    radius: float,
    falloff: float,
    inside: float = 1.0,
    outside: float = 0.1,
) -> np.ndarray:
    """Weight of the regions around ``centres``: ``outside + (inside - outside) * u``.

    ``u = 1 - prod_c (1 - s((d_c - radius) / falloff))``, with ``d_c`` the geodesic distance
    (radians) from each point to centre ``c`` and ``s`` :func:`smooth_step`; ``u`` is 1
    within ``radius`` of some centre, 0 beyond ``radius + falloff`` of all, and smooth
    (``C^infinity``) for ``falloff > 0``; ``falloff = 0`` gives the indicator of the discs.

    Parameters
    ----------
    points : (n, 3) unit vectors; centres : (m, 3) unit vectors.

    Returns
    -------
    (n,) weights.
    """
    p = np.asarray(points, dtype=np.float64)
    c = np.asarray(centres, dtype=np.float64)
    d = np.arccos(np.clip(p @ c.T, -1.0, 1.0))  # (n, m)
    if falloff > 0:
        g = smooth_step((d - radius) / falloff)
    else:
        g = (d <= radius).astype(np.float64)
    u = 1.0 - np.prod(1.0 - g, axis=1)
    return outside + (inside - outside) * u


def region_from_vertices(
    smap: SphericalMap | np.ndarray,
    indices: np.ndarray,
    *,
    cover: float = 0.15,
    falloff: float | None = None,
    inside: float = 1.0,
    outside: float = 0.1,
) -> dict[str, Any]:
    """Parameters of :class:`Localised` whose region covers the mapped points of some mesh vertices.

    The selected vertices' points on the sphere are covered greedily by discs: the first
    uncovered point becomes a centre and every point within ``cover`` of it is covered,
    until none is left. ``radius`` is the largest distance from a selected point to its
    nearest centre (at most ``cover``), so the discs of that radius hold every selected
    point.

    Parameters
    ----------
    smap : the mesh's :class:`~stochshape.SphericalMap` (from the run's parameterisation),
        or its ``(V, 3)`` points.
    indices : vertex indices (or a boolean mask of length ``V``) of the region.
    cover : covering distance in radians, ``> 0``: smaller gives more, tighter centres.
    falloff : transition width in radians (``None``: half the radius).
    inside, outside : passed through (see :class:`Localised`).

    Returns
    -------
    ``{"centres": [[x, y, z], ...], "radius": r, "falloff": ..., "inside": ..., "outside": ...}``
    of plain Python numbers, ready for ``Localised(**params)`` or a config table.
    """
    pts = as_unit_points(smap.points if isinstance(smap, SphericalMap) else smap, "points")
    idx = np.asarray(indices)
    if idx.dtype == bool:
        if idx.shape != (pts.shape[0],):
            raise InputError(f"a boolean mask of vertices must have length {pts.shape[0]}, got shape {idx.shape}")
        idx = np.flatnonzero(idx)
    idx = idx.astype(np.int64, copy=False).ravel()
    if idx.size == 0:
        raise InputError("indices select no vertex; give at least one vertex of the region")
    if idx.min() < 0 or idx.max() >= pts.shape[0]:
        raise InputError(f"vertex indices must lie in [0, {pts.shape[0]}), got {idx.min()}..{idx.max()}")
    real_parameter(cover, "cover", low=0.0, high=math.pi, low_open=True)
    sel = pts[idx]
    cos_cover = math.cos(cover)
    uncovered = np.ones(sel.shape[0], dtype=bool)
    centres = []
    while uncovered.any():
        c = sel[int(np.argmax(uncovered))]
        centres.append(c)
        uncovered &= sel @ c < cos_cover
    cen = np.array(centres)
    nearest = np.arccos(np.clip((sel @ cen.T).max(axis=1), -1.0, 1.0))
    radius = max(float(nearest.max()), 1e-6)
    return {
        "centres": cen.tolist(),
        "radius": radius,
        "falloff": radius / 2.0 if falloff is None else float(falloff),
        "inside": float(inside),
        "outside": float(outside),
    }


class VertexFieldWeight:
    """A weight function from one value per mesh vertex: ``a(omega)`` is the value at the nearest mapped vertex.

    Parameters
    ----------
    points : (V, 3) the mesh's points on the sphere (``SphericalMap.points``), or the map.
    values : (V,) the weight at each vertex.

    The instance is a callable ``(n, 3) -> (n,)`` to pass as ``Localised(weight=...)`` (in
    Python; a config needs a ``"module:function"`` reference). It is piecewise constant on
    the spherical Voronoi cells of the mapped vertices.
    """

    def __init__(self, points: SphericalMap | np.ndarray, values: np.ndarray) -> None:
        import scipy.spatial

        pts = as_unit_points(points.points if isinstance(points, SphericalMap) else points, "points")
        self.values = as_array(values, "values", shape=(pts.shape[0],))
        self._tree = scipy.spatial.cKDTree(pts)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        _, nearest = self._tree.query(np.asarray(points, dtype=np.float64))
        return self.values[nearest]

    def __repr__(self) -> str:
        return f"VertexFieldWeight({self.values.size} vertices)"


def northern_cap(points: np.ndarray) -> np.ndarray:
    """An example weight for configs: 1 where ``z >= 1/2``, 0.1 where ``z <= 0``, smooth between.

    Use it as ``weight = "stochshape_plugins.regions:northern_cap"``.
    """
    z = np.asarray(points, dtype=np.float64)[:, 2]
    return 0.1 + 0.9 * smooth_step(1.0 - 2.0 * z)
