"""An example third-party stochshape plugin.

It adds one covariance, ``example-exponential``: ``lambda_k = scale * exp(-rate * (f_k - 1))``,
a law that decays faster than any power, so its samples are smooth (regularity infinite).

Install it (``pip install examples/example_plugin``) and it appears in ``stochshape
plugins``; check it with ``stochshape.testing.check_component(Exponential)``.
"""

from __future__ import annotations

import math

import numpy as np

from stochshape import Covariance, hookimpl
from stochshape.validation import real_parameter


class Exponential(Covariance):
    """``lambda_k = scale * exp(-rate * (f_k - 1))`` with ``f_k`` the basis' frequencies."""

    name = "example-exponential"
    check_params = ({}, {"rate": 0.1, "scale": 2.0})
    invalid_params = ({"rate": 0.0}, {"scale": -1.0})

    def __init__(self, *, rate: float = 0.5, scale: float = 1.0) -> None:
        real_parameter(rate, "rate", low=0.0, low_open=True)
        real_parameter(scale, "scale", low=0.0, low_open=True)
        self.rate = rate
        self.scale = scale

    def eigenvalues(self, basis):
        f = np.asarray(basis.frequencies, dtype=np.float64)
        return self.scale * np.exp(-self.rate * (f - 1.0))

    def regularity(self, basis=None):
        return math.inf if basis is None else float(basis.smoothness)


@hookimpl
def register_covariances():
    return [Exponential]
