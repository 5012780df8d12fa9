"""The nested HEALPix grid: point location, pixel centres and face coordinates (numpy only).

HEALPix (Górski et al. 2005, ApJ 622, 759) cuts the sphere into 12 base faces of equal
area, each an ``nside x nside`` grid of pixels, ``12 nside^2`` pixels in all, every one of
area ``4 pi / (12 nside^2)``. The projection behind it (Calabretta & Roukema 2007,
MNRAS 381, 865) maps the sphere to the plane with a constant Jacobian:

* equatorial zone ``|z| <= 2/3``: ``X = 4 phi / pi``, ``Y = 3 z / 2``;
* polar caps ``|z| > 2/3``: with ``sigma = sqrt(3 (1 - |z|))`` and
  ``X_c = 2 floor(2 phi / pi) + 1`` (the middle of the quarter of the cap the point is in),
  ``X = X_c + (4 phi / pi - X_c) sigma``, ``Y = sign(z) (2 - sigma)``;

here ``z = cos theta`` and ``phi in [0, 2 pi)`` is the azimuth. In the plane ``(X, Y)``
(``X`` taken modulo 8) each base face is the square ``|X - X_f| + |Y - Y_f| <= 1`` turned
by 45 degrees, centred at

* faces 0-3 (north): ``(2 f + 1, 1)``; faces 4-7 (equator): ``(2 (f - 4), 0)``;
  faces 8-11 (south): ``(2 (f - 8) + 1, -1)``.

**Face coordinates** ``(a, b) in [0, 1]^2`` undo the turn:
``a = (dX + dY + 1) / 2`` grows towards the face's east corner seen from its south corner
(north-east), ``b = (dY - dX + 1) / 2`` towards its west corner (north-west), with
``(dX, dY)`` the offset from the face centre. The map from the sphere to ``(face, a, b)``
is area-preserving up to the constant ``4 pi / 12`` per face, so a uniform grid in
``(a, b)`` has equal-area cells. Pixel ``(ix, iy) = (floor(nside a), floor(nside b))``;
its nested index is ``face * nside^2`` plus the bits of ``ix`` and ``iy`` interleaved
(``ix`` in the even bits), so that the parent of pixel ``p`` at ``nside / 2`` is
``p // 4`` (within a face) and the four children of a pixel are consecutive. This is the
numbering of HEALPix's NESTED scheme.

All functions take and return unit vectors of shape ``(n, 3)``; ``nside`` must be a power
of two, at most :data:`MAX_NSIDE`.
"""

from __future__ import annotations

import math

import numpy as np

from stochshape.errors import InputError

__all__ = [
    "N_FACES",
    "MAX_NSIDE",
    "FACE_CENTRES_XY",
    "check_nside",
    "pixel_area",
    "face_coordinates",
    "from_face_coordinates",
    "locate",
    "nest_index",
    "nest_to_xy",
    "point_to_pixel",
    "pixel_centres",
    "face_image_order",
]

#: Number of HEALPix base faces.
N_FACES = 12

#: Largest ``nside`` accepted (``2**20``: pixels of about 0.2 arc-second).
MAX_NSIDE = 2**20

#: ``(12, 2)`` centre ``(X_f, Y_f)`` of each base face in the projection plane.
FACE_CENTRES_XY = np.array(
    [[2 * f + 1, 1] for f in range(4)] + [[2 * f, 0] for f in range(4)] + [[2 * f + 1, -1] for f in range(4)],
    dtype=np.float64,
)

_PI4 = math.pi / 4.0


def check_nside(nside: int) -> int:
    """Return ``nside`` as an int; raise :class:`InputError` unless it is a power of two in ``[1, MAX_NSIDE]``."""
    n = int(nside)
    if n != nside or n < 1 or n > MAX_NSIDE or n & (n - 1):
        raise InputError(f"nside must be a power of two between 1 and {MAX_NSIDE}, got {nside!r}")
    return n


def pixel_area(nside: int) -> float:
    """Area (steradians) of every pixel at resolution ``nside``: ``4 pi / (12 nside^2)``."""
    n = check_nside(nside)
    return 4.0 * math.pi / (N_FACES * n * n)


