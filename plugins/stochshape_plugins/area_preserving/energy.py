"""The area energy of a spherical map and its derivatives with respect to one corner.

A map sends each vertex to a unit vector. A triangle ``(p, a, b)`` of the image has a flat
(chord) area ``A = |(a - p) x (b - p)| / 2``, the area the quality report compares, and a
solid angle (Van Oosterom & Strackee 1983) ``Omega = 2 atan2(D, N)`` with
``D = det[p, a, b]`` and ``N = 1 + p.a + a.b + b.p``, which sums to ``4 pi`` over any
embedding. With ``psi(x) = x - 1 - log x`` (non-negative, zero only at 1, a barrier at 0,
``~ (log x)^2 / 2`` near 1), target measures ``tau`` and weights ``w``, the energy is one of

* ``"solid"``: ``E = sum_f w_f psi(Omega_f / tau_f)``, for coarse meshes, whose triangles can be
  as large as a hemisphere (where the chord area says little);
* ``"flat"``: ``E = sum_f w_f [psi(A_f / tau_f) + g psi(Omega_f / A_f)]``. The first term fits
  the chord areas; the second, a guard of weight ``g``, is near zero for any small triangle
  (``Omega / A = 1 + O(size^2)``) and infinite for a sliver along a great circle, whose chord
  area stays positive while its solid angle vanishes. Without it, the flat energy lets
  triangles degenerate that way.

Both are weighted least-squares fits of the logarithms of the area ratios that become
infinite as a triangle degenerates, so minimising them never crosses a fold continuously;
moves that could jump over one are caught by the orientation test ``D > 0``.

Derivatives with respect to the corner ``p`` (3-vectors; callers project them onto the
tangent plane): ``grad A = n_hat x (b - a) / 2`` with ``n`` the triangle's normal,
``grad Omega = 2 (N (a x b) - D (a + b)) / (N^2 + D^2)``. The Gauss-Newton Hessian of a term
``w psi(x)`` is ``w x^2 psi''(x) (grad log x)(grad log x)^T = w (grad log x)(grad log x)^T``,
positive semi-definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KINDS", "DEFAULT_GUARD", "psi", "chi", "measure", "reference_cotangents", "Energy", "CornerTerms", "corner_terms"]

#: The two energies.
KINDS: tuple[str, ...] = ("flat", "solid")

#: Weight of the guard term of the flat energy.
DEFAULT_GUARD = 1.0

#: A triangle counts as positively oriented when ``det[p, a, b] > MIN_DET``. Round-off in a
#: determinant of unit vectors is about 1e-16 whatever the order of evaluation, so every formula
#: (the quality report's included) agrees on the sign of such a triangle.
MIN_DET = 1e-13

#: The height barrier ``psi(min(h / HEIGHT_FLOOR, 1))`` acts on triangles whose chord plane lies closer
#: to the centre than this (``h = det / |n|``; 1/3 for a face of the regular tetrahedron).
HEIGHT_FLOOR = 0.3


def psi(x: np.ndarray) -> np.ndarray:
    """``x - 1 - log(x)`` for ``x > 0`` (``inf`` elsewhere)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out = x - 1.0 - np.log(x)
    return np.where(x > 0, out, np.inf)


def chi(x: np.ndarray) -> np.ndarray:
    """``(x + 1 / x) / 2 - 1 = cosh(log x) - 1`` for ``x > 0`` (``inf`` elsewhere)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out = 0.5 * (x + 1.0 / x) - 1.0
    return np.where(x > 0, out, np.inf)


def _penalty(x: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, derivative in ``log x`` and Gauss-Newton curvature in ``log x`` of a penalty."""
    if kind == "cosh":
        inv = 1.0 / x
        return chi(x), 0.5 * (x - inv), 0.5 * (x + inv)
    return psi(x), x - 1.0, np.ones_like(x)


