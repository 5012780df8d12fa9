"""Encoding meshes in a basis: exact recovery, convergence in K, the Gaussian prior, bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stochshape import InputError, NumericalError
from stochshape.encoding import decode, encode_mesh, vertex_weights
from stochshape.geometry import solid_angles
from stochshape.leastsquares import fit_coefficients
from stochshape.metrics import reconstruction_error, sample_surface
from stochshape.shapes import blob, sphere
from stochshape_plugins.conformal import conformal_map


def harmonics(registry, degree: int):
    return registry.create("basis", "spherical-harmonics", max_degree=degree)


@pytest.fixture(scope="module")
def spot_map(mesh):
    v, f = mesh("spot.obj")
    return v, f, conformal_map(v, f)


@pytest.fixture(scope="module")
def blob_map():
    v, f = blob()
    return v, f, conformal_map(v, f)


def test_weights_sum_to_the_sphere_area(blob_map):
    v, f, x = blob_map
    for kind in ("sphere", "mesh", "uniform"):
        w = vertex_weights(x, f, kind, v)
        assert w.shape == (len(v),) and np.all(w > 0)
        assert w.sum() == pytest.approx(4 * math.pi, rel=1e-12)
    # Spherical areas of a bijective map are exact: their raw total is 4 pi.
    assert np.abs(solid_angles(x, f)).sum() == pytest.approx(4 * math.pi, rel=1e-12)
    with pytest.raises(InputError, match="needs the mesh vertices"):
        vertex_weights(x, f, "mesh")
    with pytest.raises(InputError, match="kind must be one of"):
        vertex_weights(x, f, "voronoi")


@pytest.mark.parametrize("kind", ["sphere", "mesh", "uniform"])
def test_exact_recovery_of_a_band_limited_function(registry, spot_map, kind):
    v, f, x = spot_map
    basis = harmonics(registry, 8)
    truth = np.random.default_rng(0).standard_normal((basis.size, 3))
    values = basis.synthesise(truth, x)
    coef = fit_coefficients(basis, x, values, vertex_weights(x, f, kind, v))
    assert np.abs(coef - truth).max() < 1e-9


def test_sphere_weights_approximate_the_l2_projection_better(registry, spot_map):
    """The L2(S^2) inner product needs the image's areas.

    With the sphere's vertex areas the weighted fit is a quadrature of the L2(S^2) projection,
    whose error shrinks with the image's edge length; with the mesh's own areas it is the
    projection in another inner product, whose error does not. The sphere's must be the
    smaller by a wide margin (five times), well above what rounding could decide.
    """
    v, f, x = spot_map
    basis = harmonics(registry, 8)
    fine = harmonics(registry, 32)
    a = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

    def fun(p):
        return np.exp(1.5 * p @ a) + np.sin(3 * p[:, 0])

    exact = fine.project(fun)[: basis.size]
    err = {}
    for kind in ("sphere", "mesh"):
        c = fit_coefficients(basis, x, fun(x), vertex_weights(x, f, kind, v))
        err[kind] = np.linalg.norm(c - exact) / np.linalg.norm(exact)
    assert err["sphere"] < err["mesh"] / 5


def test_error_decreases_with_the_number_of_coefficients(registry, spot_map):
    v, f, x = spot_map
    basis = harmonics(registry, 16)
    E = basis.evaluate(x)
    w = vertex_weights(x, f)
    coef = encode_mesh(basis, v, f, x, basis_values=E)
    l2, rms, chamfer = [], [], []
    for degree in (0, 1, 2, 4, 8, 16):
        r = decode(basis, x, coef, max_level=degree, basis_values=E)
        l2.append(np.sqrt(np.sum(w * np.sum((r - v) ** 2, axis=1))))
        err = reconstruction_error(v, f, r, n_samples=4000)
        rms.append(err.rms)
        chamfer.append(err.chamfer)
    # The L2(S^2) error (what the fit minimises) and the surface distance fall at every step;
    # the unweighted vertex RMS, which the fit does not minimise, from degree 2 on. At the top
    # degree the fit must have removed most of the error of the best constant (degree 0).
    assert all(b < a for a, b in zip(l2, l2[1:])), l2
    assert all(b < a for a, b in zip(chamfer, chamfer[1:])), chamfer
    assert all(b < a for a, b in zip(rms[2:], rms[3:])), rms
    assert l2[-1] < 0.1 * l2[0] and chamfer[-1] < 0.1 * chamfer[0], (l2, chamfer)


def test_decode_truncation(registry, blob_map):
    v, f, x = blob_map
    basis = harmonics(registry, 4)
    coef = encode_mesh(basis, v, f, x)
    E = basis.evaluate(x)
    assert np.allclose(decode(basis, x, coef), E @ coef)
    assert np.allclose(decode(basis, x, coef, size=4), E[:, :4] @ coef[:4])
    assert np.allclose(decode(basis, x, coef, max_level=1), decode(basis, x, coef, size=4))
    assert decode(basis, x, coef[:, 0], size=1).shape == (len(v),)
    # Degree 0 alone is the constant: the (sphere-weighted) centroid.
    centre = decode(basis, x, coef, size=1)
    assert np.allclose(centre, centre[0])
    with pytest.raises(InputError):
        decode(basis, x, coef, size=basis.size + 1)
    with pytest.raises(InputError):
        decode(basis, x, coef, size=0)
    with pytest.raises(InputError, match="not both"):
        decode(basis, x, coef, size=2, max_level=1)
    with pytest.raises(InputError, match="rows"):
        decode(basis, x, coef[:-1])


def test_truncated_fit_matches_fit_of_the_truncated_basis(registry, spot_map):
    """With spherical weights the Gram matrix is near the identity, so truncation nearly commutes with fitting."""
    v, f, x = spot_map
    big, small = harmonics(registry, 8), harmonics(registry, 4)
    c_big = encode_mesh(big, v, f, x)
    c_small = encode_mesh(small, v, f, x)
    scale = np.abs(c_small).max()
    assert np.abs(c_big[: small.size] - c_small).max() < 0.05 * scale


def test_gaussian_prior_posterior_mean(registry, blob_map):
    v, f, x = blob_map
    basis = harmonics(registry, 6)
    E = basis.evaluate(x)
    w = vertex_weights(x, f)
    lam = (1.0 + basis.levels) ** -3.0
    lam[5] = 0.0
    sigma2 = 1e-3
    mean = np.zeros((basis.size, 3))
    mean[0] = 0.7
    c = fit_coefficients(basis, x, v, w, prior=lam, noise=sigma2, prior_mean=mean)
    # Closed form over the coefficients with a positive prior variance.
    act = lam > 0
    Ea = E[:, act]
    A = Ea.T @ (Ea * w[:, None]) + sigma2 * np.diag(1 / lam[act])
    ref = mean.copy()
    ref[act] += np.linalg.solve(A, Ea.T @ (w[:, None] * (v - E @ mean)))
    assert np.abs(c - ref).max() < 1e-10
    assert np.array_equal(c[5], mean[5])  # lambda = 0: the coefficient stays at the prior mean
    # Little noise: the least-squares fit; much noise: the prior mean.
    ls = fit_coefficients(basis, x, v, w)
    near = fit_coefficients(basis, x, v, w, prior=np.ones(basis.size), noise=1e-12)
    assert np.abs(near - ls).max() < 1e-9
    far = fit_coefficients(basis, x, v, w, prior=np.ones(basis.size), noise=1e9, prior_mean=mean)
    assert np.abs(far - mean).max() < 1e-6
    shrink = [np.linalg.norm(fit_coefficients(basis, x, v, w, prior=lam + 0.01, noise=s)) for s in (1e-4, 1e-2, 1.0)]
    assert shrink[0] > shrink[1] > shrink[2]


def test_prior_makes_an_underdetermined_fit_possible(registry):
    basis = harmonics(registry, 8)  # 81 coefficients
    v, f = sphere(1)  # 42 vertices
    w = vertex_weights(v, f)
    with pytest.raises(NumericalError, match="do not determine the 81 coefficients"):
        fit_coefficients(basis, v, v, w)
    c = fit_coefficients(basis, v, v, w, prior=(1.0 + basis.levels) ** -4.0, noise=1e-6)
    assert np.isfinite(c).all()
    assert np.abs(decode(basis, v, c) - v).max() < 1e-3


def test_bad_inputs(registry, blob_map):
    v, f, x = blob_map
    basis = harmonics(registry, 2)
    w = vertex_weights(x, f)
    with pytest.raises(InputError, match="one row per point"):
        fit_coefficients(basis, x, v[:-1], w)
    with pytest.raises(InputError, match="non-negative"):
        fit_coefficients(basis, x, v, -w)
    with pytest.raises(InputError, match="unit vectors"):
        fit_coefficients(basis, 2 * x, v, w)
    with pytest.raises(InputError, match="together with prior"):
        fit_coefficients(basis, x, v, w, prior=np.ones(basis.size))
    with pytest.raises(InputError, match="only has a meaning with prior"):
        fit_coefficients(basis, x, v, w, noise=0.1)
    with pytest.raises(InputError):
        fit_coefficients(basis, x, v, w, prior=np.ones(basis.size + 1), noise=0.1)
    with pytest.raises(InputError, match="non-negative"):
        fit_coefficients(basis, x, v, w, prior=-np.ones(basis.size), noise=0.1)
    with pytest.raises(InputError, match="prior_mean"):
        fit_coefficients(basis, x, v, w, prior=np.ones(basis.size), noise=0.1, prior_mean=np.zeros((2, 3)))
    with pytest.raises(InputError, match="one unit vector per vertex"):
        encode_mesh(basis, v, f, x[:-1])
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        fit_coefficients(basis, x, bad, w)


def test_reconstruction_error_of_known_displacements(blob_map):
    v, f, _ = blob_map
    diag = np.linalg.norm(v.max(axis=0) - v.min(axis=0))
    same = reconstruction_error(v, f, v)
    assert same.rms == 0 and same.chamfer < 1e-12 and same.hausdorff < 1e-12
    assert same.diagonal == pytest.approx(diag)
    shift = np.array([0.0, 0.0, 0.01 * diag])
    moved = reconstruction_error(v, f, v + shift, n_samples=5000, seed=3)
    assert moved.rms == pytest.approx(0.01, rel=1e-12)
    assert 0.002 < moved.chamfer <= 0.01 and moved.hausdorff <= 0.01 + 1e-12
    assert moved == reconstruction_error(v, f, v + shift, n_samples=5000, seed=3)


def test_surface_samples_are_area_uniform():
    v, f = sphere(4)
    p = sample_surface(v, f, 20000, seed=1)
    assert p.shape == (20000, 3)
    r = np.linalg.norm(p, axis=1)
    assert r.max() <= 1 + 1e-12 and r.min() > 0.99
    assert np.abs(p.mean(axis=0)).max() < 0.02  # 3.5 standard errors of a uniform sample
    upper = np.mean(p[:, 2] > 0.5)  # a cap of a quarter of the sphere's area
    assert upper == pytest.approx(0.25, abs=0.015)
    assert np.array_equal(p, sample_surface(v, f, 20000, seed=1))
