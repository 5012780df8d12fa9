"""Stiffness matrices of a triangle mesh and the Dirichlet solves the conformal maps need.

Convention: the *stiffness* matrix ``K`` is positive semi-definite, ``K = -L`` for
libigl's (negative semi-definite) cotangent Laplacian ``L``; ``u^T K u`` is twice the
Dirichlet energy of the piecewise-linear function ``u``. Rows of ``K`` sum to zero.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from stochshape.errors import NumericalError

from .ordering import nested_dissection

__all__ = [
    "LAPLACIANS",
    "stiffness",
    "positive_stiffness",
    "mesh_order",
    "factorise",
    "restrict_order",
    "dirichlet_solve",
]

#: Stiffness matrices :func:`stiffness` builds.
LAPLACIANS: tuple[str, ...] = ("cotan", "intrinsic-delaunay", "uniform")


def stiffness(vertices: np.ndarray, faces: np.ndarray, kind: str = "cotan") -> sp.csc_matrix:
    """The ``(V, V)`` positive semi-definite stiffness matrix of the mesh.

    Parameters
    ----------
    vertices : (V, 3) positions; faces : (F, 3) triangles.
    kind : ``"cotan"``, the cotangent weights ``(cot a + cot b) / 2`` of each edge (Pinkall &
        Polthier 1993; libigl's ``cotmatrix``); ``"intrinsic-delaunay"``, the cotangent
        weights of the intrinsic Delaunay triangulation of the same surface (Bobenko &
        Springborn 2007, Fisher et al. 2007; libigl's ``intrinsic_delaunay_cotmatrix``),
        whose weights are all non-negative, so the discrete maximum principle holds and
        harmonic maps fold fewer triangles on meshes with obtuse angles; ``"uniform"``, the
        graph Laplacian (Tutte 1963), which ignores the geometry.
    """
    import igl

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if kind == "cotan":
        L = igl.cotmatrix(v, f)
    elif kind == "intrinsic-delaunay":
        L = igl.intrinsic_delaunay_cotmatrix(v, f)[0]
    elif kind == "uniform":
        n = len(v)
        i = f.ravel()
        j = f[:, [1, 2, 0]].ravel()
        A = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
        A = ((A + A.T) > 0).astype(np.float64)
        return sp.csc_matrix(sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A)
    else:
        raise ValueError(f"unknown Laplacian {kind!r}; use one of {', '.join(LAPLACIANS)}")
    return sp.csc_matrix(-L)


def positive_stiffness(vertices: np.ndarray, faces: np.ndarray, *, floor: float = 1e-3) -> sp.csr_matrix:
    """The cotangent stiffness matrix with every edge weight raised to at least ``floor`` times the mean.

    With all edge weights positive, the discrete harmonic map of a disc whose boundary is
    fixed on a convex polygon is an embedding: no triangle folds (Tutte 1963; Floater 2003,
    "One-to-one piecewise linear mappings over triangulations", Math. Comp. 72, 685-696).
    Edges whose cotangent weight is above the floor keep it (negative weights come from two
    opposite angles summing past 180 degrees), so maps built with it stay close to conformal
    away from near-degenerate triangles.

    Parameters
    ----------
    vertices : (V, 3); faces : (F, 3).
    floor : the smallest edge weight, relative to the mean absolute cotangent weight.

    Returns
    -------
    csr_matrix, positive semi-definite, rows summing to zero.
    """
    L = sp.coo_matrix(-stiffness(vertices, faces, "cotan"))
    off = L.row != L.col
    rows, cols, weights = L.row[off], L.col[off], L.data[off]
    weights = np.maximum(weights, floor * np.abs(weights).mean())
    W = sp.csr_matrix((weights, (rows, cols)), shape=L.shape)
    return sp.csr_matrix(sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W)


def mesh_order(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A fill-reducing elimination order of the mesh's vertices (:func:`.ordering.nested_dissection`)."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return nested_dissection(vertices, edges)


def factorise(matrix: sp.spmatrix, order: np.ndarray | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """Factor a sparse symmetric positive-definite matrix; return its solve function.

    Parameters
    ----------
    matrix : (n, n) SPD matrix.
    order : (n,) elimination order (:func:`mesh_order`); SuperLU then factors
        ``A[order][:, order]`` as it is, without row pivoting (safe for SPD matrices).
        Without it, SuperLU's own COLAMD column order is used.

    Returns
    -------
    ``solve(b)`` for ``b`` of shape (n,) or (n, m).

    Raises
    ------
    RuntimeError
        From SuperLU when the matrix is singular.
    """
    A = sp.csc_matrix(matrix)
    if order is None:
        return sla.splu(A, permc_spec="COLAMD").solve
    order = np.asarray(order, dtype=np.int64)
    lu = sla.splu(
        sp.csc_matrix(A[order][:, order]),
        permc_spec="NATURAL",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )

    def solve(b: np.ndarray) -> np.ndarray:
        out = np.empty_like(b, dtype=np.float64)
        out[order] = lu.solve(np.ascontiguousarray(b[order], dtype=np.float64))
        return out

    return solve


def restrict_order(order: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The order of the vertices ``keep`` (sorted indices) induced by ``order``, in local indices."""
    local = np.full(len(order), -1, dtype=np.int64)
    local[keep] = np.arange(len(keep))
    sub = local[order]
    return sub[sub >= 0]


def dirichlet_solve(
    K: sp.spmatrix, fixed: np.ndarray, values: np.ndarray, order: np.ndarray | None = None
) -> np.ndarray:
    """Solve ``K x = 0`` on the free vertices with ``x[fixed] = values``.

    Parameters
    ----------
    K : (V, V) stiffness matrix.
    fixed : (B,) indices of the fixed vertices.
    values : (B, m) values at the fixed vertices.
    order : (V,) elimination order of all vertices (:func:`mesh_order`), restricted here
        to the free ones; SuperLU's COLAMD order when omitted.

    Returns
    -------
    (V, m) solution, equal to ``values`` on ``fixed``.

    Raises
    ------
    NumericalError
        If the factorisation fails or the solution is not finite.
    """
    n = K.shape[0]
    fixed = np.asarray(fixed, dtype=np.int64)
    vals = np.asarray(values, dtype=np.float64)
    free_mask = np.ones(n, dtype=bool)
    free_mask[fixed] = False
    free = np.flatnonzero(free_mask)
    K = sp.csr_matrix(K)
    K_f = K[free]
    K_ff = K_f[:, free]
    K_fb = K_f[:, fixed]
    out = np.empty((n, vals.shape[1]))
    out[fixed] = vals
    try:
        solve = factorise(K_ff, None if order is None else restrict_order(order, free))
        out[free] = solve(-(K_fb @ vals))
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise NumericalError(f"the Dirichlet Laplace system is singular: {exc}") from None
    if not np.all(np.isfinite(out)):
        raise NumericalError("the Dirichlet Laplace solve returned non-finite values")
    return out
