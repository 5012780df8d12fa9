"""The :class:`Process` interface: the dynamics of the basis coefficients."""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from .component import Component
from .random import as_generator
from .validation import as_coefficients, as_eigenvalues, as_times

__all__ = ["Process", "GaussianLaw", "Reference"]


class Reference:
    """What a process may know of shapes in the basis of a run, without seeing the basis.

    The simulator hands one to :meth:`Process.bind` before each run, so that parameters
    such as "relax towards the unit sphere" or "a bridge to this mesh" become coefficients.

    Attributes
    ----------
    start : (K, 3) coefficients of the start shape (given, or computed on first access
        from a callable: encoding a mesh costs a least-squares fit).
    sphere : (K, 3) coefficients of the unit sphere (the identity map ``omega -> omega``),
        likewise given or computed on first access.
    encode : ``encode(vertices, faces) -> (K, 3)``, the coefficients of another mesh, mapped
        by the run's parameterisation and encoded like the start shape.
    """

    def __init__(
        self,
        *,
        start: np.ndarray | Callable[[], np.ndarray],
        sphere: np.ndarray | Callable[[], np.ndarray],
        encode: Callable[[np.ndarray, np.ndarray], np.ndarray],
    ) -> None:
        self._start = start
        self._sphere = sphere
        self.encode = encode

    @cached_property
    def start(self) -> np.ndarray:
        return self._start() if callable(self._start) else self._start

    @cached_property
    def sphere(self) -> np.ndarray:
        return self._sphere() if callable(self._sphere) else self._sphere


@dataclass(frozen=True)
class GaussianLaw:
    """The exact law of a Gaussian coefficient process on a time grid.

    Coefficients and coordinates are independent; coefficient ``k`` has the same law in
    each of its three coordinates.

    Attributes
    ----------
    mean : (T+1, K, 3) mean of ``x_k(t_i)``.
    covariance : (K, T+1, T+1) covariance ``Cov(x_k(t_i), x_k(t_j))`` of each coordinate.
    """

    mean: np.ndarray
    covariance: np.ndarray


class Process(Component, abc.ABC):
    """A stochastic process on the coefficients, ``X_t = sum_k sqrt(lambda_k) x_k(t) e_k``.

    A process sees only the start coefficients, the eigenvalues of the covariance and a
    time grid, never the basis. Randomness is split from dynamics: :meth:`noise_shape`
    says how many standard normal numbers one path needs, and :meth:`drive` turns a batch
    of such draws into paths, deterministically. So path ``i`` depends only on its own
    generator, whatever the batch it is computed in.

    Obligations of an implementation:

    * :meth:`drive` maps ``noise (P, *noise_shape)`` to paths ``(P, T+1, K, 3)`` with
      ``paths[:, 0] == x0`` exactly, vectorised over the batch (no Python loop per path or
      coefficient);
    * :meth:`check_times` rejects grids the method cannot use, with an error saying why;
    * :meth:`law` returns the exact :class:`GaussianLaw` when the process is Gaussian and
      it is known (the contract kit then tests the samples against it), else ``None``;
    * invalid constructor parameters raise
      :class:`~stochshape.errors.InvalidParameterError`.
    """

    kind: ClassVar[str] = "process"
    #: ``True`` when a path minus its start, ``drive(x0, ...) - x0``, does not depend on
    #: ``x0`` (Brownian motion, fractional Brownian motion). The simulator then moves a
    #: mesh without encoding its start shape, which it computes only when asked for.
    state_independent: ClassVar[bool] = False

    def noise_shape(self, times: np.ndarray, size: int) -> tuple[int, ...]:
        """Shape of the standard normal draws one path needs; default ``(T, K, 3)``."""
        return (len(times) - 1, size, 3)

    def check_times(self, times: np.ndarray) -> None:
        """Raise :class:`~stochshape.errors.InputError` if this process cannot use the grid."""

    @abc.abstractmethod
    def drive(self, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Paths ``(P, T+1, K, 3)`` from start ``x0 (K, 3)`` and draws ``noise (P, *noise_shape)``.

        Inputs are already validated by :meth:`simulate_paths`.
        """

    def bind(self, reference: Reference) -> Process:
        """A process ready to run with the shapes of ``reference``; by default ``self``.

        Override to resolve parameters that name shapes (return a new instance or a
        bound copy; do not mutate ``self``).
        """
        return self

    def law(self, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray) -> GaussianLaw | None:
        """The exact law on the grid, or ``None`` when the process does not declare one."""
        return None

    # -- sampling ------------------------------------------------------------------------

    def simulate(
        self,
        x0: np.ndarray,
        times: np.ndarray,
        eigenvalues: np.ndarray,
        rng: np.random.Generator | int,
    ) -> np.ndarray:
        """One path ``(T+1, K, 3)`` starting at ``x0 (K, 3)`` on ``times (T+1,)``.

        ``rng`` is a generator, or a seed (then the path equals path 0 of an ensemble run
        with that seed).
        """
        return self.simulate_paths(x0, times, eigenvalues, [as_generator(rng)])[0]

    def simulate_paths(
        self,
        x0: np.ndarray,
        times: np.ndarray,
        eigenvalues: np.ndarray,
        rngs: Sequence[np.random.Generator],
    ) -> np.ndarray:
        """Independent paths ``(P, T+1, K, 3)``, path ``p`` drawn from ``rngs[p]`` alone."""
        lam, x, t = self.validate(x0, times, eigenvalues)
        shape = self.noise_shape(t, lam.size)
        noise = np.empty((len(rngs), *shape))
        for p, rng in enumerate(rngs):
            noise[p] = rng.standard_normal(shape)
        return self.drive(x, t, lam, noise)

    def validate(self, x0, times, eigenvalues) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Check and convert ``(eigenvalues, x0, times)``; raises :class:`~stochshape.errors.InputError`."""
        lam = as_eigenvalues(eigenvalues)
        x = as_coefficients(x0, lam.size, "x0")
        t = as_times(times)
        self.check_times(t)
        return lam, x, t
