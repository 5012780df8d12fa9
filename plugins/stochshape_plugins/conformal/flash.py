"""The spherical conformal map of Choi, Lam & Lui (2015), "FLASH".

Steps, for a closed genus-0 mesh with outward-facing triangles:

1. choose the most regular face ``T*`` (the smallest ``sum_i |l_i / sum(l) - 1/3|`` over
   its edge lengths ``l``);
2. fix its corners at a plane triangle similar to it, ``(0, 0), (1, 0), (x3, y3)``, and
   solve the Laplace equation ``K z = 0`` of the mesh minus ``T*`` for every other vertex
   (one sparse SPD solve, two right-hand sides): a harmonic map into the big triangle;
3. centre ``z`` and rescale it by ``sqrt(S / N)``, ``N`` the mean edge length of ``T*`` in
   ``z`` and ``S`` that of the triangle nearest ``z = 0`` in the chart ``w = 1 / conj(z)``,
   so that the two poles are resolved alike;
4. inverse stereographic projection from the north pole, which puts ``T*`` there;
5. south-pole correction: in the chart ``P = (x + i y) / (1 + z)`` (projection from the
   south pole), keep the vertices nearest the south pole (a tenth of them) where they are
   and solve the linear Beltrami equation ``div(A_mu grad f) = 0`` for the rest, with
   ``mu`` the Beltrami coefficient of ``P`` relative to the mesh; this composes the map
   with the quasi-conformal map that cancels its distortion near ``T*`` (2-3x lower
   angle distortion). Triangle by triangle the Beltrami stiffness ``A_mu`` on the chart
   equals the cotangent stiffness of the mesh (see :mod:`.beltrami`), so the step is
   assembled as the mesh's own stiffness matrix with those vertices fixed at ``P``;
6. back to the sphere by the inverse of the south-pole projection.

Fallbacks (Choi et al., section 4): a singular or non-finite step-2 solve retries with
the graph Laplacian (Tutte's embedding, which cannot fold a triangle into the convex big
triangle in exact arithmetic); step 5 can be retried with five times as many fixed
vertices, or skipped. :func:`choi_maps` yields those maps in that order and the caller
keeps the first that does not fold, judged on the balanced map (:mod:`.pipeline`):
before balancing, triangles next to the poles can span so much of the sphere that a fold
count there means little.

Reference: P. T. Choi, K. C. Lam, L. M. Lui, "FLASH: Fast landmark aligned spherical
harmonic parameterization for genus-0 closed brain surfaces", SIAM J. Imaging Sci. 8(1)
(2015), 67-94, doi:10.1137/130950008.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from stochshape.errors import NumericalError

from .laplacian import dirichlet_solve, mesh_order, stiffness

#: Meshes with at least this many vertices are solved in the nested-dissection order of
#: :mod:`.ordering` (measured break-even against SuperLU's COLAMD order: about 4000).
ORDER_MIN_VERTICES = 4000

__all__ = ["choi_map", "choi_maps", "most_regular_face", "north_projection", "south_chart", "from_south_chart"]


def most_regular_face(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Index of the face minimising ``sum_i |l_i / (l_0 + l_1 + l_2) - 1/3|`` (ties within 1e-9: the first)."""
    p = vertices[faces]
    lengths = np.linalg.norm(p[:, [1, 2, 0]] - p, axis=2)
    score = np.abs(lengths / lengths.sum(axis=1, keepdims=True) - 1.0 / 3.0).sum(axis=1)
    # Scores equal up to rounding count as ties, so that a rigid motion or a scaling of the
    # mesh (which changes the rounding) does not change the choice.
    return int(np.flatnonzero(score <= score.min() + 1e-9)[0])


def north_projection(z: np.ndarray) -> np.ndarray:
    """Inverse stereographic projection from the north pole: ``(2x, 2y, |z|^2 - 1) / (1 + |z|^2)``.

    ``z = 0`` goes to the south pole ``(0, 0, -1)`` and ``|z| -> inf`` to the north pole.
    """
    r2 = np.abs(z) ** 2
    return np.stack([2 * z.real, 2 * z.imag, r2 - 1.0], axis=1) / (1.0 + r2)[:, None]


def south_chart(points: np.ndarray) -> np.ndarray:
    """Stereographic projection from the south pole, ``P = (x + i y) / (1 + z)``; the north pole goes to 0."""
    return (points[:, 0] + 1j * points[:, 1]) / (1.0 + points[:, 2])


def from_south_chart(p: np.ndarray) -> np.ndarray:
    """Inverse of :func:`south_chart`: ``(2 Re P, 2 Im P, 1 - |P|^2) / (1 + |P|^2)``."""
    r2 = np.abs(p) ** 2
    return np.stack([2 * p.real, 2 * p.imag, 1.0 - r2], axis=1) / (1.0 + r2)[:, None]


def _planar_triangle(vertices: np.ndarray, face: np.ndarray) -> np.ndarray:
    """Corners ``(0, 0), (1, 0), (x3, y3)`` of a plane triangle similar to ``face``, as complex numbers."""
    a, b, c = vertices[face]
    lab, lac = np.linalg.norm(b - a), np.linalg.norm(c - a)
    cos_a = np.dot(b - a, c - a) / (lab * lac)
    r = lac / lab
    return np.array([0.0, 1.0, r * cos_a + 1j * r * np.sqrt(max(1.0 - cos_a**2, 0.0))])


