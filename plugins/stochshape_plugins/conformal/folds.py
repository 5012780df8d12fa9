"""Counting the folds of a spherical map, telling crowding from bad triangles, and the error to raise.

A spherical triangle *folds* when its solid angle, signed by the mesh's orientation, is
``<= 0`` — the definition of :func:`stochshape.quality.map_quality`, whose sign comes from
the triple product ``det[a, b, c] = a . (b x c)`` of its corners (Van Oosterom & Strackee
1983). That product carries an absolute rounding error of about ``1e-16`` whatever the
triangle's size, so a triangle whose area on the unit sphere is below about ``1e-17`` gets
a random sign: measured on 20 000 random equilateral triangles, 3 % of those of area
``4e-18`` and 30 % of those of area ``4e-19`` come out reversed, none of area ``4e-17``.
:data:`ORIENTATION_FLOOR` keeps a margin of a hundred above that.

A conformal map cannot avoid such triangles on a mesh with long thin parts: a tube of
length ``L`` and girth ``C`` is conformally an annulus whose radii differ by the factor
``exp(2 pi L / C)``, so the map shrinks the tube's far end by that factor, and the factors
multiply along a limb and its fingers. That is the *crowding* of conformal maps (Driscoll &
Trefethen 2002). A Möbius map enlarges one part of the sphere only by shrinking
the rest, so when several parts crowd no normalisation lifts them all. Folds among
triangles of ordinary size come from the discretisation instead (near-degenerate
triangles, negative cotangent weights) and can be repaired (:mod:`.untangle`).

References: A. van Oosterom, J. Strackee, "The solid angle of a plane triangle", IEEE
Trans. Biomed. Eng. 30(2) (1983) 125-126; T. A. Driscoll, L. N. Trefethen,
"Schwarz-Christoffel mapping", Cambridge University Press (2002).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stochshape.errors import FoldedMapError
from stochshape.geometry import corner_angles, face_areas, solid_angles

__all__ = ["ORIENTATION_FLOOR", "FoldCount", "count_folds", "folded_map_error"]

#: Spherical triangles with a smaller area (on the unit sphere, total ``4 pi``) are too small
#: for double precision to orient reliably.
ORIENTATION_FLOOR = 1e-15


@dataclass(frozen=True)
class FoldCount:
    """The folds of one spherical map.

    Attributes
    ----------
    folded : triangles with solid angle ``<= 0`` (signed by the mesh's orientation).
    tiny : triangles whose spherical area is below :data:`ORIENTATION_FLOOR`.
    tiny_folded : folded triangles among the tiny ones.
    area_ratio_min : the smallest normalised area ratio ``(a' / sum a') / (a / sum a)``, as
        in :class:`stochshape.quality.MapQuality`.
    solid_angle : the total signed solid angle (``4 pi`` for a map of degree one).
    """

    folded: int
    tiny: int
    tiny_folded: int
    area_ratio_min: float
    solid_angle: float

    @property
    def bijective(self) -> bool:
        """No fold and a total solid angle of ``4 pi`` (to ``1e-6`` relative), as the quality report says."""
        return self.folded == 0 and abs(self.solid_angle - 4 * math.pi) < 1e-6 * 4 * math.pi

    @property
    def crowded(self) -> bool:
        """At least half the folds are among triangles too small to orient: crowding, not a tangle.

        On the shared meshes the two cases are far apart: every fold of human_man's and the
        scorpion's conformal maps is such a triangle, none of the stuffed toy's.
        """
        return self.tiny_folded > 0 and 2 * self.tiny_folded >= self.folded


def count_folds(points: np.ndarray, faces: np.ndarray, mesh_areas: np.ndarray, orientation: float = 1.0) -> FoldCount:
    """Count the folded and the tiny triangles of the map ``vertex i -> points[i]``.

    Parameters
    ----------
    points : (V, 3) unit vectors.
    faces : (F, 3) triangles.
    mesh_areas : (F,) areas of the mesh's triangles (any scale).
    orientation : ``+1`` when ``faces`` face outward, ``-1`` when inward (the sign of the
        mesh's volume, as :func:`stochshape.quality.map_quality` takes it).
    """
    omega = orientation * solid_angles(points, faces)
    folded = omega <= 0
    sphere = face_areas(points, faces)
    tiny = sphere < ORIENTATION_FLOOR
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (sphere / sphere.sum()) / (mesh_areas / mesh_areas.sum())
    return FoldCount(
        folded=int(np.count_nonzero(folded)),
        tiny=int(np.count_nonzero(tiny)),
        tiny_folded=int(np.count_nonzero(folded & tiny)),
        area_ratio_min=float(np.nanmin(ratio)) if ratio.size else math.nan,
        solid_angle=float(omega.sum()),
    )


def folded_map_error(
    count: FoldCount,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    tried: list[str],
    tutte: FoldCount | None = None,
    unconverged_steps: int | None = None,
) -> FoldedMapError:
    """The :class:`~stochshape.errors.FoldedMapError` for a mesh whose conformal map still folds.

    The message gives the cause: crowding (:attr:`FoldCount.crowded`), a mean-curvature
    flow stopped before it converged, or near-degenerate triangles; and what to do.

    Parameters
    ----------
    count : the folds of the best conformal map found (the fewest folded triangles).
    vertices, faces : the mesh (for its largest corner angle).
    tried : the Laplacians tried, in words.
    tutte : the folds of Tutte's embedding, when it was tried too.
    unconverged_steps : the steps of a mean-curvature flow that did not converge.
    """
    n_faces = len(faces)
    also = f" (Tutte's embedding: {tutte.folded})" if tutte is not None and tutte.folded else ""
    flow = (
        f"the mean-curvature flow did not converge in {unconverged_steps} steps"
        if unconverged_steps is not None
        else ""
    )
    if count.crowded:
        message = (
            f"the conformal map cannot be stored without folds: this mesh's thin parts (limbs, fingers, "
            f"legs, ears) crowd it into tiny regions of the sphere. {count.folded} of {n_faces} triangles "
            f"fold{also}, {count.tiny_folded} of them among the {count.tiny} triangles whose spherical "
            f"areas are below {ORIENTATION_FLOOR:.0e}, too small for double precision to orient; smallest "
            f"area ratio {count.area_ratio_min:.2g}. A conformal map shrinks long protrusions "
            "exponentially, and no choice of pole or Möbius normalisation lifts them all. Use the "
            "'area-preserving' parameterisation, which maps such meshes bijectively"
        )
        if flow:
            message += f" ({flow})"
    elif flow:
        message = (
            f"{flow}, and its map folds {count.folded} of {n_faces} triangles even after a local repair "
            f"(smallest area ratio {count.area_ratio_min:.2g}): raise cmcf_iterations, or use "
            "method='choi'"
        )
    else:
        largest = float(np.degrees(corner_angles(vertices, faces).max()))
        message = (
            f"the conformal map folds {count.folded} of {n_faces} triangles{also} with the "
            f"{' and '.join(tried)} Laplacian{'s' if len(tried) > 1 else ''}, even after a local repair "
            f"(smallest area ratio {count.area_ratio_min:.2g}); the mesh has near-degenerate triangles "
            f"(largest corner angle {largest:.1f} degrees). Remesh it to remove them (an isotropic "
            "remesh), try laplacian='auto', or use the 'area-preserving' parameterisation, which maps "
            "such meshes bijectively"
        )
    return FoldedMapError(message)
