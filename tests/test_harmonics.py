"""Real spherical harmonics against scipy, by hand, and on their quadrature."""

import math

import numpy as np
import pytest
import scipy.special

from stochshape.geometry import from_angles, to_angles
from stochshape.testing.data import random_unit_points


def scipy_real_harmonics(L: int, points: np.ndarray) -> np.ndarray:
    """The documented convention, built from scipy's complex sph_harm_y: (n, (L+1)^2)."""
    theta, phi = to_angles(points)
    Y = scipy.special.sph_harm_y_all(L, L, theta, phi)  # Y[l, m] for m = -L..L (negative m at the end)
    out = np.empty((len(points), (L + 1) ** 2))
    for l in range(L + 1):
        out[:, l * l + l] = Y[l, 0].real
        for m in range(1, l + 1):
            out[:, l * l + l + m] = math.sqrt(2) * (-1) ** m * Y[l, m].real
            out[:, l * l + l - m] = math.sqrt(2) * (-1) ** m * Y[l, m].imag
    return out


@pytest.fixture(scope="module")
def sh31(registry):
    return registry.create("basis", "spherical-harmonics", max_degree=31)


@pytest.mark.slow
def test_matches_scipy_to_1e12_at_degree_31(sh31):
    pts = random_unit_points(20_000, seed=7)
    pts[:4] = [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, -1, 0]]  # poles and the equator
    err = np.abs(sh31.evaluate(pts) - scipy_real_harmonics(31, pts)).max()
    assert err < 1e-12, err


def test_low_degrees_by_hand(registry):
    b = registry.create("basis", "spherical-harmonics", max_degree=2)
    p = random_unit_points(30)
    x, y, z = p.T
    E = b.evaluate(p)
    c0, c1 = 1 / math.sqrt(4 * math.pi), math.sqrt(3 / (4 * math.pi))
    np.testing.assert_allclose(E[:, 0], c0, atol=1e-15)
    np.testing.assert_allclose(E[:, 1:4], c1 * np.stack([y, z, x], axis=1), atol=1e-15)
    c2 = 0.5 * math.sqrt(15 / math.pi)
    np.testing.assert_allclose(E[:, 4], c2 * x * y, atol=1e-14)  # Y_{2,-2}
    np.testing.assert_allclose(E[:, 6], 0.25 * math.sqrt(5 / math.pi) * (3 * z**2 - 1), atol=1e-14)
    np.testing.assert_allclose(E[:, 8], 0.5 * c2 * (x**2 - y**2), atol=1e-14)  # Y_{2,2}


def test_levels_and_index(sh31):
    assert sh31.size == 1024
    assert sh31.levels[sh31.index(5, -5)] == 5 and sh31.levels[sh31.index(5, 5)] == 5
    assert sh31.index(5, -5) == 25 and sh31.index(5, 5) == 35
    np.testing.assert_array_equal(np.bincount(sh31.levels), 2 * np.arange(32) + 1)
    with pytest.raises(IndexError):
        sh31.index(3, 4)


def test_quadrature_integrates_band_limited_products_exactly(registry):
    b = registry.create("basis", "spherical-harmonics", max_degree=10)
    pts, w = b.quadrature()
    assert pts.shape == (11 * 22, 3)
    # x^a y^b z^c of total degree 20 = 2L: the sphere moment has a closed form
    a, bb, c = 8, 6, 6
    exact = 2 * math.gamma((a + 1) / 2) * math.gamma((bb + 1) / 2) * math.gamma((c + 1) / 2)
    exact /= math.gamma((a + bb + c + 3) / 2)
    got = (w * pts[:, 0] ** a * pts[:, 1] ** bb * pts[:, 2] ** c).sum()
    assert abs(got - exact) < 1e-14


def test_rotation_invariance_of_degree_energy(sh31):
    """The energy per degree of a function is invariant under rotations (a property of each degree's span)."""
    rng = np.random.default_rng(0)
    c = rng.standard_normal(sh31.size)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    rotated = sh31.project(lambda p: sh31.synthesise(c, p @ q))
    e0 = np.bincount(sh31.levels, weights=c**2)
    e1 = np.bincount(sh31.levels, weights=rotated**2)
    np.testing.assert_allclose(e1, e0, rtol=1e-10)


def test_angles_roundtrip():
    p = random_unit_points(100)
    np.testing.assert_allclose(from_angles(*to_angles(p)), p, atol=1e-15)
