"""How good a map from a mesh to the sphere is: distortion, flips and bijectivity."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from .geometry import (
    TRIPLE_PRODUCT_ERROR,
    corner_angles,
    face_areas,
    is_closed,
    local_frames,
    signed_volume,
    solid_angles,
    triple_products,
    unit_scale,
)

__all__ = ["MapQuality", "map_quality", "orientation_report"]


@dataclass(frozen=True)
class MapQuality:
    """Quality report of a spherical map of a triangle mesh.

    Attributes
    ----------
    n_faces : number of triangles.
    n_flipped : spherical triangles whose orientation is opposite to the mesh's (or
        degenerate, zero solid angle).
    solid_angle : total signed solid angle of the spherical triangles (``4 pi`` for a map
        of degree one).
    bijective : ``True`` when no triangle is flipped and the total solid angle is ``4 pi``
        (to ``1e-6`` relative): the map is then a bijection of the closed surface onto the
        sphere.
    angle_mean, angle_sd, angle_p95 : mean of the absolute angle error per corner
        (spherical-chord triangle angle minus mesh angle), its standard deviation and
        95th percentile, in degrees.
    beltrami_mean : mean over faces of the Beltrami coefficient ``|mu| = (s1 - s2) / (s1 + s2)``
        of the affine map from the mesh triangle to its chord triangle (0 is conformal).
    area_log_mean : mean ``|log(a' / a)|`` of the normalised triangle areas (each area over
        the total), a measure of area distortion (0 is area-preserving).
    area_ratio_min : the smallest normalised area ratio ``a' / a``.
    area_log_mean_spherical : the same mean ``|log(a' / a)|`` with ``a'`` the true spherical
        area of each triangle (its solid angle, taken with the map's orientation) instead of
        its chord triangle's area; reversed triangles are left out of the mean.
    """

    n_faces: int
    n_flipped: int
    solid_angle: float
    bijective: bool
    angle_mean: float
    angle_sd: float
    angle_p95: float
    beltrami_mean: float
    area_log_mean: float
    area_ratio_min: float
    area_log_mean_spherical: float = math.nan

    def as_dict(self) -> dict:
        """The report as a plain dict (JSON- and TOML-friendly)."""
        return asdict(self)

    def summary(self) -> str:
        """One line for people: flips, bijectivity, angle and area distortion."""
        return (
            f"{self.n_flipped}/{self.n_faces} flipped triangles, "
            f"{'bijective' if self.bijective else 'not bijective'}, "
            f"angle error mean {self.angle_mean:.2f} deg (sd {self.angle_sd:.2f}, p95 {self.angle_p95:.2f}), "
            f"mean |mu| {self.beltrami_mean:.3f}, area mean |log ratio| {self.area_log_mean:.3f} "
            f"(min ratio {self.area_ratio_min:.2g}"
            # a map onto the mesh itself (intrinsic) has no spherical areas
            + (f"; spherical areas {self.area_log_mean_spherical:.3f})" if np.isfinite(self.area_log_mean_spherical)
               else ")")
        )


def map_quality(
    vertices: np.ndarray,
    faces: np.ndarray,
    points: np.ndarray,
    *,
    angles: Callable[[], np.ndarray] | None = None,
    mesh_areas: np.ndarray | None = None,
) -> MapQuality:
    """Measure the map ``vertices[i] -> points[i]`` of a triangle mesh to the unit sphere.

    Flips are counted against the map's own orientation (:func:`orientation_report`), so
    inward-wound meshes are measured against their own winding. Every quantity is
    invariant under rigid motions, reflections and uniform scaling of the mesh.

    Parameters
    ----------
    vertices : (V, 3) mesh vertices.
    faces : (F, 3) vertex indices.
    points : (V, 3) unit vectors, the image of each vertex.
    angles : gives the ``(F,)`` :func:`~stochshape.geometry.solid_angles` of ``points`` if
        they are known already (a :class:`~stochshape.parameterisation.SphericalMap`
        caches them); by default they are computed.
    mesh_areas : the ``(F,)`` face areas of the mesh at unit scale, if known
        (:attr:`Mesh.unit_face_areas <stochshape.mesh.Mesh.unit_face_areas>`).
    """
    vertices = unit_scale(np.asarray(vertices, dtype=np.float64))  # exact: nothing measured depends on the scale
    n_flipped, total, bijective = orientation_report(vertices, faces, points, angles=angles)

    d = np.degrees(np.abs(corner_angles(points, faces) - corner_angles(vertices, faces))).ravel()

    a0 = face_areas(vertices, faces) if mesh_areas is None else mesh_areas
    a1 = face_areas(points, faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (a1 / a1.sum()) / (a0 / a0.sum())
        log_ratio = np.abs(np.log(ratio))
    finite = np.isfinite(log_ratio)
    omega = solid_angles(points, faces) if angles is None else angles()
    omega = omega if omega.sum() >= 0 else -omega
    with np.errstate(divide="ignore", invalid="ignore"):
        log_sph = np.abs(np.log((omega / omega.sum()) / (a0 / a0.sum())))
    finite_sph = np.isfinite(log_sph)

    mu = _beltrami(vertices, faces, points)
    return MapQuality(
        n_faces=int(len(faces)),
        n_flipped=n_flipped,
        solid_angle=total,
        bijective=bool(bijective),
        angle_mean=float(d.mean()),
        angle_sd=float(d.std()),
        angle_p95=float(np.percentile(d, 95)),
        beltrami_mean=float(np.nanmean(mu)),
        area_log_mean=float(log_ratio[finite].mean()) if finite.any() else math.inf,
        area_ratio_min=float(np.nanmin(ratio)),
        area_log_mean_spherical=float(log_sph[finite_sph].mean()) if finite_sph.any() else math.inf,
    )


#: A lower bound on ``|Omega| / |det[a, b, c]|`` for a spherical triangle of unit vectors
#: (below ``2 atan(1/4) = 0.4900``, see :func:`orientation_report`).
SOLID_ANGLE_PER_DET = 0.48


def orientation_report(
    vertices: np.ndarray,
    faces: np.ndarray,
    points: np.ndarray,
    *,
    exact_total: bool = True,
    angles: Callable[[], np.ndarray] | None = None,
) -> tuple[int, float | None, bool]:
    """Flipped triangles, total solid angle and bijectivity of a spherical map (cheap).

    The map's orientation is the sign of the total signed solid angle of its triangles:
    for a closed mesh ``4 pi`` times the map's degree, whose sign is the mesh's winding for
    a map of degree one (so inward-wound meshes are measured against their own winding,
    and a reflection of the sphere is a bijection like any other). A closed mesh whose
    image has degree 0 (radial projection from a centre outside the body, say) has no
    orientation of its own: the mesh's winding, the sign of its signed volume, decides.
    A triangle whose solid angle, taken with that orientation, is at most 0 is flipped (or
    degenerate). The map is bijective when none is flipped and the total is ``4 pi`` to
    ``1e-6`` relative.

    With ``exact_total=False`` (a fold count), a map whose triangles disagree in sign may
    return ``None`` for the total: its orientation is then settled without the solid angle
    of every triangle. The signs come from
    :func:`~stochshape.geometry.triple_products`, trusted only farther than
    :data:`~stochshape.geometry.TRIPLE_PRODUCT_ERROR` from 0. Each triangle of the
    majority sign has ``|Omega| >= 2 atan(|det| / 4) >= 2 atan(1/4) |det|``, since
    ``|det| <= 1`` and the denominator of :func:`~stochshape.geometry.solid_angles` is at
    most 4 (and ``atan`` is concave); when these bounds and the exact angles of the others
    put the total at ``2 pi`` or more with the majority's sign, that is the orientation,
    and only the others can be flipped. The counts are those of the exact report.
    ``angles``, if given, returns the solid angles of ``points`` known already.
    """
    if not exact_total:
        quick = _flips_by_bound(points, faces)
        if quick is not None:
            return quick
    omega = solid_angles(points, faces) if angles is None else angles()
    total = float(omega.sum())
    if abs(total) < 2 * math.pi and is_closed(faces, len(points)):
        negative = signed_volume(vertices, faces) < 0
    else:
        negative = total < 0
    if negative:
        omega, total = -omega, -total
    n_flipped = int(np.count_nonzero(omega <= 0))
    return n_flipped, total, n_flipped == 0 and abs(total - 4 * math.pi) < 1e-6 * 4 * math.pi


def _flips_by_bound(points: np.ndarray, faces: np.ndarray) -> tuple[int, None, bool] | None:
    """The flip count of :func:`orientation_report` from the majority's bound, or ``None`` if it does not settle it."""
    det = triple_products(points, faces)
    n_positive = int(np.count_nonzero(det > TRIPLE_PRODUCT_ERROR))
    n_negative = int(np.count_nonzero(det < -TRIPLE_PRODUCT_ERROR))
    if max(n_positive, n_negative) == len(det):  # all agree: bijectivity needs the exact total
        return None
    sign = 1.0 if n_positive >= n_negative else -1.0
    others = np.flatnonzero(~(sign * det > TRIPLE_PRODUCT_ERROR))  # the minority, the near-degenerate, NaNs
    omega = sign * solid_angles(points, faces[others])  # exactly, with the majority's orientation
    majority = sign * (float(det.sum()) - float(det[others].sum()))
    if not float(omega.sum()) + SOLID_ANGLE_PER_DET * majority >= 2 * math.pi:
        return None
    n_flipped = int(np.count_nonzero(omega <= 0))
    return (n_flipped, None, False) if n_flipped else None


def _beltrami(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``|mu|`` of the affine map between each mesh triangle and its chord triangle, ``(F,)``.

    With ``J`` the 2x2 Jacobian in the triangles' own planes, ``Q = 2 |f_z|`` and
    ``R = 2 |f_zbar|`` (its conformal and anti-conformal parts), the singular values are
    ``(Q + R) / 2`` and ``|Q - R| / 2``, so ``|mu| = (s1 - s2) / (s1 + s2) = min(Q, R) / max(Q, R)``.
    """
    src = local_frames(vertices, faces)
    dst = local_frames(points, faces)
    a, b, c, d = src[:, 0, 0], src[:, 0, 1], src[:, 1, 0], src[:, 1, 1]
    det = a * d - b * c
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.stack([np.stack([d, -b], -1), np.stack([-c, a], -1)], -2) / det[:, None, None]
        J = dst @ inv
        q = np.hypot(J[:, 0, 0] + J[:, 1, 1], J[:, 1, 0] - J[:, 0, 1])
        r = np.hypot(J[:, 0, 0] - J[:, 1, 1], J[:, 1, 0] + J[:, 0, 1])
        return np.minimum(q, r) / np.maximum(q, r)
