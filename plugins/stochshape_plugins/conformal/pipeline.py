"""The conformal map of a closed genus-0 mesh, from the checks to the balanced points."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from stochshape.geometry import count_folded, face_areas, solid_angles
from stochshape.meshcheck import check_mesh

from .cmcf import cmcf_map
from .flash import choi_map
from .mobius import align as align_rotation
from .mobius import balance as mobius_balance

__all__ = ["conformal_map", "METHODS", "LAPLACIAN_CHOICES"]

#: Methods of :func:`conformal_map`.
METHODS: tuple[str, ...] = ("choi", "cmcf")

#: Values of its ``laplacian`` argument.
LAPLACIAN_CHOICES: tuple[str, ...] = ("auto", "cotan", "intrinsic-delaunay", "uniform")

#: What ``laplacian="auto"`` tries, in order, until no triangle folds (Choi's method).
AUTO_CHAIN: tuple[str, ...] = ("cotan", "intrinsic-delaunay", "uniform")


def conformal_map(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    method: str = "choi",
    laplacian: str = "auto",
    balance: bool = True,
    align: bool = True,
    south_fraction: float = 0.1,
    cmcf_step: float = 0.1,
    cmcf_iterations: int = 100,
    cmcf_tol: float = 1e-2,
    return_info: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
    """Map a closed genus-0 triangle mesh conformally onto the unit sphere.

    Parameters
    ----------
    vertices : (V, 3) positions, in any units, position and orientation.
    faces : (F, 3) triangles, wound consistently (outward or inward).
    method : ``"choi"`` (Choi, Lam & Lui 2015, :mod:`.flash`) or ``"cmcf"`` (Kazhdan,
        Solomon & Ben-Chen 2012, :mod:`.cmcf`).
    laplacian : ``"cotan"``, ``"intrinsic-delaunay"``, ``"uniform"`` (Tutte's graph
        Laplacian: bijective, not conformal), or ``"auto"``: for Choi's method the
        cotangent Laplacian, then the intrinsic Delaunay one if a triangle folds, then
        the graph Laplacian if one still folds (with a warning), keeping the map with the
        fewest folded triangles; for cMCF the cotangent Laplacian.
    balance : apply Möbius balancing (Baden, Crane & Kazhdan 2018, :mod:`.mobius`) with
        the mesh's face areas as weights, which leaves only a rotation free.
    align : rotate the sphere to line up with the mesh (:func:`.mobius.align`), which makes
        the points rotate with the mesh.
    south_fraction : fraction of vertices held in Choi's south-pole correction.
    cmcf_step, cmcf_iterations, cmcf_tol : time step (for unit area), most steps, and
        stopping tolerance (degrees of mean corner-angle change) of the flow.
    return_info : also return a dict of what was done.

    Returns
    -------
    points : (V, 3) unit vectors, ``points[i]`` the image of ``vertices[i]``; positively
        oriented relative to the mesh's own orientation (the sign of its volume).
    info : with ``return_info``: ``"method"``, ``"laplacian"``, ``"volume_sign"``,
        ``"folded"``, ``"balance_iterations"``, ``"fallbacks"``, and the method's own entries.

    Raises
    ------
    stochshape.errors.MeshError
        The subclass from :func:`stochshape.meshcheck.check_mesh` when the mesh is not a
        closed, manifold, consistently wound genus-0 surface.
    stochshape.errors.NumericalError
        If the linear solves fail even after the fallbacks.

    Notes
    -----
    The map depends only on the mesh's intrinsic geometry (edge lengths), so it does not
    change under translation and uniform scaling, and with ``align`` it rotates with the
    mesh; its quality report is invariant under all three.
    """
    report = check_mesh(vertices, faces, closed_genus0=True, purpose=f"the conformal parameterisation ({method})")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    # Work on a copy with outward-facing triangles, of unit area around the origin.
    outward = f if report.volume_sign >= 0 else f[:, [0, 2, 1]]
    areas = face_areas(v, f)
    w = np.bincount(f.ravel(), weights=np.repeat(areas / 3.0, 3), minlength=len(v))
    x = (v - w @ v / w.sum()) / math.sqrt(areas.sum())
    info: dict[str, Any] = {"method": method, "volume_sign": report.volume_sign, "fallbacks": []}

    def run(lap: str) -> tuple[np.ndarray, int, int]:
        """The map with one Laplacian: (points, balance iterations, folded triangles)."""
        if method == "choi":
            p = choi_map(x, outward, laplacian=lap, south_fraction=south_fraction, info=info)
        else:
            p = cmcf_map(
                x, outward, step=cmcf_step, iterations=cmcf_iterations, tol=cmcf_tol, laplacian=lap, info=info
            )
        # Orientation: the total solid angle is +4 pi for an outward map; a reflection fixes -4 pi.
        if solid_angles(p, outward).sum() < 0:
            p = p * np.array([1.0, 1.0, -1.0])
            info["fallbacks"].append(f"reflected the sphere to match the mesh's orientation ({lap} Laplacian)")
        # Folds are counted on the balanced map: before balancing, the triangles near the
        # pole of the big triangle can span so much of the sphere that their chords fold.
        balanced, iterations = mobius_balance(p, outward, areas)
        return (balanced if balance else p), (iterations if balance else 0), count_folded(balanced, outward)

    if laplacian == "auto":
        chain = list(AUTO_CHAIN) if method == "choi" else ["cotan"]
    else:
        chain = [laplacian]
    points, info["balance_iterations"], folded = run(chain[0])
    info["laplacian"] = chain[0]
    for lap in chain[1:]:
        if folded == 0:
            break
        info["fallbacks"].append(f"{folded} folded triangles with the {info['laplacian']} Laplacian")
        retry, iterations, now = run(lap)
        if now < folded:
            points, info["balance_iterations"], folded, info["laplacian"] = retry, iterations, now, lap
    if info["laplacian"] == "uniform" and laplacian == "auto":
        warnings.warn(
            "the cotangent Laplacians fold triangles of this mesh (angles near 180 degrees), so the map "
            "fell back to Tutte's embedding: bijective but not conformal. Remesh to remove the "
            "near-degenerate triangles for a conformal map",
            RuntimeWarning,
            stacklevel=2,
        )
    if align:
        points = align_rotation(points, x, w)
    points = points / np.linalg.norm(points, axis=1, keepdims=True)
    info["folded"] = count_folded(points, outward)
    if method == "cmcf" and not info.get("converged", True):
        warnings.warn(
            f"conformalized mean-curvature flow did not converge in {cmcf_iterations} steps "
            f"({info['folded']} folded triangles); raise cmcf_iterations or use method='choi'",
            RuntimeWarning,
            stacklevel=2,
        )
    return (points, info) if return_info else points
