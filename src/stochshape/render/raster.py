"""Vectorised rasterisation of triangles with a depth buffer, in numpy alone.

Conventions
-----------
* **Samples.** The target is a ``(height, width)`` grid of samples; sample ``(row j,
  column i)`` has its centre at the screen point ``(x, y) = (i + 0.5, j + 0.5)``, with
  ``x`` to the right and ``y`` downwards, both in sample units.
* **Coverage.** A sample belongs to a triangle when its centre lies strictly inside it,
  or on one of its edges that the tie rule gives to it: of the two directions along an
  edge, the triangle whose counter-clockwise boundary runs in the direction with
  ``dy > 0``, or ``dy = 0`` and ``dx > 0``, owns the edge. A sample on an edge shared
  by two triangles therefore belongs to exactly one of them: a closed surface has no
  cracks and no sample is counted twice. Triangles of zero area cover nothing.
* **Exact tests.** Screen positions are snapped to :data:`SUBPIXEL` of a sample before
  the edge tests, which then run on whole numbers (float32 for small triangles, float64
  for large ones, both exact), so the tie rule holds exactly.
* **Depth.** Smaller depth is nearer; each covered sample takes the depth of the
  triangle's plane at its centre, rounded to float32, and the nearest triangle wins
  (exact ties go to the triangle tested first).

Algorithm
---------
No Python loop runs per triangle. Each triangle's box of candidate samples (the samples
whose centres lie within its bounding box, clipped to the grid) is computed at once for
all triangles; those with no candidate sample are dropped (on a dense mesh, most
triangles smaller than a sample). The rest are binned by the box's width and height,
each rounded up to a size class (1, 2, 3, 4, 6, 8, 12, 16, ...), and each bin is tested
as one ``(rows, columns, triangles)`` array: an edge function is affine, so it is the sum
of a per-row and a per-column term, and the whole array costs one broadcast addition per
edge plus a minimum and a comparison. The depth buffer is a single
:func:`numpy.minimum.at` over int64 keys that hold the float32 depth's bits (which sort
like the depth, as it is made non-negative) above the triangle's number.

Optionally (``first``) the triangles likely to hide the others are drawn first, the
largest depth drawn so far is taken over tiles of :data:`TILE` x :data:`TILE` samples,
and the other triangles that lie behind everything in the tiles they touch are dropped
before their edge tests. On an open scan most triangles facing away from the viewer go
this way (on the bunny seen from the side, 29 000 of 35 000).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["SUBPIXEL", "TILE", "Fragments", "rasterise"]

#: Screen positions are snapped to this fraction of a sample.
SUBPIXEL = 1.0 / 16.0

_SCALE = 1.0 / SUBPIXEL
#: Box sides (in samples) of the size classes; larger boxes round up to a multiple of the last.
_CLASSES = np.array([1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024])
#: Boxes up to this side are tested in float32, which is exact for them (edge values below 2**24).
_FLOAT32_SIDE = 128
#: Side in samples of the square tiles whose farthest depth lets hidden triangles be skipped.
TILE = 8
#: Neighbouring bins of size classes with fewer triangles than this in all are merged.
_SMALL_BIN = 512
_MERGE_SIDE = 64
#: Most samples tested in one array (memory stays near 100 MB whatever the triangles).
_CHUNK = 1 << 21
_EMPTY = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Fragments:
    """The nearest triangle at every sample of a rasterised grid.

    Attributes
    ----------
    width, height : int
        Size of the sample grid.
    covered : numpy.ndarray
        ``(n,)`` int64 flat (row-major) indices of the samples that show a triangle,
        increasing.
    seen : numpy.ndarray
        ``(n,)`` int64: the index (into the ``faces`` given to :func:`rasterise`) of the
        triangle seen at each covered sample.
    """

    width: int
    height: int
    covered: np.ndarray
    seen: np.ndarray

    @property
    def triangle(self) -> np.ndarray:
        """``(height * width,)`` int64, row-major: the triangle seen at each sample, -1 where none."""
        out = np.full(self.width * self.height, -1, dtype=np.int64)
        out[self.covered] = self.seen
        return out

    def barycentric(self, xy: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Barycentric coordinates of the covered samples in the triangles seen there.

        Parameters
        ----------
        xy : numpy.ndarray
            ``(V, 2)`` screen positions of the vertices (sample units), as given to
            :func:`rasterise`.
        faces : numpy.ndarray
            ``(F, 3)`` the triangles given to :func:`rasterise`.

        Returns
        -------
        samples : numpy.ndarray
            ``(n,)`` flat indices of the covered samples (as :attr:`covered`).
        triangles : numpy.ndarray
            ``(n,)`` the triangle seen at each.
        weights : numpy.ndarray
            ``(n, 3)`` float64 weights of the triangle's three vertices (in the order of
            ``faces``) at the sample's centre, summing to 1.
        """
        samples, tri = self.covered, self.seen
        sx = (samples % self.width) + 0.5
        sy = (samples // self.width) + 0.5
        a, b, c = (xy[faces[tri, k]] for k in range(3))
        ux, uy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        vx, vy = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
        px, py = sx - a[:, 0], sy - a[:, 1]
        area = ux * vy - uy * vx  # nonzero: zero-area triangles cover nothing
        wb = (px * vy - py * vx) / area
        wc = (ux * py - uy * px) / area
        weights = np.stack([1.0 - wb - wc, wb, wc], axis=1)
        return samples, tri, weights

    def interpolate(self, xy: np.ndarray, faces: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear interpolation of values given at the triangles' corners, at the covered samples.

        Parameters
        ----------
        xy : numpy.ndarray
            ``(V, 2)`` screen positions of the vertices, as given to :func:`rasterise`.
        faces : numpy.ndarray
            ``(F, 3)`` the triangles given to :func:`rasterise`.
        corners : numpy.ndarray
            ``(F, 3)`` one value per corner of each triangle (per corner rather than per
            vertex, so that a triangle may use its own values, e.g. its side's lighting),
            or ``(k, F, 3)`` for ``k`` quantities at once.

        Returns
        -------
        samples : numpy.ndarray
            ``(n,)`` flat indices of the covered samples (as :attr:`covered`).
        values : numpy.ndarray
            ``(n,)`` (or ``(k, n)``) float64: at each sample, the value of the plane
            through the corner values of the triangle seen there.
        """
        samples, tri = self.covered, self.seen
        c = np.asarray(corners, dtype=np.float64)
        x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
        ends = np.ascontiguousarray(faces.T)
        (ax, bx, cx), (ay, by, cy) = x[ends], y[ends]
        ux, uy, vx, vy = bx - ax, by - ay, cx - ax, cy - ay
        area = ux * vy - uy * vx
        area[area == 0] = 1.0  # such triangles cover nothing
        du, dv = c[..., 1] - c[..., 0], c[..., 2] - c[..., 0]
        gx = (du * vy - dv * uy) / area
        gy = (dv * ux - du * vx) / area
        k0 = c[..., 0] - gx * ax - gy * ay
        sy = samples // self.width  # (numpy's divmod is much slower than // by a scalar)
        sx = samples - sy * self.width
        return samples, k0[..., tri] + gx[..., tri] * (sx + 0.5) + gy[..., tri] * (sy + 0.5)


def rasterise(
    xy: np.ndarray, depth: np.ndarray, faces: np.ndarray, width: int, height: int, first: np.ndarray | None = None
) -> Fragments:
    """Find the nearest triangle at every sample of a ``(height, width)`` grid.

    Parameters
    ----------
    xy : numpy.ndarray
        ``(V, 2)`` screen positions of the vertices in sample units (``x`` right, ``y``
        down; sample ``(j, i)`` is centred at ``(i + 0.5, j + 0.5)``). Positions off the
        grid are fine: the triangles are clipped.
    depth : numpy.ndarray
        ``(V,)`` depth of the vertices, smaller nearer.
    faces : numpy.ndarray
        ``(F, 3)`` int vertex indices of the triangles, either orientation.
    width, height : int
        Size of the grid in samples (each at least 1).
    first : numpy.ndarray, optional
        ``(F,)`` bool: triangles likely to hide the others (e.g. those facing the viewer
        on an open surface). They are drawn first; then each other triangle that covers
        at most 2 x 2 tiles of :data:`TILE` x :data:`TILE` samples, all already filled
        with something nearer than its nearest vertex, is skipped unseen. The result is
        the same as without ``first`` (except which of two triangles at exactly the same
        depth wins a sample), only faster when ``first`` hides much.

    Returns
    -------
    Fragments
        The triangle seen at each sample (see the module docstring for the coverage and
        depth rules).

    Raises
    ------
    InputError
        If the arrays have the wrong shapes or hold NaN or infinite values.
    """
    xy = np.asarray(xy, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if xy.ndim != 2 or xy.shape[1] != 2 or depth.shape != (xy.shape[0],):
        raise InputError(f"xy must be (V, 2) and depth (V,), got {xy.shape} and {depth.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"faces must be an (F, 3) index array, got shape {faces.shape}")
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(depth))):
        raise InputError("xy and depth must be finite; project only finite vertices")
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise InputError(f"the grid must have at least one sample, got {width} x {height}")
    zbuf = np.full(width * height, _EMPTY, dtype=np.int64)
    if first is None:
        passes = [(np.arange(faces.shape[0]), False)]
    else:
        first = np.asarray(first, dtype=bool)
        if first.shape != (faces.shape[0],):
            raise InputError(f"first must be one bool per triangle ({faces.shape[0]}), got shape {first.shape}")
        passes = [(np.flatnonzero(first), False), (np.flatnonzero(~first), True)]
    orders = []
    for index, cull in passes:
        tiles = _tile_max(zbuf, width, height) if cull else None
        setup = _setup(xy, depth, faces[index], width, height, tiles, offset=sum(o.size for o in orders))
        if setup is None:
            continue
        for group in setup.groups:
            _test(setup, group, width, height, zbuf)
        orders.append(index[setup.order])
    covered = np.flatnonzero(zbuf != _EMPTY)
    seen = np.concatenate(orders)[zbuf[covered] & 0xFFFFFFFF] if covered.size else covered
    return Fragments(width=width, height=height, covered=covered, seen=seen)


@dataclass
class _Setup:
    """The triangles that may cover a sample, sorted by size class; arrays of length n."""

    order: np.ndarray  # (n,) their indices into the caller's faces
    edges: np.ndarray  # (9, n): per edge, value at the first candidate (units^2), step per column, per row
    edges32: np.ndarray  # the same in float32 (exact for the triangles binned as such; `edges` itself if all are)
    depth: np.ndarray  # (3, n) float64: depth at the first candidate, its change per column, per row
    base: np.ndarray  # (n,) int64: flat index of the first candidate sample
    clipped: np.ndarray  # (n,) bool: whether the class's box reaches past the grid's edge
    groups: list[tuple[int, int, int, int, bool]]  # (start, stop, class width, class height, float32)
    offset: int  # added to the positions in `order` to make the depth buffer's triangle numbers


def _tile_max(zbuf: np.ndarray, width: int, height: int) -> np.ndarray:
    """``(rows, columns)`` of tiles: the largest key in each (``_EMPTY`` where a sample is empty)."""
    rows, cols = -(-height // TILE), -(-width // TILE)
    grid = zbuf.reshape(height, width)
    if rows * TILE != height or cols * TILE != width:
        grid = np.full((rows * TILE, cols * TILE), _EMPTY, dtype=np.int64)
        grid[:height, :width] = zbuf.reshape(height, width)
    # Rows of tiles first (long inner loops), then the columns within each tile.
    return grid.reshape(rows, TILE, cols * TILE).max(axis=1).reshape(rows, cols, TILE).max(axis=2)


def _setup(
    xy: np.ndarray,
    depth: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    tiles: np.ndarray | None = None,
    offset: int = 0,
) -> _Setup | None:
    """Per-triangle quantities; with ``tiles`` (:func:`_tile_max`), hidden triangles are left out."""
    qx = np.round(xy[:, 0] * _SCALE)  # whole numbers of subpixel units
    qy = np.round(xy[:, 1] * _SCALE)
    corners = np.ascontiguousarray(faces.T)
    X, Y = qx[corners], qy[corners]  # (3, F)
    xlo, xhi = np.minimum(np.minimum(X[0], X[1]), X[2]), np.maximum(np.maximum(X[0], X[1]), X[2])
    ylo, yhi = np.minimum(np.minimum(Y[0], Y[1]), Y[2]), np.maximum(np.maximum(Y[0], Y[1]), Y[2])
    # Candidate samples: those with centres (i + 0.5) / SUBPIXEL within [lo, hi], on the grid.
    half = 0.5 * _SCALE
    cx0 = np.maximum(np.ceil((xlo - half) / _SCALE), 0.0)
    cy0 = np.maximum(np.ceil((ylo - half) / _SCALE), 0.0)
    nx = np.minimum(np.floor((xhi - half) / _SCALE), width - 1.0) - cx0 + 1
    ny = np.minimum(np.floor((yhi - half) / _SCALE), height - 1.0) - cy0 + 1
    area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
    live = (area != 0) & (nx >= 1) & (ny >= 1)
    zmin = depth.min()
    if tiles is not None:
        live &= ~_hidden(depth[corners], cx0, cy0, nx, ny, tiles, zmin, 1e-5 * (depth.max() - zmin))
    n = int(np.count_nonzero(live))
    if n == 0:
        return None
    # Bin by size class; float32 is exact for a triangle whose bounding box has sides <= _FLOAT32_SIDE.
    cw = _side_class(np.where(live, nx, 1).astype(np.int64))
    ch = _side_class(np.where(live, ny, 1).astype(np.int64))
    exact32 = np.maximum(xhi - xlo, yhi - ylo) <= _FLOAT32_SIDE * _SCALE
    key = (~exact32 * len(_LUT) + cw) * len(_LUT) + ch  # float32 bins first, then by width, height
    key[~live] = key.max() + 1  # dead triangles sort last and are cut off
    small = key.max() < np.iinfo(np.int16).max
    order = np.argsort(key.astype(np.int16) if small else key, kind="stable")[:n]
    key = key[order]
    # Whole numbers below 2**24 throughout when every box is small: then float32 is exact.
    all32 = bool(exact32[order[-1]]) if n else True  # float32 bins sort first
    real = np.float32 if all32 else np.float64
    picked = corners[:, order]
    x0, x1, x2 = qx.astype(real, copy=False)[picked]
    y0, y1, y2 = qy.astype(real, copy=False)[picked]
    za, zb, zc = depth[picked]
    cx0, cy0, area = cx0[order], cy0[order], area[order]
    base = (cy0 * width + cx0).astype(np.int64)
    cx0, cy0 = cx0.astype(real), cy0.astype(real)
    # Inside, every edge function has the sign of the area; multiplying by it makes them positive
    # and turns each edge to run counter-clockwise (in the y-down screen), as the tie rule wants.
    sign = np.sign(area).astype(real)
    sx = cx0 * _SCALE + half  # first candidate's centre, subpixel units
    sy = cy0 * _SCALE + half
    edges = np.empty((9, n), dtype=real)
    for k, (px, py, rx, ry) in enumerate(((x0, y0, x1, y1), (x1, y1, x2, y2), (x2, y2, x0, y0))):
        dx, dy = (rx - px) * sign, (ry - py) * sign
        owns = (dy > 0) | ((dy == 0) & (dx > 0))
        # E(s) = dx (s_y - p_y) - dy (s_x - p_x), positive inside; a whole number, so +0.5 counts E = 0.
        edges[3 * k] = dx * (sy - py) - dy * (sx - px) + real(0.5) * owns
        edges[3 * k + 1] = dy * real(-_SCALE)
        edges[3 * k + 2] = dx * real(_SCALE)
    # Depth plane z = z_a + gx (x - x_a) + gy (y - y_a), gradients per subpixel unit.
    ux, uy, vx, vy = x1 - x0, y1 - y0, x2 - x0, y2 - y0
    du, dv = zb - za, zc - za
    gx = (du * vy - dv * uy) / area
    gy = (dv * ux - du * vx) / area
    plane = np.empty((3, n))
    plane[0] = za + gx * (sx - x0) + gy * (sy - y0) - zmin  # >= 0 at covered samples, up to rounding
    plane[1] = gx * _SCALE
    plane[2] = gy * _SCALE
    starts = np.concatenate([[0], np.flatnonzero(np.diff(key)) + 1, [n]])
    groups = []
    for a, b, w, h, f32 in _merged(starts, cw[order[starts[:-1]]], ch[order[starts[:-1]]], exact32[order[starts[:-1]]]):
        step = max(1, _CHUNK // (w * h))
        groups += [(i, min(i + step, b), w, h, f32) for i in range(a, b, step)]
    # The class of a merged bin is its largest: every triangle's own class is at most that.
    cw, ch = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    for a, b, w, h, _ in groups:
        cw[a:b], ch[a:b] = w, h
    clipped = (cx0 + cw > width) | (cy0 + ch > height)
    return _Setup(order, edges, edges if all32 else edges.astype(np.float32), plane, base, clipped, groups, offset)


def _merged(starts: np.ndarray, widths: np.ndarray, heights: np.ndarray, f32: np.ndarray):
    """Yield bins ``(start, stop, width, height, float32)``, small neighbours merged.

    Bins of the same width and precision follow one another by height; a run of them
    with fewer than :data:`_SMALL_BIN` triangles in all, heights at most twice the first's
    and :data:`_MERGE_SIDE`, is tested as one bin of the run's largest height, which saves
    numpy calls at a small cost in padding (and keeps float32 edge values below 2**24).
    """
    i, count = 0, len(starts) - 1
    while i < count:
        j = i + 1
        while (
            j < count
            and widths[j] == widths[i]
            and f32[j] == f32[i]
            and starts[j + 1] - starts[i] <= _SMALL_BIN
            and heights[j] <= min(2 * heights[i], _MERGE_SIDE)
        ):
            j += 1
        yield int(starts[i]), int(starts[j]), int(widths[i]), int(heights[j - 1]), bool(f32[i])
        i = j


def _hidden(z: np.ndarray, cx0, cy0, nx, ny, tiles: np.ndarray, zmin: float, margin: float) -> np.ndarray:
    """Which triangles lie behind everything drawn in the (at most 2 x 2) tiles their samples touch.

    ``z`` is ``(3, F)`` the corners' depths; ``cx0, cy0, nx, ny`` their candidate boxes.
    ``margin`` (a small fraction of the depth range) keeps the test on the safe side of
    the rounding of the depth planes.
    """
    rows, cols = tiles.shape
    x0, y0 = cx0.astype(np.intp), cy0.astype(np.intp)  # >= 0
    tx0, ty0 = np.minimum(x0 // TILE, cols - 1), np.minimum(y0 // TILE, rows - 1)
    tx1 = np.clip((x0 + nx.astype(np.intp) - 1) // TILE, 0, cols - 1)
    ty1 = np.clip((y0 + ny.astype(np.intp) - 1) // TILE, 0, rows - 1)
    small = (tx1 - tx0 <= 1) & (ty1 - ty0 <= 1)
    flat = tiles.ravel()
    top, bottom = ty0 * cols, ty1 * cols
    far = np.maximum(np.maximum(flat[top + tx0], flat[top + tx1]), np.maximum(flat[bottom + tx0], flat[bottom + tx1]))
    near = np.minimum(np.minimum(z[0], z[1]), z[2]) - zmin
    near = np.maximum(near - margin, 0.0).astype(np.float32)
    return small & (far < (near.view(np.int32).astype(np.int64) << 32))


#: Size class of every box side up to the largest class, by side.
_LUT = _CLASSES[np.searchsorted(_CLASSES, np.arange(_CLASSES[-1] + 1))]


def _side_class(n: np.ndarray) -> np.ndarray:
    """The size class of box sides ``n`` (the smallest class side at least ``n``; past the
    largest class, the next multiple of it)."""
    top = int(_CLASSES[-1])
    if n.max(initial=0) <= top:
        return _LUT[n]
    return np.where(n > top, -(-n // top) * top, _LUT[np.minimum(n, top)])


class _Slots(dict):
    """Row and column of every slot ``row * w + column`` of an ``h x w`` box, made on first use."""

    def __missing__(self, shape: tuple[int, int]) -> np.ndarray:
        h, w = shape
        self[shape] = value = np.indices((h, w)).reshape(2, -1)
        return value


_SLOTS = _Slots()


def _test(s: _Setup, group: tuple[int, int, int, int, bool], width: int, height: int, zbuf: np.ndarray) -> None:
    """Edge-test one chunk of triangles of one size class and merge its samples into ``zbuf``.

    The candidate samples form a ``(rows, columns, triangles)`` array, triangles last so
    that numpy's inner loops run along the long axis.
    """
    a, b, w, h, f32 = group
    e = (s.edges32 if f32 else s.edges)[:, a:b]
    rows = np.arange(h, dtype=e.dtype)[:, None]
    cols = np.arange(w, dtype=e.dtype)[:, None]
    inside = np.add((e[0] + e[2] * rows)[:, None, :], (e[1] * cols)[None, :, :])
    tmp = np.empty_like(inside)
    for k in (1, 2):
        np.add((e[3 * k] + e[3 * k + 2] * rows)[:, None, :], (e[3 * k + 1] * cols)[None, :, :], out=tmp)
        np.minimum(inside, tmp, out=inside)
    flat = np.flatnonzero(inside > 0)  # = slot * count + triangle, slot = row * w + column
    if flat.size == 0:
        return
    count = b - a
    slot = flat // count
    t = flat - slot * count + a
    pix = s.base[t] + ((rows * width + cols.T).astype(np.int64).ravel())[slot]
    if s.clipped[a:b].any():  # the class's box may reach past the grid's edge: drop those samples
        on = (s.base[t] % width + slot % w < width) & (pix < zbuf.size)
        if not on.all():
            flat, t, pix = flat[on], t[on], pix[on]
    d = s.depth[:, a:b].astype(e.dtype)
    z = np.add((d[0] + d[2] * rows)[:, None, :], (d[1] * cols)[None, :, :], out=tmp).ravel()[flat]
    key = (np.maximum(z, 0.0).astype(np.float32).view(np.int32).astype(np.int64) << 32) | (t + s.offset)
    np.minimum.at(zbuf, pix, key)
