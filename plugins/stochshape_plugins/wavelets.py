"""Orthonormal wavelet bases on the 12 HEALPix base faces, computed with pywavelets.

The sphere is cut into the 12 equal-area base faces of HEALPix (Górski et al. 2005; see
:mod:`stochshape_plugins.healpix`), each an ``n x n`` image of pixels, ``n = 2**level``,
all of the same area ``A = 4 pi / (12 n^2)``. A function that is constant on each pixel is
the 12 face images of its values ``f``; its coefficients are the 2-D orthogonal wavelet
transform (``pywt.wavedec2``, mode ``"periodization"``, full depth) of ``sqrt(A) f`` on
each face. Because the transform is an orthogonal matrix and the pixels have equal area,
the elements are an orthonormal basis of the piecewise-constant functions of
``L^2(S^2)`` (exactly, not only on a quadrature grid).

Element order and levels (the same for both bases):

* level 0: one element per face, the constant ``1 / sqrt(4 pi / 12)`` on it (the full-depth
  periodized scaling function is constant for every orthogonal filter); ``k = face``;
* level ``j = 1..level``: the details that refine the ``2**(j-1)`` grid of each face to
  the ``2**j`` grid, three per coarse pixel (pywt's horizontal, vertical and diagonal
  bands), ``36 * 4**(j-1)`` in all; ordered face by face, then band, then position in
  pywt's coefficient array (C order).

Levels are non-decreasing. For Haar the first ``12 * 4**j`` elements are the level-``j``
basis, the functions constant on the pixels of ``nside = 2**j``; for smooth filters they
span the periodized scaling functions of level ``j`` sampled on the finest pixels, which
are not the level-``j`` basis of the same filter (that one is constant on coarser
pixels). The degree-equivalent frequency of level ``j`` is ``2**j``: the number of
elements of frequency at most ``F`` is ``12 F^2``, the same growth as the ``F^2``
harmonics of frequency ``l + 1`` at most ``F``, so the spectral covariances (which use
frequencies) mean the same Sobolev regularity in both. (The constant 12 means that level
``j`` resolves about what harmonic degree ``sqrt(12) * 2**j - 1`` does; it does not
change a regularity.)

A function of the span is defined everywhere as constant on each finest pixel, so
evaluation at a point is HEALPix point location plus a table lookup, and the pixel centres
with weight ``A`` are an exact quadrature for products of elements.

Limits: elements live on one face and are discontinuous across face edges (and, for Haar,
across pixel edges), so no element is in ``H^s`` for ``s >= 1/2`` (:attr:`smoothness` is
``0.5``). Periodization makes each face a torus: a smooth wavelet near a face edge wraps
round to the opposite edge. See ``docs/wavelets.md``.
"""

from __future__ import annotations

import math
import warnings
from functools import cached_property
from typing import ClassVar

import numpy as np
import pywt
import scipy.sparse

from stochshape import Basis, hookimpl
from stochshape.errors import InputError, InvalidParameterError
from stochshape.validation import as_array, int_parameter

from . import healpix

__all__ = ["FaceWaveletBasis", "HealpixHaar", "HealpixWavelet", "FILTER_TOLERANCE", "filter_error"]

#: Largest accepted deviation of a filter from orthonormality (``max |sum h_k h_{k+2m} - delta_m|``);
#: above it the Gram matrix misses the 1e-12 orthonormality the contract requires.
FILTER_TOLERANCE = 1e-14

#: pywavelets families of compactly supported orthogonal wavelets.
ORTHOGONAL_FAMILIES: tuple[str, ...] = ("haar", "db", "sym", "coif")

#: Column blocks in which the per-face table of element values is built.
_TABLE_BLOCK = 512


