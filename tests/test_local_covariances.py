"""The per-level decay and the localised covariance (``level-decay``, ``localised``)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from stochshape import (
    Basis,
    IncompatibleComponentsError,
    InputError,
    InvalidParameterError,
    Registry,
    Simulator,
)
from stochshape_plugins.local_covariances import LOCALISED_SCALE, LevelDecay, Localised
from stochshape_plugins.regions import VertexFieldWeight, northern_cap, region_from_vertices, region_weight, smooth_step
from stochshape_plugins.wavelets import HealpixHaar, HealpixWavelet

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "localised_noise.py"


def unit_points(n: int, seed: int) -> np.ndarray:
    p = np.random.default_rng(seed).standard_normal((n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def pointwise_variance(basis: Basis, eigenvalues: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``diag(E diag(lambda) E^T)``: the exact variance of one coordinate at unit time."""
    E = basis.evaluate(points)
    return (E * E) @ eigenvalues


# -- level-decay ----------------------------------------------------------------------------


def test_level_decay_on_wavelets_is_a_power_of_two_per_level():
    basis = HealpixHaar(level=3)
    cov = LevelDecay(alpha=1.5, scale=0.3)
    np.testing.assert_allclose(cov.eigenvalues(basis), 0.3 * 2.0 ** (-2 * 1.5 * basis.levels), rtol=1e-15)
    assert cov.regularity() == 0.5
    assert cov.regularity(basis) == 0.5  # capped by Haar's smoothness
    assert LevelDecay(alpha=1.2).regularity(basis) == pytest.approx(0.2)
    cut = LevelDecay(min_level=2).eigenvalues(basis)
    assert np.all(cut[basis.levels < 2] == 0) and np.all(cut[basis.levels >= 2] > 0)
    with pytest.raises(IncompatibleComponentsError, match="min_level"):
        LevelDecay(min_level=4).check_compatible(basis)


def test_level_decay_on_harmonics_is_the_sobolev_law(registry):
    harmonics = registry.create("basis", "spherical-harmonics", max_degree=10)
    sobolev = registry.create("covariance", "sobolev", nu=2.5, scale=0.7)
    cov = LevelDecay(alpha=2.5, scale=0.7)
    np.testing.assert_allclose(cov.eigenvalues(harmonics), sobolev.eigenvalues(harmonics), rtol=1e-14)
    assert cov.regularity(harmonics) == pytest.approx(sobolev.regularity(harmonics))


def test_haar_variance_is_uniform_under_a_per_level_law():
    """Exactly: each point sees one element per level-0 face and three per finer level, all of the same |value|."""
    basis = HealpixHaar(level=4)
    lam = LevelDecay(alpha=2.0, scale=1.0).eigenvalues(basis)
    pts = unit_points(2000, seed=1)
    var = pointwise_variance(basis, lam, pts)
    assert var.max() / var.min() < 1.1
    assert var.max() / var.min() - 1 < 1e-12
    expected = 12 / (4 * np.pi) * sum((1 if j == 0 else 3 * 4 ** (j - 1)) * 16.0**-j for j in range(5))
    np.testing.assert_allclose(var, expected, rtol=1e-12)


def test_haar_variance_is_uniform_over_an_ensemble():
    """The same from samples: P = 4000 fields, so each sample variance has relative s.d. sqrt(2 / P) = 0.022."""
    basis = HealpixHaar(level=3)
    lam = LevelDecay(alpha=1.5).eigenvalues(basis)
    P = 4000
    rng = np.random.default_rng(20240611)
    coef = rng.standard_normal((basis.size, P)) * np.sqrt(lam)[:, None]
    pts = unit_points(40, seed=2)
    values = basis.synthesise(coef, pts)  # (40, P)
    sample = values.var(axis=1, ddof=1)
    exact = pointwise_variance(basis, lam, pts)
    tol = 5 * math.sqrt(2 / P)  # five standard deviations, for each of 40 points
    np.testing.assert_allclose(sample / exact, 1.0, atol=tol)
    assert sample.max() / sample.min() < 1.1 + 2 * tol


def test_smooth_wavelet_variance_is_not_uniform():
    """Measured for the docs: db4 on the HEALPix faces, lambda_j = 2^(-4 j), variance max / min of about 1.5."""
    basis = HealpixWavelet(wavelet="db4", level=4)
    lam = LevelDecay(alpha=2.0).eigenvalues(basis)
    var = pointwise_variance(basis, lam, basis.quadrature()[0])
    assert 1.3 < var.max() / var.min() < 1.7