def face_coordinates(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base face and face coordinates of unit vectors.

    Parameters
    ----------
    points : (n, 3) unit vectors (not checked; see :func:`stochshape.validation.as_unit_points`).

    Returns
    -------
    face : (n,) int64 in ``0..11``.
    a, b : (n,) float64 in ``[0, 1]``, the face coordinates described in the module docstring.
    """
    p = np.asarray(points, dtype=np.float64)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    n = p.shape[0]
    face = np.empty(n, dtype=np.int64)
    a = np.empty(n)
    b = np.empty(n)
    t = np.mod(np.arctan2(y, x), 2.0 * math.pi) * (2.0 / math.pi)  # 2 phi / pi in [0, 4]
    t = np.where(t >= 4.0, 0.0, t)
    za = np.abs(z)

    eq = za <= 2.0 / 3.0
    if np.any(eq):
        # rotated lattice u = (X + Y) / 2, v = (X - Y) / 2 with X = 2 t, Y = 3 z / 2:
        # the base faces are the unit squares centred on integer (u, v).
        u = t[eq] + 0.75 * z[eq] + 0.5
        v = t[eq] - 0.75 * z[eq] + 0.5
        iu = np.floor(u)
        iv = np.floor(v)
        fe = np.where(iu == iv, 4 + np.mod(iu, 4), np.where(iu > iv, np.mod(iv, 4), 8 + np.mod(iu, 4)))
        face[eq] = fe.astype(np.int64)
        a[eq] = u - iu
        b[eq] = 1.0 - (v - iv)

    po = ~eq
    if np.any(po):
        # sigma = sqrt(3 (1 - |z|)), with 1 - |z| = (x^2 + y^2) / (1 + |z|) to keep precision at the poles
        sigma = np.sqrt(3.0 * (x[po] ** 2 + y[po] ** 2) / (1.0 + za[po]))
        q = np.minimum(np.floor(t[po]), 3.0)
        tp = t[po] - q
        north = z[po] > 0
        face[po] = np.where(north, q, q + 8).astype(np.int64)
        a[po] = np.where(north, 1.0 - (1.0 - tp) * sigma, tp * sigma)
        b[po] = np.where(north, 1.0 - tp * sigma, (1.0 - tp) * sigma)
    np.clip(a, 0.0, 1.0, out=a)
    np.clip(b, 0.0, 1.0, out=b)
    return face, a, b


def from_face_coordinates(face: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit vectors ``(n, 3)`` at face coordinates ``(a, b)`` of base faces ``face``.

    The inverse of :func:`face_coordinates`; ``face``, ``a`` and ``b`` broadcast together.
    """
    f = np.asarray(face, dtype=np.int64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    f, a, b = np.broadcast_arrays(f, a, b)
    if f.size and (f.min() < 0 or f.max() >= N_FACES):
        raise InputError(f"base faces are numbered 0..{N_FACES - 1}, got {int(f.min())}..{int(f.max())}")
    xc, yc = FACE_CENTRES_XY[f, 0], FACE_CENTRES_XY[f, 1]
    dx = a - b
    dy = a + b - 1.0
    X = xc + dx
    Y = yc + dy
    z = np.empty(f.shape)
    sin_theta = np.empty(f.shape)
    phi = np.empty(f.shape)
    eq = np.abs(Y) <= 1.0
    z[eq] = Y[eq] * (2.0 / 3.0)
    sin_theta[eq] = np.sqrt((1.0 - z[eq]) * (1.0 + z[eq]))
    phi[eq] = X[eq] * _PI4
    po = ~eq
    if np.any(po):
        sigma = 2.0 - np.abs(Y[po])
        s3 = sigma * sigma / 3.0  # 1 - |z|
        z[po] = np.sign(Y[po]) * (1.0 - s3)
        sin_theta[po] = np.sqrt(s3 * (2.0 - s3))
        safe = np.where(sigma > 0, sigma, 1.0)
        phi[po] = (xc[po] + np.where(sigma > 0, dx[po] / safe, 0.0)) * _PI4
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), z], axis=-1)


