"""A smooth, long-range area correction: one linearised step of a density-equalising flow.

If triangle areas are off by a smooth factor (a whole limb too small, the body too large), no
vertex-by-vertex move sees it, and the Gauss-Newton step (:mod:`.gauss_newton`), whose
small-scale part folds triangles first, can take only a fraction of it. Moving the vertices
along a velocity field ``v`` changes the log-density of area at the rate ``-div v``; choosing
``v = grad phi`` with ``Delta phi = -rho`` cancels an error ``rho`` to first order (Moser's
construction, and the linearisation of the density-equalising flows of Gastner & Newman 2004,
Choi & Rycroft 2018 and, on the sphere, Lyu, Lui & Choi 2024).

Here ``rho`` is the per-triangle ``log(area share / target share)``, smoothed over a few
triangle widths by one implicit heat step so that the step is smooth at the scale of the mesh
(its fine part is left to the vertex sweeps); both operators are the cotangent Laplacian and
the lumped mass matrix of the current chord mesh. The step is scaled by 1/2, 1/4 or 1/8, and
the scale that lowers the mean ``|rho|`` most, without making any triangle invalid (infinite
energy), is taken; if none does, the map is left as it is.

Consecutive steps may share one pair of factorisations (``factors``): the operators of the
first step's chord mesh serve the next few, whose meshes differ little from it. Only the
smoothing and the potential are then those of a nearby mesh; the error ``rho``, the step and its
acceptance test are always the current map's.

References: J. Moser, "On the volume elements on a manifold", Trans. Amer. Math. Soc. 120
(1965) 286-294; M. T. Gastner, M. E. J. Newman, "Diffusion-based method for producing
density-equalizing maps", PNAS 101(20) (2004) 7499-7504; G. P. T. Choi, C. H. Rycroft,
"Density-equalizing maps for simply connected open surfaces", SIAM J. Imaging Sci. 11(2)
(2018) 1134-1178; Z. Lyu, L. M. Lui, G. P. T. Choi, "Spherical density-equalizing map for
genus-0 closed surfaces", SIAM J. Imaging Sci. (2024).
"""

from __future__ import annotations

import igl
import numpy as np

from stochshape.speed import factor_side_by_side

from .energy import Energy, cross, measure
from .local import unit
from .topology import own_vertices

__all__ = ["density_step", "log_ratios"]

#: Width of the smoothing, in typical triangle widths.
SMOOTHING = 3.0
#: Step scales tried.
SCALES = (0.5, 0.25, 0.125)


def log_ratios(points: np.ndarray, faces: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``log(a_f / sum a) - log(t_f)`` per triangle, with ``a`` the chord areas and ``t`` the target shares."""
    a = np.abs(measure(points, faces, "flat"))
    return np.log(a / a.sum() / targets)


def density_step(
    points: np.ndarray, faces: np.ndarray, energy: Energy, factors: dict | None = None
) -> tuple[np.ndarray, float]:
    """One smooth area correction; returns the new points and their mean ``|log ratio|``.

    Parameters
    ----------
    points : (V, 3) unit vectors, an embedding of ``faces``; vertices used by no face stay.
    faces : (F, 3); energy : the level's energy (its targets, and the validity test).
    factors : a dict shared by consecutive steps of the same ``faces``: empty, the step factors
        its operators and stores them there; filled, it reuses them (see the module's notes);
        filled with ``"current"`` false (the points have moved since), it factors the operators
        of these points again, reusing the earlier factorisations' analyses.
    """
    used, local = own_vertices(faces)
    if len(used) < len(points):
        moved, value = density_step(points[used], local[faces], energy, factors)
        out = points.copy()
        out[used] = moved
        return out, value
    a = np.abs(measure(points, faces, "flat"))
    rho = np.log(a / a.sum() / energy.targets)
    before = float(np.abs(rho).mean())
    n = len(points)
    if factors is None:
        factors = {}
    if not factors.get("current"):
        L = -igl.cotmatrix(points, faces)
        M = igl.massmatrix(points, faces, igl.MASSMATRIX_TYPE_BARYCENTRIC)
        width2 = 2.0 * float(np.median(a))
        heat, poisson = M + (SMOOTHING**2 * width2) * L, L + 1e-8 * M
        previous = [factors["heat"], factors["poisson"]] if "heat" in factors else None
        factors["heat"], factors["poisson"] = factor_side_by_side([heat, poisson], previous)
        factors.update(mass=M, current=True)
    M = factors["mass"]
    rhs = np.bincount(faces.ravel(), weights=np.repeat(rho * a / 3.0, 3), minlength=n)
    smooth = factors["heat"].solve(rhs)
    b = M @ smooth
    b -= b.mean()
    phi = factors["poisson"].solve(b)
    # grad phi per chord triangle, averaged (area-weighted) at the vertices, tangent to the sphere
    p0, p1, p2 = (points[faces[:, k]] for k in range(3))
    nrm = cross(p1 - p0, p2 - p0)
    twice = np.linalg.norm(nrm, axis=1)
    nh = nrm / twice[:, None]
    grad = (phi[faces[:, 0], None] * cross(nh, p2 - p1) + phi[faces[:, 1], None] * cross(nh, p0 - p2)
            + phi[faces[:, 2], None] * cross(nh, p1 - p0)) / twice[:, None]
    disp = np.zeros((n, 3))
    for k in range(3):
        for c in range(3):
            disp[:, c] += np.bincount(faces[:, k], weights=grad[:, c] * a, minlength=n)
    disp /= np.bincount(faces.ravel(), weights=np.repeat(a, 3), minlength=n)[:, None]
    disp -= np.einsum("ij,ij->i", disp, points)[:, None] * points
    tau = energy.targets * energy.total_measure(points, faces)
    best, best_points = before, points
    for scale in SCALES:
        trial = unit(points + scale * disp)
        if not np.isfinite(energy.face_energy(trial, faces, tau)).all():
            continue
        value = float(np.abs(log_ratios(trial, faces, energy.targets)).mean())
        if value < best:
            best, best_points = value, trial
    return best_points, best
