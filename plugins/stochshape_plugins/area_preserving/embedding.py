"""Coarse-to-fine embedding of a mesh hierarchy on the sphere (in the manner of Praun & Hoppe 2003)."""

from __future__ import annotations

import math

import numpy as np

from stochshape.errors import NumericalError

from .energy import MIN_DET, Energy, corner_terms, measure, reference_cotangents
from .hierarchy import Hierarchy, Round
from .global_step import gauss_newton
from .local import Stars, newton_moves, tangent_frames

__all__ = ["place_tetrahedron", "insert_round", "relax", "coarse_to_fine"]
CENTRE_ALL = True


def place_tetrahedron(pos: np.ndarray, faces: np.ndarray) -> None:
    """Put the four vertices of ``faces`` at a regular tetrahedron, positively oriented, in place."""
    verts = np.unique(faces)
    corners = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64) / math.sqrt(3.0)
    pos[verts] = corners
    if measure(pos, faces, "solid").min() <= 0:
        pos[verts[[0, 1]]] = corners[[1, 0]]
    if measure(pos, faces, "solid").min() <= 0:
        raise NumericalError("the base tetrahedron could not be oriented: its faces are not a closed surface")


def insert_round(pos: np.ndarray, rnd: Round, energy: Energy, n_vertices: int, *, iterations: int = 5) -> Stars:
    """Place the vertices a round removed inside the kernels of their rings, in place.

    Each removed vertex ``u`` is tried at points on the way from its partner ``w`` into the
    wedge between the two triangles that share the edge ``u w`` (along the bisector of their
    inward normals, at distances halving from a quarter of the nearest neighbour's), at the
    centroid of its ring and half-way there; it takes the valid point (every triangle around
    ``u`` positively oriented) of lowest energy, then Newton steps on its energy. Points close
    enough to ``w`` are always valid, as the coarser map is an embedding around ``w``.
    Returns the corner arrays of the finer mesh.

    Raises
    ------
    NumericalError
        If some vertex has no valid point, which means the coarser map folds around its partner.
    """
    faces = rnd.faces
    stars = Stars.of(faces, n_vertices, colour=False)
    u, w = rnd.removed, rnd.partner
    corner, owner = stars.corners(u)
    f, k = corner // 3, corner % 3
    ia, ib = faces[f, (k + 1) % 3], faces[f, (k + 2) % 3]
    n = len(u)
    pw = pos[w]
    a, b = pos[ia], pos[ib]
    tau = energy.targets * energy.total_measure(pos, faces)
    t = tau[f]
    wt = energy.weight[f]
    cot = np.stack([energy.cot[f, k], energy.cot[f, (k + 1) % 3], energy.cot[f, (k + 2) % 3]], axis=1)
    # inward normals of the two triangles on the edge u w, tangent at w
    on_edge = (ia == w[owner]) | (ib == w[owner])
    normal = np.cross(a, b)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    d = np.zeros((n, 3))
    np.add.at(d, owner[on_edge], normal[on_edge])
    d -= np.einsum("ij,ij->i", d, pw)[:, None] * pw
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    reach = np.minimum(np.linalg.norm(a - pw[owner], axis=1), np.linalg.norm(b - pw[owner], axis=1))
    reach = np.where(reach > 0, reach, np.inf)
    eps = 0.25 * np.minimum.reduceat(reach, np.r_[0, np.flatnonzero(np.diff(owner)) + 1])
    centroid = np.zeros((n, 3))
    np.add.at(centroid, owner, a)
    centroid = _unit(centroid)
    candidates = [_unit(centroid), _unit(centroid + pw)]
    candidates += [_unit(pw + (eps * 0.5**i)[:, None] * d) for i in range(60)]
    best = np.full(n, np.inf)
    best_margin = np.full(n, -np.inf)
    starts = np.r_[0, np.flatnonzero(np.diff(owner)) + 1]
    valid = np.zeros(n, dtype=bool)
    for c in candidates:
        P = c[owner]
        terms = corner_terms(P, a, b, t, wt, energy.kind, energy.guard, cot, energy.conformal, energy.small, energy.penalty)
        # margin: the smallest orientation determinant relative to the triangle's edge lengths
        scale = np.linalg.norm(a - P, axis=1) * np.linalg.norm(b - P, axis=1) + 1e-300
        margin = np.minimum.reduceat(np.where(terms.det > MIN_DET, terms.det / scale, -1.0), starts)
        ok = margin > 0
        e = np.where(ok, np.bincount(owner, weights=terms.energy, minlength=n), np.inf)
        # lowest energy; among points of infinite energy (a triangle too large), the widest margin
        take = ok & ((e < best) | (~np.isfinite(best) & ~np.isfinite(e) & (margin > best_margin)))
        pos[u[take]] = c[take]
        best[take] = e[take]
        best_margin[take] = margin[take]
        valid |= ok
    if not valid.all():
        raise NumericalError(
            f"could not insert {int((~valid).sum())} vertices into their rings without folding a triangle; "
            "the coarser map folds around their partners"
        )
    centre_in_kernel(pos, u, owner, a, b, starts, np.isfinite(best) & (not CENTRE_ALL))
    newton_moves(pos, stars, u, energy, tau, iterations=iterations)
    return stars