def locate(points: np.ndarray, nside: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base face and pixel ``(ix, iy)`` within it of each point: three ``(n,)`` int64 arrays.

    A point on a pixel edge goes to the pixel with the larger index along that axis (the
    floor of the face coordinate), except on the face's far edges (``a = 1`` or ``b = 1``),
    which belong to the last pixel.
    """
    n = check_nside(nside)
    face, a, b = face_coordinates(points)
    ix = np.minimum((a * n).astype(np.int64), n - 1)
    iy = np.minimum((b * n).astype(np.int64), n - 1)
    return face, ix, iy


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """Move bit ``i`` of each entry to bit ``2 i`` (entries below ``2**32``)."""
    v = np.asarray(v).astype(np.uint64) & np.uint64(0xFFFFFFFF)
    for shift, mask in _SPREAD:
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def _compact_bits(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_spread_bits`: keep the even bits, packed."""
    v = np.asarray(v).astype(np.uint64) & np.uint64(0x5555555555555555)
    for shift, mask in _COMPACT:
        v = (v | (v >> np.uint64(shift))) & np.uint64(mask)
    return v


# Masks of the shift-and-mask bit interleave (Morton order in two dimensions).
_SPREAD = (
    (16, 0x0000FFFF0000FFFF),
    (8, 0x00FF00FF00FF00FF),
    (4, 0x0F0F0F0F0F0F0F0F),
    (2, 0x3333333333333333),
    (1, 0x5555555555555555),
)
_COMPACT = (
    (1, 0x3333333333333333),
    (2, 0x0F0F0F0F0F0F0F0F),
    (4, 0x00FF00FF00FF00FF),
    (8, 0x0000FFFF0000FFFF),
    (16, 0x00000000FFFFFFFF),
)


def nest_index(face: np.ndarray, ix: np.ndarray, iy: np.ndarray, nside: int) -> np.ndarray:
    """Nested pixel index ``face * nside^2 + interleave(ix, iy)`` (``ix`` in the even bits), int64."""
    n = check_nside(nside)
    inner = _spread_bits(np.asarray(ix)) | (_spread_bits(np.asarray(iy)) << np.uint64(1))
    return np.asarray(face, dtype=np.int64) * (n * n) + inner.astype(np.int64)


def nest_to_xy(pix: np.ndarray, nside: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`nest_index`: ``(face, ix, iy)`` of nested pixel indices."""
    n = check_nside(nside)
    p = np.asarray(pix, dtype=np.int64)
    if p.size and (p.min() < 0 or p.max() >= N_FACES * n * n):
        raise InputError(f"nested pixel indices at nside={n} lie in [0, {N_FACES * n * n}), got {p.min()}..{p.max()}")
    face = p // (n * n)
    inner = (p - face * n * n).astype(np.uint64)
    ix = _compact_bits(inner).astype(np.int64)
    iy = _compact_bits(inner >> np.uint64(1)).astype(np.int64)
    return face, ix, iy


def point_to_pixel(points: np.ndarray, nside: int) -> np.ndarray:
    """Nested pixel index ``(n,)`` of each unit vector (HEALPix's ``ang2pix`` in the NESTED scheme)."""
    face, ix, iy = locate(points, nside)
    return nest_index(face, ix, iy, nside)


def pixel_centres(nside: int, order: str = "nested") -> np.ndarray:
    """Centres ``(12 nside^2, 3)`` of all pixels, the images of the cell centres in face coordinates.

    ``order="nested"`` lists them by nested index; ``order="image"`` face by face, each
    face's ``nside x nside`` image in C order of ``(ix, iy)`` (see :func:`face_image_order`).
    """
    n = check_nside(nside)
    if order == "nested":
        face, ix, iy = nest_to_xy(np.arange(N_FACES * n * n), n)
    elif order == "image":
        face = np.repeat(np.arange(N_FACES), n * n)
        ix = np.tile(np.repeat(np.arange(n), n), N_FACES)
        iy = np.tile(np.arange(n), N_FACES * n)
    else:
        raise InputError(f"order must be 'nested' or 'image', got {order!r}")
    return from_face_coordinates(face, (ix + 0.5) / n, (iy + 0.5) / n)


def face_image_order(nside: int) -> np.ndarray:
    """``(12 nside^2,)`` permutation: entry ``i`` is the nested index of the ``i``-th pixel in image order.

    Image order lists face 0's pixels as the C-ordered ``nside x nside`` array indexed
    ``[ix, iy]``, then face 1's, and so on; so ``values_nested[face_image_order(n)]``
    reshaped to ``(12, n, n)`` gives the face images.
    """
    n = check_nside(nside)
    face = np.repeat(np.arange(N_FACES), n * n)
    ix = np.tile(np.repeat(np.arange(n), n), N_FACES)
    iy = np.tile(np.arange(n), N_FACES * n)
    return nest_index(face, ix, iy, n)
