"""The conformal map of a closed genus-0 mesh, from the checks to the verified, balanced points."""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from stochshape.geometry import corner_angles, normalised_copy, solid_angles
from stochshape.mesh import Mesh
from stochshape.meshcheck import check_mesh

from .cmcf import cmcf_map
from .flash import choi_maps
from .folds import FoldCount, count_folds, folded_map_error
from .laplacian import positive_stiffness
from .mobius import align as align_rotation
from .mobius import balance as mobius_balance
from .untangle import untangle

__all__ = ["conformal_map", "METHODS", "LAPLACIAN_CHOICES"]

#: Methods of :func:`conformal_map`.
METHODS: tuple[str, ...] = ("choi", "cmcf")

#: Values of its ``laplacian`` argument.
LAPLACIAN_CHOICES: tuple[str, ...] = ("auto", "cotan", "intrinsic-delaunay", "uniform")

#: The conformal Laplacians ``laplacian="auto"`` tries, in order, until no triangle folds
#: (Choi's method), before the local repair and Tutte's embedding.
AUTO_CHAIN: tuple[str, ...] = ("cotan", "intrinsic-delaunay")

#: Words for the Laplacians in messages.
_NAMES = {"cotan": "cotangent", "intrinsic-delaunay": "intrinsic Delaunay", "uniform": "graph (Tutte)"}


@dataclass
class _Candidate:
    """One map tried: its points, the Laplacian, the balancing iterations and its folds."""

    points: np.ndarray
    laplacian: str
    fixed: int  # vertices held by the south-pole correction (0: uncorrected, or cMCF)
    iterations: int
    count: FoldCount
    repaired: tuple[int, int] | None = None  # (folded triangles repaired, patch width in edges)


