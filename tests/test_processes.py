"""The processes ``ou``, ``fbm``, ``ito`` and ``bridge``: their laws, convergence and contracts.

Statistical checks use fixed seeds and tolerances derived from the sample size: an
estimate must lie within ``Z`` of its standard errors of the exact value (``Z = 5``:
a false alarm about once in 1.7 million per comparison). Deterministic checks of the
linear sampling maps (Davies–Harte, Cholesky, Euler–Maruyama on a linear SDE) use
rounding tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.stats

from stochshape import InputError, InvalidParameterError, Mesh, NumericalError, Simulator
from stochshape.process import Reference
from stochshape.random import path_generators
from stochshape.shapes import blob, ellipsoid
from stochshape_plugins import fbm as fbm_module
from stochshape_plugins.bridge import BrownianBridge
from stochshape_plugins.brownian import BrownianMotion
from stochshape_plugins.fbm import FractionalBrownianMotion, cholesky_fgn, davies_harte, fgn_autocovariance
from stochshape_plugins.ito import OU_SIGMA, OU_THETA, ItoDiffusion
from stochshape_plugins.ou import OrnsteinUhlenbeck

Z = 5.0
LAM = np.array([1.0, 0.25])
X0 = np.array([[0.3, -1.2, 2.0], [1.5, 0.0, -0.4]])
UNEVEN = np.array([0.0, 0.05, 0.2, 0.21, 0.5, 1.0, 1.7, 3.0])


def pooled(paths: np.ndarray) -> np.ndarray:
    """``(P, T+1, K, 3)`` paths as ``(K, 3P, T+1)`` samples, the three coordinates pooled."""
    P, T1, K, _ = paths.shape
    return paths.transpose(2, 0, 3, 1).reshape(K, 3 * P, T1)


def assert_within(estimate, expected, se, what: str) -> None:
    z = np.abs(np.asarray(estimate) - expected) / se
    assert np.all(z <= Z), f"{what}: {np.max(z):.2f} standard errors off (allowed {Z})"


def ref(x0, sphere, encoded=None):
    """A Reference with given start and sphere; ``encode`` returns ``encoded`` (or the vertex mean)."""
    def encode(v, f):
        return np.array(encoded) if encoded is not None else np.tile(v.mean(axis=0), (len(x0), 1))

    return Reference(start=np.asarray(x0), sphere=np.asarray(sphere), encode=encode)


# -- every process: batches, start, errors -------------------------------------------------

PROCESSES = {
    "ou": lambda: OrnsteinUhlenbeck(theta=2.0, sigma=0.7),
    "ou-stationary": lambda: OrnsteinUhlenbeck(theta=2.0, sigma=0.7, mean=[[1.0, 2.0, 3.0]] * 2, stationary=True),
    "fbm-0.3": lambda: FractionalBrownianMotion(hurst=0.3),
    "fbm-0.95": lambda: FractionalBrownianMotion(hurst=0.95),
    "fbm-cholesky": lambda: FractionalBrownianMotion(hurst=0.7, method="cholesky"),
    "ito": lambda: ItoDiffusion(drift="stochshape_plugins.ito:ou_drift", diffusion=0.5, substeps=2),
    "bridge": lambda: BrownianBridge(target=[[1.0, 1.0, 1.0], [0.0, -2.0, 0.5]]),
}
EVEN = np.linspace(0.0, 1.0, 17)


@pytest.mark.parametrize("name", PROCESSES)
def test_path_is_the_same_alone_in_ten_or_in_a_thousand(name):
    proc = PROCESSES[name]()
    i = 7
    alone = proc.simulate_paths(X0, EVEN, LAM, path_generators(42, 1, start=i))[0]
    ten = proc.simulate_paths(X0, EVEN, LAM, path_generators(42, 10))
    thousand = proc.simulate_paths(X0, EVEN, LAM, path_generators(42, 1000))
    assert thousand.shape == (1000, len(EVEN), 2, 3)
    assert np.array_equal(alone, ten[i]) and np.array_equal(alone, thousand[i])
    assert np.array_equal(ten, thousand[:10])
    assert not np.array_equal(thousand[0], thousand[1])


@pytest.mark.parametrize("name", [n for n in PROCESSES if n != "ou-stationary"])
def test_path_starts_exactly_at_x0(name):
    paths = PROCESSES[name]().simulate_paths(X0, EVEN, LAM, path_generators(0, 5))
    assert np.array_equal(paths[:, 0], np.broadcast_to(X0, (5, 2, 3)))


@pytest.mark.parametrize("name", PROCESSES)
def test_bad_times_and_start_raise_input_error(name):
    proc = PROCESSES[name]()
    with pytest.raises(InputError, match="strictly increasing"):
        proc.simulate(X0, [0.0, 0.5, 0.5, 1.0], LAM, 0)
    bad = X0.copy()
    bad[0, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        proc.simulate(bad, EVEN, LAM, 0)


@pytest.mark.parametrize(
    "cls, params, match",
    [
        (OrnsteinUhlenbeck, {"theta": 0.0}, "theta"),
        (OrnsteinUhlenbeck, {"theta": -2.0}, "theta"),
        (OrnsteinUhlenbeck, {"sigma": -1.0}, "sigma"),
        (OrnsteinUhlenbeck, {"mean": "builtin:cube"}, "available"),
        (OrnsteinUhlenbeck, {"mean": [[1.0, 2.0]]}, r"\(K, 3\)"),
        (OrnsteinUhlenbeck, {"stationary": 1}, "stationary"),
        (FractionalBrownianMotion, {"hurst": 0.0}, "hurst"),
        (FractionalBrownianMotion, {"hurst": 1.0}, "hurst"),
        (FractionalBrownianMotion, {"hurst": 1.2}, "hurst"),
        (FractionalBrownianMotion, {"method": "hosking"}, "method"),
        (ItoDiffusion, {"drift": "stochshape_plugins.ito:nope"}, "no attribute"),
        (ItoDiffusion, {"drift": "stochshape_plugins_missing:f"}, "cannot import"),
        (ItoDiffusion, {"drift": "lambda x: x"}, "module:function"),
        (ItoDiffusion, {"drift": abs, "substeps": 0}, "substeps"),
        (BrownianBridge, {"target": [[0.0, 0.0, np.inf]]}, "NaN or infinite"),
    ],
)
def test_invalid_parameters_raise(cls, params, match):
    from stochshape import allow_code

    with allow_code(), pytest.raises(InvalidParameterError, match=match):
        cls(**params)


# -- Ornstein–Uhlenbeck --------------------------------------------------------------------


def ou_variance(theta, sigma, lam, tau):
    return sigma**2 * lam * (1 - np.exp(-2 * theta * tau)) / (2 * theta)


def test_ou_mean_variance_and_lag_covariance_on_an_uneven_grid():
    theta, sigma, n = 1.5, 0.8, 4000
    proc = OrnsteinUhlenbeck(theta=theta, sigma=sigma, mean=[[0.0, 1.0, -1.0], [2.0, 2.0, 2.0]])
    paths = proc.simulate_paths(X0, UNEVEN, LAM, path_generators(7, n))
    m = np.array(proc.mean)
    mean = m + (X0 - m) * np.exp(-theta * UNEVEN)[:, None, None]
    var = ou_variance(theta, sigma, LAM[None, :], UNEVEN[:, None])  # (T+1, K)
    assert_within(paths[:, 1:].mean(axis=0), mean[1:], np.sqrt(var[1:, :, None] / n), "OU mean")
    resid = pooled(paths - mean)  # (K, 3n, T+1)
    N = resid.shape[1]
    emp_var = (resid[:, :, 1:] ** 2).mean(axis=1)  # known mean: relative SD sqrt(2/N)
    assert_within(emp_var / var[1:].T, 1.0, np.sqrt(2.0 / N), "OU variance")
    for i, j in [(1, 2), (2, 3), (3, 5), (4, 7), (1, 7)]:
        s, t = UNEVEN[i], UNEVEN[j]
        cov = np.exp(-theta * (t - s)) * var[i]
        emp = (resid[:, :, i] * resid[:, :, j]).mean(axis=1)
        se = np.sqrt((var[i] * var[j] + cov**2) / N)
        assert_within(emp, cov, se, f"OU Cov(x({s}), x({t}))")


def test_ou_stationary_start_has_the_stationary_law():
    theta, sigma, n = 0.7, 1.3, 4000
    proc = OrnsteinUhlenbeck(theta=theta, sigma=sigma, mean="start", stationary=True)
    paths = proc.simulate_paths(X0, UNEVEN, LAM, path_generators(3, n))
    assert not np.any(paths[:, 0] == X0)
    resid = pooled(paths - X0)
    N = resid.shape[1]
    stat = sigma**2 * LAM / (2 * theta)
    assert_within((resid**2).mean(axis=1) / stat[:, None], 1.0, np.sqrt(2.0 / N), "stationary variance")
    emp = (resid[:, :, 0] * resid[:, :, -1]).mean(axis=1)
    cov = stat * np.exp(-theta * UNEVEN[-1])
    assert_within(emp, cov, np.sqrt((stat**2 + cov**2) / N), "stationary Cov(x(0), x(3))")
    law = proc.law(X0, UNEVEN, LAM)
    np.testing.assert_allclose(np.einsum("kii->ki", law.covariance), np.repeat(stat[:, None], len(UNEVEN), 1))
    np.testing.assert_array_equal(law.mean, np.broadcast_to(X0, law.mean.shape))


def test_ou_towards_the_sphere_relaxes_deterministically_without_noise():
    sphere = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.25]])
    proc = OrnsteinUhlenbeck(theta=2.0, sigma=0.0, mean="sphere")
    with pytest.raises(InputError, match="bind"):
        proc.simulate(X0, EVEN, LAM, 0)
    bound = proc.bind(ref(X0, sphere))
    assert proc.mean == "sphere" and bound.get_params() == proc.get_params()
    path = bound.simulate(X0, UNEVEN, LAM, 0)
    expected = sphere + (X0 - sphere) * np.exp(-2.0 * UNEVEN)[:, None, None]
    np.testing.assert_allclose(path, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(bound.law(X0, UNEVEN, LAM).mean, expected, rtol=0, atol=1e-14)


def test_ou_explicit_mean_of_the_wrong_size_is_an_input_error():
    proc = OrnsteinUhlenbeck(mean=[[0.0, 0.0, 0.0]] * 3)
    with pytest.raises(InputError, match="one row per basis element"):
        proc.simulate(X0, EVEN, LAM, 0)


# -- fractional Brownian motion -------------------------------------------------------------

HURSTS = (0.1, 0.3, 0.5, 0.7, 0.95)


def fgn_rho(k, hurst):
    k = np.asarray(k, dtype=float)
    return 0.5 * (np.abs(k + 1) ** (2 * hurst) - 2 * np.abs(k) ** (2 * hurst) + np.abs(k - 1) ** (2 * hurst))


def sampling_matrix(sampler, n_normals):
    """The linear map from normals to fGn, by feeding it the identity: ``(n, n_normals)``."""
    eye = np.eye(n_normals)[:, :, None, None]  # (n_normals, n_normals, 1, 1): one batch member per normal
    return sampler(eye)[:, :, 0, 0].T


@pytest.mark.parametrize("hurst", (*HURSTS, 0.01, 0.999))
@pytest.mark.parametrize("n", (1, 2, 17, 64))
def test_davies_harte_and_cholesky_maps_have_the_exact_fgn_covariance(hurst, n):
    target = scipy.linalg.toeplitz(fgn_autocovariance(n - 1, hurst))
    dh = sampling_matrix(lambda z: davies_harte(z, hurst, axis=1), 2 * n)
    np.testing.assert_allclose(dh @ dh.T, target, rtol=0, atol=1e-12)
    ch = sampling_matrix(lambda z: cholesky_fgn(z, hurst), n)
    np.testing.assert_allclose(ch @ ch.T, target, rtol=0, atol=1e-12)


def fbm_statistics(proc, hurst, n_paths=2000, steps=128, seed=11):
    t = np.linspace(0.0, 2.0, steps + 1)
    lam = np.array([1.0, 4.0])
    x0 = np.zeros((2, 3))
    paths = proc.simulate_paths(x0, t, lam, path_generators(seed, n_paths))
    samples = pooled(paths / np.sqrt(lam)[:, None])  # (2, 3P, T+1): unit fBM
    return t, samples.reshape(-1, steps + 1)  # (6P, T+1)


def check_fbm_law(t, b, hurst):
    N = b.shape[0]
    for i in (1, 5, 32, 128):
        var = t[i] ** (2 * hurst)
        assert_within((b[:, i] ** 2).mean() / var, 1.0, np.sqrt(2.0 / N), f"Var B_H({t[i]}) (H={hurst})")
    h = t[1] - t[0]
    fgn = np.diff(b, axis=1) / h**hurst  # (N, T): unit fGn
    for k in range(1, 6):
        per_path = (fgn[:, :-k] * fgn[:, k:]).mean(axis=1)  # independent across paths
        se = per_path.std(ddof=1) / np.sqrt(N)
        assert_within(per_path.mean(), fgn_rho(k, hurst), se, f"fGn rho({k}) (H={hurst})")


@pytest.mark.parametrize("hurst", HURSTS)
def test_fbm_variance_and_increment_autocorrelation(hurst):
    t, b = fbm_statistics(FractionalBrownianMotion(hurst=hurst), hurst)
    check_fbm_law(t, b, hurst)


def test_fbm_cholesky_fallback_gives_the_same_law(monkeypatch):
    hurst = 0.7
    real = fbm_module.circulant_eigenvalues

    def broken(n, h):
        lam = np.array(real(n, h))
        lam[n // 2] = -0.1 * lam.max()
        return lam

    monkeypatch.setattr(fbm_module, "circulant_eigenvalues", broken)
    proc = FractionalBrownianMotion(hurst=hurst)
    assert proc.sampler(128) == "cholesky"
    assert proc.noise_shape(np.linspace(0, 1, 129), 4) == (128, 4, 3)
    with pytest.raises(NumericalError, match="negative eigenvalue"):
        FractionalBrownianMotion(hurst=hurst, method="davies-harte").sampler(128)
    t, b = fbm_statistics(proc, hurst, seed=12)
    check_fbm_law(t, b, hurst)


def test_fbm_half_is_brownian_motion_in_law():
    steps, n = 64, 2000
    t = np.linspace(0.0, 1.0, steps + 1)
    lam = np.array([1.0])
    x0 = np.zeros((1, 3))
    fbm = FractionalBrownianMotion(hurst=0.5).simulate_paths(x0, t, lam, path_generators(5, n))
    bm = BrownianMotion().simulate_paths(x0, t, lam, path_generators(6, n))
    inc = np.diff(fbm, axis=1).ravel() * np.sqrt(steps)
    assert scipy.stats.kstest(inc, "norm").pvalue > 1e-3
    # two-sample KS on B(1/4), B(1) and on the lag-1 product of increments
    for i in (16, 64):
        assert scipy.stats.ks_2samp(fbm[:, i].ravel(), bm[:, i].ravel()).pvalue > 1e-3
    lag = lambda p: (np.diff(p, axis=1)[:, :-1] * np.diff(p, axis=1)[:, 1:]).ravel() * steps  # noqa: E731
    assert scipy.stats.ks_2samp(lag(fbm)[:20000], lag(bm)[:20000]).pvalue > 1e-3


def test_fbm_needs_an_even_grid():
    proc = FractionalBrownianMotion(hurst=0.3)
    with pytest.raises(InputError, match="even time grid"):
        proc.simulate(X0, UNEVEN, LAM, 0)
    proc.simulate(X0, 10.0 + np.linspace(0.0, 1.0, 51), LAM, 0)  # a shifted linspace grid is even


def test_fbm_law_is_the_fractional_covariance():
    t = np.linspace(1.0, 3.0, 5)
    law = FractionalBrownianMotion(hurst=0.8).law(X0, t, LAM)
    s = t - 1.0
    expected = 0.5 * (s[:, None] ** 1.6 + s[None] ** 1.6 - np.abs(s[:, None] - s[None]) ** 1.6)
    np.testing.assert_allclose(law.covariance, LAM[:, None, None] * expected[None], rtol=1e-14)


# -- Itô diffusions by Euler–Maruyama --------------------------------------------------------


def fitted_order(steps, errors):
    return np.polyfit(np.log(steps), np.log(errors), 1)[0]


def coarsen(fine, factor):
    """Normals of the same Brownian path on a grid ``factor`` times coarser: ``(P, T/factor, K, 3)``."""
    P, T, K, _ = fine.shape
    return fine.reshape(P, T // factor, factor, K, 3).sum(axis=2) / np.sqrt(factor)


STRONG_LEVELS = (8, 16, 32, 64)  # steps on [0, 1]
FINE = 4096


@pytest.fixture(scope="module")
def brownian_normals():
    return np.random.default_rng(2023).standard_normal((400, FINE, 1, 3))


def test_ito_strong_order_one_for_additive_noise(brownian_normals):
    """OU by Euler–Maruyama against a 4096-step solution on the same Brownian path."""
    proc = ItoDiffusion(drift="stochshape_plugins.ito:ou_drift", diffusion="stochshape_plugins.ito:ou_diffusion")
    lam, x0 = np.array([1.0]), np.ones((1, 3))
    exact = proc.drive(x0, np.linspace(0, 1, FINE + 1), lam, brownian_normals)[:, -1]
    errors = []
    for steps in STRONG_LEVELS:
        z = coarsen(brownian_normals, FINE // steps)
        errors.append(np.abs(proc.drive(x0, np.linspace(0, 1, steps + 1), lam, z)[:, -1] - exact).mean())
    order = fitted_order(1.0 / np.array(STRONG_LEVELS), errors)
    assert 0.85 <= order <= 1.15, f"strong order {order:.3f} for additive noise, expected 1"


def gbm_drift(t, x):
    return 1.0 * x


def gbm_diffusion(t, x):
    return 1.0 * x


def test_ito_strong_order_half_for_multiplicative_noise(brownian_normals):
    """Geometric Brownian motion against its exact solution ``x0 exp((mu - s^2 lam / 2) t + s sqrt(lam) W_t)``."""
    lam, x0 = np.array([1.0]), np.ones((1, 3))
    proc = ItoDiffusion(drift=gbm_drift, diffusion=gbm_diffusion)
    assert proc.drift is gbm_drift
    w_end = brownian_normals.sum(axis=1) / np.sqrt(FINE)  # W(1), (P, 1, 3)
    exact = x0 * np.exp((1.0 - 0.5 * lam[:, None]) + np.sqrt(lam)[:, None] * w_end)
    errors = []
    for steps in STRONG_LEVELS:
        z = coarsen(brownian_normals, FINE // steps)
        errors.append(np.abs(proc.drive(x0, np.linspace(0, 1, steps + 1), lam, z)[:, -1] - exact).mean())
    order = fitted_order(1.0 / np.array(STRONG_LEVELS), errors)
    assert 0.35 <= order <= 0.65, f"strong order {order:.3f} for multiplicative noise, expected 1/2"


def test_ito_weak_order_one_on_the_exact_ou_law():
    """Euler–Maruyama on a linear SDE is linear in the normals, so its mean and variance are exact sums."""
    proc = ItoDiffusion(drift="stochshape_plugins.ito:ou_drift", diffusion="stochshape_plugins.ito:ou_diffusion")
    lam, x0, t_end = np.array([0.6]), np.full((1, 3), 2.0), 1.5
    mean_err, var_err, levels = [], [], (8, 16, 32, 64, 128)
    for steps in levels:
        t = np.linspace(0.0, t_end, steps + 1)
        zero = proc.drive(x0, t, lam, np.zeros((1, steps, 1, 3)))[0, -1, 0, 0]
        unit = proc.drive(x0, t, lam, np.eye(steps)[:, :, None, None] * np.ones((1, 1, 1, 3)))[:, -1, 0, 0]
        mean_err.append(abs(zero - x0[0, 0] * np.exp(-OU_THETA * t_end)))
        var_err.append(abs(((unit - zero) ** 2).sum() - ou_variance(OU_THETA, OU_SIGMA, lam[0], t_end)))
    for what, err in (("mean", mean_err), ("variance", var_err)):
        order = fitted_order(t_end / np.array(levels), err)
        assert 0.9 <= order <= 1.1, f"weak order {order:.3f} of the {what}, expected 1"


def test_ito_substeps_equal_a_finer_grid():
    proc_sub = ItoDiffusion(drift="stochshape_plugins.ito:ou_drift", diffusion=0.5, substeps=4)
    proc_fine = ItoDiffusion(drift="stochshape_plugins.ito:ou_drift", diffusion=0.5)
    z = np.random.default_rng(0).standard_normal((3, 40, 2, 3))
    coarse = proc_sub.drive(X0, np.linspace(0, 1, 11), LAM, z)
    fine = proc_fine.drive(X0, np.linspace(0, 1, 41), LAM, z)
    np.testing.assert_allclose(coarse, fine[:, ::4], rtol=0, atol=1e-14)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_ito_reports_bad_fields():
    bad_shape = ItoDiffusion(drift=lambda t, x: np.zeros(5))
    with pytest.raises(InvalidParameterError, match="broadcast"):
        bad_shape.simulate(X0, EVEN, LAM, 0)
    explode = ItoDiffusion(drift=lambda t, x: x**3 + 1e3)
    with pytest.raises(NumericalError, match="not finite"):
        explode.simulate(X0, np.linspace(0, 10, 11), LAM, 0)


# -- Brownian bridge -----------------------------------------------------------------------


def test_bridge_endpoints_are_exact_and_the_variance_is_the_bridge_variance():
    target = np.array([[0.1, 0.7, -0.3], [1e-3, 5.0, 0.2]])
    n = 4000
    proc = BrownianBridge(target=target.tolist())
    t = UNEVEN + 0.5
    paths = proc.simulate_paths(X0, t, LAM, path_generators(9, n))
    assert np.array_equal(paths[:, -1], np.broadcast_to(target, (n, 2, 3)))
    assert np.array_equal(paths[:, 0], np.broadcast_to(X0, (n, 2, 3)))
    w = ((t - t[0]) / (t[-1] - t[0]))[:, None, None]
    mean = (1 - w) * X0 + w * target
    tau, span = t - t[0], t[-1] - t[0]
    var = LAM[None, :] * (tau * (span - tau) / span)[:, None]  # (T+1, K)
    inner = slice(1, -1)
    assert_within(paths[:, inner].mean(axis=0), mean[inner], np.sqrt(var[inner, :, None] / n), "bridge mean")
    resid = pooled(paths - mean)
    N = resid.shape[1]
    assert_within((resid[:, :, inner] ** 2).mean(axis=1) / var[inner].T, 1.0, np.sqrt(2.0 / N), "bridge variance")
    cov = LAM * tau[2] * (span - tau[5]) / span
    emp = (resid[:, :, 2] * resid[:, :, 5]).mean(axis=1)
    assert_within(emp, cov, np.sqrt((var[2] * var[5] + cov**2) / N), "bridge Cov(x(t2), x(t5))")


def test_bridge_targets_resolve_on_bind():
    sphere = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    encoded = np.array([[9.0, 8.0, 7.0], [6.0, 5.0, 4.0]])
    for target, expected in (("sphere", sphere), ("builtin:ellipsoid", encoded), ("start", X0)):
        proc = BrownianBridge(target=target)
        bound = proc.bind(ref(X0, sphere, encoded))
        assert bound.target == target and proc.target == target
        assert np.array_equal(bound.simulate(X0, EVEN, LAM, 1)[-1], expected)
    with pytest.raises(InputError, match="bind"):
        BrownianBridge(target="sphere").simulate(X0, EVEN, LAM, 0)
    with pytest.raises(InputError, match="does not exist"):
        BrownianBridge(target="/no/such/mesh.obj").bind(ref(X0, sphere))


# -- through the simulator -----------------------------------------------------------------

SIM = {
    "basis": {"name": "spherical-harmonics", "max_degree": 4},
    "parameterisation": {"name": "radial", "update": "additive"},
    "covariance": {"name": "bessel", "s": 1.0, "scale": 0.01},
}


def test_simulator_ou_relaxes_a_mesh_to_the_sphere_and_bridges_reach_their_target():
    v, f = ellipsoid(subdivisions=2)
    sim = Simulator.from_config({**SIM, "process": {"name": "ou", "theta": 4.0, "sigma": 0.0, "mean": "sphere"}})
    traj = sim.run(v, f, steps=10, t_end=5.0)
    sphere = sim.sphere_coefficients()
    np.testing.assert_allclose(traj.coefficients[-1], sphere, atol=1e-8)
    radius = np.linalg.norm(traj.vertices[-1] - traj.vertices[-1].mean(axis=0), axis=1)
    assert np.ptp(radius) < 0.5 * np.ptp(np.linalg.norm(v, axis=1))  # rounder than the ellipsoid

    bridge = Simulator.from_config({**SIM, "process": {"name": "bridge", "target": "builtin:blob"}})
    paths = bridge.run(v, f, steps=8, n_paths=3, seed=4)
    goal = bridge.encode(*blob(), frame=bridge.measure(Mesh(v, f)))[0]  # in the start's units
    assert np.array_equal(paths.coefficients[:, -1], np.broadcast_to(goal, (3, *goal.shape)))


@pytest.mark.parametrize(
    "process",
    [
        {"name": "fbm", "hurst": 0.7},
        {"name": "ito", "drift": "stochshape_plugins.ito:ou_drift", "diffusion": 0.2, "substeps": 2},
        {"name": "ou", "theta": 1.0, "sigma": 0.5, "mean": "sphere", "stationary": True},
    ],
)
def test_simulator_runs_ensembles_and_configs_round_trip(process):
    v, f = ellipsoid(subdivisions=1)
    sim = Simulator.from_config({**SIM, "process": process})
    assert sim.to_config()["process"].items() >= process.items()
    traj = sim.run(v, f, steps=6, n_paths=4, seed=2)
    assert traj.coefficients.shape == (4, 7, 25, 3)
    alone = sim.run(v, f, steps=6, seed=2)
    assert np.array_equal(alone.coefficients, traj.coefficients[0])
