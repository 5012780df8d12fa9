"""Contract checks of :class:`~stochshape.process.Process` implementations.

Processes that declare their exact law (:meth:`~stochshape.process.Process.law`) are
sampled and tested against it: means and time covariances with tolerances of five
standard errors at the sample size, and a Kolmogorov–Smirnov test of the samples
whitened by the law's covariance.
"""

from __future__ import annotations

import numpy as np
import scipy.stats

from ..errors import InputError
from ..law import transitions_from_law
from ..process import Process
from ..random import path_generators
from .skips import CheckSkipped, applies_when

#: Eigenvalues and grids the process checks run on.
EIGENVALUES = np.array([1.0, 0.3, 0.05])
UNEVEN_TIMES = np.array([0.0, 0.1, 0.15, 0.4, 0.5, 0.9, 1.0])
EVEN_TIMES = np.linspace(0.0, 1.2, 7)
#: Paths sampled for the law check (times 3 coordinates).
LAW_PATHS = 2000
#: Intervals of the transition check: from a known start, between random times, of length zero.
TRANSITION_STARTS = np.array([0.0, 0.0, 0.1, 0.35, 0.35, 0.9])
TRANSITION_ENDS = np.array([0.2, 1.0, 0.4, 0.35, 1.3, 1.0])
#: Standard errors allowed on each moment, and the KS p-value floor.
Z_MAX = 5.0
KS_P_MIN = 1e-4


def _grid(proc) -> np.ndarray:
    """The uneven test grid, or an even one for processes that need it."""
    try:
        proc.check_times(UNEVEN_TIMES)
    except InputError:
        return EVEN_TIMES
    return UNEVEN_TIMES


def _x0() -> np.ndarray:
    return np.random.default_rng(11).standard_normal((EIGENVALUES.size, 3))


def _random_start(proc, t) -> bool:
    law = proc.law(_x0(), t, EIGENVALUES)
    return law is not None and bool(np.any(law.covariance[:, 0, 0] > 0))


def check_paths_shape_and_start(cls, params) -> None:
    """Output ``(T+1, K, 3)`` (and ``(P, T+1, K, 3)``), finite, starting exactly at ``x0``."""
    proc = cls(**params)
    t = _grid(proc)
    x0 = _x0()
    path = proc.simulate(x0, t, EIGENVALUES, 0)
    assert path.shape == (len(t), EIGENVALUES.size, 3), f"simulate() returned shape {path.shape}"
    assert np.all(np.isfinite(path)), "simulate() returned non-finite values"
    paths = proc.simulate_paths(x0, t, EIGENVALUES, path_generators(0, 4))
    assert paths.shape == (4, len(t), EIGENVALUES.size, 3), f"simulate_paths() returned shape {paths.shape}"
    if not _random_start(proc, t):
        assert np.array_equal(path[0], x0), "x(t0) differs from x0"
        assert np.array_equal(paths[:, 0], np.broadcast_to(x0, paths[:, 0].shape)), "x(t0) differs from x0"


def check_reproducible(cls, params) -> None:
    """Same seed, same path; another seed, another path; path i is the same in any batch."""
    proc = cls(**params)
    t = _grid(proc)
    x0 = _x0()
    a = proc.simulate(x0, t, EIGENVALUES, 5)
    assert np.array_equal(a, proc.simulate(x0, t, EIGENVALUES, 5)), "the same seed gave different paths"
    assert not np.array_equal(a, proc.simulate(x0, t, EIGENVALUES, 6)), "different seeds gave the same path"
    batch = proc.simulate_paths(x0, t, EIGENVALUES, path_generators(5, 6))
    alone = proc.simulate_paths(x0, t, EIGENVALUES, path_generators(5, 1, start=4))
    assert np.array_equal(batch[4], alone[0]), "path 4 differs between a batch of 6 and a run alone"
    assert np.array_equal(batch[0], a), "simulate(seed) differs from path 0 of simulate_paths(seed)"


def _declared_law(cls, params):
    """``(process, times, x0, law)`` on the kit's grid, or :class:`CheckSkipped` when no law is declared."""
    reason = _no_law(cls, params)
    if reason:
        raise CheckSkipped(reason)
    proc = cls(**params)
    t = _grid(proc)
    x0 = _x0()
    return proc, t, x0, proc.law(x0, t, EIGENVALUES)


def _no_law(cls, params) -> str | None:
    proc = cls(**params)
    if proc.law(_x0(), _grid(proc), EIGENVALUES) is None:
        return f"process {cls.name!r} declares no exact law (law() returns None)"
    return None