# -- the weight -----------------------------------------------------------------------------


def test_smooth_step():
    t = np.linspace(-0.5, 1.5, 401)
    s = smooth_step(t)
    assert np.all(s[t <= 0] == 1) and np.all(s[t >= 1] == 0)
    assert np.all(np.diff(s) <= 0)
    np.testing.assert_allclose(s + smooth_step(1 - t), 1.0, atol=1e-15)
    assert smooth_step(np.array([0.5]))[0] == pytest.approx(0.5)


def test_region_weight_is_inside_within_the_radius_and_outside_beyond_the_falloff():
    centres = np.array([[0, 0, 1.0], [1.0, 0, 0]])
    pts = unit_points(20_000, seed=4)
    w = region_weight(pts, centres, radius=0.4, falloff=0.2, inside=2.0, outside=0.5)
    d = np.arccos(np.clip(pts @ centres.T, -1, 1)).min(axis=1)
    assert np.all(w[d <= 0.4] == 2.0)
    assert np.all(w[d >= 0.6] == 0.5)
    between = (d > 0.4) & (d < 0.6)
    assert np.all((w[between] >= 0.5) & (w[between] <= 2.0))
    sharp = region_weight(pts, centres, radius=0.4, falloff=0.0, inside=1.0, outside=0.0)
    np.testing.assert_array_equal(sharp, (d <= 0.4).astype(float))


def test_localised_eigenvalues_are_the_base_times_the_squared_weight():
    basis = HealpixHaar(level=3)
    cov = Localised(centres=[[0, 0, 2.0]], radius=0.5, falloff=0.25, inside=1.0, outside=0.1)
    a = region_weight(basis.locations, np.array([[0, 0, 1.0]]), radius=0.5, falloff=0.25, inside=1.0, outside=0.1)
    base = LevelDecay(scale=LOCALISED_SCALE).eigenvalues(basis)
    np.testing.assert_allclose(cov.eigenvalues(basis), base * a**2, rtol=1e-15)
    # without a region it is its base
    np.testing.assert_array_equal(Localised().eigenvalues(basis), LevelDecay(scale=LOCALISED_SCALE).eigenvalues(basis))
    # a reference string, a callable and a per-vertex field give the same weight
    by_name = Localised(weight="stochshape_plugins.regions:northern_cap").eigenvalues(basis)
    np.testing.assert_array_equal(by_name, Localised(weight=northern_cap).eigenvalues(basis))
    field = VertexFieldWeight(basis.locations, northern_cap(basis.locations))
    np.testing.assert_array_equal(Localised(weight=field).eigenvalues(basis), by_name)
    assert cov.regularity(basis) == LevelDecay().regularity(basis) == 0.5


def test_localised_config_round_trip():
    cov = Localised(base={"name": "level-decay", "alpha": 1.5, "min_level": 1}, centres=[[0, 1, 0]], radius=0.3)
    config = cov.to_config()
    text = tomli_w.dumps({"covariance": config})
    assert "[covariance.base]" in text
    again = Registry().from_config("covariance", config)
    basis = HealpixHaar(level=2)
    np.testing.assert_array_equal(again.eigenvalues(basis), cov.eigenvalues(basis))


def test_localised_rejects_bad_weights():
    with pytest.raises(InvalidParameterError, match="either weight"):
        Localised(weight=northern_cap, centres=[[0, 0, 1]])
    with pytest.raises(InvalidParameterError, match="has no attribute .nothing_here."):
        Localised(weight="stochshape_plugins.local_covariances:nothing_here")
    with pytest.raises(InvalidParameterError, match="no covariance named"):
        Localised(base={"name": "no-such"})
    bad = Localised(weight=lambda p: np.ones(3))
    with pytest.raises(InputError, match="must return"):
        bad.eigenvalues(HealpixHaar(level=1))


def test_localised_needs_element_locations(registry):
    harmonics = registry.create("basis", "spherical-harmonics", max_degree=8)
    cov = Localised(centres=[[0, 0, 1]])
    with pytest.raises(IncompatibleComponentsError) as info:
        cov.check_compatible(harmonics)
    assert "localised" in str(info.value) and "spherical-harmonics" in str(info.value)
    with pytest.raises(IncompatibleComponentsError, match="spherical-harmonics"):
        Simulator.from_config({"basis": {"name": "spherical-harmonics"}, "covariance": {"name": "localised"}}, registry)


