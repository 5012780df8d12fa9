"""Fitting: exact likelihoods, the Toeplitz solver, estimates, intervals, model choice, reports.

Deterministic checks compare with brute force: every likelihood against a dense
multivariate-normal density built from the process's own ``law()``, the Durbin–Levinson
solver against dense solves, standard errors against the analytic information.

Statistical checks run on paths simulated by the framework (``Simulator.run`` on the
built-in sphere) with known parameters and fixed seeds; their acceptance bands are
derived from the number of replicates, not from a previous run:

* coverage of the 95% Wald intervals over ``R`` replicates: the count of intervals that
  contain the truth is Binomial(R, 0.95) for calibrated intervals, so the observed
  fraction must lie within ``Z_COVERAGE = 3`` binomial standard errors,
  ``sqrt(0.95 * 0.05 / R)``, of 0.95 (a false alarm about 0.27% of the time per check);
* model choice: the number of wrong choices must not exceed the 0.999 quantile of
  Binomial(R, p_wrong) with ``p_wrong`` a bound on the probability of a wrong choice
  derived in :func:`test_aic_bic_choose_the_true_process`.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.stats

from stochshape import InputError, InvalidParameterError, NumericalError, Registry, Simulator
from stochshape.errors import UnknownComponentError
from stochshape.inference import (
    compare_models,
    durbin_levinson,
    encode_sequence,
    fit,
    log_likelihood,
    toeplitz_logdet,
    toeplitz_solve,
    write_report,
)
from stochshape.process import Reference
from stochshape.shapes import sphere
from stochshape_plugins import fbm as fbm_module
from stochshape_plugins.fbm import fgn_autocovariance

Z_COVERAGE = 3.0
DEGREE = 3  # spherical harmonics up to degree 3: K = 16
TRUE_COV = {"name": "power-law", "alpha": 2.5, "scale": 0.2}
UNEVEN = np.array([0.0, 0.05, 0.2, 0.21, 0.5, 1.0, 1.7, 3.0])


@pytest.fixture(scope="module")
def reg() -> Registry:
    return Registry()


@pytest.fixture(scope="module")
def basis(reg):
    return reg.create("basis", "spherical-harmonics", max_degree=DEGREE)


@pytest.fixture(scope="module")
def small_sphere():
    return sphere(1)  # 42 vertices: the encoding costs nothing


def simulate(reg, process: dict, *, steps: int, t_end: float, n_paths: int, seed: int, mesh):
    """Coefficient paths ``(P, T+1, K, 3)`` and times from ``Simulator.run`` on a small sphere."""
    sim = Simulator.from_config(
        {
            "basis": {"name": "spherical-harmonics", "max_degree": DEGREE},
            "parameterisation": {"name": "radial"},
            "covariance": TRUE_COV,
            "process": process,
        },
        reg,
    )
    traj = sim.run(*mesh, steps=steps, t_end=t_end, seed=seed, n_paths=n_paths)
    return traj.coefficients, traj.times


# -- the Toeplitz solver --------------------------------------------------------------------


@pytest.mark.parametrize("hurst", [0.05, 0.3, 0.5, 0.8, 0.97])
@pytest.mark.parametrize("n", [1, 2, 17, 64])
def test_durbin_levinson_matches_dense_solve(hurst, n):
    gamma = fgn_autocovariance(n - 1, hurst)  # gamma(0), ..., gamma(n - 1)
    R = scipy.linalg.toeplitz(gamma)
    b = np.random.default_rng(n).standard_normal((n, 3))
    factor = durbin_levinson(gamma)
    dense = np.linalg.solve(R, b)
    assert np.allclose(factor.solve(b), dense, rtol=1e-9, atol=1e-9 * np.abs(dense).max())
    assert np.allclose(toeplitz_solve(gamma, b[:, 0]), dense[:, 0], rtol=1e-9, atol=1e-9 * np.abs(dense).max())
    assert toeplitz_logdet(gamma) == pytest.approx(np.linalg.slogdet(R)[1], abs=1e-9)
    assert np.allclose(factor.quadratic_forms(b), np.einsum("ij,ij->j", b, dense), rtol=1e-9)
    # the modified Cholesky factorisation R^-1 = (I - A)^T D^-1 (I - A)
    I_A = np.eye(n) - factor.predictor
    assert np.allclose(
        I_A.T @ np.diag(1 / factor.variances) @ I_A, np.linalg.inv(R), atol=1e-8 * np.abs(np.linalg.inv(R)).max()
    )


def test_durbin_levinson_on_an_autoregression():
    """AR(1) with coefficient phi: the predictor is phi times the last value, error variance 1."""
    phi, n = 0.6, 12
    gamma = phi ** np.arange(n) / (1 - phi**2)
    factor = durbin_levinson(gamma)
    expected = np.zeros((n, n))
    expected[np.arange(1, n), np.arange(n - 1)] = phi
    assert np.allclose(factor.predictor, expected, atol=1e-12)
    assert np.allclose(factor.variances[1:], 1.0) and factor.variances[0] == pytest.approx(1 / (1 - phi**2))


def test_durbin_levinson_errors():
    with pytest.raises(NumericalError, match="not positive definite"):
        durbin_levinson(np.ones(4))  # a constant sequence: perfectly predictable
    with pytest.raises(InputError, match="gamma"):
        durbin_levinson(np.array([0.0, 1.0]))


# -- likelihoods against dense multivariate normals -----------------------------------------


def dense_loglik(proc, x0, times, lam, paths) -> float:
    """Sum of multivariate-normal log-densities of every series, from the process's own law."""
    law = proc.law(x0, times, lam)
    first = 0 if getattr(proc, "stationary", False) else 1  # a fixed start has no density
    total = 0.0
    for k in range(lam.size):
        cov = law.covariance[k, first:, first:]
        for p in range(paths.shape[0]):
            for c in range(3):
                total += scipy.stats.multivariate_normal(law.mean[first:, k, c], cov).logpdf(paths[p, first:, k, c])
    return total


