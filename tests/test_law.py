"""A process's law is its own: a process defined here, registered here, is fitted like a built-in one.

``ScaledBrownianMotion`` below is a Gaussian process the package does not ship: a
Brownian motion run on the clock ``tau^gamma``, with independent increments
``N(0, lambda_k (tau_{i+1}^gamma - tau_i^gamma))`` and
``Cov(x_k(s), x_k(t)) = lambda_k min(tau_s, tau_t)^gamma``. It declares only
:meth:`~stochshape.Process.law` and :meth:`~stochshape.Process.estimable`, so the fit
uses the generic dense likelihood built from the law. The statistical checks compare
with exact theory, with acceptance bands derived from the number of replicates:

* coverage of the 95% Wald intervals over ``R`` replicates: calibrated intervals cover the
  truth in Binomial(R, 0.95) of them, so the observed fraction must lie within
  ``Z_COVERAGE = 3`` binomial standard errors, ``sqrt(0.95 * 0.05 / R)``, of 0.95.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from stochshape import Estimable, GaussianLaw, Process, Registry, Simulator, hookimpl
from stochshape.inference import compare_models, fit, fittable_processes, log_likelihood
from stochshape.shapes import sphere
from stochshape.testing import check_component
from stochshape.validation import real_parameter

Z_COVERAGE = 3.0
DEGREE = 2  # K = 9
TRUE_COV = {"name": "power-law", "alpha": 2.5, "scale": 0.2}
EXPONENT = 1.5


class ScaledBrownianMotion(Process):
    """Brownian motion on the clock ``tau^gamma``: ``Cov(x_k(s), x_k(t)) = lambda_k min(tau_s, tau_t)^gamma``."""

    name = "scaled-brownian"
    state_independent = True
    check_params = ({}, {"exponent": 0.5}, {"exponent": 2.0})
    invalid_params = ({"exponent": 0.0}, {"exponent": -1.0}, {"exponent": float("nan")})

    def __init__(self, *, exponent: float = 1.0) -> None:
        real_parameter(exponent, "exponent", low=0.0, low_open=True)
        self.exponent = exponent

    def _clock(self, times: np.ndarray) -> np.ndarray:
        return (np.asarray(times, dtype=np.float64) - times[0]) ** float(self.exponent)

    def drive(self, x0, times, eigenvalues, noise):
        steps = np.sqrt(np.diff(self._clock(times)))[:, None, None] * np.sqrt(eigenvalues)[None, :, None]
        paths = np.empty((noise.shape[0], len(times), *x0.shape))
        paths[:, 0] = x0
        np.cumsum(noise * steps, axis=1, out=paths[:, 1:])
        paths[:, 1:] += x0
        return paths

    def law(self, x0, times, eigenvalues):
        clock = self._clock(times)
        x0 = np.asarray(x0, dtype=np.float64)
        mean = np.broadcast_to(x0, (len(times), *x0.shape)).copy()
        cov = np.asarray(eigenvalues, dtype=np.float64)[:, None, None] * np.minimum.outer(clock, clock)[None]
        return GaussianLaw(mean=mean, covariance=cov)

    def estimable(self, times):
        return (Estimable("exponent", "log", 0.05, 8.0),)


class ThisFilesPlugin:
    """A plugin object registering the process above."""

    @hookimpl
    def register_processes(self):
        return [ScaledBrownianMotion]


@pytest.fixture(scope="module")
def reg() -> Registry:
    return Registry([ThisFilesPlugin()])


@pytest.fixture(scope="module")
def basis(reg):
    return reg.create("basis", "spherical-harmonics", max_degree=DEGREE)


def simulate(reg, process: dict, *, steps: int, n_paths: int, seed: int, t_end: float = 1.0):
    sim = Simulator.from_config(
        {
            "basis": {"name": "spherical-harmonics", "max_degree": DEGREE},
            "parameterisation": {"name": "radial"},
            "covariance": TRUE_COV,
            "process": process,
        },
        reg,
    )
    traj = sim.run(*sphere(1), steps=steps, t_end=t_end, seed=seed, n_paths=n_paths)
    return traj.coefficients, traj.times


def test_the_process_passes_the_contract_kit(reg):
    report = check_component(ScaledBrownianMotion, reg)
    assert any("check_likelihood_matches_law" in ident for ident in report.passed)
    assert any("check_exact_law" in ident for ident in report.passed)


def test_its_likelihood_is_the_dense_density_of_its_law(reg, basis):
    """The generic likelihood against scipy's multivariate normal on an uneven grid."""
    times = np.array([0.0, 0.1, 0.35, 0.4, 0.8, 1.3])
    lam = reg.from_config("covariance", TRUE_COV).eigenvalues(basis)
    proc = ScaledBrownianMotion(exponent=0.7)
    x0 = np.random.default_rng(1).standard_normal((basis.size, 3))
    paths = proc.simulate_paths(x0, times, lam, [np.random.default_rng(s) for s in (3, 4)])
    clock = (times[1:] - times[0]) ** 0.7
    S = np.minimum.outer(clock, clock)
    dense = sum(
        scipy.stats.multivariate_normal(np.zeros(times.size - 1), lam[k] * S).logpdf(paths[p, 1:, k, c] - x0[k, c])
        for p in range(2)
        for k in range(basis.size)
        for c in range(3)
    )
    scaled = {"name": "scaled-brownian", "exponent": 0.7}
    ours = log_likelihood(paths, times, process=scaled, eigenvalues=lam, registry=reg)
    assert ours == pytest.approx(dense, rel=1e-10)
    assert log_likelihood(paths, times, process=proc, eigenvalues=lam) == pytest.approx(dense, rel=1e-10)
    assert proc.log_likelihood(paths, times, lam) == pytest.approx(dense, rel=1e-10)


