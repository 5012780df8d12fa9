"""From coefficient increments to vertex positions: the synthesis product, in fixed blocks.

Vertex ``i`` of a mesh at frame ``t`` is ``v_i(t) = v_i + g_i sum_k E[k, i] D_k(t)``, with
``D = c(t) - c(0)`` the increments of the coefficient path, ``E`` the basis at the mapped vertices and
``g_i`` the gain of the update rule (the shape's scale for the additive rule, the
vertex's distance to the centre for the radial one). Both terms come out of one matrix
product per block: the *operator* of a block of vertices is ``(K + 3, n)``, the basis
rows times the gains with the three coordinates of the start below them, and the
left-hand side of a block of frames holds, for each frame and coordinate, the
increments followed by a one-hot column that picks that coordinate of the start.

**Blocks.** The frames of a path and the vertices of the mesh are cut into blocks that
depend only on the run (its frame count, vertex count and basis size), never on which
frames or vertices are asked for: :class:`BlockLayout`. Every product therefore has the
same shapes whether a run is computed at once, frame by frame, streamed to disk, or on
another worker, and BLAS (whose rounding may depend on a product's shape and on its
thread count) gives the same bits. Products run on one BLAS thread each, several at a
time in a thread pool, so the result does not depend on the number of threads either.

**Output memory and threads** are the speed-only machinery of :mod:`stochshape.speed`:
the output of :meth:`Synthesis.frames` is allocated ahead while the run maps the mesh
(:func:`~stochshape.speed.prefetch`), and the products run on one BLAS thread each, in
one thread pool (:func:`~stochshape.speed.run_tasks`).

**Precision.** ``"float64"`` (the default) or ``"float32"``: the operator, the increments
and the output in single precision, faster for large bases, with relative errors of about
``1e-7`` of the shape's size (``docs/benchmarks.md`` gives the measurements).

**Method.** ``"matrix"``: the products above. ``"transform"``: a basis with a fast
transform at scattered points (:meth:`stochshape.Basis.transform_synthesis`; spherical
harmonics through ducc0) synthesises each frame and coordinate from its coefficients
without the ``(K, V)`` basis values, which wins at high degree (the crossover is measured
in ``docs/benchmarks.md``); the result equals the matrix product to
:data:`TRANSFORM_TOLERANCE` of the shape's size. ``"auto"`` (:func:`choose_method`) takes
the transform when the basis has one, its package is installed, and the degree is at
least :data:`TRANSFORM_DEGREE`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import InvalidParameterError, StochShapeError
from .speed import default_threads, one_blas_thread, run_tasks, take_prefetched
from .validation import choice_parameter

__all__ = [
    "FRAME_BLOCK",
    "OPERATOR_BYTES",
    "PRECISIONS",
    "METHODS",
    "TRANSFORM_DEGREE",
    "TRANSFORM_TOLERANCE",
    "TRANSFORM_BLOCK",
    "BasisRows",
    "BlockLayout",
    "Synthesis",
    "choose_method",
]

#: The most frames of one path in one product (``3 * FRAME_BLOCK`` rows).
FRAME_BLOCK = 64
#: The size aimed at for one vertex block of the operator, in bytes (float64).
OPERATOR_BYTES = 2**26
#: Numeric precisions of the synthesis.
PRECISIONS: tuple[str, ...] = ("float64", "float32")
#: Methods of the synthesis.
METHODS: tuple[str, ...] = ("auto", "matrix", "transform")
#: The smallest largest level at which ``"auto"`` takes a basis' fast transform.
TRANSFORM_DEGREE = 40
#: How far a transform's synthesis may lie from the matrix product, relative to the shape's size.
TRANSFORM_TOLERANCE = 1e-10
#: Vertices per block with the transform (no operator is held, so blocks can be large).
TRANSFORM_BLOCK = 65536
#: A mesh is cut into at least this many vertex blocks (of at least :data:`MIN_VERTEX_BLOCK`
#: vertices), so that small runs keep several cores busy; fixed, so results do not depend on it.
VERTEX_BLOCKS = 16
MIN_VERTEX_BLOCK = 8192
#: A mesh cut at all is cut into a multiple of this many vertex blocks, which 1, 2 and 4
#: threads share evenly.
BLOCK_MULTIPLE = 4


def _balanced(n: int, most: int) -> int:
    """The block length that cuts ``n`` items into ``ceil(n / most)`` blocks as even as possible."""
    count = max(1, math.ceil(n / most))
    return math.ceil(n / count)


@dataclass(frozen=True)
class BlockLayout:
    """How the frames of a path and the vertices of a mesh are cut into product blocks.

    Attributes
    ----------
    n_frames, n_vertices, size : the run's frame count ``T + 1``, vertex count ``V`` and
        basis size ``K``.
    frame_block : frames per block (the last block may be shorter); at most
        :data:`FRAME_BLOCK`, chosen so the blocks are as even as possible.
    vertex_block : vertices per block (the last may be shorter), at most about
        :data:`OPERATOR_BYTES` of operator each, and small enough for :data:`VERTEX_BLOCKS`
        blocks when the mesh is large enough; a mesh cut at all has a multiple of
        :data:`BLOCK_MULTIPLE` blocks, as even as possible.
    """

    n_frames: int
    n_vertices: int
    size: int
    frame_block: int
    vertex_block: int

    @classmethod
    def for_run(cls, n_frames: int, n_vertices: int, size: int, method: str = "matrix") -> BlockLayout:
        """The layout of a run; a function of the three sizes and the method alone."""
        most_vertices = TRANSFORM_BLOCK if method == "transform" else max(1024, OPERATOR_BYTES // (8 * (size + 3)))
        count = max(1, math.ceil(n_vertices / most_vertices), min(VERTEX_BLOCKS, n_vertices // MIN_VERTEX_BLOCK))
        if count > 1:
            count = BLOCK_MULTIPLE * math.ceil(count / BLOCK_MULTIPLE)
        return cls(n_frames, n_vertices, size, _balanced(n_frames, FRAME_BLOCK), math.ceil(n_vertices / count))

    def frame_ranges(self, start: int = 0, stop: int | None = None) -> list[tuple[int, int]]:
        """The frame blocks ``(first, end)`` that meet ``[start, stop)``."""
        return _ranges(self.n_frames, self.frame_block, start, self.n_frames if stop is None else stop)

    def vertex_ranges(self, start: int = 0, stop: int | None = None) -> list[tuple[int, int]]:
        """The vertex blocks ``(first, end)`` that meet ``[start, stop)``."""
        return _ranges(self.n_vertices, self.vertex_block, start, self.n_vertices if stop is None else stop)


def _ranges(n: int, block: int, start: int, stop: int) -> list[tuple[int, int]]:
    if stop <= start:
        return []
    first, last = start // block, (stop - 1) // block
    return [(b * block, min((b + 1) * block, n)) for b in range(first, last + 1)]


def choose_method(method: str, basis) -> str:
    """``"matrix"`` or ``"transform"`` for a run's ``method`` (see the module docstring).

    Raises :class:`~stochshape.errors.InvalidParameterError` for ``"transform"`` with a basis
    that has none, and :class:`~stochshape.errors.StochShapeError` when its package is missing.
    """
    choice_parameter(method, "synthesis", METHODS)
    if method == "matrix":
        return method
    if method == "transform":
        if not basis.has_transform:
            raise InvalidParameterError(
                f"synthesis='transform' needs a basis with a fast transform; {basis.describe()} has none: use "
                "synthesis='matrix'"
            )
        basis.check_transform()
        return method
    if basis.has_transform and int(np.max(basis.levels)) >= TRANSFORM_DEGREE:
        try:
            basis.check_transform()
        except StochShapeError:
            return "matrix"
        return "transform"
    return "matrix"


class BasisRows:
    """The basis at a mesh's mapped vertices, evaluated a block at a time: ``rows(first, end)``.

    Gives ``(K, end - first)`` values (row ``k`` is ``e_k``) without holding the whole
    ``(K, V)`` matrix; it pickles (a basis and the points), so workers of a cluster can
    evaluate their own blocks.
    """

    def __init__(self, basis, points: np.ndarray) -> None:
        self.basis = basis
        self.points = points

    def __call__(self, first: int, end: int) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(self.basis.evaluate(self.points[first:end])).T)


class Synthesis:
    """Vertex positions of the frames of coefficient paths, computed block by block.

    Parameters
    ----------
    basis_rows : ``(K, V)`` basis values at the mapped vertices (row ``k`` is ``e_k``), or
        a callable ``(first, end) -> (K, end - first)`` giving a block of them (so the
        whole matrix need not be held in memory).
    start : (V, 3) the vertices at the start.
    gains : the factor ``g_i`` of the update rule: a number, or ``(V,)``.
    layout : the run's :class:`BlockLayout`.
    precision : ``"float64"`` or ``"float32"``.
    threads : products computed at a time (default :func:`default_threads`); the result
        does not depend on it.
    method : ``"matrix"`` or ``"transform"`` (then ``basis_rows`` must be a
        :class:`BasisRows`, whose basis and points the transform uses).
    """

    def __init__(
        self,
        basis_rows: np.ndarray | Callable[[int, int], np.ndarray],
        start: np.ndarray,
        gains: float | np.ndarray,
        layout: BlockLayout,
        *,
        precision: str = "float64",
        threads: int | None = None,
        method: str = "matrix",
    ) -> None:
        if method == "transform" and not isinstance(basis_rows, BasisRows):
            raise InvalidParameterError("the transform synthesis needs the basis and points (a BasisRows)")
        self.method = choice_parameter(method, "synthesis", METHODS[1:])
        self._rows = basis_rows
        self.start = start
        self.gains = gains
        self.layout = layout
        self.precision = choice_parameter(precision, "precision", PRECISIONS)
        self.dtype = np.dtype(precision)
        self.threads = default_threads() if threads is None else max(1, int(threads))

    def operator(self, first: int, end: int) -> np.ndarray:
        """The ``(K + 3, end - first)`` operator of one vertex block (see the module docstring)."""
        K = self.layout.size
        rows = self._rows(first, end) if callable(self._rows) else self._rows[:, first:end]
        op = np.empty((K + 3, end - first), dtype=self.dtype)
        g = self.gains if np.isscalar(self.gains) else np.asarray(self.gains)[first:end]
        np.multiply(rows, g, out=op[:K], casting="same_kind")
        op[K:] = self.start[first:end].T
        return op

    def left_hand_side(self, path: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """``(T+1, 3, K + 3)`` rows of the products for one coefficient path ``(T+1, K, 3)`` from ``origin (K, 3)``."""
        n, K, _ = path.shape
        lhs = np.zeros((n, 3, K + 3), dtype=self.dtype)
        lhs[:, :, :K] = (path - origin).transpose(0, 2, 1)
        for c in range(3):
            lhs[:, c, K + c] = 1.0
        return lhs

    def frames(
        self,
        paths: np.ndarray,
        origin: np.ndarray,
        frames: tuple[int, int] | None = None,
        vertices: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """Positions of a range of frames and vertices of several paths.

        Parameters
        ----------
        paths : (P, T+1, K, 3) coefficient paths of ``P`` paths; they move the mesh by
            their increments from ``origin``.
        origin : (K, 3) the coefficients the paths started from (the start shape's, or
            zeros for a process whose increments do not depend on it).
        frames : ``(start, stop)``, all frames by default.
        vertices : ``(start, stop)``, all vertices by default.

        Returns
        -------
        (P, stop - start, 3, n) array in the precision of the synthesis, laid out
        ``(path, frame, coordinate, vertex)``: ``.transpose(0, 1, 3, 2)`` views it as
        vertex coordinates.
        """
        f0, f1 = (0, self.layout.n_frames) if frames is None else frames
        v0, v1 = (0, self.layout.n_vertices) if vertices is None else vertices
        out = take_prefetched((paths.shape[0], f1 - f0, 3, v1 - v0), self.dtype)

        def keep(p: int, fa: int, fb: int, a: int, b: int, block: np.ndarray) -> None:
            lo, hi, ca, cb = max(fa, f0), min(fb, f1), max(a, v0), min(b, v1)  # the wanted part
            out[p, lo - f0 : hi - f0, :, ca - v0 : cb - v0] = block[lo - fa : hi - fa, :, ca - a : cb - a]

        def place(p: int, fa: int, fb: int, a: int, b: int) -> np.ndarray | None:
            """Where a whole block can be written directly: its part of ``out``, as rows of a product."""
            if fa < f0 or fb > f1 or a < v0 or b > v1:
                return None
            view = out[p, fa - f0 : fb - f0, :, a - v0 : b - v0].reshape(3 * (fb - fa), b - a)
            return view if np.shares_memory(view, out) else None

        self.stream(paths, origin, keep, frames=(f0, f1), vertices=(v0, v1), place=place)
        return out

    def stream(
        self,
        paths: np.ndarray,
        origin: np.ndarray,
        sink: Callable[[int, int, int, int, int, np.ndarray], None],
        *,
        frames: tuple[int, int] | None = None,
        vertices: tuple[int, int] | None = None,
        place: Callable[[int, int, int, int, int], np.ndarray | None] | None = None,
    ) -> None:
        """Compute every block that meets the ranges and hand it to ``sink``, as it is made.

        ``sink(p, first_frame, end_frame, first_vertex, end_vertex, block)`` receives each
        block of path ``p`` as a ``(frames, 3, vertices)`` array (valid during the call
        only), from several threads at once; the blocks of one (frame block, vertex block)
        region, for every path, come from one thread, in path order, so a sink may
        accumulate per region without a lock. ``place(p, first_frame, end_frame,
        first_vertex, end_vertex)``, if given, may return a ``(3 frames, vertices)`` array
        with contiguous rows to compute a block straight into instead (then ``sink`` is not
        called for it).
        """
        f0, f1 = (0, self.layout.n_frames) if frames is None else frames
        v0, v1 = (0, self.layout.n_vertices) if vertices is None else vertices
        P = paths.shape[0]
        lhs = [self.left_hand_side(paths[p], origin) for p in range(P)]
        vblocks = self.layout.vertex_ranges(v0, v1)
        fblocks = self.layout.frame_ranges(f0, f1)

        def region(op: np.ndarray, a: int, b: int, fa: int, fb: int) -> None:
            out = np.empty(((fb - fa) * 3, b - a), dtype=self.dtype)
            for p in range(P):
                rows = lhs[p][fa:fb].reshape(-1, op.shape[0])
                direct = None if place is None else place(p, fa, fb, a, b)
                if direct is not None:
                    np.matmul(rows, op, out=direct)
                else:
                    np.matmul(rows, op, out=out)
                    sink(p, fa, fb, a, b, out.reshape(fb - fa, 3, b - a))

        def vertex_task(a: int, b: int) -> None:
            op = self.operator(a, b)
            for fa, fb in fblocks:
                region(op, a, b, fa, fb)

        def transformed(a: int, b: int, fa: int, fb: int) -> None:
            rows = self._rows
            K = self.layout.size
            g = self.gains if np.isscalar(self.gains) else np.asarray(self.gains)[a:b]
            for p in range(P):
                maps = lhs[p][fa:fb, :, :K].reshape(-1, K).astype(np.float64)  # (3 frames, K) increments
                out = rows.basis.transform_synthesis(maps, rows.points[a:b]).reshape(fb - fa, 3, b - a)
                out *= g
                out += self.start[a:b].T
                sink(p, fa, fb, a, b, out.astype(self.dtype, copy=False))

        if self.method == "transform":
            tasks = [functools.partial(transformed, a, b, fa, fb) for a, b in vblocks for fa, fb in fblocks]
            run_tasks(self.threads, tasks)
            return
        with one_blas_thread():
            if len(vblocks) >= self.threads or self.threads == 1:
                run_tasks(self.threads, [functools.partial(vertex_task, a, b) for a, b in vblocks])
            else:
                for a, b in vblocks:
                    op = self.operator(a, b)
                    run_tasks(self.threads, [functools.partial(region, op, a, b, fa, fb) for fa, fb in fblocks])


