"""Conformalized mean-curvature flow (Kazhdan, Solomon & Ben-Chen 2012).

Mean-curvature flow with the stiffness matrix frozen at the original surface: each
implicit step solves ``(M_t + delta K_0) x_{t+1} = M_t x_t``, with ``K_0`` the stiffness
(cotangent) matrix of the input mesh and ``M_t`` the lumped mass matrix of the current
positions, then re-centres and rescales to unit area. Freezing ``K_0`` removes the
singularities of ordinary mean-curvature flow: a genus-0 surface flows to a round sphere
and the flow stays conformal, so the radial projection of the limit is a conformal map
(Kazhdan et al., sections 4-5). The flow is stopped when the radial projection no longer
changes its triangles' angles (mean corner-angle change below ``tol`` degrees) and folds
no triangle.

Cost: one sparse factorisation per step (the mass matrix changes); 15-30 steps on the
meshes tried, so several times the cost of :mod:`.flash`. In exchange the result is
nearly insensitive to small changes of the mesh (it has no pole to choose).

Reference: M. Kazhdan, J. Solomon, M. Ben-Chen, "Can mean-curvature flow be modified to
be non-singular?", Computer Graphics Forum 31(5) (SGP 2012), 1745-1754.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from stochshape.errors import NumericalError
from stochshape.geometry import corner_angles, count_folded, normalised_copy, solid_angles, vertex_areas

from .laplacian import factorise, mesh_order, stiffness

__all__ = ["cmcf_map"]


def cmcf_map(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    step: float = 0.1,
    iterations: int = 100,
    tol: float = 1e-2,
    laplacian: str = "cotan",
    info: dict | None = None,
) -> np.ndarray:
    """Map a closed genus-0 mesh to the sphere by conformalized mean-curvature flow.

    Parameters
    ----------
    vertices : (V, 3); faces : (F, 3), outward-facing.
    step : time step ``delta`` of the implicit flow, for a surface of unit area.
    iterations : the most steps taken.
    tol : stop when the mean change of the corner angles of the radial projection between
        two steps is below ``tol`` degrees (and no triangle folds).
    laplacian : the frozen stiffness matrix (:func:`.laplacian.stiffness`).
    info : if given, filled with ``"iterations"``, ``"converged"`` and ``"folded"``.

    Returns
    -------
    (V, 3) unit vectors, the radial projection of the flowed surface from its centroid.
    """
    info = {} if info is None else info
    x = normalised_copy(vertices, faces)[0]
    K = stiffness(x, faces, laplacian)
    order = mesh_order(x, faces)  # the sparsity pattern of every step's matrix is that of K
    previous = None
    converged = False
    points = x / np.linalg.norm(x, axis=1, keepdims=True)
    it = 0
    for it in range(1, iterations + 1):
        mass = vertex_areas(x, faces)
        A = sp.csc_matrix(sp.diags(mass) + step * K)
        try:
            x_new = factorise(A, order)(mass[:, None] * x)
        except RuntimeError as exc:
            raise NumericalError(f"conformalized mean-curvature flow: step {it} is singular ({exc})") from None
        if not np.all(np.isfinite(x_new)):
            raise NumericalError(f"conformalized mean-curvature flow: step {it} gave non-finite positions")
        x = normalised_copy(x_new, faces)[0]
        points = x / np.linalg.norm(x, axis=1, keepdims=True)
        angles = corner_angles(points, faces)
        if previous is not None:
            change = float(np.degrees(np.abs(angles - previous).mean()))
            if change < tol and np.all(solid_angles(points, faces) > 0):
                converged = True
                break
        previous = angles
    info["iterations"] = it
    info["converged"] = converged
    info["folded"] = count_folded(points, faces)
    return points