LIKELIHOOD_CASES = {
    "brownian-even": ({"name": "brownian"}, "even"),
    "brownian-uneven": ({"name": "brownian"}, "uneven"),
    "ou-start-even": ({"name": "ou", "theta": 1.7, "sigma": 0.6}, "even"),
    "ou-start-uneven": ({"name": "ou", "theta": 0.4, "sigma": 1.3}, "uneven"),
    "ou-sphere-uneven": ({"name": "ou", "theta": 2.5, "sigma": 0.8, "mean": "sphere"}, "uneven"),
    "ou-stationary-uneven": ({"name": "ou", "theta": 0.9, "sigma": 0.7, "mean": "given", "stationary": True}, "uneven"),
    "fbm-0.3-even": ({"name": "fbm", "hurst": 0.3}, "even"),
    "fbm-0.85-even": ({"name": "fbm", "hurst": 0.85}, "even"),
    "fbm-0.7-uneven": ({"name": "fbm", "hurst": 0.7}, "uneven"),
}


@pytest.mark.parametrize("case", list(LIKELIHOOD_CASES))
def test_likelihood_matches_dense_density(case, reg):
    conf, grid = LIKELIHOOD_CASES[case]
    basis = reg.create("basis", "spherical-harmonics", max_degree=1)
    cov = reg.create("covariance", "bessel", s=1.5, scale=0.3)
    lam = cov.eigenvalues(basis)
    rng = np.random.default_rng(len(case))
    times = np.linspace(0.5, 2.0, 9) if grid == "even" else UNEVEN
    x0 = rng.standard_normal((4, 3))
    conf = dict(conf)
    if conf.get("mean") == "given":
        conf["mean"] = rng.standard_normal((4, 3)).tolist()
    proc = reg.from_config("process", conf).bind(Reference(start=x0, sphere=basis.project(lambda p: p), encode=None))
    # any data has a density; these are rough paths that start at x0
    paths = rng.standard_normal((2, times.size, 4, 3)) * 0.7
    paths[:, 0] = x0
    if conf.get("stationary"):
        paths[:, 0] = rng.standard_normal((2, 4, 3))
    ours = log_likelihood(paths, times, process=conf, covariance=cov, basis=basis, registry=reg)
    assert ours == pytest.approx(dense_loglik(proc, x0, times, lam, paths), rel=1e-10, abs=1e-8)
    # the same from eigenvalues, and from a process instance
    assert log_likelihood(paths, times, process=proc, eigenvalues=lam, basis=basis) == pytest.approx(ours, rel=1e-12)


