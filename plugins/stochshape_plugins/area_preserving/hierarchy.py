"""A hierarchy of coarser meshes by rounds of independent half-edge collapses.

A half-edge collapse ``u -> w`` removes vertex ``u``: the two triangles on the edge ``u w``
disappear and ``w`` takes ``u``'s place in the others. On a closed surface it keeps the
topology exactly when ``u`` and ``w`` have precisely two common neighbours (the link condition
of Dey, Edelsbrunner, Guha & Nekhayev 1999), and every triangulated sphere but the tetrahedron
has such an edge, so collapses can go on down to four vertices.

One *round* collapses many edges at once: vertices whose closed neighbourhoods are disjoint
(graph distance at least 3), so that the collapses of a round touch disjoint sets of
triangles, their link conditions can all be checked on the mesh before the round, and the
reverse step can place all their vertices at once (:mod:`.insertion`). Within the round, a
vertex's collapse is chosen by the quadric error of Garland & Heckbert (1997): the area-weighted
squared distance from its partner to the planes of the triangles merged into it so far, which
removes vertices from flat regions first and keeps the ones that carry the shape (the rims of
thin parts); edge length breaks ties. Of a vertex's :data:`TURN_ATTEMPTS` cheapest collapses,
the first that turns no surviving triangle's normal by more than :data:`MAX_TURN` is taken; a
vertex without one waits for a later round (unless no vertex has one, when the cheapest are
taken as they are).

Each vertex carries a *mass*, its share of the surface area; a removed vertex's mass goes to
its partner, so a coarse vertex's mass is the area of the cluster of fine vertices merged into
it, and each level's triangles get target areas from the masses: a corner's share is the
vertex's mass over the number of its triangles. Every level's targets sum to the surface area.

References: T. K. Dey, H. Edelsbrunner, S. Guha, D. V. Nekhayev, "Topology preserving edge
contraction", Publ. Inst. Math. (Beograd) 66(80) (1999) 23-45; M. Garland, P. S. Heckbert,
"Surface simplification using quadric error metrics", SIGGRAPH 1997, 209-216.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stochshape.errors import NumericalError

from .energy import cross
from .topology import adjacency, ball_min

__all__ = ["Round", "Hierarchy", "build_hierarchy", "corner_targets", "MAX_TURN"]

#: Collapses that turn a surviving triangle's normal by more than this (degrees) are avoided.
MAX_TURN = 78.0
#: How many of a vertex's cheapest collapses are tried against :data:`MAX_TURN` in one round.
TURN_ATTEMPTS = 3
#: The most passes of the selection of a round's collapses: each adds the local minima of the priority
#: among the vertices not yet blocked, until none is left (a smooth cost field has few local minima
#: per pass, so on a smooth mesh a few passes would leave most of the round's candidates out).
PICK_PASSES = 64

#: Costs are rounded to this resolution (for a unit-area surface), and ties broken by vertex index,
#: so that the order of the collapses does not change under a rigid motion, whose round-off
#: moves a cost by ~1e-16 relative.
COST_QUANTUM = 2.0**-40


@dataclass(frozen=True)
class Round:
    """One round of collapses, from the finer mesh ``faces`` to the next coarser one.

    Attributes
    ----------
    faces : (F, 3) triangles of the finer mesh (global vertex indices).
    targets : (F,) target areas of those triangles.
    removed : (n,) the vertices the round removes; no two share a neighbour.
    partner : (n,) the vertex each removed vertex was merged into (one of its neighbours).
    """

    faces: np.ndarray
    targets: np.ndarray
    removed: np.ndarray
    partner: np.ndarray


@dataclass(frozen=True)
class Hierarchy:
    """Rounds of collapses, finest first, down to a tetrahedron.

    Attributes
    ----------
    rounds : the rounds; ``rounds[0]`` starts from the input mesh (empty for a tetrahedron).
    base_faces : (4, 3) the tetrahedron's triangles; ``base_targets`` their target areas.
    """

    rounds: list[Round]
    base_faces: np.ndarray
    base_targets: np.ndarray


def corner_targets(faces: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Target area of each triangle: the sum over its corners of ``mass / (triangles at the corner)``."""
    count = np.bincount(faces.ravel(), minlength=len(mass)).astype(np.float64)
    share = np.divide(mass, count, out=np.zeros_like(mass), where=count > 0)
    return share[faces].sum(axis=1)


