"""A hierarchy of coarser meshes by rounds of independent half-edge collapses.

A half-edge collapse ``u -> w`` removes vertex ``u``: the two triangles on the edge
``u w`` disappear and ``w`` takes ``u``'s place in the others. On a closed surface it
keeps the topology (a manifold of the same genus) exactly when ``u`` and ``w`` have
precisely two common neighbours, the link condition of Dey, Edelsbrunner, Guha &
Nekhayev (1999); every triangulated sphere but the tetrahedron has such an edge
(Steinitz), so collapses can go on down to four vertices.

One *round* collapses many edges at once: vertices whose closed neighbourhoods are
disjoint (graph distance at least 3), chosen shortest edge first, so that the collapses
of a round touch disjoint sets of triangles, their link conditions can all be checked on
the mesh before the round, and the reverse step (inserting the round's vertices back) can
place them all at once. Each vertex carries a *mass* (its share of the surface area); a
removed vertex passes its mass in equal parts to its neighbours, and each level's
triangles get target areas from the masses (a corner's share is the vertex mass over the
number of its triangles), so every level's targets sum to the surface area.

Reference: T. K. Dey, H. Edelsbrunner, S. Guha, D. V. Nekhayev, "Topology preserving edge
contraction", Publ. Inst. Math. (Beograd) 66(80) (1999) 23-45.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stochshape.errors import NumericalError

from .topology import adjacency, ball_min

__all__ = ["Round", "Hierarchy", "build_hierarchy", "corner_targets"]

#: Resolution of the quantised edge lengths that order the collapses (relative to a unit-area
#: surface): ties at this resolution are broken by vertex index, so the order does not change
#: under rigid motions, whose round-off moves a length by ~1e-16.
LENGTH_QUANTUM = 2.0**-32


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
    rounds : the rounds, ``rounds[0]`` starting from the input mesh.
    base_faces : (4, 3) the tetrahedron's triangles; ``base_targets`` their target areas.
    """

    rounds: list[Round]
    base_faces: np.ndarray
    base_targets: np.ndarray

    @property
    def base_vertices(self) -> np.ndarray:
        """The four vertices of the tetrahedron (sorted)."""
        return np.unique(self.base_faces)


def corner_targets(faces: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Target area of each triangle: the sum over its corners of ``mass / (triangles at the corner)``."""
    count = np.bincount(faces.ravel(), minlength=len(mass)).astype(np.float64)
    share = np.divide(mass, count, out=np.zeros_like(mass), where=count > 0)
    return share[faces].sum(axis=1)


def _common_neighbours(adj: sp.csr_matrix, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``|N(src) & N(dst)|`` for each pair (vertices adjacent in ``adj``)."""
    n = adj.shape[0]
    a = adj.astype(np.int32)
    c = (a @ a).tocsr()
    c.sort_indices()
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(c.indptr))
    keys = rows * n + c.indices
    pos = np.searchsorted(keys, src * n + dst)
    pos = np.minimum(pos, len(keys) - 1)
    found = keys[pos] == src * n + dst
    return np.where(found, c.data[pos], 0)