def test_fbm_at_half_is_brownian(reg, basis):
    rng = np.random.default_rng(3)
    paths = np.cumsum(rng.standard_normal((2, 21, 16, 3)), axis=1)
    times = np.linspace(0.0, 2.0, 21)
    bm = log_likelihood(paths, times, process="brownian", covariance=TRUE_COV, basis=basis, registry=reg)
    fbm = log_likelihood(
        paths, times, process={"name": "fbm", "hurst": 0.5}, covariance=TRUE_COV, basis=basis, registry=reg
    )
    assert fbm == pytest.approx(bm, rel=1e-12)


def test_paths_are_independent_in_the_likelihood(reg, basis):
    rng = np.random.default_rng(4)
    paths = np.cumsum(rng.standard_normal((3, 11, 16, 3)), axis=1)
    times = np.linspace(0.0, 1.0, 11)
    conf = {"name": "fbm", "hurst": 0.35}
    joint = log_likelihood(paths, times, process=conf, covariance=TRUE_COV, basis=basis, registry=reg)
    alone = sum(log_likelihood(p, times, process=conf, covariance=TRUE_COV, basis=basis, registry=reg) for p in paths)
    assert joint == pytest.approx(alone, rel=1e-12)


# -- fits: consistency, identifiability, standard errors --------------------------------------


@pytest.fixture(scope="module")
def ou_paths(reg, small_sphere):
    return simulate(
        reg, {"name": "ou", "theta": 2.0, "sigma": 1.0}, steps=60, t_end=6.0, n_paths=2, seed=5, mesh=small_sphere
    )


@pytest.mark.parametrize(
    "process",
    [{"name": "brownian"}, {"name": "ou"}, {"name": "ou", "mean": "free"}, {"name": "fbm"}],
    ids=["brownian", "ou", "ou-free-mean", "fbm"],
)
def test_fitted_config_reproduces_the_maximised_likelihood(process, reg, basis, ou_paths):
    coef, times = ou_paths
    result = fit(coef, times, process=process, covariance="power-law", basis=basis, registry=reg)
    assert result.converged
    again = log_likelihood(
        coef, times, process=result.config["process"], covariance=result.config["covariance"], basis=basis, registry=reg
    )
    assert again == pytest.approx(result.loglik, rel=1e-12)
    # no parameter value nearby does better (a maximum), the truth included
    truth = log_likelihood(
        coef, times, process={"name": "ou", "theta": 2.0}, covariance=TRUE_COV, basis=basis, registry=reg
    )
    if process["name"] == "ou":
        assert result.loglik >= truth
    K = 16
    k_expected = {"brownian": 2, "ou": 3, "fbm": 3}[process["name"]] + (3 * K if process.get("mean") == "free" else 0)
    assert result.n_params == k_expected
    assert result.n_obs == 3 * coef.shape[0] * (coef.shape[1] - 1) * K
    assert result.aic == pytest.approx(2 * k_expected - 2 * result.loglik)
    assert result.bic == pytest.approx(k_expected * math.log(result.n_obs) - 2 * result.loglik)


def test_fixed_process_parameter(reg, basis, ou_paths):
    coef, times = ou_paths
    half = fit(
        coef, times, process="fbm", covariance="power-law", basis=basis, fixed={"process.hurst": 0.5}, registry=reg
    )
    bm = fit(coef, times, process="brownian", covariance="power-law", basis=basis, registry=reg)
    assert "process.hurst" not in half.params and half.fixed["process.hurst"] == 0.5
    assert half.n_params == bm.n_params == 2
    assert half.loglik == pytest.approx(bm.loglik, rel=1e-9)
    assert half.params["covariance.alpha"] == pytest.approx(bm.params["covariance.alpha"], rel=1e-5)


