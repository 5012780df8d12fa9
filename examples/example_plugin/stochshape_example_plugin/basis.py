"""``example-low-harmonics``: the real spherical harmonics of degree at most 3, in closed form.

Each element is a homogeneous polynomial in the coordinates ``(x, y, z)`` of a unit
vector, written out (Cartesian real harmonics, Condon–Shortley phase). Element
``k = l^2 + l + m`` has degree ``l`` and order ``m`` from ``-l`` to ``l``, so that
degree 1 is ``sqrt(3 / (4 pi))`` times ``(y, z, x)``. A product of two elements is a
polynomial of degree at most 6, which the Gauss–Legendre grid of degree 3 integrates
exactly.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from stochshape.plugin import Basis, gauss_legendre_grid, int_parameter

#: The largest degree written out.
MAX_DEGREE = 3


def _elements(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
    """The 16 real harmonics of degree 0 to 3 at the points ``(x, y, z)``, in element order."""
    pi = math.pi
    one = np.ones_like(x)
    c1 = math.sqrt(3 / (4 * pi))
    c2 = math.sqrt(15 / pi)
    c3a = math.sqrt(35 / (2 * pi)) / 4
    c3b = math.sqrt(105 / pi)
    c3c = math.sqrt(21 / (2 * pi)) / 4
    zz = z * z
    return [
        one / (2 * math.sqrt(pi)),
        c1 * y,
        c1 * z,
        c1 * x,
        c2 / 2 * x * y,
        c2 / 2 * y * z,
        math.sqrt(5 / pi) / 4 * (3 * zz - 1),
        c2 / 2 * x * z,
        c2 / 4 * (x * x - y * y),
        c3a * y * (3 * x * x - y * y),
        c3b / 2 * x * y * z,
        c3c * y * (5 * zz - 1),
        math.sqrt(7 / pi) / 4 * z * (5 * zz - 3),
        c3c * x * (5 * zz - 1),
        c3b / 4 * z * (x * x - y * y),
        c3a * x * (x * x - 3 * y * y),
    ]


class LowHarmonics(Basis):
    """Real spherical harmonics of degree ``0..degree`` (``degree <= 3``): ``K = (degree + 1)^2``.

    Levels are the degrees; frequencies ``l + 1`` (the default). The quadrature is the
    Gauss–Legendre grid of degree ``degree``, exact for products of two elements.

    Parameters
    ----------
    degree : the largest degree, an int from 0 to 3.
    """

    name = "example-low-harmonics"
    check_params = ({}, {"degree": 0}, {"degree": 1})
    invalid_params = ({"degree": -1}, {"degree": 4}, {"degree": 1.5}, {"degree": True})

    def __init__(self, *, degree: int = MAX_DEGREE) -> None:
        int_parameter(degree, "degree", low=0, high=MAX_DEGREE)
        self.degree = degree

    @property
    def size(self) -> int:
        return (self.degree + 1) ** 2

    @cached_property
    def levels(self) -> np.ndarray:
        ls = np.arange(self.degree + 1, dtype=np.int64)
        return np.repeat(ls, 2 * ls + 1)

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        pts = self.checked_points(points)  # InputError for NaN, wrong shapes, points off the sphere
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        return np.stack(_elements(x, y, z)[: self.size], axis=1)

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        return gauss_legendre_grid(self.degree)
