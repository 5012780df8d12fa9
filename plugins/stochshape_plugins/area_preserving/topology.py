"""Vertex adjacency of triangle meshes, as sparse matrices and CSR arrays (numpy and scipy only)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["adjacency", "ball_min", "greedy_colouring", "own_vertices", "scrambled_order"]

#: An odd multiplier (Knuth's multiplicative hash): ``i -> i * HASH mod 2**32`` permutes ``[0, 2**32)``.
HASH = 2654435761


def adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """The symmetric 0/1 vertex adjacency ``(V, V)`` of the edges of ``faces`` (int8, no diagonal)."""
    f = np.asarray(faces, dtype=np.int64)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    a = sp.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n_vertices, n_vertices))
    a.sum_duplicates()
    a.data[:] = 1
    return a


def own_vertices(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices ``ids`` (ascending) that ``faces`` uses, and ``local`` with ``local[ids[i]] = i``.

    ``local[faces]`` is the same mesh on its own vertices, numbered in the order of ``ids``.
    """
    n = int(faces.max()) + 1
    used = np.zeros(n, dtype=bool)
    used[faces.ravel()] = True
    ids = np.flatnonzero(used)
    local = np.zeros(n, dtype=np.int64)
    local[ids] = np.arange(len(ids))
    return ids, local


def ball_min(values: np.ndarray, closed: sp.csr_matrix) -> np.ndarray:
    """The smallest of ``values`` over each vertex's closed neighbourhood ``N[i]``.

    Parameters
    ----------
    values : (V,) numbers.
    closed : (V, V) CSR adjacency with the diagonal set, so no row is empty.
    """
    return np.minimum.reduceat(values[closed.indices], closed.indptr[:-1])


def scrambled_order(ids: np.ndarray) -> np.ndarray:
    """Distinct priorities for :func:`greedy_colouring` of the vertices ``ids`` that follow no spatial order.

    Vertex indices of a mesh run along its surface, so with the index as priority the rounds of
    :func:`greedy_colouring` advance like a front, one band at a time; scattered priorities (a
    multiplicative hash of the index, the same on every call) colour in a few rounds. A vertex
    keeps its priority in any submesh that numbers it ``i`` with ``ids[i]`` its index in the mesh.
    """
    return (np.asarray(ids, dtype=np.int64) * HASH) % (1 << 32)


def greedy_colouring(adj: sp.csr_matrix, order: np.ndarray | None = None) -> np.ndarray:
    """A proper vertex colouring: adjacent vertices get different colours.

    Jones & Plassmann (1993) in rounds: an uncoloured vertex whose priority beats every
    uncoloured neighbour's takes the smallest colour its neighbours do not use, so all
    vertices coloured in one round are independent and the rounds are array operations.

    Parameters
    ----------
    adj : (V, V) CSR adjacency without diagonal.
    order : (V,) distinct priorities (lower goes first); by default the vertex index.

    Returns
    -------
    (V,) int64 colours ``0, 1, ...``; vertices without neighbours get colour 0.

    Reference: M. T. Jones, P. E. Plassmann, "A parallel graph coloring heuristic",
    SIAM J. Sci. Comput. 14(3) (1993) 654-669.
    """
    n = adj.shape[0]
    prio = np.arange(n, dtype=np.int64) if order is None else np.asarray(order, dtype=np.int64)
    indptr, indices = adj.indptr, adj.indices
    deg = np.diff(indptr)
    has = deg > 0
    starts = indptr[:-1][has]
    colour = np.full(n, -1, dtype=np.int64)
    big = np.iinfo(np.int64).max
    while True:
        todo = colour < 0
        if not todo.any():
            return colour
        # lowest priority among uncoloured neighbours
        nb_prio = np.where(todo[indices], prio[indices], big)
        best = np.full(n, big, dtype=np.int64)
        if len(indices):
            best[has] = np.minimum.reduceat(nb_prio, starts)
        pick = todo & (prio < best)
        # colours used by neighbours, as a bit mask (at most 63 colours)
        used_bits = np.where(colour[indices] >= 0, np.left_shift(1, np.maximum(colour[indices], 0)), 0)
        used = np.zeros(n, dtype=np.int64)
        if len(indices):
            used[has] = np.bitwise_or.reduceat(used_bits, starts)
        free = ~used[pick]
        lowest = free & -free
        colour[pick] = np.log2(lowest.astype(np.float64)).astype(np.int64)