@applies_when(_no_law)
def check_exact_law(cls, params) -> None:
    """Samples agree with the declared Gaussian law (moments within 5 standard errors; KS)."""
    proc, t, x0, law = _declared_law(cls, params)
    T1, K = len(t), EIGENVALUES.size
    assert law.mean.shape == (T1, K, 3) and law.covariance.shape == (K, T1, T1), "law() shapes"
    paths = proc.simulate_paths(x0, t, EIGENVALUES, path_generators(2024, LAW_PATHS))
    n = LAW_PATHS
    resid = paths - law.mean  # (n, T+1, K, 3)
    var = np.einsum("kii->ki", law.covariance)  # (K, T+1)
    se_mean = np.sqrt(var.T[:, :, None] / n)
    worst = np.abs(resid.mean(axis=0)) - Z_MAX * se_mean
    assert np.all(worst <= 1e-12), f"sample mean off the law's by more than {Z_MAX} standard errors"
    samples = resid.transpose(2, 0, 3, 1).reshape(K, n * 3, T1)  # coordinates pooled: 3n samples
    for k in range(K):
        cov = law.covariance[k]
        emp = samples[k].T @ samples[k] / (3 * n)
        se = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / (3 * n))
        excess = np.abs(emp - cov) - Z_MAX * se
        i, j = np.unravel_index(np.argmax(excess), excess.shape)
        assert excess[i, j] <= 1e-12, (
            f"coefficient {k}: sample Cov(x(t{i}), x(t{j})) = {emp[i, j]:.5g}, law {cov[i, j]:.5g} "
            f"(more than {Z_MAX} standard errors {se[i, j]:.2g})"
        )
        random = np.diag(cov) > 1e-12 * np.diag(cov).max()
        c = cov[np.ix_(random, random)]
        z = np.linalg.solve(np.linalg.cholesky(c), samples[k][:, random].T)
        p = scipy.stats.kstest(z.ravel(), "norm").pvalue
        assert p > KS_P_MIN, f"coefficient {k}: whitened samples fail a KS test against N(0, 1) (p = {p:.2g})"
        fixed = ~random
        assert np.all(np.abs(samples[k][:, fixed]) < 1e-9), "a time the law says is deterministic varies"


@applies_when(_no_law)
def check_likelihood_matches_law(cls, params) -> None:
    """The law is linear in the eigenvalues, and the likelihood equals the law's dense density.

    Checks that ``law()`` scales its covariance with the eigenvalues and not its mean, that
    :meth:`~stochshape.Process.time_covariance` times ``a^2 lambda_k`` is the law's
    covariance, and that :meth:`~stochshape.Process.log_likelihood` (through the process's
    own :meth:`~stochshape.Process.path_statistics`, fast path or not) equals the sum of
    multivariate normal log-densities of each series on the times the law leaves random,
    to ``1e-9`` relative.
    """
    proc, t, x0, law = _declared_law(cls, params)
    double = proc.law(x0, t, 2.0 * EIGENVALUES)
    scale = np.abs(law.covariance).max()
    assert np.allclose(double.covariance, 2.0 * law.covariance, rtol=1e-12, atol=1e-14 * scale), (
        "law(): doubling the eigenvalues does not double the covariance; a fit assumes a^2 lambda_k S"
    )
    assert np.allclose(double.mean, law.mean, rtol=1e-12, atol=1e-14), "law(): the mean depends on the eigenvalues"
    a = proc.amplitude_value()
    S = proc.time_covariance(t)
    assert S is not None and S.shape == (len(t), len(t)), "time_covariance() must return (T+1, T+1)"
    expected = (a * a) * EIGENVALUES[:, None, None] * S[None]
    assert np.allclose(law.covariance, expected, rtol=1e-10, atol=1e-14 * scale), (
        "time_covariance() times a^2 lambda_k differs from law().covariance"
    )
    paths = proc.simulate_paths(x0, t, EIGENVALUES, path_generators(7, 2))
    try:
        ours = proc.log_likelihood(paths, t, EIGENVALUES)
    except InputError as exc:
        raise CheckSkipped(
            f"process {cls.name!r} with {dict(params)} has no likelihood of its own paths: {exc}"
        ) from None
    dense = 0.0
    for p in range(paths.shape[0]):
        path_law = proc.law(paths[p, 0], t, EIGENVALUES)
        for k in range(EIGENVALUES.size):
            cov = path_law.covariance[k]
            random = np.diag(cov) > 1e-12 * np.diag(cov).max()
            mvn = scipy.stats.multivariate_normal(path_law.mean[random, k, 0] * 0.0, cov[np.ix_(random, random)])
            for c in range(3):
                dense += float(mvn.logpdf(paths[p, random, k, c] - path_law.mean[random, k, c]))
    assert np.isclose(ours, dense, rtol=1e-9, atol=1e-9), (
        f"log_likelihood() = {ours:.10g} but the law's dense density is {dense:.10g}"
    )