def _edges_with_common_neighbours(adj: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every directed edge ``(src, dst)`` of the adjacency and ``|N(src) & N(dst)|``, grouped by ``src``.

    The counts are the entries of ``A @ A`` on the pattern of ``A`` (one sparse product and one
    element-wise product); ``src`` is ascending, ``dst`` in the product's storage order.
    """
    a = adj.astype(np.int32)
    counts = sp.csr_matrix(a.multiply(a @ a))
    src = np.repeat(np.arange(adj.shape[0], dtype=np.int64), np.diff(counts.indptr))
    return src, counts.indices.astype(np.int64), counts.data


def _cheapest(
    candidate: np.ndarray, keys: tuple[np.ndarray, ...], starts: np.ndarray, counts: np.ndarray
) -> np.ndarray:
    """In each group of consecutive entries, the candidate that is smallest in ``keys`` (compared in order).

    Parameters
    ----------
    candidate : (m,) bool; keys : integer arrays (m,), the first compared first, the last unique
        within a group; starts, counts : (g,) where each group starts and its size.

    Returns
    -------
    The indices of the chosen entries, ascending; a group without candidates has none.
    """
    cand = candidate.copy()
    big = np.iinfo(np.int64).max
    for key in keys:
        k = np.where(cand, key, big)
        cand &= k == np.repeat(np.minimum.reduceat(k, starts), counts)
    return np.flatnonzero(cand)


@dataclass(frozen=True)
class _CornerGroups:
    """The corners of a mesh grouped by vertex: vertex ``i``'s are ``order[start[i]:start[i] + count[i]]``."""

    order: np.ndarray
    start: np.ndarray
    count: np.ndarray

    @classmethod
    def of(cls, fc: np.ndarray, n: int) -> _CornerGroups:
        corner_vertex = fc.ravel()
        count = np.bincount(corner_vertex, minlength=n)
        return cls(np.argsort(corner_vertex, kind="stable"), np.r_[0, np.cumsum(count)][:-1], count)


def _normal_turn(
    vertices: np.ndarray, fc: np.ndarray, groups: _CornerGroups, u: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """The smallest cosine between a surviving triangle's normal before and after each collapse ``u -> w``.

    Returns ``(len(u),)``: 1 when no triangle turns, -1 for a reversal or a triangle that becomes
    degenerate.
    """
    deg = groups.count[u]
    first = np.cumsum(deg) - deg
    pair = np.repeat(np.arange(len(u)), deg)
    corner = groups.order[np.repeat(groups.start[u], deg) + np.arange(int(deg.sum())) - np.repeat(first, deg)]
    f, k = corner // 3, corner % 3
    a = fc[f, (k + 1) % 3]
    b = fc[f, (k + 2) % 3]
    wp = w[pair]
    keep = (a != wp) & (b != wp)
    xu, xw, xa, xb = vertices[u[pair]], vertices[wp], vertices[a], vertices[b]
    n_old = cross(xa - xu, xb - xu)
    n_new = cross(xa - xw, xb - xw)
    norm = np.sqrt(np.einsum("ij,ij->i", n_old, n_old) * np.einsum("ij,ij->i", n_new, n_new))
    cos = np.einsum("ij,ij->i", n_old, n_new) / np.maximum(norm, 1e-300)
    cos = np.where(keep, np.where(norm > 0, cos, -1.0), 1.0)
    return np.minimum.reduceat(cos, first) if len(u) else np.ones(0)


def _quadrics(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Garland-Heckbert quadrics ``(V, 4, 4)``: area-weighted sums of the planes of each vertex's triangles."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    nrm = cross(b - a, c - a)
    dbl = np.linalg.norm(nrm, axis=1)
    unit_n = nrm / np.maximum(dbl, 1e-300)[:, None]
    plane = np.concatenate([unit_n, -np.einsum("ij,ij->i", unit_n, a)[:, None]], axis=1)
    per_face = (0.5 * dbl)[:, None, None] * plane[:, :, None] * plane[:, None, :]
    q = np.zeros((len(vertices), 16))
    for i in range(3):
        q += np.stack([np.bincount(faces[:, i], weights=per_face.reshape(-1, 16)[:, j], minlength=len(vertices))
                       for j in range(16)], axis=1)
    return q.reshape(-1, 4, 4)


def build_hierarchy(vertices: np.ndarray, faces: np.ndarray, mass: np.ndarray) -> Hierarchy:
    """Collapse a closed genus-0 mesh to a tetrahedron in rounds of independent collapses.

    Parameters
    ----------
    vertices : (V, 3) positions of a unit-area surface (they order the collapses).
    faces : (F, 3) triangles of a closed, manifold genus-0 mesh.
    mass : (V,) vertex masses (a third of the area of the triangles around each).

    Returns
    -------
    Hierarchy

    Raises
    ------
    NumericalError
        If no collapse satisfies the link condition before four vertices are left (which cannot
        happen on a valid triangulated sphere).
    """
    n = len(vertices)
    fc = np.asarray(faces, dtype=np.int64)
    m = np.asarray(mass, dtype=np.float64).copy()
    quadric = _quadrics(vertices, fc)
    alive = np.zeros(n, dtype=bool)
    alive[fc.ravel()] = True
    eye = sp.identity(n, dtype=np.int8, format="csr")
    rounds: list[Round] = []
    big = np.iinfo(np.int64).max
    min_cos = np.cos(np.radians(MAX_TURN))
    while alive.sum() > 4:
        adj = adjacency(fc, n)
        src, dst, common = _edges_with_common_neighbours(adj)
        link = np.flatnonzero(common == 2)
        if link.size == 0:
            raise NumericalError(
                f"mesh simplification stalled at {int(alive.sum())} vertices: no edge satisfies the link "
                "condition; is the mesh a closed genus-0 manifold?"
            )
        xw = np.concatenate([vertices[dst[link]], np.ones((link.size, 1))], axis=1)
        error = np.maximum(np.einsum("ij,ijk,ik->i", xw, quadric[src[link]], xw), 0.0)
        length = np.linalg.norm(vertices[src[link]] - vertices[dst[link]], axis=1)
        q_err = np.round(error / COST_QUANTUM).astype(np.int64)
        q_len = np.round(length / COST_QUANTUM**0.5).astype(np.int64)
        # each vertex's collapses in order of cost (error, then length, then partner); the first
        # that turns no triangle too far is its collapse; a vertex without one has none, unless no
        # vertex has one (then the cheapest collapses are taken as they are)
        ls, ld = src[link], dst[link]
        starts = np.flatnonzero(np.r_[True, ls[1:] != ls[:-1]])  # the edges come grouped by source
        counts = np.diff(np.r_[starts, len(ls)])
        untried = np.ones(len(ls), dtype=bool)
        chosen = np.full(n, -1, dtype=np.int64)
        groups = _CornerGroups.of(fc, n)
        firsts = np.zeros(0, dtype=np.int64)
        for attempt in range(TURN_ATTEMPTS):
            trial = _cheapest(untried & (chosen[ls] < 0), (q_err, q_len, ld), starts, counts)
            if attempt == 0:
                firsts = trial
            if trial.size == 0:
                break
            untried[trial] = False
            flat = _normal_turn(vertices, fc, groups, ls[trial], ld[trial]) >= min_cos
            chosen[ls[trial[flat]]] = trial[flat]
        if not (chosen >= 0).any():
            chosen[ls[firsts]] = firsts
        best = chosen[chosen >= 0]
        u_all, w_all = src[link][best], dst[link][best]
        rank = np.empty(len(u_all), dtype=np.int64)
        rank[np.lexsort((u_all, q_len[best], q_err[best]))] = np.arange(len(u_all))
        prio = np.full(n, big, dtype=np.int64)
        prio[u_all] = rank
        partner = np.full(n, -1, dtype=np.int64)
        partner[u_all] = w_all
        closed = (adj + eye).tocsr()
        selected = np.zeros(n, dtype=bool)
        blocked = np.zeros(n, dtype=bool)
        for _ in range(PICK_PASSES):  # a vertex is picked when it has the lowest priority within distance 2
            p = np.where(blocked, big, prio)
            pick = (p < big) & (p == ball_min(ball_min(p, closed), closed))
            if not pick.any():
                break
            selected |= pick
            blocked |= (closed @ (closed @ pick.astype(np.int32))) > 0
        u = np.flatnonzero(selected)
        surplus = int(alive.sum()) - 4
        if len(u) > surplus:
            u = np.sort(u[np.argsort(prio[u])[:surplus]])
        w = partner[u]
        rounds.append(Round(faces=fc, targets=corner_targets(fc, m), removed=u, partner=w))
        np.add.at(m, w, m[u])
        m[u] = 0.0
        quadric[w] += quadric[u]
        alive[u] = False
        relabel = np.arange(n)
        relabel[u] = w
        g = relabel[fc]
        keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 2] != g[:, 0])
        fc = g[keep]
    return Hierarchy(rounds=rounds, base_faces=fc, base_targets=corner_targets(fc, m))
