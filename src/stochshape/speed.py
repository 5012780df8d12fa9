"""Speed-only machinery: compiled kernels, memory made ready ahead, one thread pool.

Nothing here states the maths: each function computes what a plain formula elsewhere
defines (named in its docstring), only faster, and the results do not depend on whether
the machinery is used (the tree pruning's only to rounding, ``1e-15`` relative). The
rest of the package reads the maths; this module holds how it is made fast on a machine:

* :func:`double_areas` and :func:`six_volumes`: libigl's compiled loops for triangle areas
  and tetrahedron volumes (three to four times faster than numpy's column arithmetic on
  large meshes), with the sign convention of libigl's volume read once from one
  tetrahedron;
* :func:`prefetch` and :func:`take_prefetched`: an output array allocated ahead, its pages
  touched on a pool thread while the run maps the mesh. The kernel hands out a fresh
  array's memory page by page when it is first written, zeroing each page: for the 34 MB
  of the paper's job (34 834 vertices, 41 frames) that takes about as long as the
  products that fill it. One such array is held at a time, of at most
  :data:`PREFETCH_BYTES` and of what the machine can give; one still being touched (which
  the kernel can stall for tens of milliseconds while it compacts memory into huge pages)
  is not waited for;
* :func:`run_tasks` and :func:`one_blas_thread`: tasks on one process-wide thread pool,
  each BLAS call on one thread, so that the result does not depend on the thread count;
* :class:`SPDFactor`: a sparse ``L D L^T`` factorisation of a symmetric positive definite
  matrix (qdldl), whose ordering and symbolic analysis a later matrix of the same pattern
  reuses (:meth:`SPDFactor.update`): the area-preserving map's systems and the manifold
  harmonics' shifted operator, refactored as the shape moves; a block of right-hand sides
  is solved in one compiled pass over the factor (numba), with qdldl's own numbers;
  :func:`factor_side_by_side` factors independent matrices on pool threads at once, and
  :func:`side_by_side` runs any independent tasks so;
* :func:`prune_contrasts`: the tree likelihood of a law that factors by node and
  coefficient in one compiled pass over the leaves (numba, the ``fast`` extra; ``None``
  without it, and :mod:`stochshape.trees` prunes with numpy).
"""

from __future__ import annotations

import functools
import math
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from . import interrupts
from .resources import available_memory

__all__ = [
    "PREFETCH_BYTES",
    "SPDFactor",
    "default_threads",
    "double_areas",
    "factor_side_by_side",
    "one_blas_thread",
    "prefetch",
    "prune_contrasts",
    "run_tasks",
    "side_by_side",
    "six_volumes",
    "take_prefetched",
]

#: The largest output :func:`prefetch` allocates ahead, in bytes.
PREFETCH_BYTES = 2**28


