"""Putting removed vertices back: the base tetrahedron and the reverse of a round of collapses.

The coarse-to-fine embedding (in the manner of Praun & Hoppe 2003) starts from the base
tetrahedron of the hierarchy (:mod:`.hierarchy`) on a regular spherical tetrahedron and undoes
the rounds of collapses in reverse order. Undoing the collapse ``u -> w`` gives back the
triangles around ``u``; ``u`` must go into its *kernel*, the region where all of them are
positively oriented (an intersection of hemispheres). The kernel is never empty: the coarser
map is an embedding around ``w``, so points close to ``w``, pushed into the wedge between the
two triangles on the edge ``u w``, are in it. The vertices of one round share no neighbour, so
they are placed all at once.

Reference: E. Praun, H. Hoppe, "Spherical parametrization and remeshing", ACM Trans. Graph.
22(3) (SIGGRAPH 2003) 340-349.
"""

from __future__ import annotations

import math

import numpy as np

from stochshape.errors import NumericalError

from .energy import MIN_DET, Energy, corner_terms, cross, measure
from .hierarchy import Round
from .local import Stars, newton_moves, tangent_frames, unit

__all__ = ["place_tetrahedron", "insert_round", "centre_in_kernel"]

#: The analytic-centre iteration leaves a vertex once its Newton decrement (of the log barrier) is below this.
CENTRED = 1e-6
#: How many valid points on the way into the wedge have their energy compared with the centroid's.
EPS_TRIED = 2
#: Points tried on the way from the partner into the wedge, at distances shrinking by 4.
CANDIDATE_STEPS = 30


def place_tetrahedron(pos: np.ndarray, faces: np.ndarray) -> None:
    """Put the four vertices of ``faces`` at a regular tetrahedron, positively oriented, in place."""
    verts = np.unique(faces)
    corners = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64) / math.sqrt(3.0)
    pos[verts] = corners
    if measure(pos, faces, "solid").min() <= 0:
        pos[verts[[0, 1]]] = corners[[1, 0]]
    if measure(pos, faces, "solid").min() <= 0:
        raise NumericalError("the base tetrahedron could not be oriented: its four triangles are not a closed surface")


def insert_round(pos: np.ndarray, rnd: Round, energy: Energy, n_vertices: int, *, iterations: int = 5) -> Stars:
    """Place the vertices a round removed inside the kernels of their rings, in place.

    Each removed vertex ``u`` is tried at the centroid of its ring, half-way between it and the
    partner ``w``, and at points ``w + eps d`` with ``d`` the bisector of the inward normals of the
    two triangles on the edge ``u w`` and ``eps`` shrinking by 4 from a quarter of the nearest
    neighbour's distance. Of the valid points (every triangle around ``u`` positively oriented,
    so of finite energy) it takes the one of lowest energy among the centroid, the midpoint and
    the first :data:`EPS_TRIED` valid wedge points (the points nearer the partner only crowd
    it), then moves towards the analytic centre of its
    kernel (:func:`centre_in_kernel`) and takes Newton steps on its energy
    (:func:`.local.newton_moves`).

    Parameters
    ----------
    pos : (V, 3) unit vectors, updated in place: an embedding of the coarser mesh on entry, of
        ``rnd.faces`` on return.
    rnd : the round to undo; energy : the finer level's energy; n_vertices : V.
    iterations : Newton steps per inserted vertex.

    Returns
    -------
    The corner arrays (:class:`.local.Stars`, without colouring) of the finer mesh.

    Raises
    ------
    NumericalError
        If some vertex has no valid point, which means that the coarser map folds, or nearly so,
        around its partner.
    """
    faces = rnd.faces
    stars = Stars.of(faces, n_vertices, colour=False)
    u, w = rnd.removed, rnd.partner
    if len(u) == 0:
        return stars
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
    starts = np.r_[0, np.flatnonzero(np.diff(owner)) + 1]
    # the bisector of the inward normals of the two triangles on the edge u w, tangent at w
    on_edge = (ia == w[owner]) | (ib == w[owner])
    d = np.zeros((n, 3))
    np.add.at(d, owner[on_edge], unit(cross(a[on_edge], b[on_edge])))
    d -= np.einsum("ij,ij->i", d, pw)[:, None] * pw
    d /= np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]  # zero (no wedge) only for a folded map
    reach = np.minimum(np.linalg.norm(a - pw[owner], axis=1), np.linalg.norm(b - pw[owner], axis=1))
    eps = 0.25 * np.minimum.reduceat(np.where(reach > 0, reach, np.inf), starts)
    centroid = np.zeros((n, 3))
    np.add.at(centroid, owner, a)
    size = np.linalg.norm(centroid, axis=1)
    centroid = np.where((size > 1e-9)[:, None], centroid / np.maximum(size, 1e-300)[:, None], pw)
    middle = centroid + pw
    middle = np.where((np.linalg.norm(middle, axis=1) > 1e-9)[:, None], middle, pw)
    shrink = 0.25 ** np.arange(CANDIDATE_STEPS)
    cands = np.concatenate([centroid[None], unit(middle)[None],
                            pw[None] + (shrink[:, None, None] * eps[None, :, None]) * d[None]], axis=0)
    cands /= np.linalg.norm(cands, axis=2, keepdims=True)
    # the orientation test for every candidate, the energy only for the shortlist
    normal = cross(a, b)
    det = np.einsum("cmj,mj->cm", cands[:, owner], normal)
    ok = np.minimum.reduceat(det, starts, axis=1) > MIN_DET  # (C, n)
    short = _shortlist(ok)  # (S, n) candidate indices
    cols = np.arange(n)
    S, m = len(short), len(owner)
    rep = np.tile(np.arange(m), S)
    trial = cands[short[:, owner], owner[None, :]].reshape(-1, 3)
    terms = corner_terms(trial, a[rep], b[rep], t[rep], wt[rep], energy, cot[rep])
    group = (np.arange(S)[:, None] * n + owner[None, :]).ravel()
    e = np.bincount(group, weights=terms.energy, minlength=S * n).reshape(S, n)
    e = np.where(ok[short, cols[None, :]], e, np.inf)  # finite where every triangle is oriented
    choice = short[np.argmin(e, axis=0), cols]
    valid = ok.any(axis=0)
    pos[u[valid]] = cands[choice[valid], np.flatnonzero(valid)]
    if not valid.all():
        raise NumericalError(
            f"could not insert {int((~valid).sum())} vertices into their rings without folding a triangle: "
            "the coarser map folds around their partners"
        )
    centre_in_kernel(pos, u, owner, a, b)
    newton_moves(pos, stars, u, energy, tau, iterations=iterations)
    return stars