def centre_in_kernel(
    pos: np.ndarray,
    verts: np.ndarray,
    owner: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    starts: np.ndarray,
    skip: np.ndarray,
    *,
    iterations: int = 8,
) -> None:
    """Move each vertex towards the analytic centre of its kernel, in place.

    The kernel of a vertex is where every triangle ``(p, a_k, b_k)`` around it is positively
    oriented, ``det_k = p . (a_k x b_k) > 0``: an intersection of hemispheres. Damped Newton steps
    on the barrier ``-sum_k log det_k`` (convex in the gnomonic chart at the current point), with
    backtracking that keeps every ``det_k`` positive, move the vertex away from the kernel's edges,
    so that a vertex placed close to its partner gets room. ``skip`` marks vertices left alone.
    """
    n = len(verts)
    normal = np.cross(a, b)
    for _ in range(iterations):
        p0 = pos[verts]
        e1, e2 = tangent_frames(p0)
        det = np.einsum("ij,ij->i", p0[owner], normal)
        g1 = np.einsum("ij,ij->i", normal, e1[owner]) / det
        g2 = np.einsum("ij,ij->i", normal, e2[owner]) / det
        G1 = -np.bincount(owner, weights=g1, minlength=n)
        G2 = -np.bincount(owner, weights=g2, minlength=n)
        H11 = np.bincount(owner, weights=g1 * g1, minlength=n) + 1e-12
        H12 = np.bincount(owner, weights=g1 * g2, minlength=n)
        H22 = np.bincount(owner, weights=g2 * g2, minlength=n) + 1e-12
        dh = H11 * H22 - H12 * H12
        dx = -(H22 * G1 - H12 * G2) / dh
        dy = -(H11 * G2 - H12 * G1) / dh
        f0 = -np.bincount(owner, weights=np.log(det), minlength=n)
        direction = dx[:, None] * e1 + dy[:, None] * e2

        def barrier(step: np.ndarray) -> np.ndarray:
            trial = _unit(p0 + step[:, None] * direction)
            dt = np.einsum("ij,ij->i", trial[owner], normal)
            bad = np.bincount(owner, weights=(dt <= MIN_DET).astype(np.float64), minlength=n) > 0
            with np.errstate(invalid="ignore", divide="ignore"):
                val = -np.bincount(owner, weights=np.log(np.maximum(dt, 1e-300)), minlength=n)
            return np.where(bad, np.inf, val)

        step = np.ones(n)
        best = f0.copy()
        accepted = np.zeros(n, dtype=bool)
        active = ~skip
        for _h in range(30):  # halve until the barrier decreases
            fv = barrier(step)
            good = active & ~accepted & (fv < f0)
            best[good] = fv[good]
            accepted |= good
            step[active & ~accepted] *= 0.5
            if not (active & ~accepted).any():
                break
        grow = accepted & (step >= 1.0)
        for _g in range(30):  # far from the centre, Newton only doubles the distance to the edge: extend
            if not grow.any():
                break
            trial_step = np.where(grow, 2.0 * step, step)
            fv = barrier(trial_step)
            better = grow & (fv < best)
            step[better] = trial_step[better]
            best[better] = fv[better]
            grow = better
        move = accepted
        pos[verts[move]] = _unit(p0[move] + step[move, None] * direction[move])