def test_fitted_config_reproduces_the_maximised_likelihood(reg, basis):
    coef, times = simulate(reg, {"name": "scaled-brownian", "exponent": EXPONENT}, steps=30, n_paths=2, seed=8)
    r = fit(coef, times, process="scaled-brownian", covariance="power-law", basis=basis, registry=reg)
    assert r.converged and r.method == "dense-gaussian"
    assert list(r.params) == ["process.exponent", "covariance.alpha", "covariance.scale"]
    assert r.config["process"] == {"name": "scaled-brownian", "exponent": r.params["process.exponent"]}
    again = log_likelihood(
        coef, times, process=r.config["process"], covariance=r.config["covariance"], basis=basis, registry=reg
    )
    assert again == pytest.approx(r.loglik, rel=1e-12)
    assert r.n_obs == 3 * 2 * 30 * basis.size and r.n_params == 3
    # the fitted increment variance follows the clock: Var d_i = h_i^gamma-differences, not dt
    assert r.diagnostics["lag1_fitted"] == pytest.approx(0.0, abs=1e-12)  # independent increments


@pytest.mark.slow
def test_coverage_of_95_percent_intervals(reg, basis):
    """R replicate paths; the intervals of exponent, alpha and scale each cover ~95%.

    The band: 0.95 +/- Z_COVERAGE * sqrt(0.95 * 0.05 / R), [0.897, 1.0] for R = 150.
    """
    R = 150
    coef, times = simulate(reg, {"name": "scaled-brownian", "exponent": EXPONENT}, steps=30, n_paths=R, seed=2026)
    truth = {"process.exponent": EXPONENT, "covariance.alpha": TRUE_COV["alpha"], "covariance.scale": TRUE_COV["scale"]}
    hits = dict.fromkeys(truth, 0)
    for p in range(R):
        r = fit(coef[p], times, process="scaled-brownian", covariance="power-law", basis=basis, registry=reg)
        assert set(r.params) == set(truth)
        for key, (lo, hi) in r.confint(0.95).items():
            hits[key] += lo <= truth[key] <= hi
    band = Z_COVERAGE * math.sqrt(0.95 * 0.05 / R)
    coverage = {k: h / R for k, h in hits.items()}
    for key, c in coverage.items():
        assert abs(c - 0.95) <= band, f"coverage of {key} is {c:.3f}, outside 0.95 +/- {band:.3f}: {coverage}"


