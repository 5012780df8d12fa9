"""The area energy of a spherical map, triangle by triangle, and its derivatives at one corner.

A map sends each vertex to a unit vector. A triangle ``(p, a, b)`` of the image has a flat
(chord) area ``A = |n| / 2`` with ``n = (a - p) x (b - p)``, the area the quality report
compares, and a solid angle ``Omega = 2 atan2(D, N)`` (Van Oosterom & Strackee 1983) with
``D = det[p, a, b]`` and ``N = 1 + p.a + a.b + b.p``, which sums to ``4 pi`` over any embedding.
With ``chi(x) = (x + 1 / x) / 2 - 1 = cosh(log x) - 1`` (zero only at 1, ``~ (log x)^2 / 2`` near
it, and growing like ``1 / (2 x)`` as ``x -> 0``, a barrier), target measures ``tau`` and weights
``w``, each triangle contributes

* ``"solid"`` (coarse meshes, whose triangles can be large): ``w chi(Omega / tau)``;
* ``"flat"`` (fine meshes): ``w [chi(A / tau) + g chi(Omega / A)]``, the chord area fitted to its
  target plus a *guard*: ``Omega / A = 1 + O(size^2)`` for a small, well-shaped triangle, but it
  vanishes for a sliver lying along a great circle, whose chord area stays positive while its
  solid angle goes to zero;

plus two terms for both kinds:

* a *height barrier* ``w chi(min(h / h0, 1))`` on ``h = D / |n|``, the distance of the chord plane
  from the centre (1 for a tiny triangle, 1/3 for a face of the regular tetrahedron, 0 for three
  corners on a great circle), which keeps triangles from flattening onto great circles or growing
  towards hemispheres, where the solid angle becomes ill-conditioned;
* a *conformal term* ``c w (m - 1)``, ``m = sum_k cot(theta_k) |e_k|^2 / (4 A) >= 1`` the MIPS energy
  (Hormann & Greiner 2000) of the affine map from a reference triangle with angles ``theta_k`` to
  the chord triangle (``e_k`` the image edge opposite corner ``k``), which is 1 for a similarity:
  among the many maps with the right areas it prefers well-shaped triangles.

Every term is infinite for a triangle that is not positively oriented, ``D <= MIN_DET``, and the
barriers make it grow without bound as a triangle degenerates, so minimising never crosses a fold.

Derivatives in ``p`` (3-vectors; callers project them onto the tangent plane):
``grad log A = n_hat x (b - a) / |n|``, ``grad Omega = 2 (N (a x b) - D (a + b)) / (N^2 + D^2)``,
``grad log D = (a x b) / D``. With ``s = log x``, ``chi = cosh s - 1`` has derivative ``sinh s`` and
curvature ``cosh s > 0`` in ``s``; the Gauss-Newton Hessian of ``w chi(x)`` is
``w cosh(s) (grad s)(grad s)^T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "KINDS",
    "MIN_DET",
    "HEIGHT_FLOOR",
    "chi",
    "cross",
    "measure",
    "reference_cotangents",
    "Energy",
    "CornerTerms",
    "EdgeTerms",
    "corner_terms",
]

#: The two kinds of energy.
KINDS: tuple[str, ...] = ("flat", "solid")

#: A triangle counts as positively oriented when ``det[p, a, b] > MIN_DET``. Round-off in a
#: determinant of unit vectors is about 1e-16 whatever the order of evaluation, so every formula
#: (the quality report's included) agrees on the sign of such a triangle.
MIN_DET = 1e-13

#: ``h0`` of the height barrier: it acts on triangles whose chord plane lies closer to the centre.
HEIGHT_FLOOR = 0.1


def chi(x: np.ndarray) -> np.ndarray:
    """``(x + 1 / x) / 2 - 1 = cosh(log x) - 1`` for ``x > 0``."""
    return 0.5 * (x + 1.0 / x) - 1.0


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two ``(m, 3)`` arrays (``numpy.cross`` without its axis handling)."""
    out = np.empty(a.shape, dtype=np.result_type(a, b))
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of two ``(m, 3)`` arrays (column by column: twice as fast as ``einsum`` here)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def measure(points: np.ndarray, faces: np.ndarray, kind: str) -> np.ndarray:
    """Flat area (``"flat"``, negative for reversed triangles) or solid angle (``"solid"``), ``(F,)``."""
    a, b, c = (points[faces[:, i]] for i in range(3))
    det = _dot(a, cross(b, c))
    if kind == "flat":
        n = cross(b - a, c - a)
        area = 0.5 * np.sqrt(_dot(n, n))
        return np.where(det > 0, area, -area)
    den = 1.0 + _dot(a, b) + _dot(b, c) + _dot(c, a)
    return 2.0 * np.arctan2(det, den)