def test_select_fits_a_subset_of_the_coefficients(reg, basis, ou_paths):
    coef, times = ou_paths
    keep = basis.levels >= 1
    sub = fit(coef, times, process="ou", covariance="power-law", basis=basis, select=keep, registry=reg)
    assert sub.n_obs == 3 * coef.shape[0] * (coef.shape[1] - 1) * 15
    assert sub.diagnostics["level"] == [1, 2, 3]
    assert sub.loglik == pytest.approx(
        log_likelihood(
            coef[:, :, 1:],
            times,
            process=sub.config["process"],
            eigenvalues=reg.from_config("covariance", sub.config["covariance"]).eigenvalues(basis)[1:],
        ),
        rel=1e-12,
    )
    with pytest.raises(InputError, match="select"):
        fit(coef, times, process="ou", basis=basis, select=keep[:-1], registry=reg)
    # the same data with a constant translation: left out with select
    still = coef.copy()
    still[:, :, 0] = still[:, :1, 0]
    with pytest.raises(InputError, match="select="):
        fit(still, times, process="ou", basis=basis, registry=reg)
    assert fit(still, times, process="ou", basis=basis, select=keep, registry=reg).loglik == pytest.approx(sub.loglik)


def test_free_mean_is_the_least_squares_mean(reg, basis, ou_paths):
    coef, times = ou_paths
    result = fit(coef, times, process={"name": "ou", "mean": "free"}, covariance="power-law", basis=basis, registry=reg)
    assert result.mean.shape == (16, 3) and result.mean_stderr.shape == (16, 3)
    base = result.config["process"]
    for delta in (1e-3, -1e-3):
        moved = np.array(result.mean)
        moved[2, 1] += delta * result.mean_stderr[2, 1]
        ll = log_likelihood(
            coef,
            times,
            process={**base, "mean": moved},
            covariance=result.config["covariance"],
            basis=basis,
            registry=reg,
        )
        assert ll < result.loglik


def test_ou_reports_one_amplitude(reg, basis, ou_paths):
    """sigma and scale enter as sigma^2 * scale: one of them is estimated, the other held."""
    coef, times = ou_paths
    by_scale = fit(coef, times, process="ou", covariance="power-law", basis=basis, registry=reg)
    assert set(by_scale.params) == {"process.theta", "covariance.alpha", "covariance.scale"}
    assert list(by_scale.params) == ["process.theta", "covariance.alpha", "covariance.scale"]
    assert by_scale.fixed["process.sigma"] == 1.0
    assert any("sigma^2 * scale" in n for n in by_scale.notes)
    by_sigma = fit(
        coef, times, process="ou", covariance="power-law", basis=basis, fixed={"covariance.scale": 0.5}, registry=reg
    )
    assert set(by_sigma.params) == {"process.theta", "covariance.alpha", "process.sigma"}
    assert by_sigma.loglik == pytest.approx(by_scale.loglik, rel=1e-9)
    assert by_sigma.params["process.sigma"] ** 2 * 0.5 == pytest.approx(by_scale.params["covariance.scale"], rel=1e-5)
    held = fit(coef, times, process={"name": "ou", "sigma": 0.5}, covariance="power-law", basis=basis, registry=reg)
    assert held.params["covariance.scale"] * 0.25 == pytest.approx(by_scale.params["covariance.scale"], rel=1e-5)
    # delta method: se(sigma) = se(sigma^2 * 0.5) / (2 * sigma * 0.5)
    sigma = by_sigma.params["process.sigma"]
    assert by_sigma.stderr["process.sigma"] == pytest.approx(
        by_scale.stderr["covariance.scale"] / (2 * sigma * 0.5), rel=1e-2
    )
    with pytest.raises(InvalidParameterError, match="no parameter"):
        fit(coef, times, process="ou", basis=basis, fixed={"process.hurst": 0.5}, registry=reg)


def test_brownian_standard_errors_match_the_analytic_information(reg, basis, small_sphere):
    coef, times = simulate(reg, {"name": "brownian"}, steps=40, t_end=1.0, n_paths=1, seed=2, mesh=small_sphere)
    r = fit(coef, times, process="brownian", covariance="power-law", basis=basis, registry=reg)
    # nll(u, alpha) = 1/2 sum_k [n (u - alpha L_k) + q_k e^{-u} f_k^alpha] + const, u = log scale
    d = np.diff(coef, axis=1)
    q = np.einsum("ptkc,t->k", d * d, 1 / np.diff(times))
    L = np.log(basis.frequencies)
    s, a = r.params["covariance.scale"], r.params["covariance.alpha"]
    w = q / s * np.exp(a * L)
    info = 0.5 * np.array([[w.sum(), -(w * L).sum()], [-(w * L).sum(), (w * L * L).sum()]])
    cov = np.linalg.inv(info)
    assert r.stderr["covariance.scale"] == pytest.approx(s * math.sqrt(cov[0, 0]), rel=2e-3)
    assert r.stderr["covariance.alpha"] == pytest.approx(math.sqrt(cov[1, 1]), rel=2e-3)
    # the closed-form scale given alpha
    n = 3 * 40
    assert s == pytest.approx(np.sum(q * np.exp(a * L)) / (n * 16), rel=1e-8)