def _shortlist(ok: np.ndarray) -> np.ndarray:
    """The candidates whose energies are compared, ``(2 + EPS_TRIED, n)`` row indices of ``ok`` ``(C, n)``.

    They are the centroid (row 0), the midpoint (row 1) and the first :data:`EPS_TRIED` valid
    points on the way into the wedge (rows 2 onwards, the farthest from the partner first); a
    vertex with fewer valid wedge points repeats its last one (or the first wedge point).
    """
    n = ok.shape[1]
    rank = np.cumsum(ok[2:], axis=0)  # how many valid wedge points up to each
    rows = [np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64)]
    previous = np.zeros(n, dtype=np.int64)
    for j in range(1, EPS_TRIED + 1):
        previous = np.where(rank[-1] >= j, np.argmax(rank >= j, axis=0), previous)
        rows.append(2 + previous)
    return np.stack(rows)


def centre_in_kernel(
    pos: np.ndarray,
    verts: np.ndarray,
    owner: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    *,
    iterations: int = 8,
) -> None:
    """Move each vertex towards the analytic centre of its kernel, in place.

    The kernel of a vertex is where every triangle ``(p, a_k, b_k)`` around it is positively
    oriented, ``det_k = p . (a_k x b_k) > 0``. Damped Newton steps on the barrier
    ``-sum_k log det_k`` (convex in the gnomonic chart at the current point), halved until the
    barrier decreases and every ``det_k`` stays above :data:`.energy.MIN_DET`, then doubled while
    it keeps decreasing (from close to an edge of the kernel a Newton step only doubles the
    distance to it), move a vertex placed near its partner into the interior.

    Parameters
    ----------
    pos : (V, 3), updated in place; verts : (n,) independent vertices.
    owner : (m,) the position in ``verts`` of each triangle ``(p, a_k, b_k)``; a, b : (m, 3).
    """
    n = len(verts)
    normal = cross(a, b)

    def barrier(p0: np.ndarray, direction: np.ndarray, step: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """The barrier at ``p0 + step direction`` of the vertices ``sel`` (infinite elsewhere)."""
        val = np.full(n, np.inf)
        idx = np.flatnonzero(sel)
        if len(idx) == 0:
            return val
        rows = sel[owner]
        o = owner[rows]
        trial = unit(p0[idx] + step[idx, None] * direction[idx])
        where = np.full(n, -1)
        where[idx] = np.arange(len(idx))
        dt = np.einsum("ij,ij->i", trial[where[o]], normal[rows])
        bad = np.bincount(o, weights=(dt <= MIN_DET).astype(np.float64), minlength=n) > 0
        out = -np.bincount(o, weights=np.log(np.maximum(dt, 1e-300)), minlength=n)
        val[idx] = np.where(bad, np.inf, out)[idx]
        return val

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
        direction = dx[:, None] * e1 + dy[:, None] * e2
        # a vertex whose Newton decrement is below CENTRED is at the centre to within what matters
        # here (it only has to be away from the kernel's edges) and stays where it is
        centred = -(G1 * dx + G2 * dy) <= CENTRED
        if centred.all():
            break
        f0 = -np.bincount(owner, weights=np.log(det), minlength=n)
        step = np.ones(n)
        best = f0.copy()
        accepted = centred.copy()
        for _h in range(30):
            fv = barrier(p0, direction, step, ~accepted)
            good = ~accepted & (fv < f0)
            best[good] = fv[good]
            accepted |= good
            if accepted.all():
                break
            step[~accepted] *= 0.5
        grow = accepted & ~centred
        for _g in range(30):
            if not grow.any():
                break
            longer = np.where(grow, 2.0 * step, step)
            fv = barrier(p0, direction, longer, grow)
            better = grow & (fv < best)
            step[better] = longer[better]
            best[better] = fv[better]
            grow = better
        moved = accepted & ~centred
        if not moved.any():
            break
        pos[verts[moved]] = unit(p0[moved] + step[moved, None] * direction[moved])
