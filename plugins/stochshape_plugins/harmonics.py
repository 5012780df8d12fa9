"""Real spherical harmonics, orthonormal on the unit sphere.

Convention (that of scipy's ``sph_harm_y`` with the Condon–Shortley phase, made real):
for degree ``l`` and order ``|m| <= l``, with ``Y_l^m`` scipy's complex harmonic,

* ``Y_{l,0} = Y_l^0``,
* ``Y_{l,m} = sqrt(2) (-1)^m Re Y_l^m`` for ``m > 0``,
* ``Y_{l,-m} = sqrt(2) (-1)^m Im Y_l^m`` for ``m > 0``,

so that ``Y_{1,-1}, Y_{1,0}, Y_{1,1}`` are ``sqrt(3 / (4 pi))`` times ``y, z, x``. Element
``k = l^2 + l + m``: degree by degree, order from ``-l`` to ``l``.

Evaluation uses a stable recurrence in the degree for all orders at once, written for
``Q_l^m(z) = Pbar_l^m(z) / sin^m(theta)`` (a polynomial in ``z = cos theta``), and
``sin^m(theta) e^{i m phi} = (x + i y)^m``; so no trigonometric function is evaluated and
the poles need no special case. The normalised recurrence (e.g. Holmes & Featherstone,
J. Geodesy 76, 2002) is

``Q_m^m = c_m``, ``Q_{m+1}^m = sqrt(2m + 3) z Q_m^m``,
``Q_l^m = a_lm (z Q_{l-1}^m - b_lm Q_{l-2}^m)``, with
``a_lm = sqrt((4 l^2 - 1) / (l^2 - m^2))``, ``b_lm = sqrt(((l - 1)^2 - m^2) / (4 (l - 1)^2 - 1))``
and ``c_0 = 1 / sqrt(4 pi)``, ``c_m = c_{m-1} sqrt((2m + 1) / (2m))``.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from stochshape import Basis, hookimpl
from stochshape.errors import StochShapeError
from stochshape.geometry import gauss_legendre_grid, to_angles
from stochshape.validation import int_parameter

#: Points are processed in blocks of this many so the recurrence's working set stays in cache.
POINT_BLOCK = 8192


class SphericalHarmonics(Basis):
    """Real spherical harmonics of degree ``0..max_degree``: ``K = (max_degree + 1)^2``.

    Levels are the degrees ``l``; frequencies ``l + 1``. Analysis on the Gauss–Legendre
    grid of :meth:`quadrature` (``max_degree + 1`` nodes in ``cos theta`` times
    ``2 max_degree + 2`` equispaced azimuths) is exact for band-limited functions.
    """

    name = "spherical-harmonics"
    has_transform = True
    check_params = ({"max_degree": 6}, {"max_degree": 40})
    invalid_params = ({"max_degree": -1}, {"max_degree": 2.5}, {"max_degree": "3"}, {"max_degree": True})

    def __init__(self, *, max_degree: int = 15) -> None:
        int_parameter(max_degree, "max_degree", low=0, high=1000)
        self.max_degree = max_degree

    @property
    def size(self) -> int:
        return (self.max_degree + 1) ** 2

    @classmethod
    def with_size(cls, size: int) -> SphericalHarmonics:
        """Harmonics up to the smallest degree ``L`` with ``(L + 1)^2 >= size``."""
        int_parameter(size, "size", low=1)
        return cls(max_degree=math.isqrt(size - 1))

    @cached_property
    def levels(self) -> np.ndarray:
        L = self.max_degree
        return np.repeat(np.arange(L + 1, dtype=np.int64), 2 * np.arange(L + 1) + 1)

    @cached_property
    def _recurrence(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``c_m`` (L+1,), and ``a[l, m]``, ``b[l, m]`` for ``m <= l - 2`` (zero elsewhere)."""
        L = self.max_degree
        c = np.empty(L + 1)
        c[0] = 1.0 / math.sqrt(4.0 * math.pi)
        for m in range(1, L + 1):
            c[m] = c[m - 1] * math.sqrt((2 * m + 1) / (2 * m))
        a = np.zeros((L + 1, L + 1))
        b = np.zeros((L + 1, L + 1))
        for l in range(2, L + 1):
            m = np.arange(l - 1)
            a[l, : l - 1] = np.sqrt((4.0 * l * l - 1.0) / (l * l - m * m))
            b[l, : l - 1] = np.sqrt(((l - 1.0) ** 2 - m * m) / (4.0 * (l - 1.0) ** 2 - 1.0))
        return c, a, b

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """``(n, K)`` values at unit vectors ``points (n, 3)``.

        The array is the transpose of a C-ordered ``(K, n)`` array (one row per harmonic),
        the layout in which synthesis products are fastest.
        """
        pts = self._points(points)
        out = np.empty((self.size, pts.shape[0]))
        for a in range(0, pts.shape[0], POINT_BLOCK):
            self._evaluate_block(pts[a : a + POINT_BLOCK], out[:, a : a + POINT_BLOCK])
        return out.T

    def _evaluate_block(self, pts: np.ndarray, out: np.ndarray) -> None:
        L = self.max_degree
        c, a, b = self._recurrence
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        n = pts.shape[0]
        # sqrt(2) Re / Im of (x + i y)^m, m = 0..L
        re = np.empty((L + 1, n))
        im = np.empty((L + 1, n))
        re[0], im[0] = math.sqrt(2.0), 0.0
        for m in range(1, L + 1):
            re[m] = re[m - 1] * x - im[m - 1] * y
            im[m] = re[m - 1] * y + im[m - 1] * x
        q_prev2 = np.empty((L + 1, n))  # Q_{l-2}^m, rows m <= l - 2
        q_prev = np.empty((L + 1, n))  # Q_{l-1}^m, rows m <= l - 1
        q = np.empty((L + 1, n))
        for l in range(L + 1):
            if l >= 2:
                np.multiply(z, q_prev[: l - 1], out=q[: l - 1])
                q[: l - 1] -= b[l, : l - 1, None] * q_prev2[: l - 1]
                q[: l - 1] *= a[l, : l - 1, None]
            if l >= 1:
                np.multiply(z, q_prev[l - 1], out=q[l - 1])
                q[l - 1] *= math.sqrt(2 * l + 1)
            q[l] = c[l]
            centre = l * l + l
            out[centre] = q[0]
            if l:
                np.multiply(q[1 : l + 1], re[1 : l + 1], out=out[centre + 1 : centre + l + 1])
                np.multiply(q[l:0:-1], im[l:0:-1], out=out[l * l : centre])
            q_prev2, q_prev, q = q_prev, q, q_prev2

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre grid: ``(L+1) (2L+2)`` points, exact for products of two elements."""
        return gauss_legendre_grid(self.max_degree)  # read-only, computed once per degree

    def check_transform(self) -> None:
        try:
            import ducc0  # noqa: F401
        except ImportError:
            raise StochShapeError(
                "the fast synthesis of spherical harmonics needs ducc0: pip install 'stochshape[fast]' (or pip "
                "install ducc0), or use synthesis='matrix'"
            ) from None

    @cached_property
    def _complex_layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For each ``(l, m >= 0)``: its index in ducc0's ``alm``, and our elements of ``m`` and ``-m``."""
        L = self.max_degree
        m = np.repeat(np.arange(L + 1), np.arange(L + 1, 0, -1))
        l = np.concatenate([np.arange(order, L + 1) for order in range(L + 1)])  # noqa: E741 - the degree
        alm_index = m * (2 * L + 1 - m) // 2 + l
        factor = np.where(m % 2 == 0, 1.0, -1.0) * np.where(m == 0, 1.0, 1 / math.sqrt(2))
        return alm_index, l * l + l + m, l * l + l - m, factor

    def transform_synthesis(self, coefficients: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Synthesis at scattered points by ducc0's non-uniform spherical-harmonic transform.

        Our real harmonics are ``sqrt(2) (-1)^m Re / Im`` of the complex ones (module
        docstring), so a real function's complex coefficients are ``a_{l0} = c_{l,0}`` and
        ``a_{lm} = (-1)^m (c_{l,m} - i c_{l,-m}) / sqrt(2)`` for ``m > 0``, in the layout
        ducc0's ``synthesis_general`` reads (Reinecke, Belkner & Carron 2023), called with
        ``epsilon = 1e-12`` and one thread per call.
        """
        import ducc0

        c = np.asarray(coefficients, dtype=np.float64)
        idx, plus, minus, factor = self._complex_layout
        alm = np.zeros((c.shape[0], len(idx)), dtype=np.complex128)
        alm[:, idx] = factor * (c[:, plus] - 1j * np.where(plus == minus, 0.0, c[:, minus]))
        theta, phi = to_angles(points)
        loc = np.ascontiguousarray(np.stack([theta, phi], axis=-1))
        out = np.empty((c.shape[0], len(points)))
        for i in range(c.shape[0]):
            out[i] = ducc0.sht.synthesis_general(
                alm=alm[i : i + 1], spin=0, lmax=self.max_degree, loc=loc, epsilon=1e-12, nthreads=1
            )[0]
        return out

    def index(self, degree: int, order: int) -> int:
        """The element index ``k = l^2 + l + m`` of ``Y_{l,m}``."""
        if not (0 <= degree <= self.max_degree and -degree <= order <= degree):
            raise IndexError(f"no harmonic of degree {degree} and order {order} up to degree {self.max_degree}")
        return degree * degree + degree + order


@hookimpl
def register_bases():
    return [SphericalHarmonics]
