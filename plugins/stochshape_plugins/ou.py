"""The Ornstein–Uhlenbeck process on the coefficients, sampled with its exact transition.

References
----------
G. E. Uhlenbeck and L. S. Ornstein, "On the theory of the Brownian motion", Physical
Review 36, 823-841, 1930.
D. T. Gillespie, "Exact numerical simulation of the Ornstein-Uhlenbeck process and its
integral", Physical Review E 54(2), 2084-2091, 1996.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from stochshape import GaussianLaw, Process, Transition, hookimpl
from stochshape.errors import InputError
from stochshape.law import Estimable, PathStatistics
from stochshape.process import Reference
from stochshape.validation import bool_parameter, real_parameter

from .shape_targets import bind_shape, check_shape, shape_coefficients


class OrnsteinUhlenbeck(Process):
    """Mean reversion of every coefficient towards a shape ``m``.

    Each coordinate of coefficient ``k`` solves

    ``dx_k = -theta (x_k - m_k) dt + sigma sqrt(lambda_k) dB_k``,

    with independent Brownian motions ``B_k``. The path is sampled with the exact
    Gaussian transition over each step ``dt = t_{i+1} - t_i`` of any increasing grid
    (uneven steps included), not by Euler–Maruyama::

        x(t_{i+1}) = m + e^{-theta dt} (x(t_i) - m) + sigma sqrt(lambda_k (1 - e^{-2 theta dt}) / (2 theta)) Z_i

    Law, with ``tau = t - t_0`` and ``x(t_0) = x0``:

    * mean ``m + (x0 - m) e^{-theta tau}``;
    * covariance ``Cov(x_k(s), x_k(t)) = sigma^2 lambda_k e^{-theta |t - s|}
      (1 - e^{-2 theta min(tau_s, tau_t)}) / (2 theta)``, so the variance is
      ``sigma^2 lambda_k (1 - e^{-2 theta tau}) / (2 theta)``, tending to the stationary
      ``sigma^2 lambda_k / (2 theta)``; the relaxation time is ``1 / theta``.

    **Stationary start.** With ``stationary=True`` the path starts from the stationary
    law instead of ``x0``: ``x(t_0) ~ N(m, sigma^2 lambda_k / (2 theta))``, drawn from the
    path's own generator, so ``x(t_0) != x0`` and ``x0`` matters only through
    ``mean="start"``. The process is then stationary: mean ``m`` at every time and
    covariance ``sigma^2 lambda_k e^{-theta |t - s|} / (2 theta)``, which is what
    :meth:`law` returns. It needs one more normal draw per coefficient than the default.

    Parameters
    ----------
    theta : float > 0
        Mean-reversion rate, per unit time.
    sigma : float >= 0
        Noise scale, multiplying the covariance's ``sqrt(lambda_k)``; ``0`` gives the
        deterministic relaxation ``m + (x0 - m) e^{-theta tau}``.
    mean : str or array_like
        The shape ``m`` relaxed to: ``"start"`` (default: fluctuations around the start
        shape), ``"sphere"`` (the unit sphere: a mesh relaxes to a sphere, the paper's OU
        figure, with the additive update rule), ``"builtin:NAME"`` or a mesh file path
        (encoded in the run's basis), or ``(K, 3)`` coefficients. Named shapes become
        coefficients when the simulator binds the process (see
        :mod:`stochshape_plugins.shape_targets`). ``"free"`` is for fitting only: a
        constant per coefficient and coordinate, unknown, estimated by generalised least
        squares in :meth:`path_statistics` (a run with it raises).
    stationary : bool
        Start from the stationary law around ``m`` instead of at ``x0`` (see above).

    Notes
    -----
    Likelihood (:meth:`path_statistics`): the process is a Markov chain with the Gaussian
    transition above over each step of any grid (Uhlenbeck & Ornstein 1930; Gillespie
    1996), so the density of a path is the product of the transition densities,
    ``O(P T K)`` with no matrix; with ``stationary=True`` the stationary density of
    ``x(t_0)`` is included. A free mean enters the transitions linearly,
    ``x_{i+1} - e^{-theta dt} x_i = (1 - e^{-theta dt}) m + eps_i``, and is profiled in
    closed form for each ``theta``. The estimable parameter is ``theta`` (log scale,
    searched between ``1e-6`` per span and ``1e4`` per step); ``sigma`` is the amplitude.

    Cost: one normal draw per coefficient, coordinate and step, and a recursion over the
    ``T`` steps, each vectorised over all paths and coefficients; ``O(P T K)``.
    The paper (its section 4.3) writes the OU drift as ``b(t, x) = x``; the mean-reverting
    form here, with ``m`` the sphere, is the process its figure shows.
    """

    name = "ou"
    amplitude = "sigma"
    #: The mean keyword that a fit estimates (see ``mean``).
    FREE = "free"
    check_params = (
        {},
        {"theta": 3.0, "sigma": 0.5},
        {"theta": 0.25, "sigma": 2.0, "mean": "start"},
        {"theta": 1.5, "sigma": 0.7, "stationary": True},
    )
    invalid_params = (
        {"theta": 0.0},
        {"theta": -1.0},
        {"theta": float("inf")},
        {"sigma": -0.1},
        {"sigma": float("nan")},
        {"mean": "builtin:no-such-shape"},
        {"mean": [[1.0, 2.0]]},
        {"mean": [[0.0, 0.0, float("nan")]]},
        {"stationary": "yes"},
    )

    def __init__(
        self,
        *,
        theta: float = 1.0,
        sigma: float = 1.0,
        mean: str | Any = "start",
        stationary: bool = False,
    ) -> None:
        real_parameter(theta, "theta", low=0.0, low_open=True)
        real_parameter(sigma, "sigma", low=0.0)
        if not (isinstance(mean, str) and mean == self.FREE):
            check_shape(mean, "mean")
        bool_parameter(stationary, "stationary")
        self.theta = theta
        self.sigma = sigma
        self.mean = mean
        self.stationary = stationary
        self._mean = mean  # resolved by bind()

    @property
    def free_mean(self) -> bool:
        """Whether the mean is unknown and estimated by a fit (``mean="free"``)."""
        return isinstance(self.mean, str) and self.mean == self.FREE

    def bind(self, reference: Reference) -> OrnsteinUhlenbeck:
        bound = copy.copy(self)
        if not self.free_mean:
            bound._mean = bind_shape(self.mean, "mean", reference)
        return bound

    def noise_shape(self, times, size):
        return (len(times) - (0 if self.stationary else 1), size, 3)

    def validate(self, x0, times, eigenvalues):
        lam, x, t = super().validate(x0, times, eigenvalues)
        self.mean_coefficients(x)
        return lam, x, t

    def mean_coefficients(self, x0: np.ndarray) -> np.ndarray:
        """The coefficients ``m (K, 3)`` relaxed to, for a path starting at ``x0 (K, 3)``."""
        if self.free_mean:
            raise InputError(
                "mean='free' is unknown and only a fit estimates it: give 'start', 'sphere', a shape or (K, 3) "
                "coefficients to run or to evaluate the law"
            )
        return shape_coefficients(self._mean, "mean", np.asarray(x0, dtype=np.float64))

    def drive(self, x0, times, eigenvalues, noise):
        theta, sigma = float(self.theta), float(self.sigma)
        m = self.mean_coefficients(x0)
        dt = np.diff(times)
        decay = np.exp(-theta * dt)  # (T,)
        step_sd = sigma * np.sqrt(-np.expm1(-2.0 * theta * dt) / (2.0 * theta))  # (T,)
        root = np.sqrt(eigenvalues)[:, None]  # (K, 1)
        P, T = noise.shape[0], len(dt)
        y = np.empty((P, T + 1, *x0.shape))  # deviation x - m
        if self.stationary:
            y[:, 0] = (sigma * np.sqrt(0.5 / theta)) * root * noise[:, 0]
            draws = noise[:, 1:]
        else:
            y[:, 0] = x0 - m
            draws = noise
        for i in range(T):
            np.multiply(y[:, i], decay[i], out=y[:, i + 1])
            y[:, i + 1] += (step_sd[i] * root) * draws[:, i]
        y += m
        if not self.stationary:
            y[:, 0] = x0  # exactly, not (x0 - m) + m
        return y

    def time_covariance(self, times):
        theta = float(self.theta)
        tau = np.asarray(times, dtype=np.float64) - times[0]
        lag = np.exp(-theta * np.abs(tau[:, None] - tau[None, :]))
        if self.stationary:
            return lag / (2.0 * theta)
        return lag * (-np.expm1(-2.0 * theta * np.minimum.outer(tau, tau)) / (2.0 * theta))

    def law(self, x0, times, eigenvalues):
        theta, sigma = float(self.theta), float(self.sigma)
        x0 = np.asarray(x0, dtype=np.float64)
        lam = np.asarray(eigenvalues, dtype=np.float64)
        m = self.mean_coefficients(x0)
        tau = np.asarray(times, dtype=np.float64) - times[0]
        if self.stationary:
            mean = np.broadcast_to(m, (len(tau), *m.shape)).copy()
        else:
            mean = m + (x0 - m) * np.exp(-theta * tau)[:, None, None]
            mean[0] = x0
        base = self.time_covariance(times)
        return GaussianLaw(mean=mean, covariance=sigma**2 * lam[:, None, None] * base[None])

    # -- likelihood ----------------------------------------------------------------------

    def estimable(self, times):
        t = np.asarray(times, dtype=np.float64)
        span = float(t[-1] - t[0])
        return (
            Estimable(
                "theta",
                "log",
                1e-6 / span,
                1e4 / float(np.diff(t).min()),
                note="the data look like Brownian motion (no mean reversion)",
            ),
        )

    def _over(self, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Over intervals ``dt``: the decay ``e^{-theta dt}``, unit variance ``(1 - e^{-2 theta dt}) / (2 theta)``."""
        theta = float(self.theta)
        return np.exp(-theta * dt), -np.expm1(-2.0 * theta * dt) / (2.0 * theta)

    def transition(self, x0, start, end, eigenvalues):
        # x(end) = m + e^{-theta dt} (x(start) - m) + sigma sqrt(lambda_k w) z, stationary or not
        dt = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
        m = self.mean_coefficients(x0)
        a, w = self._over(dt)
        lam = np.asarray(eigenvalues, dtype=np.float64)
        return Transition(offset=-np.expm1(-float(self.theta) * dt)[:, None, None] * m[None],
                          gain=np.repeat(a[:, None], lam.size, axis=1),
                          variance=float(self.sigma) ** 2 * w[:, None] * lam[None, :])

    def path_statistics(self, paths, times):
        theta = float(self.theta)
        a, w = self._over(np.diff(times))
        P, n_times, K, _ = paths.shape
        T = n_times - 1
        w0 = 0.5 / theta  # the stationary unit variance
        if self.stationary and isinstance(self._mean, str) and self._mean == "start":
            raise InputError(
                "a stationary OU process does not start at its mean, so mean='start' is not observed in the "
                "paths: give mean='free' (estimated), 'sphere' or (K, 3) coefficients"
            )
        count = 3 * P * (T + (1 if self.stationary else 0))
        logdet = 3 * P * (float(np.sum(np.log(w))) + (math.log(w0) if self.stationary else 0.0))
        if self.free_mean:
            y = paths[:, 1:] - a[None, :, None, None] * paths[:, :-1]  # (P, T, K, 3)
            c = -np.expm1(-theta * np.diff(times))  # 1 - a
            info = P * float(np.sum(c * c / w))
            num = np.einsum("ptkc,t->kc", y, c / w)
            if self.stationary:
                info += P / w0
                num += paths[:, 0].sum(axis=0) / w0
            m = num / info
            r = y - c[None, :, None, None] * m
            quad = np.einsum("ptkc,t->k", r * r, 1.0 / w)
            if self.stationary:
                r0 = paths[:, 0] - m
                quad += np.einsum("pkc->k", r0 * r0) / w0
            return PathStatistics(
                quad, logdet, count, mean=m, mean_information=np.full(K, info), mean_parameters=3
            )
        if isinstance(self._mean, str) and self._mean == "start":
            dev = paths - paths[:, :1]
        else:
            dev = paths - shape_coefficients(self._mean, "mean", paths[0, 0])
        r = dev[:, 1:] - a[None, :, None, None] * dev[:, :-1]
        quad = np.einsum("ptkc,t->k", r * r, 1.0 / w)
        if self.stationary:
            quad = quad + np.einsum("pkc->k", dev[:, 0] ** 2) / w0
        return PathStatistics(quad, logdet, count)

    def profiled(self, statistics):
        if not self.free_mean or statistics.mean is None:
            return self
        out = copy.copy(self)
        out.mean = out._mean = np.asarray(statistics.mean, dtype=np.float64)
        return out


@hookimpl
def register_processes():
    return [OrnsteinUhlenbeck]