def test_region_from_vertices_covers_the_selected_points():
    pts = unit_points(3000, seed=6)
    chosen = np.flatnonzero(pts[:, 0] > 0.8)
    region = region_from_vertices(pts, chosen, cover=0.1)
    centres = np.array(region["centres"])
    d = np.arccos(np.clip(pts[chosen] @ centres.T, -1, 1)).min(axis=1)
    assert d.max() <= region["radius"] + 1e-12 and region["radius"] <= 0.1
    mask = np.zeros(3000, dtype=bool)
    mask[chosen] = True
    assert region_from_vertices(pts, mask, cover=0.1) == region
    Localised(**region)  # the parameters build the covariance
    with pytest.raises(InputError, match="no vertex"):
        region_from_vertices(pts, [], cover=0.1)


# -- localised noise on a real mesh -----------------------------------------------------------


def test_localised_noise_stays_on_the_cows_head(mesh, registry):
    """Spot the cow, its head as the region: pointwise variance >= 10x larger inside than outside.

    Measured over P = 300 paths of the simulator with a fixed seed. Each vertex's sample
    variance (three coordinates) has relative s.d. at most sqrt(2 / P) = 0.082, and so has a
    mean of them; five of those bound the distance to the exact value.
    """
    v, f = mesh("spot.obj")
    head = np.flatnonzero((v[:, 2] < -0.2) & (v[:, 1] > 0.1))  # the head: in front (-z) and above the body
    smap = registry.create("parameterisation", "radial").fit(v, f)
    region = region_from_vertices(smap, head, cover=0.15, inside=1.0, outside=0.1)
    config = {
        "basis": {"name": "healpix-haar", "level": 3},
        "parameterisation": {"name": "radial"},
        "covariance": {"name": "localised", "base": {"name": "level-decay", "alpha": 2.0, "scale": 1e-3}, **region},
        "process": {"name": "brownian"},
    }
    sim = Simulator.from_config(config, registry)
    P = 300
    traj = sim.run(v, f, steps=1, seed=7, n_paths=P)
    # the additive rule, v_i(1) - v_i = s sum_k E[i, k] (c_k(1) - c_k(0)) with s the shape's scale, as
    # one product over all paths (traj.vertices computes the same path by path); path 0 is the
    # single run of the seed
    delta = traj.frame.scale * (traj.increments[:, -1] - traj.increments[:, 0])  # (P, K, 3)
    K, V = traj.basis_rows.shape
    moved = (delta.transpose(0, 2, 1).reshape(-1, K) @ traj.basis_rows).reshape(P, 3, V).transpose(0, 2, 1)
    np.testing.assert_allclose(moved[0], sim.run(v, f, steps=1, seed=7).vertices[-1] - v, atol=1e-12)
    sample = moved.var(axis=0, ddof=1).sum(axis=1)
    exact = 3 * traj.frame.scale**2 * (traj.basis_rows**2 * sim.eigenvalues[:, None]).sum(axis=0)
    weight = region_weight(smap.points, np.array(region["centres"]), radius=region["radius"],
                           falloff=region["falloff"], inside=1.0, outside=0.1)
    outside = np.flatnonzero(weight == 0.1)  # beyond radius + falloff of every centre
    assert head.size > 500 and outside.size > 1000
    ratio = sample[head].mean() / sample[outside].mean()
    assert ratio >= 10, f"inside / outside variance ratio {ratio:.1f}"
    tol = 5 * math.sqrt(2 / P)
    assert abs(sample[head].mean() / exact[head].mean() - 1) < tol
    assert abs(sample[outside].mean() / exact[outside].mean() - 1) < tol


@pytest.mark.slow  # the area-preserving map of Spot
def test_localised_noise_example_writes_its_pictures(tmp_path, capsys):
    from PIL import Image

    spec = importlib.util.spec_from_file_location("localised_noise", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main([str(tmp_path), "--steps", "4", "--seed", "1", "--level", "3"])
    printed = capsys.readouterr().out
    ratios = [float(line.rsplit("=", 1)[1]) for line in printed.splitlines() if "away from it" in line]
    assert len(ratios) == 2 and ratios[0] >= 10 and abs(ratios[1] - 1) < 0.1, printed
    for name, panels in (("localised_noise.png", 5 / 2), ("localised_paths.png", 5)):
        with Image.open(tmp_path / name) as image:
            width, height = image.size
        assert image.format == "PNG" and width == panels * height, (name, image.size)