def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def relax(pos: np.ndarray, stars: Stars, energy: Energy, sweeps: int) -> None:
    """Nonlinear Gauss-Seidel sweeps over the colour classes of ``stars``, in place."""
    for _ in range(sweeps):
        tau = energy.targets * energy.total_measure(pos, stars.faces)
        for cls in stars.classes:
            newton_moves(pos, stars, cls, energy, tau)


def coarse_to_fine(
    hierarchy: Hierarchy,
    vertices: np.ndarray,
    final_targets: np.ndarray,
    *,
    growth: float = 1.3,
    sweeps: int = 10,
    flat_from: int = 10**9,
    weight_power: float = 0.0,
    insert_iterations: int = 5,
    final_sweeps: int = 50,
    guard: float = 1.0,
    conformal: float = 0.05,
    reference: str = "mesh",
    gn_below: int = 0,
    gn_iterations: int = 20,
    final_kind: str = "flat",
    relax_below: int = 1000,
    conformal_final: float | None = None,
    final_gn: int = 0,
    callback=None,
) -> np.ndarray:
    """Embed the hierarchy level by level, from the tetrahedron to the input mesh."""
    n_vertices = len(vertices)
    pos = np.zeros((n_vertices, 3))
    base = hierarchy.base_faces
    place_tetrahedron(pos, base)
    last = 4
    count = 4
    rounds = hierarchy.rounds
    for j in range(len(rounds) - 1, -1, -1):
        rnd = rounds[j]
        t = final_targets if j == 0 else rnd.targets
        t = t / t.sum()
        kind = final_kind if j == 0 else ("flat" if len(rnd.faces) >= flat_from else "solid")
        cot = reference_cotangents(vertices if (j == 0 or reference == "mesh") else None, rnd.faces)
        if not np.all(np.isfinite(cot)):
            cot = np.where(np.isfinite(cot).all(axis=1, keepdims=True), cot, 1.0 / math.sqrt(3.0))
        conf = conformal
        if conformal_final is not None:
            frac = np.clip(np.log(len(rnd.faces) / 100.0) / np.log(max(len(rounds[0].faces) / 100.0, 1.0001)), 0.0, 1.0)
            conf = float(np.exp((1 - frac) * np.log(conformal) + frac * np.log(conformal_final)))
        energy = Energy(
            targets=t,
            weight=(t / t.mean()) ** weight_power,
            kind=kind,
            guard=guard,
            conformal=conf,
            cot=cot,
            small=True,
        )
        stars = insert_round(pos, rnd, energy, n_vertices, iterations=insert_iterations)
        count += len(rnd.removed)
        if count >= growth * last or j == 0 or len(rnd.faces) < relax_below:
            stars = Stars.of(rnd.faces, n_vertices)
            if len(rnd.faces) < gn_below:
                pos[:] = gauss_newton(pos, rnd.faces, energy, iterations=gn_iterations)
            if j == 0 and final_gn:
                pos[:] = gauss_newton(pos, rnd.faces, energy, iterations=final_gn, damping=1e-4)
            relax(pos, stars, energy, final_sweeps if j == 0 else sweeps)
            last = count
            if callback is not None:
                callback(j, pos, rnd.faces, t)
    return pos
