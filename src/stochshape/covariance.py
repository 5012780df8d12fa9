"""The :class:`Covariance` interface: a trace-class operator diagonal in a basis."""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from .basis import Basis
from .component import Component

__all__ = ["Covariance"]


class Covariance(Component, abc.ABC):
    """The operator ``Q = sum_k lambda_k <., e_k> e_k``, given by its eigenvalues in a basis.

    The noise amplitude of coefficient ``k`` is ``sqrt(lambda_k)``.

    Obligations of an implementation:

    * :meth:`eigenvalues` returns ``K`` finite, non-negative numbers for a basis of size
      ``K`` (it may use the basis' levels, frequencies and locations);
    * :meth:`regularity` returns the supremum of the Sobolev orders ``nu`` for which the
      untruncated series ``sum_k lambda_k f_k^(2 nu)`` converges (``f_k`` the basis'
      frequencies), capped by the basis' own :attr:`~stochshape.basis.Basis.smoothness`:
      samples of the Q-Wiener process then lie in ``H^nu`` for every ``nu`` below it.
      With ``~F^2`` elements of frequency below ``F``, a law ``lambda ~ f^(-p)`` gives
      ``p / 2 - 1``;
    * :meth:`check_compatible` raises :class:`~stochshape.errors.IncompatibleComponentsError`
      when the basis lacks what the covariance needs.
    """

    kind: ClassVar[str] = "covariance"

    @abc.abstractmethod
    def eigenvalues(self, basis: Basis) -> np.ndarray:
        """``(K,)`` non-negative eigenvalues in ``basis``."""

    @abc.abstractmethod
    def regularity(self, basis: Basis | None = None) -> float:
        """Supremum Sobolev order ``nu`` of the untruncated series (see the class docstring).

        A float: ``inf`` for a decay faster than any power, at most 0 when the untruncated
        series is not trace class (the simulator then warns that the noise depends on the
        truncation). With ``basis``, capped by its :attr:`~stochshape.basis.Basis.smoothness`.
        """

    def check_compatible(self, basis: Basis) -> None:
        """Raise :class:`~stochshape.errors.IncompatibleComponentsError` if ``basis`` cannot be used."""