def default_threads() -> int:
    """Threads used for synthesis by default: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def prefetch(shape: tuple[int, ...], dtype: np.dtype | str) -> None:
    """Allocate an output of ``shape`` and ``dtype`` ahead, its pages touched on a pool thread.

    For :meth:`Synthesis.frames` (see the module docstring), which takes it through
    :func:`take_prefetched`. Nothing is done for an array larger than
    :data:`PREFETCH_BYTES` or than a quarter of the memory this process may use, nor on
    one CPU; a later prefetch replaces one that was not taken.
    """
    dtype = np.dtype(dtype)
    nbytes = math.prod(shape) * dtype.itemsize
    threads = default_threads()
    if threads == 1 or nbytes > min(PREFETCH_BYTES, available_memory() / 4):
        return

    def touched() -> np.ndarray:
        out = np.empty(shape, dtype=dtype)
        out.reshape(-1)[:: max(1, 4096 // dtype.itemsize)] = 0  # one write per page of memory
        return out

    future = _pool(threads).submit(touched)
    with _SPARE_LOCK:
        _SPARE[:] = [(tuple(shape), dtype), future]


def take_prefetched(shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """The array :func:`prefetch` allocated for ``shape`` and ``dtype``, once, if it is ready; else a new one."""
    with _SPARE_LOCK:
        key, future = _SPARE
        if key != (tuple(shape), np.dtype(dtype)) or not future.done():
            return np.empty(shape, dtype=dtype)
        _SPARE[:] = [None, None]
    if future.exception() is not None:  # it could not be allocated then: try again now
        return np.empty(shape, dtype=dtype)
    return future.result()


_SPARE_LOCK = threading.Lock()
_SPARE: list = [None, None]  # (shape, dtype) and the future of its array


def run_tasks(threads: int, tasks: list[Callable[[], None]]) -> None:
    """Run the tasks, ``threads`` at a time; re-raise the first failure.

    Tasks started from a thread of the pool itself run there, one after the other: a pool
    thread that waited on others of the pool could wait for ever.
    """
    if threads == 1 or threading.current_thread().name.startswith(_POOL_NAME):
        for task in tasks:
            task()
        interrupts.check()
        return
    pool = _pool(threads)
    futures = [pool.submit(task) for task in tasks]
    try:
        for future in futures:
            future.result()
    except BaseException:  # an interrupt or a failure: drop the tasks not yet started, wait for the others
        for future in futures:
            future.cancel()
        for future in futures:
            if not future.cancelled():
                future.exception()
        interrupts.check()  # a stop asked for takes precedence over a failure it caused
        raise
    interrupts.check()


_POOL_NAME = "stochshape-synthesis"


@functools.cache
def _pool(threads: int) -> ThreadPoolExecutor:
    """One pool of ``threads`` worker threads per process, kept for the next synthesis."""
    return ThreadPoolExecutor(threads, thread_name_prefix=_POOL_NAME)


@functools.cache
def _blas_controller():
    """The process' BLAS libraries, found once (threadpoolctl scans the loaded libraries)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread():
    """A context in which every BLAS call runs on one thread."""
    return _blas_controller().limit(limits=1, user_api="blas")


def double_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(F,)`` twice the area of each triangle, ``|(b - a) x (c - a)|``, by libigl's ``doublearea``."""
    import igl  # a core dependency, already loaded by the plugins; imported here to keep this module light

    v = np.asarray(vertices, dtype=np.float64)  # either memory layout: the bindings take both
    f = np.asarray(faces, dtype=np.int64)
    return igl.doublearea(v, f).reshape(len(f))