def test_a_parameter_the_data_cannot_see_is_named(reg):
    b0 = reg.create("basis", "spherical-harmonics", max_degree=0)  # frequency 1 only: 1^-alpha = 1
    rng = np.random.default_rng(0)
    coef = np.cumsum(rng.standard_normal((30, 1, 3)), axis=0)
    with pytest.raises(NumericalError, match="covariance.alpha"):
        fit(coef, np.arange(30.0), process="brownian", covariance="power-law", basis=b0, registry=reg)
    fit(
        coef,
        np.arange(30.0),
        process="brownian",
        covariance="power-law",
        basis=b0,
        fixed={"covariance.alpha": 2.0},
        registry=reg,
    )


def test_boundary_estimate_has_no_standard_error(reg, basis, small_sphere):
    """Persistent fBM increments: OU's best theta is its lower search limit (Brownian motion)."""
    coef, times = simulate(
        reg, {"name": "fbm", "hurst": 0.8}, steps=50, t_end=1.0, n_paths=1, seed=1, mesh=small_sphere
    )
    r = fit(coef, times, process="ou", covariance="power-law", basis=basis, registry=reg)
    assert math.isnan(r.stderr["process.theta"])
    assert any("edge of its search range" in n for n in r.notes)
    assert np.isfinite(r.stderr["covariance.alpha"])
    assert json.loads(r.to_json())["stderr"]["process.theta"] is None


def test_fbm_on_an_uneven_grid_uses_cholesky(reg, basis):
    rng = np.random.default_rng(9)
    lam = reg.from_config("covariance", TRUE_COV).eigenvalues(basis)
    steps = rng.standard_normal((UNEVEN.size - 1, 16, 3)) * np.sqrt(np.diff(UNEVEN)[:, None, None] * lam[:, None])
    coef = np.concatenate([np.zeros((1, 16, 3)), np.cumsum(steps, axis=0)])
    r = fit(coef, UNEVEN, process="fbm", covariance="power-law", basis=basis, registry=reg)
    assert r.method == "cholesky"
    assert log_likelihood(
        coef, UNEVEN, process=r.config["process"], covariance=r.config["covariance"], basis=basis, registry=reg
    ) == pytest.approx(r.loglik, rel=1e-12)


def test_covariance_parameter_at_the_edge_of_its_range(reg, basis):
    """Equal variances in every coefficient: the power law's best alpha is its smallest value, 0."""
    rng = np.random.default_rng(1)
    coef = np.cumsum(rng.standard_normal((40, 16, 3)), axis=0)
    r = fit(
        coef,
        np.arange(40.0),
        process="brownian",
        covariance={"name": "power-law", "alpha": 1.0},
        basis=basis,
        registry=reg,
    )
    assert r.params["covariance.alpha"] == pytest.approx(0.0, abs=1e-3)
    assert math.isnan(r.stderr["covariance.alpha"]) and any("edge of the values" in n for n in r.notes)
    assert np.isfinite(r.stderr["covariance.scale"])


# -- coverage of the 95% intervals ---------------------------------------------------------

COVERAGE_CASES = {
    "brownian": ({"name": "brownian"}, 1.0, {}),
    "ou": ({"name": "ou", "theta": 2.0, "sigma": 1.0}, 5.0, {"process.theta": 2.0}),
    "fbm": ({"name": "fbm", "hurst": 0.7}, 1.0, {"process.hurst": 0.7}),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(COVERAGE_CASES))
