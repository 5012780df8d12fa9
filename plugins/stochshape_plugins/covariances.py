"""Spectral covariances: eigenvalues as a function of each basis element's frequency.

Every law here depends on the basis only through its degree-equivalent frequencies
``f_k`` (``l + 1`` for spherical harmonics of degree ``l``), so the same law gives the same
Sobolev regularity in any basis. With ``~F^2`` elements below frequency ``F``, the series
``sum_k lambda_k f_k^(2 nu)`` of a law ``lambda ~ f^(-p)`` converges for ``nu < p/2 - 1``:
that supremum is what :meth:`~stochshape.Covariance.regularity` reports (capped by the
basis' own smoothness). See the paper's section 3 for the role of the decay.
"""

from __future__ import annotations

import abc
import math

import numpy as np

from stochshape import Basis, Covariance, hookimpl
from stochshape.validation import real_parameter


class SpectralCovariance(Covariance):
    """``lambda_k = scale * law(f_k)``; subclasses give :meth:`law` and :meth:`decay`."""

    def _check_scale(self, scale) -> None:
        real_parameter(scale, "scale", low=0.0, low_open=True)

    @abc.abstractmethod
    def law(self, frequencies: np.ndarray) -> np.ndarray:
        """Eigenvalue for each frequency, before ``scale``."""

    @abc.abstractmethod
    def decay(self) -> float:
        """The exponent ``p`` of the asymptotic law ``lambda ~ f^(-p)``."""

    def eigenvalues(self, basis: Basis) -> np.ndarray:
        return self.scale * self.law(np.asarray(basis.frequencies, dtype=np.float64))

    def regularity(self, basis: Basis | None = None) -> float:
        nu = self.decay() / 2.0 - 1.0
        return nu if basis is None else min(nu, basis.smoothness)


class Identity(SpectralCovariance):
    """The truncated identity, ``lambda_k = scale``: no decay.

    Untruncated it is not trace class (regularity ``-1``): how rough a sample is depends
    on the truncation alone (the paper's first and last rows of its sphere figure).
    """

    name = "identity"
    invalid_params = ({"scale": 0.0}, {"scale": -1.0}, {"scale": float("nan")})

    def __init__(self, *, scale: float = 1.0) -> None:
        self._check_scale(scale)
        self.scale = scale

    def law(self, frequencies):
        return np.ones_like(frequencies)

    def decay(self):
        return 0.0


class PowerLaw(SpectralCovariance):
    """``lambda_k = scale * f_k^(-alpha)``; for harmonics ``(l + 1)^(-alpha)``. Regularity ``alpha/2 - 1``."""

    name = "power-law"
    check_params = ({}, {"alpha": 1.0, "scale": 0.5})
    invalid_params = ({"alpha": -1.0}, {"alpha": "2"}, {"scale": 0.0})

    def __init__(self, *, alpha: float = 4.0, scale: float = 1.0) -> None:
        real_parameter(alpha, "alpha", low=0.0)
        self._check_scale(scale)
        self.alpha = alpha
        self.scale = scale

    def law(self, frequencies):
        return frequencies ** (-float(self.alpha))

    def decay(self):
        return float(self.alpha)


class Bessel(SpectralCovariance):
    """The Bessel potential ``(1 - Delta)^(-s)``: ``lambda_k = scale * (1 + l(l+1))^(-s)``.

    ``l(l+1)`` is the eigenvalue of ``-Delta`` on degree-``l`` harmonics, written with the
    frequency ``f = l + 1`` as ``f (f - 1)``. Decays like ``f^(-2s)``: regularity ``s - 1``.
    The paper's mesh figures use ``s = 1``.
    """

    name = "bessel"
    check_params = ({}, {"s": 1.0})
    invalid_params = ({"s": -0.5}, {"scale": -2.0})

    def __init__(self, *, s: float = 2.0, scale: float = 1.0) -> None:
        real_parameter(s, "s", low=0.0)
        self._check_scale(scale)
        self.s = s
        self.scale = scale

    def law(self, frequencies):
        return (1.0 + frequencies * (frequencies - 1.0)) ** (-float(self.s))

    def decay(self):
        return 2.0 * float(self.s)


class Sobolev(SpectralCovariance):
    """The paper's map of ``L^2`` into ``H^nu``: coefficients scaled by ``(l+1)^(-nu)``.

    ``lambda_k = scale * f_k^(-2 nu)`` (the square of the coefficient scaling). A white
    noise mapped this way has regularity ``nu - 1``, one less than ``nu`` because the
    noise itself is not in ``L^2``.
    """

    name = "sobolev"
    check_params = ({}, {"nu": 3.0, "scale": 2.0})
    invalid_params = ({"nu": -1.0}, {"nu": math.inf})

    def __init__(self, *, nu: float = 2.0, scale: float = 1.0) -> None:
        real_parameter(nu, "nu", low=0.0)
        self._check_scale(scale)
        self.nu = nu
        self.scale = scale

    def law(self, frequencies):
        return frequencies ** (-2.0 * float(self.nu))

    def decay(self):
        return 2.0 * float(self.nu)


@hookimpl
def register_covariances():
    return [Identity, PowerLaw, Bessel, Sobolev]