def six_volumes(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(F,)`` ``det[a, b, c]`` of each triangle's corners: six times the signed volume with the origin.

    libigl's ``volume`` of the tetrahedra the triangles make with an added vertex at the
    origin, times the sign of libigl's convention (:func:`_volume_sign`).
    """
    import igl

    n = len(points)
    ends = np.empty((n + 1, 3), order="F")
    ends[:n] = points
    ends[n] = 0.0
    tets = np.empty((len(faces), 4), dtype=np.int64, order="F")
    tets[:, :3] = faces
    tets[:, 3] = n
    return (6.0 * _volume_sign()) * igl.volume(ends, tets)


@functools.cache
def _volume_sign() -> float:
    """The sign relating libigl's tetrahedron volume to ``det``, read from one tetrahedron."""
    import igl

    corners = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    return float(np.sign(igl.volume(corners, np.array([[0, 1, 2, 3]]))[0]))


class SPDFactor:
    """A sparse ``L D L^T`` factorisation of a symmetric positive definite matrix, refactorable in place.

    qdldl's factorisation (an approximate minimum degree ordering, then an up-looking
    ``L D L^T`` without pivoting) of the upper triangle. :meth:`update` factors another
    matrix of the same sparsity pattern reusing the ordering and the symbolic analysis:
    on the 34 839-vertex bunny's cotangent operator plus its mass matrix, 0.09 s against
    0.15 s for a fresh factorisation, and 0.21 s for SuperLU's (a general ``L U`` in a
    symmetric minimum-degree order). Results are those of a direct solve, to rounding.

    Parameters
    ----------
    A : (n, n) sparse, symmetric positive definite (only its upper triangle is read).

    Raises
    ------
    RuntimeError
        From qdldl, if a pivot is zero (the matrix is singular or indefinite); callers
        turn it into their own error.
    """

    def __init__(self, A) -> None:
        import qdldl

        upper = self._upper(A)
        self._pattern = (upper.indptr.copy(), upper.indices.copy())
        self._solver = qdldl.Solver(upper, upper=True)
        self._factors: tuple[np.ndarray, ...] | None = None  # (L's columns, rows, values, 1 / D, order), read on use
        self.shape = upper.shape

    @staticmethod
    def _upper(A):
        import scipy.sparse as sp

        upper = sp.triu(A, format="csc")
        upper.sort_indices()
        return upper

    def update(self, A) -> SPDFactor:
        """Factor ``A`` in place of the matrix factored so far; returns this factorisation.

        With the same pattern the ordering and symbolic analysis are reused; with another
        (an entry that cancelled to zero and was dropped) the analysis is made afresh.
        """
        upper = self._upper(A)
        indptr, indices = self._pattern
        same = upper.shape == self.shape and np.array_equal(upper.indptr, indptr)
        if same and np.array_equal(upper.indices, indices):
            self._solver.update(upper, upper=True)
            self._factors = None
        else:
            self.__init__(A)
        return self

    def solve(self, b: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
        """``A^(-1) (scale b)`` for ``b`` of shape ``(n,)`` or a block ``(n, k)`` of columns.

        ``scale`` (n,) multiplies the rows of ``b`` first (a diagonal matrix, such as a lumped
        mass; none by default). A block is solved in one pass over the factor for its
        columns where numba is installed (the ``fast`` extra; 0.05 s against 0.29 s for 80
        columns of the bunny's operator, whose factor has 1.3 million entries and is read
        once instead of 80 times), the columns split between two pool threads where the
        machine has two CPUs, with the operations of qdldl's own solve in its order, so the
        same numbers bit for bit as column by column, whatever the threads.
        """
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 1:
            return self._solver.solve(b if scale is None else scale * b)
        kernel = _block_solve_kernel()
        if kernel is not None and b.shape[1] > 1:
            if self._factors is None:
                L, d, order = self._solver.factors()
                L = L.tocsc()
                self._factors = (L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data, 1.0 / d,
                                 np.asarray(order, dtype=np.int64))
            indptr, rows, values, dinv, order = self._factors
            b = np.ascontiguousarray(b)
            rescale = np.ones(len(b)) if scale is None else np.asarray(scale, dtype=np.float64)
            out = np.empty_like(b)
            threads = min(2, default_threads(), b.shape[1] // 8 or 1)
            cuts = np.linspace(0, b.shape[1], threads + 1).astype(np.int64)
            side_by_side(*(
                functools.partial(kernel, indptr, rows, values, dinv, order, b, rescale, out, int(c0), int(c1))
                for c0, c1 in zip(cuts[:-1], cuts[1:])
            ))
            return out
        if scale is not None:
            b = scale[:, None] * b
        b = np.asfortranarray(b)  # each column contiguous, as qdldl reads one
        out = np.empty_like(b)
        for j in range(b.shape[1]):
            out[:, j] = self._solver.solve(b[:, j])
        return out


def side_by_side(*tasks: Callable[[], Any]) -> list[Any]:
    """The tasks' results, the tasks run at once on the pool's threads, as many as the machine has CPUs.

    One after the other on one CPU (or from a pool thread, :func:`run_tasks`); the first
    failure is re-raised. For work whose numbers do not depend on how it is shared out: each
    task's own, each BLAS call on one thread where the caller asks (:func:`one_blas_thread`).
    """
    out: list[Any] = [None] * len(tasks)

    def run(i: int) -> Callable[[], None]:
        def task() -> None:
            out[i] = tasks[i]()
        return task

    run_tasks(min(len(tasks), default_threads()), [run(i) for i in range(len(tasks))])
    return out


def factor_side_by_side(matrices: list, factors: list[SPDFactor] | None = None) -> list[SPDFactor]:
    """:class:`SPDFactor` of each matrix, or ``factors[i].update(matrices[i])``, on pool threads at once.

    qdldl factors without holding the interpreter's lock, so two factorisations take about
    the time of one on two cores (0.11 s against 0.21 s for the area-preserving map's two
    operators of the 34 839-vertex bunny), with the numbers of one after the other.
    """
    if factors is None:
        return side_by_side(*(functools.partial(SPDFactor, A) for A in matrices))
    return side_by_side(*(functools.partial(F.update, A) for F, A in zip(factors, matrices, strict=True)))


@functools.cache
def _block_solve_kernel() -> Callable[..., None] | None:
    """The compiled block solve of :meth:`SPDFactor.solve` (numba, cached on disk), or ``None`` without numba."""
    try:
        import numba
    except ImportError:
        return None

    # no fast-math: each column's operations are qdldl's (``L x = P b``, times ``1 / D``, ``L^T x``), in its order
    @numba.njit(cache=True, boundscheck=False, nogil=True)
    def kernel(indptr, rows, values, dinv, order, b, scale, out, c0, c1):  # pragma: no cover - compiled
        n, r = len(order), c1 - c0
        x = np.empty((n, r))  # the columns c0:c1 in the factor's order
        for i in range(n):
            p = order[i]
            for c in range(r):
                x[i, c] = scale[p] * b[p, c0 + c]
        for i in range(n):  # forward, column by column of L (unit diagonal)
            for j in range(indptr[i], indptr[i + 1]):
                k, lk = rows[j], values[j]
                for c in range(r):
                    x[k, c] -= lk * x[i, c]
        for i in range(n):
            for c in range(r):
                x[i, c] *= dinv[i]
        for i in range(n - 1, -1, -1):  # backward, by L^T
            for j in range(indptr[i], indptr[i + 1]):
                k, lk = rows[j], values[j]
                for c in range(r):
                    x[i, c] -= lk * x[k, c]
        for i in range(n):
            p = order[i]
            for c in range(r):
                out[p, c0 + c] = x[i, c]

    return kernel


def prune_contrasts(
    y: np.ndarray,
    layout: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int],
    u: np.ndarray,
    bu: np.ndarray,
    pi: np.ndarray,
    a: np.ndarray,
    mu: np.ndarray,
    w: np.ndarray,
) -> tuple[float, np.ndarray] | None:
    """Felsenstein's pruning of a law that factors by node and coefficient, in one pass over the leaves.

    The quadratic form and the root's message of :func:`stochshape.trees.tree_loglik` when
    every branch's variance is ``alpha_c beta_k``, its gain ``b_c`` and its offset
    ``a_c mu_kj`` (Brownian motion and Ornstein–Uhlenbeck with one rate, exact leaves):
    the weights are then scalars per node (``u = 1 / (alpha + pi)``, ``bu = b u``, the
    message variance factors ``pi``), shared by every coefficient. Each internal node, in
    postorder (``layout``, :attr:`stochshape.trees.Tree._contrast_layout`), makes its sum
    ``h_n = sum_c bu_c x_c`` of its children's residuals ``x_c`` (a leaf's data, or an
    internal child's ``pi_c h_c``, less the branch's offset) in one pass that reads the
    children and writes ``h_n``: a leaf ``y (L, J)`` row (``J = 3 K``, the coefficients'
    coordinates flattened) is read once, where it is used, and each sum lives in one of a
    few scratch rows, never the row of a child it reads (so the loop vectorises), until
    its parent has read it. ``w (J,)`` is ``1 / beta`` per column. Returns ``(sum over
    nodes of the weighted squared residuals minus the parents' terms, the root's weighted
    sum (J,))``, or ``None`` without numba (the ``fast`` extra), when the caller takes its
    numpy path.
    """
    kernel = _contrast_kernel()
    if kernel is None:
        return None
    order, starts, kids, leaf, slot, rows = layout
    scratch = np.empty((rows + 1, y.shape[1]))  # one more row: the sum of a node of more than two children
    own = np.zeros(len(leaf))
    quad = kernel(y, order, starts, kids, leaf, slot, u, bu, pi, a, mu, w, scratch, own, bool(np.any(a)))
    return float(quad), scratch[slot[order[-1]]]


@functools.cache
def _contrast_kernel() -> Callable[..., float] | None:
    """The compiled loop of :func:`prune_contrasts` (numba, compiled once and cached on disk), or ``None``."""
    try:
        import numba
    except ImportError:
        return None

    # reassociation (vectorised sums) but no assumption of finite values: a NaN leaf reaches the result
    @numba.njit(cache=True, fastmath={"reassoc", "contract", "arcp", "nsz"}, boundscheck=False, error_model="numpy")
    def kernel(y, order, starts, kids, leaf, slot, u, bu, pi, a, mu, w, scratch, own, offsets):  # pragma: no cover
        J = w.shape[0]
        quad = 0.0
        spare = scratch[scratch.shape[0] - 1]
        for t in range(order.shape[0]):
            n = order[t]
            h = scratch[slot[n]]
            k0, k1 = starts[t], starts[t + 1]
            o = 0.0  # own[n]: the weighted square of h
            if k1 - k0 == 2:  # two children (most nodes): one fused pass
                c1, c2 = kids[k0], kids[k0 + 1]
                l1, l2 = leaf[c1] >= 0, leaf[c2] >= 0
                v1 = y[leaf[c1]] if l1 else scratch[slot[c1]]
                v2 = y[leaf[c2]] if l2 else scratch[slot[c2]]
                s1 = 1.0 if l1 else pi[c1]  # the child's residual is s v less the branch's offset
                s2 = 1.0 if l2 else pi[c2]
                b1, b2 = bu[c1], bu[c2]
                d1 = 0.0
                d2 = 0.0
                if offsets:
                    a1, a2 = a[c1], a[c2]
                    for j in range(J):
                        x1 = s1 * v1[j] - a1 * mu[j]
                        x2 = s2 * v2[j] - a2 * mu[j]
                        d1 += w[j] * x1 * x1
                        d2 += w[j] * x2 * x2
                        hj = b1 * x1 + b2 * x2
                        o += w[j] * hj * hj
                        h[j] = hj
                else:  # residual s v: an internal child's weighted square is s^2 own, known already
                    g1, g2 = b1 * s1, b2 * s2
                    if l1 and l2:
                        for j in range(J):
                            d1 += w[j] * v1[j] * v1[j]
                            d2 += w[j] * v2[j] * v2[j]
                            hj = g1 * v1[j] + g2 * v2[j]
                            o += w[j] * hj * hj
                            h[j] = hj
                    elif l1 or l2:
                        vl = v1 if l1 else v2
                        dl = 0.0
                        for j in range(J):
                            dl += w[j] * vl[j] * vl[j]
                            hj = g1 * v1[j] + g2 * v2[j]
                            o += w[j] * hj * hj
                            h[j] = hj
                        d1, d2 = (dl, s2 * s2 * own[c2]) if l1 else (s1 * s1 * own[c1], dl)
                    else:
                        for j in range(J):
                            hj = g1 * v1[j] + g2 * v2[j]
                            o += w[j] * hj * hj
                            h[j] = hj
                        d1, d2 = s1 * s1 * own[c1], s2 * s2 * own[c2]
                quad += u[c1] * d1 + u[c2] * d2
                if not l1:
                    quad -= s1 * own[c1]
                if not l2:
                    quad -= s2 * own[c2]
            else:  # one child, or more than two: child by child into the spare row
                for k in range(k0, k1):
                    c = kids[k]
                    lc = leaf[c] >= 0
                    v = y[leaf[c]] if lc else scratch[slot[c]]
                    sc = 1.0 if lc else pi[c]
                    b, ac = bu[c], a[c]
                    d = 0.0
                    for j in range(J):
                        x = sc * v[j] - ac * mu[j]
                        d += w[j] * x * x
                        spare[j] = b * x if k == k0 else spare[j] + b * x
                    quad += u[c] * d
                    if not lc:
                        quad -= sc * own[c]
                for j in range(J):
                    o += w[j] * spare[j] * spare[j]
                    h[j] = spare[j]
            own[n] = o
        return quad - pi[order[order.shape[0] - 1]] * own[order[order.shape[0] - 1]]

    return kernel