def test_coverage_of_95_percent_intervals(name, reg, basis, small_sphere):
    """R replicate paths from Simulator.run; every estimated parameter's interval covers ~95%.

    Calibrated intervals cover the truth in Binomial(R, 0.95) replicates: the fraction must be
    within Z_COVERAGE binomial standard errors of 0.95, [0.904, 0.996] for R = 200.
    """
    process, t_end, truth_process = COVERAGE_CASES[name]
    R = 200
    coef, times = simulate(reg, process, steps=50, t_end=t_end, n_paths=R, seed=2024, mesh=small_sphere)
    truth = {**truth_process, "covariance.alpha": TRUE_COV["alpha"], "covariance.scale": TRUE_COV["scale"]}
    hits = dict.fromkeys(truth, 0)
    for p in range(R):
        r = fit(coef[p], times, process=process["name"], covariance="power-law", basis=basis, registry=reg)
        assert set(r.params) == set(truth)
        for key, (lo, hi) in r.confint(0.95).items():
            hits[key] += lo <= truth[key] <= hi
    band = Z_COVERAGE * math.sqrt(0.95 * 0.05 / R)
    coverage = {k: h / R for k, h in hits.items()}
    for key, c in coverage.items():
        assert abs(c - 0.95) <= band, f"{name}: coverage of {key} is {c:.3f}, outside 0.95 +/- {band:.3f}: {coverage}"


# -- model choice --------------------------------------------------------------------------


@pytest.mark.slow
def test_aic_bic_choose_the_true_process(reg, basis, small_sphere):
    """On R replicates from each process, AIC and BIC pick the true one often enough.

    Bounds on the probability of a wrong choice, ``p_wrong``:

    * Brownian data: both alternatives contain Brownian motion (OU as theta -> 0, on the
      boundary; fBM at H = 1/2, inside), so each wins only when its likelihood-ratio
      statistic exceeds the penalty of its one extra parameter: 2 for AIC, log(n) for BIC.
      By Wilks' theorem that statistic is chi^2_1 for fBM and, on the boundary, the
      half-half mixture of 0 and chi^2_1 for OU (Self & Liang 1987); by the union bound
      ``p_wrong <= P(chi^2_1 > c) + P(chi^2_1 > c) / 2``: 0.236 for AIC, 0.008 for BIC.
    * OU or fBM data: the alternatives are misspecified, the expected log-likelihood gap
      grows like n times a Kullback–Leibler divergence and is hundreds of units here (the
      median margin is asserted below); ``p_wrong = 0.01`` is a generous bound.

    Accepted: wrong choices <= the 0.999 quantile of Binomial(R, p_wrong).
    """
    R, steps = 30, 50
    n = 3 * steps * 16
    bounds = {
        "brownian": {
            "aic": 1.5 * scipy.stats.chi2.sf(2.0, 1),
            "bic": 1.5 * scipy.stats.chi2.sf(math.log(n), 1),
        },
        "ou": {"aic": 0.01, "bic": 0.01},
        "fbm": {"aic": 0.01, "bic": 0.01},
    }
    setups = {
        "brownian": ({"name": "brownian"}, 1.0),
        "ou": ({"name": "ou", "theta": 2.0, "sigma": 1.0}, 5.0),
        "fbm": ({"name": "fbm", "hurst": 0.7}, 1.0),
    }
    for seed, (truth, (process, t_end)) in enumerate(setups.items()):
        coef, times = simulate(reg, process, steps=steps, t_end=t_end, n_paths=R, seed=100 + seed, mesh=small_sphere)
        wrong = {"aic": 0, "bic": 0}
        margins = []
        for p in range(R):
            comp = compare_models(coef[p], times, covariance="power-law", basis=basis, registry=reg)
            assert next(iter(comp.results.values())).n_obs == n
            wrong["aic"] += comp.best_aic != truth
            wrong["bic"] += comp.best_bic != truth
            rows = {row["model"]: row for row in comp.table()}
            margins.append(min(row["aic"] for m, row in rows.items() if m != truth) - rows[truth]["aic"])
        for crit in ("aic", "bic"):
            allowed = int(scipy.stats.binom.ppf(0.999, R, bounds[truth][crit]))
            assert wrong[crit] <= allowed, (
                f"{truth} data: {crit} chose wrongly {wrong[crit]} of {R} times (allowed {allowed})"
            )
        if truth != "brownian":
            assert np.median(margins) > 20, f"{truth}: median AIC margin {np.median(margins):.1f}"


# -- errors --------------------------------------------------------------------------------