def conformal_map(
    vertices: Mesh | np.ndarray,
    faces: np.ndarray | None = None,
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
    """Map a closed genus-0 triangle mesh conformally and bijectively onto the unit sphere.

    Parameters
    ----------
    vertices : (V, 3) positions, in any units, position and orientation; or a
        :class:`~stochshape.mesh.Mesh`, whose arrays are not checked again.
    faces : (F, 3) triangles, wound consistently (outward or inward); not with a Mesh.
    method : ``"choi"`` (Choi, Lam & Lui 2015, :mod:`.flash`) or ``"cmcf"`` (Kazhdan,
        Solomon & Ben-Chen 2012, :mod:`.cmcf`).
    laplacian : ``"cotan"``, ``"intrinsic-delaunay"``, ``"uniform"`` (Tutte's graph
        Laplacian: bijective, not conformal), or ``"auto"``: for Choi's method the
        cotangent Laplacian, then the intrinsic Delaunay one if a triangle folds, then a
        local repair of the least folded of those maps (:mod:`.untangle`), then Tutte's
        embedding (with a warning); for cMCF the cotangent Laplacian and the repair. Every
        choice is followed by the repair when its map folds.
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
    points : (V, 3) unit vectors, ``points[i]`` the image of ``vertices[i]``; no spherical
        triangle folds (solid angle ``<= 0`` relative to the mesh's orientation, the test
        of :func:`stochshape.quality.map_quality`) and the total solid angle is ``4 pi``.
    info : with ``return_info``: ``"method"``, ``"laplacian"``, ``"volume_sign"``,
        ``"folded"`` (0), ``"repaired"`` (``None``, or the number of folded triangles the
        local repair fixed and the patch width in edges), ``"balance_iterations"``,
        ``"fallbacks"``, and the method's own entries.

    Raises
    ------
    stochshape.errors.MeshError
        The subclass from :func:`stochshape.meshcheck.check_mesh` when the mesh is not a
        closed, manifold, consistently wound genus-0 surface.
    stochshape.errors.FoldedMapError
        When every map tried still folds a triangle. Its message says why: the mesh's thin
        parts crowd the conformal map into regions too small for double precision
        (:mod:`.folds`), the mean-curvature flow did not converge, or the mesh has
        near-degenerate triangles; and what to do instead (the ``area-preserving``
        parameterisation, more flow steps, or a remesh).
    stochshape.errors.NumericalError
        If the linear solves fail even after the fallbacks.

    Notes
    -----
    The map depends only on the mesh's intrinsic geometry (edge lengths), so it does not
    change under translation and uniform scaling, and with ``align`` it rotates with the
    mesh; its quality report is invariant under all three.
    """
    report = check_mesh(vertices, faces, closed_genus0=True, purpose=f"the conformal parameterisation ({method})")
    known = vertices.unit_face_areas if isinstance(vertices, Mesh) else None  # the mesh's cached areas
    if isinstance(vertices, Mesh):
        vertices, faces = vertices
    f = np.asarray(faces, dtype=np.int64)
    # Work on a copy with outward-facing triangles, of unit area around the origin.
    outward = f if report.volume_sign >= 0 else f[:, [0, 2, 1]]
    x, areas, w = normalised_copy(vertices, f, face_area=known)
    info: dict[str, Any] = {"method": method, "volume_sign": report.volume_sign, "fallbacks": [], "repaired": None}

    def candidates(lap: str) -> Iterator[_Candidate]:
        """The maps with one Laplacian, most conformal first, balanced as asked, with their folds."""
        if method == "choi":
            maps: Iterable[tuple[np.ndarray, int]] = choi_maps(
                x, outward, laplacian=lap, south_fraction=south_fraction, info=info
            )
        else:
            maps = [(cmcf_map(x, outward, step=cmcf_step, iterations=cmcf_iterations, tol=cmcf_tol,
                              laplacian=lap, info=info), 0)]
        for p, fixed in maps:
            # Orientation: the total solid angle is +4 pi for an outward map; a reflection fixes -4 pi.
            if solid_angles(p, outward).sum() < 0:
                p = p * np.array([1.0, 1.0, -1.0])
                info["fallbacks"].append(f"reflected the sphere to match the mesh's orientation ({lap} Laplacian)")
            iterations = 0
            if balance:
                p, iterations = mobius_balance(p, outward, areas)
            yield _Candidate(p, lap, fixed, iterations, count_folds(p, outward, areas))

    positive: list[sp.csr_matrix] = []

    def label(candidate: _Candidate) -> str:
        """The candidate in words, for ``info["fallbacks"]``."""
        text = f"the {candidate.laplacian} Laplacian"
        if method == "choi":
            text += (f", south-pole correction holding {candidate.fixed} vertices" if candidate.fixed
                     else ", no south-pole correction")
        return text

    def repair(candidate: _Candidate) -> _Candidate | None:
        """The candidate with its folds untangled, or ``None`` (crowded, or the repair failed)."""
        if candidate.count.crowded:
            return None
        if not positive:
            positive.append(positive_stiffness(x, outward))
        fixed = untangle(candidate.points, outward, positive[0])
        if fixed is None:
            info["fallbacks"].append(f"the local repair could not untangle the {candidate.count.folded} folded "
                                     f"triangles of the map with {label(candidate)}")
            return None
        points, rings = fixed
        info["fallbacks"].append(f"repaired {candidate.count.folded} folded triangles of the map with "
                                 f"{label(candidate)} (patches {rings} edge(s) wide)")
        return replace(candidate, points=points, count=count_folds(points, outward, areas),
                       repaired=(candidate.count.folded, rings))

    def first_unfolded(laps: list[str], tried: list[_Candidate]) -> _Candidate | None:
        """The first map of these Laplacians with no fold; the others are appended to ``tried``.

        A crowded map (:attr:`.folds.FoldCount.crowded`) ends its Laplacian's turn: the
        other variants of the south-pole correction do not lift tiny triangles.
        """
        for lap in laps:
            for candidate in candidates(lap):
                if candidate.count.folded == 0:
                    return candidate
                info["fallbacks"].append(f"{candidate.count.folded} folded triangles with {label(candidate)}")
                tried.append(candidate)
                if candidate.count.crowded:
                    break
        return None

    def first_repaired(tried: list[_Candidate]) -> _Candidate | None:
        """The first map that the repair untangles: corrected maps first, then by fewest folds."""
        for candidate in sorted(tried, key=lambda c: (method == "choi" and not c.fixed, c.count.folded)):
            fixed = repair(candidate)
            if fixed is not None:
                return fixed
        return None

    if laplacian == "auto":
        conformal_chain = list(AUTO_CHAIN) if method == "choi" else ["cotan"]
        fallback_chain = ["uniform"] if method == "choi" else []
    else:
        conformal_chain, fallback_chain = [laplacian], []
    tried: list[_Candidate] = []
    chosen = first_unfolded(conformal_chain, tried) or first_repaired(tried)
    tutte: list[_Candidate] = []
    if chosen is None and fallback_chain:
        chosen = first_unfolded(fallback_chain, tutte) or first_repaired(tutte)
    unconverged = method == "cmcf" and not info.get("converged", True)
    steps = cmcf_iterations if unconverged else None
    best = min(tried, key=lambda c: c.count.folded) if tried else None
    if chosen is None:
        raise folded_map_error(
            best.count,
            x,
            outward,
            tried=list(dict.fromkeys(_NAMES[c.laplacian] for c in tried)),
            tutte=min((c.count for c in tutte), key=lambda c: c.folded) if tutte else None,
            unconverged_steps=steps,
        )

    points = chosen.points
    if align:
        points = align_rotation(points, x, w)
    points = points / np.linalg.norm(points, axis=1, keepdims=True)
    # The final test is the quality report's: the original faces, signed by the mesh's volume.
    final = count_folds(points, f, areas, orientation=1.0 if report.volume_sign >= 0 else -1.0)
    if not final.bijective:
        raise folded_map_error(final, x, outward, tried=[_NAMES[chosen.laplacian]], unconverged_steps=steps)
    info["laplacian"] = chosen.laplacian
    info["fixed"] = chosen.fixed
    info["balance_iterations"] = chosen.iterations
    info["repaired"] = chosen.repaired
    info["folded"] = final.folded
    if chosen.laplacian == "uniform" and laplacian == "auto" and best is not None:
        _warn_tutte(best, points, x, f)
    if unconverged:
        warnings.warn(
            f"conformalized mean-curvature flow did not converge in {cmcf_iterations} steps "
            f"(the map has no folded triangle, but it is not yet conformal); raise cmcf_iterations "
            "or use method='choi'",
            RuntimeWarning,
            stacklevel=2,
        )
    return (points, info) if return_info else points


def _warn_tutte(best: _Candidate, points: np.ndarray, x: np.ndarray, faces: np.ndarray) -> None:
    """Warn that the map is Tutte's embedding: bijective (it was just verified) but not conformal."""
    error = float(np.degrees(np.abs(corner_angles(points, faces) - corner_angles(x, faces))).mean())
    if best.count.crowded:
        cause = ("its thin parts crowd the conformal map into regions too small for double precision, "
                 "which no local repair fixes")
        advice = "The 'area-preserving' parameterisation maps such meshes bijectively"
    else:
        largest = float(np.degrees(corner_angles(x, faces).max()))
        cause = (f"near-degenerate triangles, largest corner angle {largest:.1f} degrees, which the local "
                 "repair could not untangle")
        advice = "Remesh to remove the near-degenerate triangles for a conformal map"
    warnings.warn(
        f"the conformal Laplacians fold {best.count.folded} triangles of this mesh ({cause}), so the map "
        f"fell back to Tutte's embedding: bijective (no folded triangle) but not conformal (mean angle "
        f"error {error:.2f} degrees). {advice}",
        RuntimeWarning,
        stacklevel=3,
    )
