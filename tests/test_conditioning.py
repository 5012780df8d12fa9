"""Exact conditioning on observed shapes, against closed forms and dense Gaussian algebra.

Tolerances: the exact laws to 1e-10 in the coefficients; sampled moments within 4.5
standard errors of the exact ones (mean: sd / sqrt(n); variance: var sqrt(2 / (n - 1)));
coverage of 95 % intervals within 0.95 +- 3 sqrt(0.95 * 0.05 / n).
"""

from __future__ import annotations

import numpy as np
import pytest

from stochshape import InputError, Simulator
from stochshape.conditioning import (
    Condition,
    Observation,
    condition,
    conditioned_summary,
    run_conditioned,
    save_conditioned,
    simulate_conditioned,
)
from stochshape.random import path_generators

K = 6
LAM = np.linspace(1.0, 0.2, K)


@pytest.fixture(scope="module")
def x0():
    return np.random.default_rng(1).normal(size=(K, 3))


def test_brownian_conditioned_at_one_is_the_bridge(registry, x0):
    t = np.linspace(0.0, 1.0, 21)
    y = np.random.default_rng(2).normal(size=(K, 3))
    law = condition(registry.create("process", "brownian"), x0, t, LAM, [Observation(1.0, y)]).law
    bridge = registry.create("process", "bridge", target=y).law(x0, t, LAM)
    # the closed form, written out: straight mean, variance lambda t (1 - t)
    mean = (1 - t)[:, None, None] * x0 + t[:, None, None] * y
    var = LAM[None, :] * (t * (1 - t))[:, None]
    np.testing.assert_allclose(law.mean, mean, atol=1e-12)
    np.testing.assert_allclose(law.variance, var, atol=1e-12)
    np.testing.assert_allclose(law.mean, bridge.mean, atol=1e-12)
    np.testing.assert_allclose(law.covariance, bridge.covariance, atol=1e-12)