def choi_maps(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    laplacian: str = "cotan",
    south_fraction: float = 0.1,
    info: dict | None = None,
) -> Iterator[tuple[np.ndarray, int]]:
    """The maps of Choi's method, most conformal first: with the south-pole correction, then without.

    Parameters
    ----------
    vertices : (V, 3) positions (any position and scale); faces : (F, 3), outward-facing.
    laplacian : stiffness of the two Laplace solves (see :func:`.laplacian.stiffness`).
    south_fraction : fraction of the vertices held fixed in the south-pole correction.
    info : if given, filled with ``"laplacian"`` and ``"fallbacks"``.

    Yields
    ------
    (points, fixed) : (V, 3) unit vectors and the number of vertices the correction held
        (0 for the uncorrected map). In order: the correction with ``south_fraction`` of the
        vertices fixed, with five times as many (Choi et al.'s fallback; it helps on very
        coarse meshes), and the map of step 4 without correction; a correction whose solve is
        singular or not finite is left out. The caller stops at the first map it accepts, so
        only the maps it asks for are computed.

    Raises
    ------
    NumericalError
        If even the graph Laplacian gives no finite harmonic map.
    """
    info = {} if info is None else info
    info.setdefault("fallbacks", [])
    n = len(vertices)
    K = stiffness(vertices, faces, laplacian)
    # One elimination order for all solves; below ORDER_MIN_VERTICES SuperLU's own is as fast.
    order = mesh_order(vertices, faces) if n >= ORDER_MIN_VERTICES else None
    info["laplacian"] = laplacian

    star = most_regular_face(vertices, faces)
    corners = faces[star]
    target = _planar_triangle(vertices, corners)
    try:
        sol = dirichlet_solve(K, corners, np.c_[target.real, target.imag], order)
    except NumericalError:
        info["fallbacks"].append("uniform Laplacian for the big-triangle map")
        K = stiffness(vertices, faces, "uniform")
        sol = dirichlet_solve(K, corners, np.c_[target.real, target.imag], order)
    z = sol[:, 0] + 1j * sol[:, 1]
    z -= z.mean()

    # The disk (mesh minus T*) must be clockwise in z, so that the projection from the
    # north pole (orientation-reversing) leaves the sphere outward-facing.
    others = np.ones(len(faces), dtype=bool)
    others[star] = False
    zf = z[faces[others]]
    signed = ((zf[:, 1] - zf[:, 0]) * np.conj(zf[:, 2] - zf[:, 0])).imag  # > 0 for clockwise
    if signed.sum() < 0:
        z = np.conj(z)

    # Balance the resolution of the two poles. A vertex can sit exactly at z = 0 (on a
    # tiny mesh, the centroid of T*'s opposite vertex): its chart value 1 / conj(z) is then
    # infinite, which the finiteness checks handle, so the division is not warned about.
    zs = z[corners]
    north = np.mean(np.abs(zs - zs[[1, 2, 0]]))
    near = np.abs(z[faces]).sum(axis=1)
    near[star] = np.inf
    inner = faces[int(np.argmin(near))]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = 1.0 / np.conj(z[inner])
        south = np.mean(np.abs(w - w[[1, 2, 0]]))
    if np.isfinite(south) and south > 0 and north > 0:
        z *= np.sqrt(south / north)
    sphere = north_projection(z)

    # South-pole correction. P = south_chart(sphere) = 1 / conj(z), computed from z to
    # avoid the cancellation in 1 + z_3 near the south pole, where the fixed vertices are.
    by_height = np.argsort(sphere[:, 2], kind="stable")
    counts = dict.fromkeys(min(max(int(round(c * south_fraction * n)), 3), n - 3) for c in (1, 5))
    for count in counts:
        fixed = by_height[:count]
        with np.errstate(divide="ignore", invalid="ignore"):
            p = 1.0 / np.conj(z[fixed])
        corrected = None
        if np.all(np.isfinite(p)):
            try:
                q = dirichlet_solve(K, fixed, np.c_[p.real, p.imag], order)
                corrected = from_south_chart(q[:, 0] + 1j * q[:, 1])
            except NumericalError:
                pass
        if corrected is not None and np.all(np.isfinite(corrected)):
            yield corrected, count
        else:
            info["fallbacks"].append(
                f"south-pole correction with {count} fixed vertices failed (singular or not finite)"
            )
    yield sphere, 0


def choi_map(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    laplacian: str = "cotan",
    south_fraction: float = 0.1,
    info: dict | None = None,
) -> np.ndarray:
    """Map a closed genus-0 mesh with outward-facing triangles conformally onto the sphere.

    The first, most conformal map of :func:`choi_maps` (the south-pole correction when its
    solve succeeds); whether it folds is for the caller to check (:mod:`.pipeline` does,
    after balancing). ``info`` also gets ``"fixed"``, the vertices the correction held.
    """
    info = {} if info is None else info
    maps = choi_maps(vertices, faces, laplacian=laplacian, south_fraction=south_fraction, info=info)
    points, info["fixed"] = next(maps)
    return points
