"""The Ornstein–Uhlenbeck process on the coefficients, sampled with its exact transition."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from stochshape import GaussianLaw, Process, hookimpl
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
        :mod:`stochshape_plugins.shape_targets`).
    stationary : bool
        Start from the stationary law around ``m`` instead of at ``x0`` (see above).

    Notes
    -----
    Cost: one normal draw per coefficient, coordinate and step, and a recursion over the
    ``T`` steps, each vectorised over all paths and coefficients; ``O(P T K)``.
    The paper (its section 4.3) writes the OU drift as ``b(t, x) = x``; the mean-reverting
    form here, with ``m`` the sphere, is the process its figure shows.
    """

    name = "ou"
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
        check_shape(mean, "mean")
        bool_parameter(stationary, "stationary")
        self.theta = theta
        self.sigma = sigma
        self.mean = mean
        self.stationary = stationary
        self._mean = mean  # resolved by bind()

    def bind(self, reference: Reference) -> OrnsteinUhlenbeck:
        bound = copy.copy(self)
        bound._mean = bind_shape(self.mean, "mean", reference)
        return bound

    def noise_shape(self, times, size):
        return (len(times) - (0 if self.stationary else 1), size, 3)

    def validate(self, x0, times, eigenvalues):
        lam, x, t = super().validate(x0, times, eigenvalues)
        shape_coefficients(self._mean, "mean", x)
        return lam, x, t

    def mean_coefficients(self, x0: np.ndarray) -> np.ndarray:
        """The coefficients ``m (K, 3)`` relaxed to, for a path starting at ``x0 (K, 3)``."""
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

    def law(self, x0, times, eigenvalues):
        theta, sigma = float(self.theta), float(self.sigma)
        x0 = np.asarray(x0, dtype=np.float64)
        lam = np.asarray(eigenvalues, dtype=np.float64)
        m = self.mean_coefficients(x0)
        tau = np.asarray(times, dtype=np.float64) - times[0]
        lag = np.exp(-theta * np.abs(tau[:, None] - tau[None, :]))
        if self.stationary:
            mean = np.broadcast_to(m, (len(tau), *m.shape)).copy()
            base = lag / (2.0 * theta)
        else:
            mean = m + (x0 - m) * np.exp(-theta * tau)[:, None, None]
            mean[0] = x0
            base = lag * (-np.expm1(-2.0 * theta * np.minimum.outer(tau, tau)) / (2.0 * theta))
        return GaussianLaw(mean=mean, covariance=sigma**2 * lam[:, None, None] * base[None])


@hookimpl
def register_processes():
    return [OrnsteinUhlenbeck]
