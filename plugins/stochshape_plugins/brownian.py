"""Brownian motion on the coefficients: the Q-Wiener process."""

from __future__ import annotations

import numpy as np

from stochshape import GaussianLaw, Process, Transition, hookimpl
from stochshape.law import PathStatistics


class BrownianMotion(Process):
    """The Q-Wiener process ``X_t = sum_k sqrt(lambda_k) B_k(t) e_k``, sampled exactly.

    Each coordinate of coefficient ``k`` moves by independent Gaussian increments
    ``sqrt(lambda_k) * N(0, t_{i+1} - t_i)`` (variance ``dt``, not ``sqrt(dt)`` as the
    paper's text misprints it), on any increasing grid. Law:
    ``x_k(t) ~ N(x_k(t_0), lambda_k (t - t_0))`` with independent increments, so
    ``Cov(x_k(s), x_k(t)) = lambda_k (min(s, t) - t_0)``.

    Transition (:meth:`transition`, for trees): ``x_k(t) = x_k(s) + sqrt(lambda_k (t - s)) z``.

    Cost: one normal draw per coefficient, coordinate and step; ``O(T K)``.

    Likelihood (:meth:`path_statistics`): the increments are independent
    ``N(0, lambda_k dt_i)`` on any grid, so the statistics are sums over the steps,
    ``O(P T K)`` with no matrix.
    """

    name = "brownian"
    state_independent = True

    def drive(self, x0, times, eigenvalues, noise):
        scale = np.sqrt(np.diff(times))[:, None, None] * np.sqrt(eigenvalues)[None, :, None]  # (T, K, 1)
        paths = np.empty((noise.shape[0], len(times), *x0.shape))
        paths[:, 0] = x0
        np.cumsum(noise * scale, axis=1, out=paths[:, 1:])
        paths[:, 1:] += x0
        return paths

    def time_covariance(self, times):
        t = np.asarray(times, dtype=np.float64) - times[0]
        return np.minimum.outer(t, t)

    def law(self, x0, times, eigenvalues):
        x0 = np.asarray(x0, dtype=np.float64)
        mean = np.broadcast_to(x0, (len(times), *x0.shape)).copy()
        cov = np.asarray(eigenvalues, dtype=np.float64)[:, None, None] * self.time_covariance(times)[None]
        return GaussianLaw(mean=mean, covariance=cov)

    def transition(self, x0, start, end, eigenvalues):
        # x(end) = x(start) + sqrt(lambda_k (end - start)) z
        E, K = len(start), len(eigenvalues)
        dt = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
        return Transition(offset=np.zeros((E, K, 3)), gain=np.ones((E, K)),
                          variance=dt[:, None] * np.asarray(eigenvalues, dtype=np.float64)[None, :])

    def path_statistics(self, paths, times):
        dt = np.diff(times)
        d = np.diff(paths, axis=1)
        P, T = d.shape[:2]
        quad = np.einsum("ptkc,t->k", d * d, 1.0 / dt)
        return PathStatistics(quad=quad, logdet=3 * P * float(np.sum(np.log(dt))), count=3 * P * T)


@hookimpl
def register_processes():
    return [BrownianMotion]
