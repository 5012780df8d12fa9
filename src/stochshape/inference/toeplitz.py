"""The Durbin–Levinson Toeplitz solver, :mod:`stochshape.toeplitz`, under its earlier name."""

from __future__ import annotations

from ..toeplitz import ToeplitzFactor, durbin_levinson, toeplitz_logdet, toeplitz_solve

__all__ = ["ToeplitzFactor", "durbin_levinson", "toeplitz_solve", "toeplitz_logdet"]