def test_model_comparison_iterates_over_the_registry(reg, basis):
    assert "scaled-brownian" in fittable_processes(reg)
    assert "scaled-brownian" not in fittable_processes(Registry())
    assert "bridge" not in fittable_processes(reg)  # a required target: not fitted with defaults
    coef, times = simulate(reg, {"name": "scaled-brownian", "exponent": 2.5}, steps=30, n_paths=1, seed=4)
    comp = compare_models(coef, times, covariance="power-law", basis=basis, registry=reg)
    assert set(comp.results) == set(fittable_processes(reg))
    assert comp.best_bic == "scaled-brownian"


def test_a_bridge_is_fitted_through_its_law(reg, basis):
    """The built-in bridge has no likelihood of its own: the dense fallback pins both ends."""
    process = {"name": "bridge", "target": "start"}
    coef, times = simulate(reg, process, steps=20, n_paths=3, seed=5)
    r = fit(coef, times, process=process, covariance="power-law", basis=basis, registry=reg)
    assert r.n_obs == 3 * 3 * (20 - 1) * basis.size  # the end is fixed by the law, not observed
    assert set(r.params) == {"covariance.alpha", "covariance.scale"}
    lam = reg.from_config("covariance", r.config["covariance"]).eigenvalues(basis)
    tau = times - times[0]
    S = (np.minimum.outer(tau, tau) * (tau[-1] - np.maximum.outer(tau, tau)) / tau[-1])[1:-1, 1:-1]
    dense = sum(
        scipy.stats.multivariate_normal(np.full(times.size - 2, coef[p, 0, k, c]), lam[k] * S).logpdf(
            coef[p, 1:-1, k, c]
        )
        for p in range(3)
        for k in range(basis.size)
        for c in range(3)
    )
    assert r.loglik == pytest.approx(dense, rel=1e-10)


# -- where the formulas live ---------------------------------------------------------------


ROOT = Path(__file__).resolve().parents[1]


def test_the_inference_package_names_no_process():
    """Fitting reaches processes only through the interface: no registered name appears in its source."""
    text = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "src" / "stochshape" / "inference").rglob("*.py"))
    for name in Registry().names("process"):
        assert not re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", text, re.IGNORECASE), (
            f"stochshape.inference names the process {name!r}"
        )


def test_one_definition_of_the_fgn_autocovariance():
    sources = [*(ROOT / "src").rglob("*.py"), *(ROOT / "plugins").rglob("*.py")]
    defining = [
        p.relative_to(ROOT).as_posix() for p in sources if "def fgn_autocovariance" in p.read_text(encoding="utf-8")
    ]
    assert defining == ["plugins/stochshape_plugins/fbm.py"]


class MisdeclaredScaledBrownian(ScaledBrownianMotion):
    """Declares an estimable parameter its constructor does not have."""

    name = "misdeclared"

    def estimable(self, times):
        return (Estimable("rate", "log", 0.1, 10.0),)


def test_an_estimable_parameter_must_be_a_constructor_parameter(basis):
    from stochshape.errors import InvalidParameterError

    class Plugin:
        @hookimpl
        def register_processes(self):
            return [MisdeclaredScaledBrownian]

    registry = Registry([Plugin()])
    coef = np.cumsum(np.random.default_rng(0).standard_normal((8, basis.size, 3)), axis=0)
    with pytest.raises(InvalidParameterError, match="no such parameter"):
        fit(coef, np.arange(8.0), process="misdeclared", basis=basis, registry=registry)