def _normal_turn(vertices: np.ndarray, fc: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The smallest cosine between a surviving triangle's normal before and after each collapse.

    Half-edge ``h = 3 f + k`` runs from corner ``k`` of face ``f`` to the next corner, and its
    collapse moves ``fc[f, k]`` onto ``dst[h]``. Returns ``(3F,)``: 1 when no triangle turns,
    -1 for a reversal (or a triangle that becomes degenerate).
    """
    n = len(vertices)
    corner_vertex = fc.ravel()
    order = np.argsort(corner_vertex, kind="stable")  # corners (and half-edges) grouped by vertex
    counts = np.bincount(corner_vertex, minlength=n)
    start = np.r_[0, np.cumsum(counts)][:-1]
    slot_u = corner_vertex[order]
    d = counts[slot_u]
    first = np.cumsum(d) - d
    pair_h = np.repeat(order, d)
    pair_c = order[np.repeat(start[slot_u], d) + np.arange(int(d.sum())) - np.repeat(first, d)]
    f, k = pair_c // 3, pair_c % 3
    u = corner_vertex[pair_c]
    a = fc[f, (k + 1) % 3]
    b = fc[f, (k + 2) % 3]
    w = dst[pair_h]
    keep = (a != w) & (b != w)
    xu, xw, xa, xb = vertices[u], vertices[w], vertices[a], vertices[b]
    n_old = np.cross(xa - xu, xb - xu)
    n_new = np.cross(xa - xw, xb - xw)
    norm = np.linalg.norm(n_old, axis=1) * np.linalg.norm(n_new, axis=1)
    cos = np.einsum("ij,ij->i", n_old, n_new) / np.maximum(norm, 1e-300)
    cos = np.where(keep, np.where(norm > 0, cos, -1.0), 1.0)
    out = np.empty(len(dst))
    out[order] = np.minimum.reduceat(cos, first)
    return out


def build_hierarchy(vertices: np.ndarray, faces: np.ndarray, mass: np.ndarray, spread: str = "partner",
                    max_turn: float = 78.0, order_by: str = "length") -> Hierarchy:
    """Collapse a closed genus-0 mesh to a tetrahedron in rounds of independent collapses.

    Parameters
    ----------
    vertices : (V, 3) positions of a unit-area surface (they order the collapses).
    faces : (F, 3) triangles of a closed, manifold genus-0 mesh.
    mass : (V,) vertex masses (for instance a third of the area of the triangles around each).

    Returns
    -------
    Hierarchy

    Raises
    ------
    NumericalError
        If no collapse satisfies the link condition before four vertices are left (which
        cannot happen on a valid triangulated sphere).
    """
    n = len(vertices)
    fc = np.asarray(faces, dtype=np.int64)
    m = np.asarray(mass, dtype=np.float64).copy()
    total_mass = float(m.sum())
    alive = np.zeros(n, dtype=bool)
    alive[fc.ravel()] = True
    eye = sp.identity(n, dtype=np.int8, format="csr")
    rounds: list[Round] = []
    big = np.iinfo(np.int64).max
    while alive.sum() > 4:
        adj = adjacency(fc, n)
        src = fc.ravel()
        dst = fc[:, [1, 2, 0]].ravel()
        ok = _common_neighbours(adj, src, dst) == 2
        if max_turn < 180.0:
            flat = ok & (_normal_turn(vertices, fc, dst) >= np.cos(np.radians(max_turn)))
            if flat.any():
                ok = flat
        length = np.linalg.norm(vertices[src] - vertices[dst], axis=1)
        if order_by == "mass":
            merged = (m[src] + m[dst]) / total_mass
            cost = np.round(merged / LENGTH_QUANTUM * 1e-3).astype(np.int64)
        else:
            cost = np.round(length / LENGTH_QUANTUM).astype(np.int64)
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            raise NumericalError(
                f"mesh simplification stalled at {int(alive.sum())} vertices: no edge satisfies the link "
                "condition; is the mesh a closed genus-0 manifold?"
            )
        # the best collapse of each vertex: lowest cost, then lowest partner index
        order = cand[np.lexsort((dst[cand], cost[cand], src[cand]))]
        first = np.r_[True, src[order][1:] != src[order][:-1]]
        best = order[first]
        u_all, w_all, c_all = src[best], dst[best], cost[best]
        # priority: rank by (cost, vertex)
        rank = np.empty(len(u_all), dtype=np.int64)
        rank[np.lexsort((u_all, c_all))] = np.arange(len(u_all))
        prio = np.full(n, big, dtype=np.int64)
        prio[u_all] = rank
        partner = np.full(n, -1, dtype=np.int64)
        partner[u_all] = w_all
        closed = (adj + eye).tocsr()
        selected = np.zeros(n, dtype=bool)
        blocked = np.zeros(n, dtype=bool)
        for _ in range(4):
            p = np.where(blocked, big, prio)
            pick = (p < big) & (p == ball_min(ball_min(p, closed), closed))
            if not pick.any():
                break
            selected |= pick
            near = closed @ (closed @ pick.astype(np.int32))
            blocked |= near > 0
        u = np.flatnonzero(selected)
        surplus = int(alive.sum()) - 4
        if len(u) > surplus:
            u = u[np.argsort(prio[u])[:surplus]]
            u.sort()
        w = partner[u]
        targets = corner_targets(fc, m)
        rounds.append(Round(faces=fc, targets=targets, removed=u, partner=w))
        if spread == "ring":  # pass each removed vertex's mass to its neighbours in equal parts
            deg = np.diff(adj.indptr)[u]
            ring = adj[u]
            share = np.repeat(m[u] / deg, np.diff(ring.indptr))
            np.add.at(m, ring.indices, share)
        else:  # to its partner: a vertex's mass is the area of the cluster merged into it
            np.add.at(m, w, m[u])
        m[u] = 0.0
        alive[u] = False
        relabel = np.arange(n)
        relabel[u] = w
        g = relabel[fc]
        keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 2] != g[:, 0])
        fc = g[keep]
    return Hierarchy(rounds=rounds, base_faces=fc, base_targets=corner_targets(fc, m))