def test_ou_conditioned_at_two_times_closed_form(registry, x0):
    theta, sigma = 1.7, 0.8
    t = np.linspace(0.0, 2.0, 41)
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    t1, t2 = t[10], t[30]
    proc = registry.create("process", "ou", theta=theta, sigma=sigma, mean=np.zeros((K, 3)))
    law = condition(proc, x0, t, LAM, [Observation(t1, a), Observation(t2, b)]).law
    inside = np.arange(11, 30)
    s, u = t[inside] - t1, t2 - t[inside]
    sh = np.sinh
    mean = (a[None] * (sh(theta * u) / sh(theta * (s + u)))[:, None, None]
            + b[None] * (sh(theta * s) / sh(theta * (s + u)))[:, None, None])
    var = (sigma**2 / theta) * LAM[None, :] * (sh(theta * s) * sh(theta * u) / sh(theta * (s + u)))[:, None]
    np.testing.assert_allclose(law.mean[inside], mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(law.variance[inside], var, rtol=0, atol=1e-10)
    assert np.array_equal(law.mean[10], a) and np.array_equal(law.mean[30], b)
    assert np.all(law.variance[[10, 30]] == 0.0)


def _dense_conditional(mean, cov, idx, y, tau):
    """Textbook Gaussian conditioning of one coefficient's coordinate on the full joint."""
    n = len(mean)
    rest = np.setdiff1d(np.arange(n), idx)
    Syy = cov[np.ix_(idx, idx)] + np.diag(tau**2)
    Sxy = cov[np.ix_(rest, idx)]
    m = mean[rest] + Sxy @ np.linalg.solve(Syy, y - mean[idx])
    c = cov[np.ix_(rest, rest)] - Sxy @ np.linalg.solve(Syy, Sxy.T)
    return rest, m, c


def test_fbm_matches_dense_gaussian(registry, x0):
    hurst = 0.3
    t = np.linspace(0.0, 1.0, 13)
    rng = np.random.default_rng(4)
    obs = [Observation(t[4], rng.normal(size=(K, 3)), 0.1), Observation(t[12], rng.normal(size=(K, 3)))]
    law = condition(registry.create("process", "fbm", hurst=hurst), x0, t, LAM, obs).law
    tau = t - t[0]
    h2 = 2 * hurst
    base = 0.5 * (tau[:, None] ** h2 + tau[None, :] ** h2 - np.abs(tau[:, None] - tau[None, :]) ** h2)
    idx = np.array([4, 12])
    for k in range(K):
        for c in range(3):
            y = np.array([obs[0].coefficients[k, c], obs[1].coefficients[k, c]])
            # the start is known exactly: condition the other times only
            sub = np.arange(1, len(t))
            rest, m, cc = _dense_conditional(
                np.full(len(sub), x0[k, c]), LAM[k] * base[1:, 1:], idx - 1, y, np.array([0.1, 0.0])
            )
            np.testing.assert_allclose(law.mean[sub[rest], k, c], m, atol=1e-10)
            np.testing.assert_allclose(law.covariance[k][np.ix_(sub[rest], sub[rest])], cc, atol=1e-10)


def test_samples_follow_conditioned_law_and_hit_exact_observations(registry, x0):
    t = np.linspace(0.0, 1.0, 11)
    rng = np.random.default_rng(5)
    obs = [Observation(0.3, rng.normal(size=(K, 3))), Observation(0.8, rng.normal(size=(K, 3)), 0.2)]
    proc = registry.create("process", "ou", theta=2.0, sigma=1.0)
    cond = condition(proc, x0, t, LAM, obs)
    n = 4000
    paths = simulate_conditioned(proc, x0, t, LAM, cond, path_generators(7, n))
    assert np.array_equal(paths[:, 3], np.broadcast_to(obs[0].coefficients, (n, K, 3)))
    assert np.array_equal(paths[:, 0], np.broadcast_to(x0, (n, K, 3)))
    law = cond.law
    free = law.variance > 0  # (T+1, K)
    sd = np.sqrt(law.variance)[:, :, None]
    z = (paths.mean(axis=0) - law.mean) / np.where(sd > 0, sd / np.sqrt(n), 1.0)
    assert np.max(np.abs(z[free])) < 4.5
    var = paths.var(axis=0, ddof=1)
    rel = (var / np.where(law.variance[:, :, None] > 0, law.variance[:, :, None], 1.0) - 1) / np.sqrt(2 / (n - 1))
    assert np.max(np.abs(rel[free])) < 4.5
    # a path is the same alone as in a batch
    one = simulate_conditioned(proc, x0, t, LAM, cond, path_generators(7, 1, start=5))
    np.testing.assert_array_equal(one[0], paths[5])


def test_noisy_observation_intervals_are_calibrated(registry, x0):
    """Truths drawn from the process, observed with noise: the 95 % posterior intervals cover them."""
    t = np.linspace(0.0, 1.0, 11)
    proc = registry.create("process", "brownian")
    tau = 0.3
    n = 300
    truths = proc.simulate_paths(x0, t, LAM, path_generators(11, n))
    rng = np.random.default_rng(12)
    hits, total = 0, 0
    for p in range(n):
        y = truths[p, 6] + tau * rng.standard_normal((K, 3))
        law = condition(proc, x0, t, LAM, [Observation(0.6, y, tau)]).law
        half = 1.959964 * np.sqrt(law.variance[6])[:, None]
        inside = np.abs(truths[p, 6] - law.mean[6]) <= half  # independent over coefficients and coordinates
        hits += int(inside.sum())
        total += inside.size
    rate = hits / total
    assert abs(rate - 0.95) < 3 * np.sqrt(0.95 * 0.05 / total)


def test_no_gaussian_law_refused(registry, x0):
    proc = registry.create("process", "ito", drift=lambda t, x: -x)
    with pytest.raises(InputError, match="declares no Gaussian law"):
        condition(proc, x0, np.linspace(0, 1, 5), LAM, [Observation(0.5, x0)])


@pytest.mark.parametrize(
    "obs, match",
    [
        ([Observation(1.5, np.zeros((K, 3)))], "outside the run's times"),
        ([Observation(0.33, np.zeros((K, 3)))], "not a time of the run's grid"),
        ([Observation(0.5, np.zeros((K, 3))), Observation(0.5, np.ones((K, 3)), 0.1)], "two observations at t=0.5"),
        ([Observation(0.0, np.ones((K, 3)))], "conflict with the process"),
        ([Observation(0.5, np.zeros((K, 2)))], "shape"),
        ([Observation(0.5, np.zeros((K, 3)), -1.0)], "noise"),
        ([], "no observations"),
    ],
)
def test_bad_observations_refused(registry, obs, match):
    with pytest.raises(InputError, match=match) as err:
        condition(registry.create("process", "brownian"), np.zeros((K, 3)), np.linspace(0, 1, 5), LAM, obs)
    assert "\n" not in str(err.value)


def test_conflicting_bridge_end_refused(registry):
    y = np.ones((K, 3))
    proc = registry.create("process", "bridge", target=y)
    with pytest.raises(InputError, match="conflict"):
        condition(proc, np.zeros((K, 3)), np.linspace(0, 1, 5), LAM, [Observation(1.0, 2 * y)])
    law = condition(proc, np.zeros((K, 3)), np.linspace(0, 1, 5), LAM, [Observation(1.0, y)]).law  # agrees: kept
    np.testing.assert_array_equal(law.mean[-1], y)


@pytest.fixture(scope="module")
def simulator():
    return Simulator.from_config(
        {"basis": {"name": "spherical-harmonics", "max_degree": 3}, "process": {"name": "ou", "theta": 1.0}}
    )


def test_run_conditioned_on_meshes(simulator, tmp_path):
    from stochshape.shapes import builtin

    v, f = builtin("blob")
    later = simulator.run(v, f, steps=10, seed=1)
    target = later.vertices[5]
    traj = run_conditioned(simulator, v, f, steps=10, seed=2, n_paths=3, conditions=[Condition(target, 0.5)])
    # the observed frame is the observed shape encoded in the run's basis: the same in every path
    assert np.array_equal(traj.paths[0, 5], traj.paths[2, 5])
    np.testing.assert_allclose(traj.paths[0, 5], traj.conditioned.mean[5], atol=0)
    assert traj.config["condition"][0]["time"] == 0.5
    summary = conditioned_summary(traj)
    assert summary["sd_vertices"].shape == (11, len(v))
    assert np.all(summary["sd_vertices"][5] < 1e-12) and np.all(summary["sd_vertices"][8] > 0)
    save_conditioned(traj, tmp_path / "run")
    from stochshape import load

    np.testing.assert_allclose(load(tmp_path / "run").conditioned["mean_coefficients"], traj.conditioned.mean)


def test_run_conditioned_refusals(simulator):
    from stochshape.shapes import builtin

    v, f = builtin("blob")
    sv, sf = builtin("sphere")
    with pytest.raises(InputError, match="connectivity"):
        run_conditioned(simulator, v, f, steps=4, conditions=[Condition(sv[: len(sv) // 2], 0.5)])
    with pytest.raises(InputError, match="connectivity"):
        run_conditioned(simulator, v, f, steps=4, conditions=["builtin:torus@0.5"])
    with pytest.raises(Exception, match="MESH@TIME"):
        run_conditioned(simulator, v, f, steps=4, conditions=["meshes/x.obj"])
    assert Condition.parse("a/b.obj@0.5~0.01") == Condition("a/b.obj", 0.5, 0.01)
    assert Condition.parse("builtin:blob@1") == Condition("builtin:blob", 1.0, 0.0)
