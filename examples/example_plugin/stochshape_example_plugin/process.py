"""``example-scaled-brownian``: Brownian motion run on the clock ``(t - t_0)^exponent``.

``x_k(t) = x_k(t_0) + sigma sqrt(lambda_k) B(tau(t))`` with ``tau(t) = (t - t_0)^exponent``:
a Gaussian process with independent increments whose variance grows like a power of the
elapsed time (scaled Brownian motion: sub-diffusive for ``exponent < 1``, super-diffusive
above). Its law,

``Cov(x_k(s), x_k(t)) = sigma^2 lambda_k tau(min(s, t))``,

is what fitting uses: ``exponent`` is estimable and ``sigma`` is the amplitude, so
``stochshape.inference.fit`` estimates both from observed paths with no change to the core.
"""

from __future__ import annotations

import numpy as np

from stochshape.plugin import (
    Estimable,
    GaussianLaw,
    InputError,
    PathStatistics,
    Process,
    real_parameter,
)


class ScaledBrownian(Process):
    """Brownian motion on the clock ``tau(t) = (t - t_0)^exponent``, sampled exactly.

    Increments are independent, ``N(0, sigma^2 lambda_k (tau(t_{i+1}) - tau(t_i)))``, on
    any increasing grid; ``exponent = 1`` is the ``brownian`` process times ``sigma``.

    Parameters
    ----------
    exponent : positive power of the elapsed time in the variance.
    sigma : positive amplitude; its square multiplies every eigenvalue.
    """

    name = "example-scaled-brownian"
    state_independent = True
    amplitude = "sigma"
    check_params = ({}, {"exponent": 0.5, "sigma": 2.0}, {"exponent": 1.8})
    invalid_params = ({"exponent": 0.0}, {"exponent": -1.0}, {"sigma": 0.0}, {"sigma": "1"})

    def __init__(self, *, exponent: float = 1.0, sigma: float = 1.0) -> None:
        real_parameter(exponent, "exponent", low=0.0, low_open=True)
        real_parameter(sigma, "sigma", low=0.0, low_open=True)
        self.exponent = exponent
        self.sigma = sigma

    def clock(self, times: np.ndarray) -> np.ndarray:
        """``tau(t_i) = (t_i - t_0)^exponent`` on the grid, ``(T+1,)``."""
        t = np.asarray(times, dtype=np.float64)
        return (t - t[0]) ** self.exponent

    def check_times(self, times: np.ndarray) -> None:
        steps = np.diff(self.clock(times))
        if not np.all(steps > 0):
            raise InputError(
                f"the clock (t - t0)^{self.exponent} does not increase on every step of these times; "
                "use fewer, wider time steps or an exponent nearer 1"
            )

    def drive(self, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray, noise: np.ndarray) -> np.ndarray:
        dtau = np.diff(self.clock(times))
        scale = self.sigma * np.sqrt(dtau)[:, None, None] * np.sqrt(eigenvalues)[None, :, None]  # (T, K, 1)
        paths = np.empty((noise.shape[0], len(times), *x0.shape))
        paths[:, 0] = x0
        np.cumsum(noise * scale, axis=1, out=paths[:, 1:])
        paths[:, 1:] += x0
        return paths

    def time_covariance(self, times: np.ndarray) -> np.ndarray:
        tau = self.clock(times)
        return np.minimum.outer(tau, tau)

    def law(self, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray) -> GaussianLaw:
        x0 = np.asarray(x0, dtype=np.float64)
        mean = np.broadcast_to(x0, (len(times), *x0.shape)).copy()
        lam = self.sigma**2 * np.asarray(eigenvalues, dtype=np.float64)
        return GaussianLaw(mean=mean, covariance=lam[:, None, None] * self.time_covariance(times)[None])

    def estimable(self, times: np.ndarray) -> tuple[Estimable, ...]:
        return (Estimable("exponent", "log", 0.05, 20.0, note="the variance barely grows with time"),)

    def path_statistics(self, paths: np.ndarray, times: np.ndarray) -> PathStatistics:
        # independent increments: sums over the steps, O(P T K), no matrix
        dtau = np.diff(self.clock(times))
        d = np.diff(paths, axis=1)
        P, T = d.shape[:2]
        quad = np.einsum("ptkc,t->k", d * d, 1.0 / dtau)
        return PathStatistics(quad=quad, logdet=3 * P * float(np.sum(np.log(dtau))), count=3 * P * T)
