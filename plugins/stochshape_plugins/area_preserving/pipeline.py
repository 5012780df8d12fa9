"""The area-preserving map of a closed genus-0 mesh, from the checks to the aligned points."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from stochshape.errors import FoldedMapError
from stochshape.geometry import normalised_copy, solid_angles
from stochshape.meshcheck import check_mesh
from stochshape.plugin import stage as progress_stage

from .hierarchy import build_hierarchy
from .multilevel import coarse_to_fine

__all__ = ["area_preserving_map", "align_to_mesh", "verify_embedding"]


def align_to_mesh(points: np.ndarray, vertices: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rotate the sphere so that its points line up with the mesh's directions.

    The rotation ``R`` (``det R = +1``) maximising ``sum_i w_i (R omega_i) . (v_i - c)``, with ``c``
    the weighted centroid, is Kabsch's solution of the orthogonal Procrustes problem; the
    returned points are ``omega_i R^T``. A rotation of the sphere changes no measure of a map's
    quality; this one makes the map turn with the mesh under rigid motions.

    Parameters
    ----------
    points : (V, 3) unit vectors; vertices : (V, 3); weights : (V,) vertex areas.
    """
    w = np.asarray(weights, dtype=np.float64)
    centred = vertices - (w @ vertices) / w.sum()
    U, _, Vt = np.linalg.svd((points * w[:, None]).T @ centred)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return points @ R.T


def verify_embedding(points: np.ndarray, faces: np.ndarray) -> tuple[int, float]:
    """Count the reversed or degenerate spherical triangles and sum the solid angles.

    Uses the same definitions as :func:`stochshape.quality.map_quality` (for outward-facing
    triangles): a triangle is folded when its solid angle is ``<= 0``; a bijection has none and a
    total of ``4 pi``.

    Raises
    ------
    FoldedMapError
        If a triangle is folded or the total is not ``4 pi`` (to ``1e-9`` relative).
    """
    omega = solid_angles(points, faces)
    folded = int(np.count_nonzero(omega <= 0))
    total = float(omega.sum())
    if folded or abs(total - 4.0 * math.pi) > 1e-9 * 4.0 * math.pi:
        raise FoldedMapError(
            f"the area-preserving map folds {folded} of {len(faces)} triangles (total solid angle "
            f"{total:.9f}, 4 pi = {4 * math.pi:.9f}); this is a bug: please report the mesh. Meanwhile "
            "the conformal parameterisation may map it"
        )
    return folded, total


def area_preserving_map(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    conformal_weight: float = 0.1,
    iterations: int = 300,
    sweeps: int = 5,
    tolerance: float = 0.05,
    align: bool = True,
    return_info: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
    """Map a closed genus-0 triangle mesh bijectively onto the unit sphere, preserving area.

    Parameters
    ----------
    vertices : (V, 3) positions, in any units, position and orientation.
    faces : (F, 3) triangles, wound consistently (outward or inward).
    conformal_weight : weight of the conformal term of the energy, in ``[0, 1]``: 0 fits the
        areas alone; larger values trade area accuracy for better-shaped spherical triangles.
    iterations : the most Gauss-Newton steps of the whole map at the finest level (0: none).
    sweeps : vertex-by-vertex relaxation sweeps per level, at least 1.
    tolerance : at the finest level, global corrections stop once the mean ``|log(area ratio)|``
        (chord areas as fractions of their total against the mesh's) is at most this; the map
        usually ends below it, as sweeps follow.
    align : rotate the sphere to line up with the mesh (:func:`align_to_mesh`), which makes the
        points rotate with the mesh.
    return_info : also return a dict of what was done.

    Returns
    -------
    points : (V, 3) unit vectors, ``points[i]`` the image of ``vertices[i]``: every spherical
        triangle positively oriented relative to the mesh's own orientation (the sign of its
        volume), their solid angles summing to ``4 pi``, and the chord triangles' areas, as
        fractions of their total, close to the mesh's.
    info : with ``return_info``: ``"levels"`` (rounds of the hierarchy), ``"volume_sign"``,
        ``"seconds"`` (``"hierarchy"``, ``"embedding"``), ``"solid_angle"``.

    Raises
    ------
    stochshape.errors.MeshError
        The subclass from :func:`stochshape.meshcheck.check_mesh` when the mesh is not a closed,
        manifold, consistently wound genus-0 surface without degenerate triangles.
    stochshape.errors.FoldedMapError
        If the final check finds a folded triangle (a bug: every step keeps the map an embedding).
    stochshape.errors.NumericalError
        If the simplification stalls or a vertex cannot be placed (both mean the mesh is not the
        surface the checks saw).

    Notes
    -----
    While it runs, the map names its stage (simplification, each level of the embedding, each
    cycle of the finest level's corrections) with :func:`stochshape.progress.stage`, which
    writes only where the command line turned progress on (on a terminal, without ``--quiet``).

    The map depends only on the mesh's intrinsic quantities (triangle areas and shapes, and the
    order of the simplification, which uses relative distances), so it does not change under
    translation and uniform scaling, and with ``align`` it rotates with the mesh.
    """
    report = check_mesh(vertices, faces, closed_genus0=True, purpose="the area-preserving parameterisation")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    outward = f if report.volume_sign >= 0 else f[:, [0, 2, 1]]
    x, areas, mass = normalised_copy(v, outward)

    def stage(text: str) -> None:
        progress_stage(f"area-preserving map of {len(v)} vertices: {text}")

    t0 = time.perf_counter()
    stage("simplifying the mesh to a tetrahedron")
    hierarchy = build_hierarchy(x, outward, mass / mass.sum())
    t1 = time.perf_counter()
    points = coarse_to_fine(
        hierarchy, x, areas, conformal=conformal_weight, iterations=iterations, sweeps=sweeps, tolerance=tolerance,
        stage=stage,
    )
    t2 = time.perf_counter()
    stage("checking the embedding")
    points = points / np.linalg.norm(points, axis=1, keepdims=True)
    if align:
        points = align_to_mesh(points, x, mass)
        points = points / np.linalg.norm(points, axis=1, keepdims=True)
    _, total = verify_embedding(points, outward)
    if not return_info:
        return points
    info = {
        "levels": len(hierarchy.rounds),
        "volume_sign": report.volume_sign,
        "seconds": {"hierarchy": t1 - t0, "embedding": t2 - t1},
        "solid_angle": total,
    }
    return points, info
