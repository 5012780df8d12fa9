"""A Brownian bridge in coefficient space: from the start shape to a target shape."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from stochshape import GaussianLaw, Process, hookimpl
from stochshape.process import Reference

from .shape_targets import bind_shape, check_shape, shape_coefficients


class BrownianBridge(Process):
    """The Q-Wiener process pinned at both ends of the grid: ``x(t_0) = x0``, ``x(t_end) = target``.

    On a grid ``t_0 < ... < t_end`` (write ``T = t_end``), each coordinate of coefficient
    ``k`` is

    ``x_k(t) = (1 - w) x0_k + w y_k + sqrt(lambda_k) (W_k(t) - w W_k(T))``,
    ``w = (t - t_0) / (T - t_0)``,

    with ``y`` the target's coefficients and ``W_k`` independent Brownian motions from
    ``t_0``: the Brownian path minus the linear interpolation of its end value, an exact
    sample of the bridge on any increasing grid. The end points are exact, bit for bit
    (``w = 0`` and ``w = 1`` there, and ``W(T) - W(T) = 0``). Law:

    * mean ``(1 - w) x0 + w y``, the straight line in coefficient space;
    * covariance ``Cov(x_k(s), x_k(t)) = lambda_k (min(s, t) - t_0) (T - max(s, t)) / (T - t_0)``,
      so the variance is ``lambda_k (t - t_0) (T - t) / (T - t_0)``, largest in the middle.

    It is the law of the Q-Wiener process (``brownian``) conditioned on reaching the
    target at ``T``, equivalently of the SDE ``dx = (y - x) / (T - t) dt + sqrt(lambda_k) dB``.

    Parameters
    ----------
    target : str or array_like
        The shape at the end of the grid: ``(K, 3)`` coefficients (array or nested
        list), ``"builtin:NAME"`` or a mesh file path (mapped by the run's
        parameterisation and encoded in its basis, :meth:`Reference.encode`),
        ``"sphere"`` (the unit sphere) or ``"start"`` (a loop back to the start shape).
        Named shapes become coefficients when the simulator binds the process.

    Notes
    -----
    Likelihood: the default of :meth:`~stochshape.Process.path_statistics`, the dense
    Gaussian density of :meth:`law` on the times between the two pinned ends (which must
    equal the start and the target), ``O(T^3)``; the bridge has no estimable parameter,
    so a fit estimates the covariance only.

    With the radial update rule every mesh is encoded as the unit sphere, so a mesh
    target equals the start; use the additive rule to bridge two meshes.
    Cost: one normal draw per coefficient, coordinate and step; ``O(P T K)``.
    """

    name = "bridge"
    check_params = ({"target": "start"},)
    invalid_params = (
        {"target": "builtin:no-such-shape"},
        {"target": [[0.0, 1.0]]},
        {"target": [[0.0, 1.0, float("inf")]]},
        {"target": ""},
        {"target": 3},
    )

    def __init__(self, *, target: str | Any) -> None:
        check_shape(target, "target")
        self.target = target
        self._target = target  # resolved by bind()

    def bind(self, reference: Reference) -> BrownianBridge:
        bound = copy.copy(self)
        bound._target = bind_shape(self.target, "target", reference)
        return bound

    def validate(self, x0, times, eigenvalues):
        lam, x, t = super().validate(x0, times, eigenvalues)
        shape_coefficients(self._target, "target", x)
        return lam, x, t

    def target_coefficients(self, x0: np.ndarray) -> np.ndarray:
        """The coefficients ``(K, 3)`` at the end of a path starting at ``x0 (K, 3)``."""
        return shape_coefficients(self._target, "target", np.asarray(x0, dtype=np.float64))

    @staticmethod
    def _weights(times: np.ndarray) -> np.ndarray:
        w = (times - times[0]) / (times[-1] - times[0])
        w[-1] = 1.0  # exactly, whatever the rounding of the division
        return w

    def drive(self, x0, times, eigenvalues, noise):
        y = self.target_coefficients(x0)
        w = self._weights(times)[:, None, None]  # (T+1, 1, 1)
        scale = np.sqrt(np.diff(times))[:, None, None] * np.sqrt(eigenvalues)[None, :, None]  # (T, K, 1)
        P = noise.shape[0]
        walk = np.empty((P, len(times), *x0.shape))
        walk[:, 0] = 0.0
        np.cumsum(noise * scale, axis=1, out=walk[:, 1:])
        walk -= w * walk[:, -1:]
        walk += (1.0 - w) * x0 + w * y
        return walk

    def time_covariance(self, times):
        t = np.asarray(times, dtype=np.float64)
        tau = t - t[0]
        span = t[-1] - t[0]
        cov_t = np.minimum.outer(tau, tau) * (span - np.maximum.outer(tau, tau)) / span
        cov_t[-1, :] = cov_t[:, -1] = 0.0
        return cov_t

    def law(self, x0, times, eigenvalues):
        x0 = np.asarray(x0, dtype=np.float64)
        y = self.target_coefficients(x0)
        t = np.asarray(times, dtype=np.float64)
        w = self._weights(t)[:, None, None]
        mean = (1.0 - w) * x0 + w * y
        cov_t = self.time_covariance(t)
        return GaussianLaw(mean=mean, covariance=np.asarray(eigenvalues, dtype=np.float64)[:, None, None] * cov_t[None])


@hookimpl
def register_processes():
    return [BrownianBridge]