def filter_error(wavelet: str) -> float:
    """``max_m |sum_k h_k h_{k+2m} - delta_m|`` of pywt's low-pass decomposition filter.

    Zero (up to round-off, ~2e-16) for an exactly orthonormal filter; pywavelets 1.8's
    tables of most ``sym`` filters are off by 1e-14 to 1e-11 (``sym8``: ~1.7e-13).
    """
    h = np.asarray(pywt.Wavelet(wavelet).dec_lo, dtype=np.float64)
    n = h.size
    err = abs(float(h @ h) - 1.0)
    for m in range(1, n // 2 + 1):
        err = max(err, abs(float(h[: n - 2 * m] @ h[2 * m :])))
    return err


class FaceWaveletBasis(Basis):
    """Shared machinery of the bases on HEALPix faces (see the module docstring).

    Subclasses set :attr:`wavelet_name` (the pywt filter) and validate their parameters;
    ``level`` is the finest level, ``K = 12 * 4**level``.
    """

    smoothness: ClassVar[float] = 0.5
    level: int

    @property
    def wavelet_name(self) -> str:
        """Name of the pywt filter."""
        raise NotImplementedError

    # -- sizes and labels ---------------------------------------------------------------

    @property
    def nside(self) -> int:
        """Pixels along a face edge at the finest level, ``2**level``."""
        return 2**self.level

    @classmethod
    def with_size(cls, size: int) -> FaceWaveletBasis:
        """The smallest level with ``12 * 4**level >= size`` (other parameters at their defaults)."""
        int_parameter(size, "size", low=1)
        level = 0
        while 12 * 4**level < size:
            level += 1
        if level > cls.MAX_LEVEL:
            raise InvalidParameterError(
                f"{cls.name} goes up to level {cls.MAX_LEVEL} ({12 * 4**cls.MAX_LEVEL} elements); "
                f"{size} elements need level {level}"
            )
        return cls(level=level)

    @property
    def size(self) -> int:
        return healpix.N_FACES * 4**self.level

    @property
    def pixel_area(self) -> float:
        """Area of a finest pixel (steradians), ``4 pi / K``."""
        return 4.0 * math.pi / self.size

    @cached_property
    def levels(self) -> np.ndarray:
        counts = [healpix.N_FACES] + [3 * healpix.N_FACES * 4 ** (j - 1) for j in range(1, self.level + 1)]
        out = np.repeat(np.arange(self.level + 1, dtype=np.int64), counts)
        out.setflags(write=False)
        return out

    @property
    def frequencies(self) -> np.ndarray:
        """``2.0**levels`` (see the module docstring for the convention)."""
        return np.exp2(self.levels.astype(np.float64))

    # -- coefficient layout -------------------------------------------------------------

    @cached_property
    def _local_to_global(self) -> np.ndarray:
        """``(12, 4**level)``: global index of local element ``i`` of face ``f``.

        Local order is the face's pywt coefficients: ``cA``, then for each level from
        coarse to fine ``cH, cV, cD``, each in C order.
        """
        F, L = healpix.N_FACES, self.level
        out = np.empty((F, 4**L), dtype=np.int64)
        out[:, 0] = np.arange(F)
        for j in range(1, L + 1):
            lo, hi = 4 ** (j - 1), 4**j
            per_face = hi - lo
            out[:, lo:hi] = F * lo + np.arange(F)[:, None] * per_face + np.arange(per_face)[None, :]
        out.setflags(write=False)
        return out

    @cached_property
    def _global_face_local(self) -> tuple[np.ndarray, np.ndarray]:
        """``(face (K,), local (K,))`` of each global element."""
        l2g = self._local_to_global
        face = np.empty(self.size, dtype=np.int64)
        local = np.empty(self.size, dtype=np.int64)
        face[l2g] = np.arange(healpix.N_FACES)[:, None]
        local[l2g] = np.arange(l2g.shape[1])[None, :]
        return face, local

    def _wavedec(self, images: np.ndarray) -> np.ndarray:
        """Local coefficients ``(12, 4**L, m)`` of face images ``(12, n, n, m)`` (already scaled by ``sqrt(A)``)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # full depth: pywt warns of boundary effects
            coeffs = pywt.wavedec2(images, self.wavelet_name, mode="periodization", level=self.level, axes=(1, 2))
        F, m = images.shape[0], images.shape[3]
        parts = [coeffs[0].reshape(F, -1, m)]
        for bands in coeffs[1:]:
            parts.extend(band.reshape(F, -1, m) for band in bands)
        return np.concatenate(parts, axis=1)

    def _waverec(self, local: np.ndarray) -> np.ndarray:
        """Face images ``(12, n, n, m)`` (times ``sqrt(A)``) of local coefficients ``(12, 4**L, m)``."""
        F, _, m = local.shape
        coeffs: list = [local[:, :1].reshape(F, 1, 1, m)]
        for j in range(1, self.level + 1):
            lo, s = 4 ** (j - 1), 2 ** (j - 1)
            block = local[:, lo : 4**j].reshape(F, 3, s, s, m)
            coeffs.append((block[:, 0], block[:, 1], block[:, 2]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            images = pywt.waverec2(coeffs, self.wavelet_name, mode="periodization", axes=(1, 2))
        return images

    # -- transforms on the pixel grid ---------------------------------------------------

    @cached_property
    def _image_order(self) -> np.ndarray:
        return healpix.face_image_order(self.nside)

    def analyse(self, values: np.ndarray) -> np.ndarray:
        """Coefficients from values at the :meth:`quadrature` points (nested pixel order), by pywt.

        ``values`` is ``(Q,)`` or ``(Q, m)`` with ``Q = K``; returns ``(K,)`` or ``(K, m)``.
        Exact for every function constant on the finest pixels (the transform is square
        and orthogonal).
        """
        v = as_array(values, "values")
        Q = self.size
        if v.ndim not in (1, 2) or v.shape[0] != Q:
            raise InputError(
                f"values must have {Q} rows, one per quadrature point of {self.describe()}, got shape {v.shape}"
            )
        n = self.nside
        cols = v.reshape(Q, -1)
        images = cols[self._image_order].reshape(healpix.N_FACES, n, n, -1) * math.sqrt(self.pixel_area)
        local = self._wavedec(images)
        out = np.empty((Q, cols.shape[1]))
        out[self._local_to_global.ravel()] = local.reshape(Q, -1)
        return out.reshape(v.shape)

    def grid_values(self, coefficients: np.ndarray) -> np.ndarray:
        """Values at the :meth:`quadrature` points (nested pixel order), by pywt's inverse transform.

        The inverse of :meth:`analyse`: ``(K,)`` or ``(K, m)`` coefficients give ``(K,)`` or
        ``(K, m)`` values.
        """
        c = self._coefficients(coefficients)
        Q = self.size
        cols = c.reshape(Q, -1)
        local = cols[self._local_to_global]  # (12, 4**L, m)
        images = self._waverec(local) / math.sqrt(self.pixel_area)
        out = np.empty((Q, cols.shape[1]))
        out[self._image_order] = images.reshape(Q, -1)
        return out.reshape(c.shape)

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """Finest pixel centres in nested order ``(K, 3)``, each with weight ``4 pi / K``.

        Exact for products of elements, which are constant on each pixel.
        """
        return self._grid

    @cached_property
    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        pts = healpix.pixel_centres(self.nside, order="nested")
        w = np.full(self.size, self.pixel_area)
        pts.setflags(write=False)
        w.setflags(write=False)
        return pts, w

    # -- values at points ---------------------------------------------------------------

    @cached_property
    def _table(self) -> scipy.sparse.csr_array:
        """``(n^2, 4**L)`` sparse: entry ``[cell, i]`` is ``sqrt(A)`` times local element ``i`` on image cell ``cell``.

        The same for every face (all pixels have the same area). Built by the inverse pywt
        transform of unit coefficient vectors, in blocks of columns; exact zeros are dropped.
        """
        N = 4**self.level
        n = self.nside
        blocks = []
        for start in range(0, N, _TABLE_BLOCK):
            stop = min(start + _TABLE_BLOCK, N)
            unit = np.zeros((1, N, stop - start))
            unit[0, start + np.arange(stop - start), np.arange(stop - start)] = 1.0
            cols = self._waverec(unit).reshape(n * n, stop - start)
            blocks.append(scipy.sparse.csr_array(cols))
        table = scipy.sparse.hstack(blocks, format="csr")
        table.eliminate_zeros()
        table.sort_indices()
        return table

    def pixel_index(self, points: np.ndarray) -> np.ndarray:
        """Nested index ``(n,)`` of the finest pixel containing each unit vector."""
        return healpix.point_to_pixel(self._points(points), self.nside)

    def _gather(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR arrays ``(indptr, global column, value)`` of the element values at the points."""
        pts = self._points(points)
        face, ix, iy = healpix.locate(pts, self.nside)
        cell = ix * self.nside + iy
        t = self._table
        starts = t.indptr[cell]
        counts = t.indptr[cell + 1] - starts
        indptr = np.zeros(pts.shape[0] + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        pos = np.arange(indptr[-1], dtype=np.int64) + np.repeat(starts - indptr[:-1], counts)
        local = t.indices[pos]
        cols = self._local_to_global[np.repeat(face, counts), local]
        vals = t.data[pos] * (1.0 / math.sqrt(self.pixel_area))
        return indptr, cols, vals

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """Dense ``(n, K)`` values ``E[i, k] = e_k(points[i])``.

        Most entries are zero (a point lies in the support of ``1 + 3 level`` Haar
        elements, about ``64`` to ``112`` db4 elements at levels 3 to 4);
        :meth:`evaluate_sparse` returns the same matrix in CSR form, which is what pays
        for many points or large ``K`` (the dense array of 100 000 points at ``K = 3072``
        takes 2.5 GB).
        """
        indptr, cols, vals = self._gather(points)
        n = indptr.size - 1
        out = np.zeros((n, self.size))
        rows = np.repeat(np.arange(n), np.diff(indptr))
        out[rows, cols] = vals
        return out

    def evaluate_sparse(self, points: np.ndarray) -> scipy.sparse.csr_array:
        """``(n, K)`` CSR array equal to :meth:`evaluate` (explicit zeros dropped)."""
        indptr, cols, vals = self._gather(points)
        out = scipy.sparse.csr_array((vals, cols, indptr), shape=(indptr.size - 1, self.size))
        out.sort_indices()
        return out

    def synthesise(self, coefficients: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Values ``sum_k c_k e_k`` at the points: ``(n,)`` or ``(n, m)`` for ``(K,)`` or ``(K, m)`` input.

        The function is constant on each finest pixel, so this is pywt's inverse transform
        on the grid (:meth:`grid_values`) looked up at each point's pixel: ``O(K + n)``,
        with no ``(n, K)`` array.
        """
        values = self.grid_values(coefficients)
        return values[self.pixel_index(points)]

    # -- locations ----------------------------------------------------------------------

    @cached_property
    def face_coordinates(self) -> np.ndarray:
        """``(K, 2)`` centre ``(a, b)`` of each element in the face coordinates of its face.

        The energy-weighted circular mean of the element along each face axis (period 1,
        the wrap of periodization); ``0.5`` where the energy is spread evenly round the
        period (the level-0 and level-1 elements). For Haar elements this is exactly the
        centre of the element's square support.
        """
        n = self.nside
        t = self._table.tocoo()
        energy = t.data**2
        cell_ix, cell_iy = np.divmod(t.row, n)
        N = 4**self.level
        centre = np.empty((N, 2))
        for axis, idx in enumerate((cell_ix, cell_iy)):
            angle = 2.0 * math.pi * (idx + 0.5) / n
            c = np.bincount(t.col, weights=energy * np.cos(angle), minlength=N)
            s = np.bincount(t.col, weights=energy * np.sin(angle), minlength=N)
            total = np.bincount(t.col, weights=energy, minlength=N)
            spread = np.hypot(c, s) <= 1e-9 * total
            mean = np.mod(np.arctan2(s, c) / (2.0 * math.pi), 1.0)
            centre[:, axis] = np.where(spread, 0.5, mean)
        _, local = self._global_face_local
        out = centre[local]
        out.setflags(write=False)
        return out

    @cached_property
    def locations(self) -> np.ndarray:
        """``(K, 3)`` unit vector at the centre of each element (see :attr:`face_coordinates`)."""
        face, _ = self._global_face_local
        ab = self.face_coordinates
        out = healpix.from_face_coordinates(face, ab[:, 0], ab[:, 1])
        out.setflags(write=False)
        return out

    @cached_property
    def faces(self) -> np.ndarray:
        """``(K,)`` int64 base face (0..11) on which each element lives."""
        face, _ = self._global_face_local
        return face


class HealpixHaar(FaceWaveletBasis):
    """Haar wavelets on the 12 HEALPix base faces: ``K = 12 * 4**level``.

    An exact orthonormal basis of the functions constant on the ``12 * 4**level`` pixels
    of the nested HEALPix grid at ``nside = 2**level``; coefficients are (scaled) pixel
    averages and differences. Each point lies in the support of ``1 + 3 level`` elements.
    Levels ``0..level`` (see :mod:`stochshape_plugins.wavelets`), frequencies ``2**j``,
    locations the centres of the elements' square supports.

    Parameters
    ----------
    level : finest level, ``0 <= level <= 9`` (default 3: ``K = 768``, pixels of about
        7.3 degrees). Above 5 the simulator's dense paths (``(V, K)`` basis values, the
        ``K x K`` Gram matrix of the mesh encoding) need gigabytes; :meth:`evaluate_sparse`,
        :meth:`synthesise`, :meth:`analyse` and :meth:`grid_values` stay cheap.

    Smoothness: ``1/2`` (elements jump across pixel edges), so samples of any covariance
    lie in ``H^s`` only for ``s < 1/2``.
    """

    name = "healpix-haar"
    MAX_LEVEL: ClassVar[int] = 9
    check_params = ({"level": 2}, {"level": 0})
    invalid_params = ({"level": -1}, {"level": 2.0}, {"level": "3"}, {"level": True}, {"level": 10})

    def __init__(self, *, level: int = 3) -> None:
        int_parameter(level, "level", low=0, high=self.MAX_LEVEL)
        self.level = level

    @property
    def wavelet_name(self) -> str:
        return "haar"

    @cached_property
    def _table(self) -> scipy.sparse.csr_array:
        """The table of :class:`FaceWaveletBasis`, in closed form (``O(4**L * L)``, not ``O(16**L)``).

        A finest cell lies in the support of the face's constant (value ``2**-L``) and of
        three details per level ``j``: those of the coarse pixel ``(ix, iy) >> (L - j + 1)``
        of the ``2**(j-1)`` grid, with value ``p[band, qx, qy] * 2**-(L - j)``, where
        ``(qx, qy)`` is the cell's quadrant in that pixel and ``p`` the ``2 x 2`` pattern
        of pywt's one-level Haar bands (from ``pywt.waverec2``). Equal to the generic
        table built from pywt's inverse transform (a test checks it).
        """
        L, n = self.level, self.nside
        pattern = _haar_pattern()
        ix, iy = np.divmod(np.arange(n * n, dtype=np.int64), n)
        per_row = 1 + 3 * L
        indices = np.empty((n * n, per_row), dtype=np.int64)
        data = np.empty((n * n, per_row))
        indices[:, 0] = 0
        data[:, 0] = 2.0**-L
        for j in range(1, L + 1):
            shift = L - j
            side = 2 ** (j - 1)
            px, py = ix >> (shift + 1), iy >> (shift + 1)
            qx, qy = (ix >> shift) & 1, (iy >> shift) & 1
            for band in range(3):
                col = 1 + 3 * (j - 1) + band
                indices[:, col] = 4 ** (j - 1) + band * side * side + px * side + py
                data[:, col] = pattern[band, qx, qy] * 2.0**-shift
        indptr = np.arange(0, n * n * per_row + 1, per_row, dtype=np.int64)
        return scipy.sparse.csr_array((data.ravel(), indices.ravel(), indptr), shape=(n * n, 4**L))


def _haar_pattern() -> np.ndarray:
    """``(3, 2, 2)``: pywt's one-level Haar band elements (horizontal, vertical, diagonal) on a ``2 x 2`` image."""
    out = np.empty((3, 2, 2))
    for band in range(3):
        details = [np.zeros((1, 1)) for _ in range(3)]
        details[band][0, 0] = 1.0
        out[band] = pywt.waverec2([np.zeros((1, 1)), tuple(details)], "haar", mode="periodization")
    return out


class HealpixWavelet(FaceWaveletBasis):
    """Smooth orthogonal wavelets (pywt's ``db``, ``coif``, ...) on the 12 HEALPix base faces.

    Each face is transformed with ``pywt.wavedec2(..., mode="periodization")`` to full
    depth, so each face is treated as a torus; the basis is orthonormal for the
    (uniform) area-weighted inner product of the pixels, and its functions are constant on
    each finest pixel. Same levels, frequencies, size and quadrature as
    :class:`HealpixHaar`; ``wavelet="haar"`` gives exactly that basis.

    Parameters
    ----------
    wavelet : a compactly supported orthogonal pywt filter: ``"haar"``, ``"dbN"``,
        ``"coifN"`` or ``"symN"``, whose table is orthonormal to :data:`FILTER_TOLERANCE`
        (default ``"db4"``, 8 taps, 4 vanishing moments). pywavelets' ``sym`` tables
        (except ``sym9``) are not, and are rejected: ``sym8``'s is off by ~1.7e-13, which
        leaves the Gram matrix ~1e-12 from the identity; ``db8`` has the same smoothness
        and is exact.
    level : finest level, ``0 <= level <= 6`` (default 3: ``K = 768``).

    Limits (see ``docs/wavelets.md``): the elements are smooth inside a face but the basis
    is discontinuous across face edges (smoothness ``1/2``, as Haar), and periodization
    wraps each element that reaches a face edge round to the opposite edge, which on the
    sphere is far away; no boundary-adapted filters are used. Locations are the
    energy-weighted centres on the face torus (:attr:`face_coordinates`).
    """

    name = "wavelet"
    MAX_LEVEL: ClassVar[int] = 6
    check_params = ({"level": 2}, {"wavelet": "db8", "level": 2}, {"wavelet": "coif2", "level": 1})
    invalid_params = (
        {"wavelet": "sym8"},
        {"wavelet": "bior2.2"},
        {"wavelet": "dmey"},
        {"wavelet": "morl"},
        {"wavelet": "db99"},
        {"wavelet": 4},
        {"level": -1},
        {"level": 7},
        {"level": 1.5},
    )

    def __init__(self, *, wavelet: str = "db4", level: int = 3) -> None:
        _check_wavelet(wavelet)
        int_parameter(level, "level", low=0, high=self.MAX_LEVEL)
        self.wavelet = wavelet
        self.level = level

    @property
    def wavelet_name(self) -> str:
        return self.wavelet


def _check_wavelet(wavelet: object) -> None:
    if not isinstance(wavelet, str):
        raise InvalidParameterError(f"wavelet must be the name of a pywt filter such as 'db4', got {wavelet!r}")
    family = wavelet.rstrip("0123456789")
    if family not in ORTHOGONAL_FAMILIES or wavelet not in pywt.wavelist(family, kind="discrete"):
        raise InvalidParameterError(
            f"wavelet must be a compactly supported orthogonal pywt filter (families "
            f"{', '.join(ORTHOGONAL_FAMILIES)}; e.g. 'db4', 'db8', 'coif3'), got {wavelet!r}"
        )
    err = filter_error(wavelet)
    if err > FILTER_TOLERANCE:
        raise InvalidParameterError(
            f"pywt's filter table for {wavelet!r} is orthonormal only to {err:.2g} (tolerance {FILTER_TOLERANCE:g}), "
            "so the basis would not be orthonormal to 1e-12; use a 'db' or 'coif' filter "
            "('db8' has the smoothness of 'sym8' and is exact)"
        )


@hookimpl
def register_bases():
    return [HealpixHaar, HealpixWavelet]
