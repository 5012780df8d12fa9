"""Beltrami coefficients of maps between triangle meshes, and the linear Beltrami stiffness.

For an orientation-preserving map ``f`` of a plane domain, the Beltrami coefficient is
``mu = f_zbar / f_z`` (``|mu| < 1``; ``mu = 0`` is conformal). On a triangle mesh each map
is affine per face, so ``mu`` is one complex number per face.

The *linear Beltrami solver* of Lui, Lam, Yau, Gu (2014) finds a map ``g`` of a plane
domain with a given Beltrami coefficient by solving ``div(A_mu grad g) = 0`` for its real
and imaginary parts, with, for ``mu = rho + i tau``,

    A_mu = [[(1 - rho)^2 + tau^2, -2 tau], [-2 tau, (1 + rho)^2 + tau^2]] / (1 - |mu|^2).

When ``mu`` is the Beltrami coefficient of a map ``h`` from the domain onto a surface,
``A_mu = det(J) (J^T J)^-1`` for the Jacobian ``J`` of ``h`` in an isometric chart of each
face: the Beltrami stiffness on the domain is, triangle by triangle, the cotangent
stiffness of the surface (the Dirichlet energy is conformally invariant). The conformal
map uses that identity (see :mod:`.flash`); :func:`beltrami_stiffness` is here to state it
and to test it.

References
----------
L. M. Lui, K. C. Lam, S.-T. Yau, X. Gu, "Teichmüller mapping (T-map) and its applications
to landmark matching registration", SIAM J. Imaging Sci. 7(1) (2014), 391-426.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from stochshape.geometry import local_frames

__all__ = ["local_coordinates", "beltrami_coefficient", "beltrami_stiffness"]


def local_coordinates(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each triangle in an isometric chart of its own plane: ``(F, 2, 2)``, columns ``b - a``, ``c - a``.

    The chart's x axis runs along ``b - a`` and its y axis is ``n x x`` for the face normal
    ``n = (b - a) x (c - a)``, so every non-degenerate triangle is counter-clockwise in it.
    2-D input ``(V, 2)`` is used as it is.
    """
    if vertices.shape[1] == 2:
        a, b, c = (vertices[faces[:, i]] for i in range(3))
        return np.stack([b - a, c - a], axis=2)
    return local_frames(vertices, faces)


def beltrami_coefficient(domain: np.ndarray, faces: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Per-face Beltrami coefficient ``mu`` (complex, ``(F,)``) of the map ``domain[i] -> target[i]``.

    Parameters
    ----------
    domain : (V, 2) plane coordinates.
    faces : (F, 3).
    target : (V, 3) surface (or (V, 2) plane) positions; each face is measured in its own
        isometric chart (:func:`local_coordinates`).

    With the affine map's Jacobian ``J = [[a, b], [c, d]]``, ``f_z = ((a + d) + i (c - b)) / 2``
    and ``f_zbar = ((a - d) + i (c + b)) / 2``; for ``det J > 0`` this equals the
    first-fundamental-form expression ``(E - G + 2 i F) / (E + G + 2 sqrt(EG - F^2))``.
    ``|mu| > 1`` marks a face whose orientation the map reverses.
    """
    J = local_coordinates(target, faces) @ np.linalg.inv(local_coordinates(domain, faces))
    a, b, c, d = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    fz = 0.5 * ((a + d) + 1j * (c - b))
    fzbar = 0.5 * ((a - d) + 1j * (c + b))
    return fzbar / fz


def beltrami_stiffness(domain: np.ndarray, faces: np.ndarray, mu: np.ndarray) -> sp.csc_matrix:
    """The ``(V, V)`` stiffness matrix of ``div(A_mu grad u)`` on a plane triangle mesh.

    Parameters
    ----------
    domain : (V, 2) plane coordinates (counter-clockwise faces).
    faces : (F, 3).
    mu : (F,) complex Beltrami coefficients, ``|mu| < 1``.

    Returns
    -------
    csc_matrix, ``K[i, j] = sum_T area_T grad(phi_i)^T A_mu(T) grad(phi_j)`` for the hat
    functions ``phi``; positive semi-definite.
    """
    n = len(domain)
    p = domain[faces]  # (F, 3, 2)
    e = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)  # edge opposite corner k
    double_area = e[:, 1, 0] * e[:, 2, 1] - e[:, 1, 1] * e[:, 2, 0]
    # grad(phi_k) = rot90(e_k) / (2 area), rot90(x, y) = (-y, x)
    grad = np.stack([-e[..., 1], e[..., 0]], axis=2) / double_area[:, None, None]
    rho, tau = mu.real, mu.imag
    s = 1.0 - np.abs(mu) ** 2
    A = np.empty((len(faces), 2, 2))
    A[:, 0, 0] = ((1 - rho) ** 2 + tau**2) / s
    A[:, 0, 1] = A[:, 1, 0] = -2 * tau / s
    A[:, 1, 1] = ((1 + rho) ** 2 + tau**2) / s
    local = 0.5 * double_area[:, None, None] * np.einsum("fka,fab,flb->fkl", grad, A, grad)
    rows = np.repeat(faces, 3, axis=1).ravel()
    cols = np.tile(faces, (1, 3)).ravel()
    return sp.csc_matrix((local.ravel(), (rows, cols)), shape=(n, n))
