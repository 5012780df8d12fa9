"""Reference bases of the contract kit: what a covariance is checked with, and nothing more.

A covariance sees a basis only through its ``levels``, ``frequencies``, ``locations`` and
``smoothness``. The kit checks every covariance against these two stand-ins, so that its
checks depend on the covariance alone, not on whichever bases happen to be installed (a
third-party basis can then never fail someone else's covariance):

* :class:`GlobalReference`: the levels of the real spherical harmonics up to a degree
  (``2 l + 1`` elements of level ``l``, frequency ``l + 1``), no locations, smooth;
* :class:`LocalReference`: the levels of a nested HEALPix Haar hierarchy (12 elements at
  scale 0, four times as many at each finer scale, frequency ``2^j``), each located at a
  point of the sphere, smoothness ``1/2``.

They cannot be evaluated: a covariance that needs values of the basis is not a
diagonal covariance in the sense of :class:`~stochshape.Covariance`.
"""

from __future__ import annotations

import math

import numpy as np

from ..basis import Basis

__all__ = ["GlobalReference", "LocalReference", "reference_bases"]


class _Reference(Basis):
    """Levels, frequencies and locations only."""

    def __init__(self, *, max_level: int = 4) -> None:
        self.max_level = max_level

    @property
    def size(self) -> int:
        return int(self.levels.size)

    def evaluate(self, points):
        raise NotImplementedError(f"{self.describe()} is a stand-in with levels only; it cannot be evaluated")

    def quadrature(self):
        raise NotImplementedError(f"{self.describe()} is a stand-in with levels only; it has no quadrature")


class GlobalReference(_Reference):
    """The levels of the real spherical harmonics up to degree ``max_level``: ``(max_level + 1)^2`` elements."""

    name = "kit-global-reference"

    @property
    def levels(self) -> np.ndarray:
        return np.repeat(np.arange(self.max_level + 1, dtype=np.int64), 2 * np.arange(self.max_level + 1) + 1)


class LocalReference(_Reference):
    """The levels of a HEALPix Haar hierarchy to scale ``max_level``, each element at a point of the sphere."""

    name = "kit-local-reference"
    smoothness = 0.5

    @property
    def levels(self) -> np.ndarray:
        return np.repeat(np.arange(self.max_level + 1, dtype=np.int64), 12 * 4 ** np.arange(self.max_level + 1))

    @property
    def frequencies(self) -> np.ndarray:
        return 2.0 ** self.levels.astype(np.float64)

    @property
    def locations(self) -> np.ndarray:
        n = self.size
        i = np.arange(n) + 0.5
        z = 1.0 - 2.0 * i / n  # a Fibonacci lattice: evenly spread unit vectors
        phi = math.pi * (1.0 + math.sqrt(5.0)) * i
        r = np.sqrt(1.0 - z * z)
        return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def reference_bases() -> tuple[Basis, ...]:
    """The reference bases a covariance is checked with: global and local, at two sizes each."""
    return (
        GlobalReference(max_level=4), GlobalReference(max_level=12),
        LocalReference(max_level=2), LocalReference(max_level=4),
    )
