"""An example third-party stochshape plugin: one component of three kinds.

* ``example-low-harmonics`` (:class:`LowHarmonics`): a basis, the real spherical
  harmonics of degree at most 3 written out as polynomials;
* ``example-exponential`` (:class:`Exponential`): a covariance,
  ``lambda_k = scale * exp(-rate * (f_k - 1))``, whose samples are smooth;
* ``example-scaled-brownian`` (:class:`ScaledBrownian`): a process, Brownian motion on
  the clock ``(t - t_0)^exponent``, with its Gaussian law, so it can be fitted.

Everything it uses from stochshape comes from the plugin SDK, ``stochshape.plugin``.
Install it (``pip install examples/example_plugin``) and the three appear in
``stochshape plugins``; check each with ``stochshape.plugin.check_component``.
"""

from __future__ import annotations

from stochshape.plugin import hookimpl

from .basis import LowHarmonics
from .covariance import Exponential
from .process import ScaledBrownian

__all__ = ["Exponential", "LowHarmonics", "ScaledBrownian"]


@hookimpl
def register_bases():
    return [LowHarmonics]


@hookimpl
def register_covariances():
    return [Exponential]


@hookimpl
def register_processes():
    return [ScaledBrownian]