def _transition_from_law(cls, params=None) -> str | None:
    if cls.transition is Process.transition:
        return f"process {cls.name!r} reads its transitions off its law (no closed form to check)"
    return None


@applies_when(_transition_from_law)
def check_transition_matches_law(cls, params) -> None:
    """A closed-form :meth:`~stochshape.Process.transition` is the conditional law read off ``law()``, to 1e-10.

    From a random state the gain, offset and variance are compared with those of
    :func:`~stochshape.law.transitions_from_law`; from a known start (no variance) only the
    mean it gives that start and the variance, which is all the law fixes there.
    """
    proc, _, x0, _ = _declared_law(cls, params)
    start, end = TRANSITION_STARTS, TRANSITION_ENDS
    got = proc.transition(x0, start, end, EIGENVALUES)
    read = transitions_from_law(proc, x0, start, end, EIGENVALUES)
    E, K = len(start), EIGENVALUES.size
    assert got is not None and read is not None, "transition() or law() returned None"
    ref = read[0]
    assert got.offset.shape == (E, K, 3) and got.gain.shape == got.variance.shape == (E, K), "transition() shapes"
    grid = np.unique(np.concatenate([[0.0], start, end]))
    law = proc.law(x0, grid, EIGENVALUES)
    at = np.searchsorted(grid, start)
    mu_start, mu_end = law.mean[at], law.mean[np.searchsorted(grid, end)]
    scale = 1.0 + float(np.abs(law.mean).max())
    assert np.abs(got.variance - ref.variance).max() <= 1e-10 * float(ref.variance.max()), (
        "transition() variances differ from the law's conditional variances"
    )
    given = got.offset + got.gain[..., None] * mu_start
    assert np.abs(given - mu_end).max() <= 1e-10 * scale, "transition() from the law's mean does not give its mean"
    random = law.covariance[:, at, at].T > 1e-12 * float(law.covariance.max())  # (E, K)
    assert np.abs(got.gain - ref.gain)[random].max(initial=0.0) <= 1e-10, "transition() gains differ from the law's"
    assert np.abs(got.offset - ref.offset)[random].max(initial=0.0) <= 1e-10 * scale, (
        "transition() offsets differ from the law's"
    )


def _state_dependent(cls, params=None) -> str | None:
    if not cls.state_independent:
        return f"process {cls.name!r} is not declared state_independent"
    return None


@applies_when(_state_dependent)
def check_state_independence(cls, params) -> None:
    """A process declared ``state_independent`` moves by the same amounts from any start."""
    reason = _state_dependent(cls)
    if reason:
        raise CheckSkipped(reason)
    proc = cls(**params)
    t = _grid(proc)
    x0 = _x0()
    a = proc.simulate(x0, t, EIGENVALUES, 3)
    b = proc.simulate(3.0 * x0 - 1.0, t, EIGENVALUES, 3)
    err = np.abs((a - a[0]) - (b - b[0])).max()
    assert err < 1e-12, f"state_independent, but the increments depend on the start (by {err:.3g})"


def check_bad_input(cls, params) -> None:
    """NaN start, non-increasing times and wrong eigenvalues raise InputError."""
    proc = cls(**params)
    t = _grid(proc)
    x0 = _x0()
    nan = x0.copy()
    nan[1, 2] = np.nan
    backwards = t.copy()
    backwards[[2, 3]] = backwards[[3, 2]]
    for args, what in [
        ((nan, t, EIGENVALUES), "a NaN start"),
        ((x0, backwards, EIGENVALUES), "non-increasing times"),
        ((x0, t, EIGENVALUES[:2]), "K - 1 eigenvalues"),
        ((x0, t, -EIGENVALUES), "negative eigenvalues"),
        ((x0[:, :2], t, EIGENVALUES), "a (K, 2) start"),
    ]:
        try:
            proc.simulate(*args, 0)
        except InputError as exc:
            assert str(exc)
        else:
            raise AssertionError(f"simulate() with {what} did not raise InputError")


CHECKS = (
    check_paths_shape_and_start,
    check_reproducible,
    check_exact_law,
    check_likelihood_matches_law,
    check_transition_matches_law,
    check_state_independence,
    check_bad_input,
)
