"""The spectral covariances: eigenvalues by hand, regularity from the series."""

import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def sh(registry):
    return registry.create("basis", "spherical-harmonics", max_degree=20)


def test_eigenvalues_by_degree(registry, sh):
    l = sh.levels.astype(float)
    cases = {
        ("identity", ()): np.ones_like(l),
        ("power-law", (("alpha", 3.0),)): (l + 1) ** -3.0,
        ("bessel", (("s", 1.5),)): (1 + l * (l + 1)) ** -1.5,
        ("sobolev", (("nu", 2.5),)): (l + 1) ** -5.0,
    }
    for (name, params), expected in cases.items():
        cov = registry.create("covariance", name, scale=0.7, **dict(params))
        np.testing.assert_allclose(cov.eigenvalues(sh), 0.7 * expected, rtol=1e-14, err_msg=name)


@pytest.mark.parametrize(
    "name, params, nu",
    [
        ("identity", {}, -1.0),
        ("power-law", {"alpha": 6.0}, 2.0),
        ("bessel", {"s": 3.0}, 2.0),
        ("sobolev", {"nu": 2.0}, 1.0),
    ],
)
def test_regularity_is_where_the_sobolev_series_stops_converging(registry, name, params, nu):
    """sum_l (2l+1) lambda_l (l+1)^(2 nu') grows like a power L^(2 (nu' - nu)) when nu' > nu.

    At nu' = nu + 1/2 the partial sums up to L and 2L must differ by the factor 2^(2 * 0.5) = 2
    (up to lower-order terms); at nu' = nu - 1/2 the series converges: the tail from L to 2L
    is small compared with the sum.
    """
    cov = registry.create("covariance", name, **params)
    assert cov.regularity() == pytest.approx(nu)

    def partial(L, order):
        l = np.arange(L + 1, dtype=float)
        lam = cov.law(l + 1)
        return float(((2 * l + 1) * lam * (l + 1) ** (2 * order)).sum())

    ratio = partial(4000, nu + 0.5) / partial(2000, nu + 0.5)
    assert 1.9 < ratio < 2.1, ratio
    tail = partial(4000, nu - 0.5) - partial(2000, nu - 0.5)
    assert tail < 2e-3 * partial(2000, nu - 0.5)


def test_regularity_capped_by_basis_smoothness(registry, sh):
    cov = registry.create("covariance", "power-law", alpha=8.0)
    assert cov.regularity(sh) == 3.0  # harmonics are smooth: no cap

    class Rough(type(sh)):
        smoothness = 0.5

    assert cov.regularity(Rough(max_degree=2)) == 0.5
    assert math.isinf(type(sh).smoothness)
