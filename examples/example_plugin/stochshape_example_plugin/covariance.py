"""``example-exponential``: a covariance whose eigenvalues decay faster than any power."""

from __future__ import annotations

import math

import numpy as np

from stochshape.plugin import Basis, Covariance, real_parameter


class Exponential(Covariance):
    """``lambda_k = scale * exp(-rate * (f_k - 1))`` with ``f_k`` the basis' frequencies.

    The decay is faster than any power, so the samples are as smooth as the basis allows:
    the regularity is infinite, capped by the basis' smoothness.

    Parameters
    ----------
    rate : positive decay rate per unit of frequency.
    scale : positive eigenvalue of the constant element (``f = 1``).
    """

    name = "example-exponential"
    check_params = ({}, {"rate": 0.1, "scale": 2.0})
    invalid_params = ({"rate": 0.0}, {"scale": -1.0})

    def __init__(self, *, rate: float = 0.5, scale: float = 1.0) -> None:
        real_parameter(rate, "rate", low=0.0, low_open=True)
        real_parameter(scale, "scale", low=0.0, low_open=True)
        self.rate = rate
        self.scale = scale

    def eigenvalues(self, basis: Basis) -> np.ndarray:
        f = np.asarray(basis.frequencies, dtype=np.float64)
        return self.scale * np.exp(-self.rate * (f - 1.0))

    def regularity(self, basis: Basis | None = None) -> float:
        return math.inf if basis is None else float(basis.smoothness)