def good_data(n_times: int = 6):
    rng = np.random.default_rng(0)
    return np.cumsum(rng.standard_normal((n_times, 16, 3)), axis=0), np.linspace(0.0, 1.0, n_times)


@pytest.mark.parametrize(
    "mutate, error, message",
    [
        (lambda c, t: (np.where(np.arange(c.size).reshape(c.shape) == 7, np.nan, c), t), InputError, "NaN"),
        (lambda c, t: (c[:2], t[:2]), InputError, "at least 3 time points"),
        (lambda c, t: (c, t[:-1]), InputError, "one time per observed frame"),
        (lambda c, t: (c[..., :2], t), InputError, r"\(T\+1, K, 3\)"),
        (lambda c, t: (c[:, :9], t), InputError, "basis the coefficients were computed in"),
        (lambda c, t: (c, t[::-1]), InputError, "strictly increasing"),
        (lambda c, t: (np.broadcast_to(c[:1], c.shape), t), InputError, "constant"),
        (
            lambda c, t: (np.concatenate([np.broadcast_to(c[:1, :1], (6, 1, 3)), c[:, 1:]], axis=1), t),
            InputError,
            "constant over every path",
        ),
    ],
    ids=[
        "nan",
        "too-few-times",
        "times-mismatch",
        "not-3-columns",
        "basis-size",
        "decreasing",
        "constant",
        "one-constant-coefficient",
    ],
)
def test_data_that_cannot_be_fitted(mutate, error, message, reg, basis):
    coef, times = mutate(*good_data())
    with pytest.raises(error, match=message):
        fit(coef, times, process="brownian", basis=basis, registry=reg)


def test_models_that_cannot_be_fitted(reg, basis):
    coef, times = good_data()
    with pytest.raises(InputError, match="fixes some observations"):  # random walks do not end at the sphere
        fit(coef, times, process={"name": "bridge", "target": "sphere"}, basis=basis, registry=reg)
    with pytest.raises(InvalidParameterError, match="no likelihood here"):
        fit(coef, times, process={"name": "ito", "drift": "stochshape_plugins.ito:ou_drift"}, basis=basis, registry=reg)
    with pytest.raises(UnknownComponentError, match="available"):
        fit(coef, times, process="levy", basis=basis, registry=reg)
    with pytest.raises(InvalidParameterError, match="fixed key"):
        fit(coef, times, process="ou", basis=basis, fixed={"theta": 1.0}, registry=reg)
    with pytest.raises(InvalidParameterError, match="no parameter 'beta'"):
        fit(coef, times, process="ou", covariance={"name": "power-law", "beta": 1.0}, basis=basis, registry=reg)
    with pytest.raises(InputError, match="mean='start' is not observed"):
        fit(coef, times, process={"name": "ou", "stationary": True}, basis=basis, registry=reg)
    with pytest.raises(InputError, match="Simulator.encode"):
        fit(coef, times, process={"name": "ou", "mean": "builtin:ellipsoid"}, basis=basis, registry=reg)
    b0 = reg.create("basis", "spherical-harmonics", max_degree=0)
    with pytest.raises(InputError, match="scalar observations cannot determine"):  # 6 scalars, 6 parameters
        fit(coef[:3, :1], times[:3], process={"name": "ou", "mean": "free"}, basis=b0, registry=reg)
    with pytest.raises(InvalidParameterError, match="repeat a name"):
        compare_models(coef, times, processes=["ou", "ou"], basis=basis, registry=reg)
    with pytest.raises(InputError, match="different observations"):
        compare_models(
            coef,
            times,
            processes={"bm": "brownian", "stat": {"name": "ou", "mean": "free", "stationary": True}},
            basis=basis,
            registry=reg,
        )
    level = reg.create("covariance", "level-decay", min_level=1)
    with pytest.raises(InputError, match="eigenvalue 0"):
        fit(coef, times, process="brownian", covariance=level.to_config(), basis=basis, registry=reg)


def test_fbm_refuses_a_long_uneven_grid(reg, basis, monkeypatch):
    monkeypatch.setattr(fbm_module, "MAX_CHOLESKY_TIMES", 7)
    with pytest.raises(InputError, match="even grid"):
        fit(
            np.cumsum(np.ones((UNEVEN.size, 16, 3)), axis=0) * np.arange(1, 17)[:, None] ** 0.5,
            UNEVEN,
            process="fbm",
            basis=basis,
            registry=reg,
        )


