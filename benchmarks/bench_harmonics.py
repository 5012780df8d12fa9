"""Evaluating all real spherical harmonics up to degree 31 at 100 000 points.

Compares the basis' recurrence with scipy's ``sph_harm_y_all`` plus the conversion to the
real basis, and reports the ratio and the largest difference. Run:
``python benchmarks/bench_harmonics.py``.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.special
from common import best_of

from stochshape import Registry
from stochshape.geometry import to_angles
from stochshape.testing.data import random_unit_points


def scipy_real(L: int, points: np.ndarray) -> np.ndarray:
    theta, phi = to_angles(points)
    Y = scipy.special.sph_harm_y_all(L, L, theta, phi)
    out = np.empty(((L + 1) ** 2, len(points)))
    for l in range(L + 1):
        out[l * l + l] = Y[l, 0].real
        for m in range(1, l + 1):
            out[l * l + l + m] = math.sqrt(2) * (-1) ** m * Y[l, m].real
            out[l * l + l - m] = math.sqrt(2) * (-1) ** m * Y[l, m].imag
    return out.T


def main(L: int = 31, n: int = 100_000) -> None:
    basis = Registry().create("basis", "spherical-harmonics", max_degree=L)
    pts = random_unit_points(n)
    ours = best_of(lambda: basis.evaluate(pts), repeat=5)
    start = time.perf_counter()
    ref = scipy_real(L, pts)
    theirs = time.perf_counter() - start
    err = np.abs(basis.evaluate(pts) - ref).max()
    print(f"degree {L}, {n} points, K = {basis.size}")
    print(f"  stochshape recurrence: {ours:.3f} s")
    print(f"  scipy sph_harm_y_all + real conversion: {theirs:.3f} s")
    print(f"  speed-up: {theirs / ours:.1f}x, max |difference| = {err:.2e}")


if __name__ == "__main__":
    main()
