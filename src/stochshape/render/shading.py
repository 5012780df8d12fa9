"""Shading for the renderer: Lambert terms from a headlight, vertex normals, a colour map.

* **Lambert with a headlight.** The brightness of a surface point is
  ``AMBIENT + (1 - AMBIENT) * max(0, n . l)`` for its unit normal ``n`` and the light
  direction ``l``, :data:`LIGHT` in camera coordinates (right, up, towards the viewer):
  the light sits at the camera, a little above the line of sight, and moves with it.
* **Two-sided.** A triangle seen from its back is lit as if its normal pointed the other
  way, so open meshes show their insides shaded and inward-oriented meshes look like
  outward ones.
* **Flat or smooth.** ``"flat"`` lights each triangle with its own normal; ``"smooth"``
  lights each vertex with its normal (the area-weighted mean of the normals of the
  triangles around it) and interpolates the brightness across the triangle (Gouraud).
* **Colour map.** :func:`colormap` maps values in ``[0, 1]`` to a perceptual ramp made in
  the OKLab colour space: lightness rises linearly from 0.30 to 0.92 while the hue turns
  from blue-violet through teal and green to yellow, with the chroma kept inside the
  sRGB gamut; equal steps in value look like equal steps in colour, and the ramp reads
  correctly in grey.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = [
    "AMBIENT",
    "LIGHT",
    "SHADINGS",
    "face_normals",
    "incidence",
    "vertex_normals",
    "lambert",
    "colormap",
    "colormap_table",
    "colormap_index",
]

#: Share of the brightness that does not depend on the light direction.
AMBIENT = 0.25
#: Headlight direction in camera coordinates (right, up, towards the viewer).
LIGHT = np.array([0.0, 0.35, 1.0]) / np.linalg.norm([0.0, 0.35, 1.0])
#: The shading modes.
SHADINGS = ("smooth", "flat")

_RAMP_SIZE = 256


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(F, 3)`` cross products ``(b - a) x (c - a)``: normals of length twice the area."""
    x, y, z = (np.ascontiguousarray(vertices[:, k]) for k in range(3))
    corners = np.ascontiguousarray(faces.T)
    (ax, bx, cx), (ay, by, cy), (az, bz, cz) = x[corners], y[corners], z[corners]
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    out = np.empty((faces.shape[0], 3))
    out[:, 0] = uy * vz - uz * vy
    out[:, 1] = uz * vx - ux * vz
    out[:, 2] = ux * vy - uy * vx
    return out


def incidence(faces: np.ndarray, n_vertices: int):
    """The ``(V, F)`` sparse matrix with a 1 where a vertex is a corner of a face (CSR)."""
    from scipy.sparse import csr_matrix

    rows = faces.T.ravel()  # every first corner, then every second, then every third
    cols = np.tile(np.arange(faces.shape[0]), 3)
    return csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, faces.shape[0]))


def vertex_normals(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None, corners=None
) -> np.ndarray:
    """``(V, 3)`` unit vertex normals: the area-weighted mean of the adjacent face normals.

    ``normals`` are the faces' unnormalised normals (:func:`face_normals`) and
    ``corners`` the :func:`incidence` matrix, if already at hand (a trajectory reuses
    it). A vertex whose normals cancel (or that no face uses) gets the zero vector.
    """
    fn = face_normals(vertices, faces) if normals is None else normals
    m = incidence(faces, vertices.shape[0]) if corners is None else corners
    out = m @ fn
    length = np.sqrt(np.einsum("ij,ij->i", out, out))[:, None]
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)


def lambert(cosine: np.ndarray) -> np.ndarray:
    """Brightness in ``[AMBIENT, 1]`` for the cosines between unit normals and the light."""
    return AMBIENT + (1.0 - AMBIENT) * np.clip(cosine, 0.0, 1.0)


def _oklab_to_linear_srgb(lab: np.ndarray) -> np.ndarray:
    """``(n, 3)`` OKLab ``(L, a, b)`` to linear sRGB (Ottosson's published matrices)."""
    lms = (
        lab
        @ np.array(
            [
                [1.0, 1.0, 1.0],
                [0.3963377774, -0.1055613458, -0.0894841775],
                [0.2158037573, -0.0638541728, -1.2914855480],
            ]
        )
    ) ** 3
    return lms @ np.array(
        [
            [4.0767416621, -1.2684380046, -0.0041960863],
            [-3.3077115913, 2.6097574011, -0.7034186147],
            [0.2309699292, -0.3413193965, 1.7076147010],
        ]
    )


def _encode_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear sRGB in ``[0, 1]`` to gamma-encoded sRGB in ``[0, 1]``."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


@lru_cache(maxsize=1)
def _ramp() -> np.ndarray:
    """The ``(256, 3)`` sRGB table of :func:`colormap`, in ``[0, 1]``."""
    t = np.linspace(0.0, 1.0, _RAMP_SIZE)
    lightness = 0.30 + 0.62 * t
    hue = np.radians(285.0 - 180.0 * t)
    wanted = 0.10 + 0.06 * np.sin(np.pi * t)
    # Largest chroma up to `wanted` that stays in gamut (bisection), less a small margin.
    lo, hi = np.zeros_like(t), wanted.copy()
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lab = np.stack([lightness, mid * np.cos(hue), mid * np.sin(hue)], axis=1)
        rgb = _oklab_to_linear_srgb(lab)
        ok = np.all((rgb >= 0.0) & (rgb <= 1.0), axis=1)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    chroma = 0.97 * lo
    lab = np.stack([lightness, chroma * np.cos(hue), chroma * np.sin(hue)], axis=1)
    return _encode_srgb(_oklab_to_linear_srgb(lab))


@lru_cache(maxsize=1)
def colormap_table() -> np.ndarray:
    """The colour map as a ``(3, n)`` table (red, green, blue rows, fractions in ``[0, 1]``)."""
    return np.ascontiguousarray(_ramp().T)


def colormap_index(values: np.ndarray) -> np.ndarray:
    """The columns of :func:`colormap_table` for ``values`` in ``[0, 1]`` (clipped)."""
    return np.rint(np.clip(values, 0.0, 1.0) * (_RAMP_SIZE - 1)).astype(np.intp)


def colormap(values: np.ndarray) -> np.ndarray:
    """Colours of ``values`` in ``[0, 1]`` (clipped) on the perceptual ramp.

    Parameters
    ----------
    values : numpy.ndarray
        Any shape ``S``.

    Returns
    -------
    numpy.ndarray
        Shape ``S + (3,)``, sRGB fractions in ``[0, 1]``.
    """
    return _ramp()[colormap_index(values)]
