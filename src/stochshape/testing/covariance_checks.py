"""Contract checks of :class:`~stochshape.covariance.Covariance` implementations.

A covariance is checked with the kit's reference bases (:mod:`.reference`: the levels of
spherical harmonics, and of a located HEALPix hierarchy, each at two sizes) that it
accepts (its ``check_compatible`` decides), never with the installed bases: the checks
depend on the covariance under test alone.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import IncompatibleComponentsError
from .reference import reference_bases


def _compatible_bases(cov) -> list:
    bases = []
    for basis in reference_bases():
        try:
            cov.check_compatible(basis)
        except IncompatibleComponentsError:
            continue
        bases.append(basis)
    assert bases, (
        f"{cov.describe()} accepts none of the kit's reference bases (levels of spherical harmonics, and of a "
        "located HEALPix hierarchy): a covariance must work from a basis's levels, frequencies and locations"
    )
    return bases


def check_eigenvalues(cls, params) -> None:
    """``K`` finite, non-negative eigenvalues, not all zero, for each compatible basis."""
    cov = cls(**params)
    for basis in _compatible_bases(cov):
        lam = np.asarray(cov.eigenvalues(basis), dtype=float)
        assert lam.shape == (basis.size,), f"{basis.name}: eigenvalues of shape {lam.shape}, expected ({basis.size},)"
        assert np.all(np.isfinite(lam)), f"{basis.name}: non-finite eigenvalues"
        assert np.all(lam >= 0), f"{basis.name}: negative eigenvalue {lam.min()!r}"
        assert np.any(lam > 0), f"{basis.name}: every eigenvalue is zero"


def check_regularity(cls, params) -> None:
    """The reported regularity is a number, capped by the basis, that matches the eigenvalues' decay.

    ``regularity(basis)`` must be a float, not NaN (``inf`` for a decay faster than any
    power). The decay exponent ``p`` of ``lambda ~ f^(-p)`` is fitted (log-log least
    squares over the upper half of the frequencies) and ``p/2 - 1`` must agree with the
    reported value to within 0.3 (or both exceed the basis' smoothness); an infinite
    regularity is only checked against the cap.
    """
    cov = cls(**params)
    for basis in _compatible_bases(cov):
        nu = cov.regularity(basis)
        assert isinstance(nu, float), f"regularity() must return a float, got {nu!r}"
        assert not math.isnan(nu), (
            f"{basis.name}: regularity() returned nan; it must return the supremum Sobolev order of the "
            "untruncated series (inf for a decay faster than any power, a negative number if not trace class)"
        )
        assert nu <= basis.smoothness, f"{basis.name}: regularity {nu} exceeds the basis' smoothness {basis.smoothness}"
        f = np.asarray(basis.frequencies, dtype=float)
        lam = np.asarray(cov.eigenvalues(basis), dtype=float)
        upper = (f >= np.median(f)) & (lam > 0)
        if np.unique(f[upper]).size < 3 or math.isinf(nu):
            continue
        slope = np.polyfit(np.log(f[upper]), np.log(lam[upper]), 1)[0]
        fitted = min(-slope / 2.0 - 1.0, basis.smoothness)
        assert abs(fitted - nu) < 0.3, (
            f"{basis.name}: regularity() says {nu:.3f} but the eigenvalues decay like f^{slope:.2f} "
            f"(regularity {fitted:.3f})"
        )


CHECKS = (check_eigenvalues, check_regularity)
