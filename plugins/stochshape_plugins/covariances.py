"""Spectral covariances: eigenvalues as a function of each basis element's frequency.

Every law here depends on the basis only through its degree-equivalent frequencies
``f_k`` (``l + 1`` for spherical harmonics of degree ``l``), so the same law gives the same
Sobolev regularity in any basis. With ``~F^2`` elements below frequency ``F``, the series
``sum_k lambda_k f_k^(2 nu)`` of a law ``lambda ~ f^(-p)`` converges for ``nu < p/2 - 1``:
that supremum is what :meth:`~stochshape.Covariance.regularity` reports (capped by the
basis' own smoothness). See the paper's section 3 for the role of the decay.

One noise level
---------------
Every family's default parameters give the same noise level as the default run's Bessel
covariance (``s = 2``, ``scale = 0.05``): the same trace ``sum_k lambda_k`` on the
default basis, spherical harmonics to degree :data:`REFERENCE_DEGREE` (256 elements).
The trace sets the expected mean-square displacement over the sphere, ``E |X_t(omega)|^2``
averaged over ``omega``, to ``3 t sum_k lambda_k / (4 pi)`` (three coordinates, an
orthonormal basis for the area measure of total ``4 pi``), so every default moves a shape
by the same root-mean-square amount at ``t = 1``: :data:`REFERENCE_RMS` (0.134) of the
shape's RMS radius. Each default ``scale`` is :func:`default_scale` of the family's law at
its default parameters; a family with other parameters keeps that ``scale`` unless given
one, so its trace, and its motion, change with them.
"""

from __future__ import annotations

import abc
import math

import numpy as np

from stochshape import Basis, Covariance, hookimpl
from stochshape.validation import real_parameter

#: The degree of the default basis (spherical harmonics) on which the noise levels agree.
REFERENCE_DEGREE = 15
#: The frequencies ``l + 1`` of that basis, each degree ``2 l + 1`` times.
_REFERENCE_FREQUENCIES = np.repeat(np.arange(1.0, REFERENCE_DEGREE + 2.0), 2 * np.arange(REFERENCE_DEGREE + 1) + 1)
#: The default Bessel covariance's scale (the default run's).
BESSEL_SCALE = 0.05
#: The trace of the default Bessel covariance, ``0.05 (1 + l(l+1))^-2``, on the default basis.
REFERENCE_TRACE = float(BESSEL_SCALE * np.sum((1.0 + _REFERENCE_FREQUENCIES * (_REFERENCE_FREQUENCIES - 1.0)) ** -2.0))
#: The expected root-mean-square displacement over the sphere at ``t = 1``, in units of the shape's size.
REFERENCE_RMS = math.sqrt(3.0 * REFERENCE_TRACE / (4.0 * math.pi))


def default_scale(law) -> float:
    """The ``scale`` that gives a law the default noise level.

    Parameters
    ----------
    law : callable
        Eigenvalue for each frequency (``f = l + 1`` for harmonics), before ``scale``.

    Returns
    -------
    float
        :data:`REFERENCE_TRACE` divided by the law's trace on the default basis, so that
        ``scale * law`` has the default Bessel covariance's trace there.
    """
    return REFERENCE_TRACE / float(np.sum(law(_REFERENCE_FREQUENCIES)))


#: The default scales of the families here (see "One noise level" above).
IDENTITY_SCALE = default_scale(np.ones_like)
POWER_LAW_SCALE = default_scale(lambda f: f**-4.0)
SOBOLEV_SCALE = default_scale(lambda f: f ** (-2.0 * 2.0))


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
    on the truncation alone (the paper's first and last rows of its sphere figure). The
    default ``scale`` (:data:`IDENTITY_SCALE`) gives the default noise level.
    """

    name = "identity"
    invalid_params = ({"scale": 0.0}, {"scale": -1.0}, {"scale": float("nan")})

    def __init__(self, *, scale: float = IDENTITY_SCALE) -> None:
        self._check_scale(scale)
        self.scale = scale

    def law(self, frequencies):
        return np.ones_like(frequencies)

    def decay(self):
        return 0.0


class PowerLaw(SpectralCovariance):
    """``lambda_k = scale * f_k^(-alpha)``; for harmonics ``(l + 1)^(-alpha)``. Regularity ``alpha/2 - 1``.

    The default ``scale`` (:data:`POWER_LAW_SCALE`) gives the default noise level at ``alpha = 4``.
    """

    name = "power-law"
    check_params = ({}, {"alpha": 1.0, "scale": 0.5})
    invalid_params = ({"alpha": -1.0}, {"alpha": "2"}, {"scale": 0.0})

    def __init__(self, *, alpha: float = 4.0, scale: float = POWER_LAW_SCALE) -> None:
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
    The paper's mesh figures use ``s = 1``. The default ``scale``, 0.05, is the default run's:
    it sets the noise level every family's default matches.
    """

    name = "bessel"
    check_params = ({}, {"s": 1.0})
    invalid_params = ({"s": -0.5}, {"scale": -2.0})

    def __init__(self, *, s: float = 2.0, scale: float = BESSEL_SCALE) -> None:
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
    noise itself is not in ``L^2``. The default ``scale`` (:data:`SOBOLEV_SCALE`) gives the
    default noise level at ``nu = 2``.
    """

    name = "sobolev"
    check_params = ({}, {"nu": 3.0, "scale": 2.0})
    invalid_params = ({"nu": -1.0}, {"nu": math.inf})

    def __init__(self, *, nu: float = 2.0, scale: float = SOBOLEV_SCALE) -> None:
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