# -- meshes as input -----------------------------------------------------------------------


@pytest.mark.parametrize("update", ["additive", "radial"])
def test_encode_sequence_recovers_the_run(update, reg, basis, small_sphere):
    sim = Simulator.from_config(
        {
            "basis": {"name": "spherical-harmonics", "max_degree": DEGREE},
            "parameterisation": {"name": "radial", "update": update},
            "covariance": TRUE_COV,
            "process": {"name": "ou", "theta": 1.0},
        },
        reg,
    )
    from stochshape.shapes import blob

    mesh = blob(2)
    traj = sim.run(*mesh, steps=8, seed=3)
    seq = encode_sequence(traj.vertices, mesh[1], traj.times, simulator=sim)
    assert seq.coefficients.shape == (9, 16, 3)
    inc = seq.coefficients - seq.coefficients[0]
    assert np.allclose(inc, traj.increments, atol=1e-7 * np.abs(traj.increments).max())
    assert np.allclose(seq.residual, seq.residual[0], rtol=1e-6)  # truncation: constant in time
    seq2 = encode_sequence(
        list(traj.vertices),
        mesh[1],
        traj.times,
        basis=sim.basis.to_config(),
        parameterisation=sim.parameterisation.to_config(),
        registry=reg,
    )
    assert np.allclose(seq2.coefficients, seq.coefficients)
    if update == "additive":  # the same motion in a frame of other units: increments scale with 1 / scale
        moved = encode_sequence(traj.vertices, mesh[1], traj.times, simulator=sim, centre=[1.0, 2.0, 3.0], scale=2.0)
        own = traj.frame.scale  # the default frame is the run's: the mesh's RMS radius
        assert np.allclose(moved.coefficients - moved.coefficients[0], inc * own / 2.0, atol=1e-7)
        assert np.allclose(moved.residual, seq.residual)
    with pytest.raises(InputError, match="one time per frame"):
        encode_sequence(traj.vertices, mesh[1], traj.times[:-1], simulator=sim)
    with pytest.raises(InputError, match="same number of vertices"):
        encode_sequence([traj.vertices[0], traj.vertices[1][:-1]], mesh[1], traj.times[:2], simulator=sim)


# -- reports and packaging -----------------------------------------------------------------


def test_write_report(tmp_path, reg, basis, ou_paths):
    coef, times = ou_paths
    comp = compare_models(coef, times, covariance="power-law", basis=basis, registry=reg)
    best = comp.results[comp.best_bic]
    paths = write_report(best, tmp_path / "out", comparison=comp)
    data = json.loads(paths["json"].read_text())
    for key in ("params", "stderr", "loglik", "aic", "bic", "n_obs", "n_params", "fixed", "config", "diagnostics"):
        assert key in data
    assert data["params"] == pytest.approx(best.params)
    assert data["comparison"]["best_bic"] == comp.best_bic
    text = paths["markdown"].read_text()
    assert "| parameter | estimate |" in text and "Model comparison" in text and "fit_variance.png" in text
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["fit.json", "fit.md", "fit_variance.png"]
    d = best.diagnostics
    assert len(d["level"]) == DEGREE + 1 and all(v > 0 for v in d["fitted"])
    assert best.as_dict()["params"] == json.loads(best.to_json())["params"]


def test_import_stays_light():
    code = (
        "import sys, stochshape; assert 'stochshape.inference' not in sys.modules; "
        "import stochshape.inference; assert 'matplotlib' not in sys.modules; "
        "assert stochshape.inference.fit is not None"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_example_fits_a_sequence(tmp_path, capsys):
    """examples/fit_sequence.py on the built-in blob (a fixed seed; the OU margin is large)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "fit_sequence.py"
    spec = importlib.util.spec_from_file_location("fit_sequence_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main([str(tmp_path), "--mesh", "builtin:blob", "--degree", "3", "--steps", "40"])
    data = json.loads((tmp_path / "fit.json").read_text())
    assert data["process"] == "ou" and data["comparison"]["best_bic"] == "ou"
    others = [row["delta_bic"] for row in data["comparison"]["table"] if row["model"] != "ou"]
    assert min(others) > 10
    assert "best by BIC: ou" in capsys.readouterr().out
