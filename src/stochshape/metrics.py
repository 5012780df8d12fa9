"""How far a reconstructed mesh lies from the original.

Errors are relative to the bounding-box diagonal of the original mesh: the RMS distance
between corresponding vertices, and symmetric surface distances from area-uniform samples
of each surface to the other surface (exact point-to-triangle distances, so identical
surfaces score 0 rather than the sampling spacing).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .errors import InputError
from .geometry import face_areas
from .validation import as_array, as_faces, as_points, int_parameter

__all__ = ["sample_surface", "ReconstructionError", "reconstruction_error"]


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed over the area of a triangle mesh, ``(n, 3)``.

    A face is drawn with probability proportional to its area, then a uniform point of it
    (barycentric coordinates ``(1 - sqrt(r1), sqrt(r1) (1 - r2), sqrt(r1) r2)``), from
    ``numpy.random.default_rng(seed)``.
    """
    v = as_points(vertices, "vertices")
    f = as_faces(faces, len(v))
    n = int_parameter(n, "n", low=1)
    rng = np.random.default_rng(seed)
    area = face_areas(v, f)
    cdf = np.cumsum(area)
    if not cdf[-1] > 0:
        raise InputError("the mesh has zero area; it cannot be sampled")
    idx = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(f) - 1)
    r1 = np.sqrt(rng.random(n))
    r2 = rng.random(n)
    a, b, c = (v[f[idx, i]] for i in range(3))
    return (1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b + (r1 * r2)[:, None] * c


@dataclass(frozen=True)
class ReconstructionError:
    """How far a reconstructed mesh is from the original, relative to its bounding-box diagonal.

    Attributes
    ----------
    rms : root-mean-square distance between corresponding vertices.
    chamfer : symmetric mean surface distance, ``(d(A -> B) + d(B -> A)) / 2``, each the
        mean over area-uniform samples of one surface of the distance to the other.
    hausdorff : the largest sampled distance in either direction.
    diagonal : the bounding-box diagonal of the original mesh (the unit of the others).
    """

    rms: float
    chamfer: float
    hausdorff: float
    diagonal: float

    def as_dict(self) -> dict:
        """The errors as a plain dict."""
        return asdict(self)


def reconstruction_error(
    vertices: np.ndarray,
    faces: np.ndarray,
    reconstructed: np.ndarray,
    *,
    n_samples: int = 20000,
    seed: int = 0,
) -> ReconstructionError:
    """Compare a reconstructed mesh (same faces) with the original.

    Parameters
    ----------
    vertices : (V, 3) original positions; faces : (F, 3).
    reconstructed : (V, 3) decoded positions of the same vertices.
    n_samples : area-uniform samples drawn on each surface (:func:`sample_surface`).
    seed : seed of the samples (``seed`` on the original, ``seed + 1`` on the reconstruction).

    Returns
    -------
    ReconstructionError, every distance divided by the original's bounding-box diagonal.
    """
    import igl

    v = as_points(vertices, "vertices")
    f = as_faces(faces, len(v))
    r = as_array(reconstructed, "reconstructed", shape=v.shape)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    if not diag > 0:
        raise InputError("the original mesh has a zero bounding box; relative errors are undefined")
    rms = float(np.sqrt(np.mean(np.sum((v - r) ** 2, axis=1))))
    fc = np.ascontiguousarray(f)
    d_ab = np.sqrt(igl.point_mesh_squared_distance(sample_surface(v, f, n_samples, seed), r, fc)[0])
    # A reconstruction collapsed to zero area (degree 0 alone) is measured by its vertices.
    samples_r = sample_surface(r, f, n_samples, seed + 1) if face_areas(r, f).sum() > 0 else r
    d_ba = np.sqrt(igl.point_mesh_squared_distance(samples_r, v, fc)[0])
    return ReconstructionError(
        rms=rms / diag,
        chamfer=float(0.5 * (d_ab.mean() + d_ba.mean())) / diag,
        hausdorff=float(max(d_ab.max(), d_ba.max())) / diag,
        diagonal=diag,
    )