def reference_cotangents(vertices: np.ndarray | None, faces: np.ndarray) -> np.ndarray:
    """Cotangents of each triangle's angles at its three corners, ``(F, 3)``.

    ``vertices=None`` gives equilateral triangles (``cot 60 deg`` everywhere). Angles are clamped
    to ``[1, 178]`` degrees so that a needle-like mesh triangle cannot make the term singular.
    """
    if vertices is None:
        return np.full(faces.shape, 1.0 / np.sqrt(3.0))
    p = vertices[faces]
    out = np.empty(faces.shape)
    lo, hi = np.radians(1.0), np.radians(178.0)
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        angle = np.arctan2(np.linalg.norm(cross(u, v), axis=1), _dot(u, v))
        out[:, k] = 1.0 / np.tan(np.clip(angle, lo, hi))
    return out


@dataclass
class Energy:
    """The energy of one mesh level.

    Attributes
    ----------
    targets : (F,) target shares of the triangles (positive, summing to 1).
    kind : ``"flat"`` or ``"solid"``.
    guard : weight ``g`` of the flat energy's guard term.
    conformal : weight ``c`` of the conformal term (0 switches it off).
    cot : (F, 3) cotangents of the reference triangles' angles, for the conformal term.
    weight : (F,) weight of each triangle (ones by default).
    """

    targets: np.ndarray
    kind: str
    guard: float
    conformal: float
    cot: np.ndarray
    weight: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.weight is None:
            self.weight = np.ones(len(self.targets))

    def total_measure(self, points: np.ndarray, faces: np.ndarray) -> float:
        """What the target shares are shares of: ``4 pi`` (solid) or the total chord area (flat)."""
        if self.kind == "solid":
            return 4.0 * np.pi
        return float(np.abs(measure(points, faces, "flat")).sum())

    def face_energy(self, points: np.ndarray, faces: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Each triangle's energy for target measures ``tau``, ``(F,)`` (``inf`` if not valid)."""
        a, b, c = (points[faces[:, i]] for i in range(3))
        return corner_terms(a, b, c, tau, self.weight, self, self.cot).energy


@dataclass
class CornerTerms:
    """Energy terms of triangles ``(p, a, b)`` seen from their corner ``p``.

    Attributes
    ----------
    energy : (m,) the triangle's energy (``inf`` if ``det <= MIN_DET``).
    det : (m,) ``det[p, a, b]``.
    grad : (m, 3) gradient of the energy in ``p`` (``None`` unless asked for).
    hess : list of ``(c (m,), v (m, 3))``, with ``iso`` (m,): the Hessian approximation is
        ``sum c v v^T + iso I`` on the tangent plane.
    """

    energy: np.ndarray
    det: np.ndarray
    grad: np.ndarray | None = None
    hess: list | None = None
    iso: np.ndarray | float = 0.0


@dataclass(frozen=True)
class EdgeTerms:
    """The parts of :func:`corner_terms` that depend only on the edge ``(a, b)`` opposite ``p``.

    A vertex that moves while its neighbours stay (:mod:`.local`) evaluates its triangles at
    many points ``p`` with the same ``a`` and ``b``; these are computed once, by the same
    formulas, so the energies are the same numbers either way.

    Attributes
    ----------
    axb : (m, 3) ``a x b``; ab_dot : (m,) ``a . b``; ab : (m, 3) ``b - a``;
    opposite : (m,) ``cot[:, 0] |b - a|^2``, the conformal term's part of the edge opposite ``p``.
    """

    axb: np.ndarray
    ab_dot: np.ndarray
    ab: np.ndarray
    opposite: np.ndarray

    @classmethod
    def of(cls, a: np.ndarray, b: np.ndarray, cot: np.ndarray) -> EdgeTerms:
        ab = b - a
        return cls(axb=cross(a, b), ab_dot=_dot(a, b), ab=ab, opposite=cot[:, 0] * _dot(ab, ab))

    def take(self, rows: np.ndarray) -> EdgeTerms:
        """The terms of the edges ``rows`` (an index or a boolean mask)."""
        return EdgeTerms(self.axb[rows], self.ab_dot[rows], self.ab[rows], self.opposite[rows])


def corner_terms(
    p: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    tau: np.ndarray,
    weight: np.ndarray,
    energy: Energy,
    cot: np.ndarray,
    *,
    gradient: bool = False,
    edges: EdgeTerms | None = None,
) -> CornerTerms:
    """Energy (and, with ``gradient``, its derivatives in ``p``) of triangles ``(p, a, b)``.

    Parameters
    ----------
    p, a, b : (m, 3) unit vectors, counter-clockwise seen from outside for a positive triangle.
    tau : (m,) target measures; weight : (m,) weights.
    energy : the kind and the weights of the terms (its per-triangle arrays are not used).
    cot : (m, 3) reference cotangents at ``p``, ``a``, ``b``.
    edges : ``EdgeTerms.of(a, b, cot)``, if the caller keeps it for repeated calls with these edges.
    """
    e_ab = edges if edges is not None else EdgeTerms.of(a, b, cot)
    axb = e_ab.axb
    det = _dot(p, axb)
    ok = det > MIN_DET
    valid = bool(ok.all())  # the usual case: no masking needed

    def masked(x: np.ndarray, fill: float) -> np.ndarray:  # x where the triangle is valid, else fill
        if valid:
            return x
        return np.where(ok if x.ndim == 1 else ok[:, None], x, fill)

    safe_det = masked(det, 1.0)
    pa, pb = a - p, b - p
    n = cross(pa, pb)
    twice = np.sqrt(_dot(n, n))
    area = masked(0.5 * twice, 1.0)
    den = 1.0 + _dot(p, a) + e_ab.ab_dot + _dot(b, p)
    omega = masked(2.0 * np.arctan2(det, den), 1.0)
    safe_twice = masked(twice, 1.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if energy.kind == "solid":
            x1 = omega / tau
        else:
            x1 = area / tau
            x2 = omega / area
        e = chi(x1)
        if energy.kind == "flat":
            e = e + energy.guard * chi(x2)
        height = np.minimum(safe_det / safe_twice / HEIGHT_FLOOR, 1.0)
        e = e + chi(height)
        c = energy.conformal
        if c > 0:
            mips = (e_ab.opposite + cot[:, 1] * _dot(pb, pb) + cot[:, 2] * _dot(pa, pa)) / (4.0 * area)
            e = e + c * (mips - 1.0)
        value = masked(weight * e, np.inf)
    if not gradient:
        return CornerTerms(value, det)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        la = cross(n / safe_twice[:, None], e_ab.ab) / safe_twice[:, None]  # grad log A
        lo = ((2.0 / (den * den + det * det))[:, None] * (den[:, None] * axb - det[:, None] * (a + b))) / omega[:, None]
        s1, h1 = 0.5 * (x1 - 1.0 / x1), 0.5 * (x1 + 1.0 / x1)
        if energy.kind == "solid":
            grad = (weight * s1)[:, None] * lo
            hess = [(weight * h1, lo)]
        else:
            lr = lo - la  # grad log (Omega / A)
            s2, h2 = 0.5 * (x2 - 1.0 / x2), 0.5 * (x2 + 1.0 / x2)
            g = energy.guard
            grad = (weight * s1)[:, None] * la + (g * weight * s2)[:, None] * lr
            hess = [(weight * h1, la), (g * weight * h2, lr)]
        low = height < 1.0
        lh = axb / safe_det[:, None] - la  # grad log h
        sh = np.where(low, 0.5 * (height - 1.0 / height), 0.0)
        hh = np.where(low, 0.5 * (height + 1.0 / height), 0.0)
        grad = grad + (weight * sh)[:, None] * lh
        hess.append((weight * hh, lh))
        iso: np.ndarray | float = 0.0
        if c > 0:
            cw = c * weight
            grad = (
                grad
                - (cw / (2.0 * area))[:, None] * (cot[:, 1, None] * pb + cot[:, 2, None] * pa)
                - (cw * mips)[:, None] * la
            )
            hess.append((cw * mips, la))
            iso = cw * (cot[:, 1] + cot[:, 2]) / (2.0 * area)
    grad = masked(grad, 0.0)
    hess = [(masked(hc, 0.0), masked(hv, 0.0)) for hc, hv in hess]
    if c > 0:
        iso = masked(iso, 0.0)
    return CornerTerms(value, det, grad, hess, iso)