def measure(points: np.ndarray, faces: np.ndarray, kind: str) -> np.ndarray:
    """Flat area (``"flat"``, negative for reversed triangles) or solid angle (``"solid"``), ``(F,)``."""
    a, b, c = (points[faces[:, i]] for i in range(3))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    if kind == "flat":
        n = np.cross(b - a, c - a)
        area = 0.5 * np.sqrt(np.einsum("ij,ij->i", n, n))
        return np.where(det > 0, area, -area)
    den = 1.0 + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, c) + np.einsum("ij,ij->i", c, a)
    return 2.0 * np.arctan2(det, den)


def reference_cotangents(vertices: np.ndarray | None, faces: np.ndarray) -> np.ndarray:
    """Cotangents of the angles of each triangle at its three corners, ``(F, 3)``.

    ``vertices=None`` gives equilateral triangles (``cot 60 deg`` everywhere).
    """
    if vertices is None:
        return np.full(faces.shape, 1.0 / np.sqrt(3.0))
    p = vertices[faces]
    out = np.empty(faces.shape)
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        out[:, k] = np.einsum("ij,ij->i", u, v) / np.linalg.norm(np.cross(u, v), axis=1)
    return out


@dataclass
class Energy:
    """The energy of one mesh level: per-triangle data and the choice of terms.

    Attributes
    ----------
    targets : (F,) target shares of the triangles (summing to 1).
    weight : (F,) weight of each triangle's terms.
    kind : ``"flat"`` or ``"solid"``.
    guard : weight of the flat energy's guard term.
    conformal : weight of the conformal term ``w (m - 1)``, with ``m >= 1`` the MIPS energy of
        the affine map from the reference triangle to the chord triangle (1 for a similarity);
        it prefers well-shaped triangles among the many with the right areas.
    cot : (F, 3) cotangents of the reference triangles' angles.
    small : add the height barrier: ``w psi(min(h / h0, 1))`` with ``h = det / |n|`` the distance
        of the chord plane from the centre, which keeps triangles from growing towards a
        hemisphere or flattening onto a great circle (both have ``h -> 0``).
    """

    targets: np.ndarray
    weight: np.ndarray
    kind: str
    guard: float
    conformal: float
    cot: np.ndarray
    small: bool = True
    penalty: str = "cosh"

    def total_measure(self, points: np.ndarray, faces: np.ndarray) -> float:
        """What the target shares are shares of: ``4 pi`` (solid) or the total chord area (flat)."""
        if self.kind == "solid":
            return 4.0 * np.pi
        return float(np.abs(measure(points, faces, "flat")).sum())

    def face_energy(self, points: np.ndarray, faces: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The energy of each triangle for target measures ``tau``, ``(F,)`` (``inf`` if reversed)."""
        a, b, c = (points[faces[:, i]] for i in range(3))
        return corner_terms(a, b, c, tau, self.weight, self.kind, self.guard, self.cot, self.conformal, self.small,
                            self.penalty).energy


@dataclass
class CornerTerms:
    """Energy terms of triangles ``(p, a, b)`` seen from their corner ``p``.

    Attributes
    ----------
    energy : (m,) the triangle's energy (``inf`` if ``det <= 0``).
    det : (m,) ``det[p, a, b]``.
    grad : (m, 3) gradient of the energy in ``p`` (``None`` unless asked for).
    hess : list of ``(c (m,), v (m, 3))``, and ``iso`` (m,) or 0: the Hessian approximation is
        ``sum c v v^T + iso I`` (on the tangent plane).
    """

    energy: np.ndarray
    det: np.ndarray
    grad: np.ndarray | None = None
    hess: list | None = None
    iso: np.ndarray | float = 0.0


def corner_terms(
    p: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    tau: np.ndarray,
    weight: np.ndarray,
    kind: str,
    guard: float = DEFAULT_GUARD,
    cot: np.ndarray | None = None,
    conformal: float = 0.0,
    small: bool = False,
    penalty: str = "cosh",
    *,
    gradient: bool = False,
) -> CornerTerms:
    """Energy (and, with ``gradient``, its derivatives in ``p``) of triangles ``(p, a, b)``.

    Parameters
    ----------
    p, a, b : (m, 3) unit vectors, counter-clockwise seen from outside for a positive triangle.
    tau : (m,) target measures; weight : (m,) weights.
    kind : ``"flat"`` or ``"solid"``; guard : weight of the flat energy's guard term.
    cot : (m, 3) cotangents of the reference triangle's angles at ``p``, ``a``, ``b``, for the
        conformal term; conformal : its weight (0: no conformal term).
    small : add the height barrier (see :class:`Energy`).
    """
    axb = np.cross(a, b)
    det = np.einsum("ij,ij->i", p, axb)
    pa, pb = a - p, b - p
    # orientation with a margin far above round-off, so that any evaluation order agrees on the sign
    pos = det > MIN_DET
    den = 1.0 + np.einsum("ij,ij->i", p, a) + np.einsum("ij,ij->i", a, b) + np.einsum("ij,ij->i", b, p)
    n = np.cross(pa, pb)
    twice = np.sqrt(np.einsum("ij,ij->i", n, n))
    omega = 2.0 * np.arctan2(det, den)
    safe_omega = np.where(pos, omega, 1.0)
    need_area = kind == "flat" or conformal > 0
    if need_area:
        area = np.where(pos, 0.5 * twice, 1.0)
    if kind == "solid":
        v1, d1, h1 = _penalty(safe_omega / tau, penalty)
        energy = weight * v1
    else:
        ratio = safe_omega / area
        v1, d1, h1 = _penalty(area / tau, penalty)
        v2, d2, h2 = _penalty(ratio, penalty)
        energy = weight * (v1 + guard * v2)
    if conformal > 0:
        ab = b - a
        num = (cot[:, 0] * np.einsum("ij,ij->i", ab, ab) + cot[:, 1] * np.einsum("ij,ij->i", pb, pb)
               + cot[:, 2] * np.einsum("ij,ij->i", pa, pa))
        mips = num / (4.0 * area)
        energy = energy + conformal * weight * (mips - 1.0)
    if small:
        # the height of the chord plane above the centre, det / |n|: 1 for a tiny triangle, 1/3 for a
        # face of the regular tetrahedron, 0 for three corners on a great circle
        height = np.where(pos, det / np.maximum(twice, 1e-300), 1.0) / HEIGHT_FLOOR
        low = height < 1.0
        vh, dh, hh = _penalty(np.minimum(height, 1.0), penalty)
        energy = energy + weight * np.where(low, vh, 0.0)
    energy = np.where(pos, energy, np.inf)
    if not gradient:
        return CornerTerms(energy, det)
    g_omega = (2.0 / (den * den + det * det))[:, None] * (den[:, None] * axb - det[:, None] * (a + b))
    lo = g_omega / safe_omega[:, None]  # grad log Omega
    if need_area:
        la = 0.5 * np.cross(n / np.maximum(twice, 1e-300)[:, None], b - a) / area[:, None]  # grad log A
    if kind == "solid":
        grad = (weight * d1)[:, None] * lo
        hess = [(weight * h1, lo)]
    else:
        lr = lo - la  # grad log (Omega / A)
        grad = (weight * d1)[:, None] * la + (guard * weight * d2)[:, None] * lr
        hess = [(weight * h1, la), (guard * weight * h2, lr)]
    if small:
        la_ = 0.5 * np.cross(n / np.maximum(twice, 1e-300)[:, None], b - a) / np.where(pos, 0.5 * twice, 1.0)[:, None]
        lh = axb / np.where(pos, det, 1.0)[:, None] - la_  # grad log height
        grad = grad + (weight * np.where(low, dh, 0.0))[:, None] * lh
        hess.append((weight * np.where(low, hh, 0.0), lh))
    iso: np.ndarray | float = 0.0
    if conformal > 0:
        cw = conformal * weight
        grad = grad + (cw / (2.0 * area))[:, None] * (-cot[:, 1, None] * pb - cot[:, 2, None] * pa) - (cw * mips)[:, None] * la
        hess.append((cw * mips, la))
        iso = cw * (cot[:, 1] + cot[:, 2]) / (2.0 * area)
    return CornerTerms(energy, det, grad, hess, iso)
