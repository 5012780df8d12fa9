"""The :class:`Process` interface: the dynamics of the basis coefficients."""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from functools import cached_property
from typing import ClassVar

import numpy as np

from .component import Component
from .errors import InputError, StochShapeError
from .law import Estimable, GaussianLaw, PathStatistics, Transition, gaussian_statistics, transitions_from_law
from .random import as_generator
from .validation import as_array, as_coefficients, as_eigenvalues, as_times

__all__ = ["Process", "GaussianLaw", "Estimable", "PathStatistics", "Reference"]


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

    **The law, for fitting, conditioning and trees.** A Gaussian process gives the
    covariance of each coordinate of coefficient ``k`` as ``a^2 lambda_k S``: the
    eigenvalue, the square of its :attr:`amplitude` parameter ``a`` (``1`` without one)
    and a unit covariance in time ``S`` (:meth:`time_covariance`) that depends on the
    other parameters only. Fitting (:mod:`stochshape.inference`) uses only this
    interface and never names a process:

    * :meth:`estimable` declares the parameters a fit may estimate, with their scale and
      search interval;
    * :meth:`path_statistics` computes the sufficient statistics of observed paths; the
      default derives them from :meth:`law` by a dense Gaussian density, and a process
      with a faster exact form overrides it (a Markov transition, a Toeplitz solver);
    * :meth:`log_likelihood` combines them with the eigenvalues;
    * :meth:`profiled` puts quantities the statistics estimate in closed form (a free
      mean) back into the process.

    So a third-party process becomes fittable by implementing :meth:`law` (and
    :meth:`estimable` for its parameters), with no change to the core. A Markov process
    may also give its :meth:`transition` in closed form, which trees use (by default it
    is read off :meth:`law`).
    """

    kind: ClassVar[str] = "process"
    #: ``True`` when a path minus its start, ``drive(x0, ...) - x0``, does not depend on
    #: ``x0`` (Brownian motion, fractional Brownian motion). The simulator then moves a
    #: mesh without encoding its start shape, which it computes only when asked for.
    state_independent: ClassVar[bool] = False
    #: The constructor parameter whose square multiplies every eigenvalue in the law
    #: (Ornstein–Uhlenbeck's noise scale), or ``None``. A fit estimates it or the
    #: covariance's scale, never both: they enter the likelihood only as a product.
    amplitude: ClassVar[str | None] = None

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

    def transition(
        self, x0: np.ndarray, start: np.ndarray, end: np.ndarray, eigenvalues: np.ndarray
    ) -> Transition | None:
        """The Gaussian transitions of a Markov process from ``start[e]`` to ``end[e]``, started at ``x0`` at time 0.

        For processes along a tree (:func:`stochshape.trees.tree_law`: one interval per
        branch). The default reads them off :meth:`law`
        (:func:`~stochshape.law.transitions_from_law`: a few law evaluations per chunk of
        intervals); a Markov process with a closed form overrides it, and the contract kit
        checks the override against the default. ``None`` when the process declares no law.

        Parameters
        ----------
        x0 : (K, 3) the start at time 0; start, end : (E,) times, ``0 <= start <= end``;
        eigenvalues : (K,).
        """
        read = transitions_from_law(self, x0, start, end, eigenvalues)
        return None if read is None else read[0]

    # -- the law, for fitting ------------------------------------------------------------

    @classmethod
    def has_law(cls) -> bool:
        """Whether the class declares a Gaussian law (overrides :meth:`law` or :meth:`path_statistics`)."""
        return cls.law is not Process.law or cls.path_statistics is not Process.path_statistics

    def amplitude_value(self) -> float:
        """The value ``a`` of the :attr:`amplitude` parameter (``1.0`` without one)."""
        return 1.0 if self.amplitude is None else float(getattr(self, self.amplitude))

    def estimable(self, times: np.ndarray) -> tuple[Estimable, ...]:
        """The parameters of the law a fit may estimate on ``times``, besides the amplitude.

        Parameters
        ----------
        times : (T+1,) the observation times (a search interval may depend on the grid:
            a rate between ``1e-6`` per span and ``1e4`` per step).

        Returns
        -------
        tuple of Estimable
            Empty by default: the process has no parameter a fit estimates.
        """
        return ()

    def time_covariance(self, times: np.ndarray) -> np.ndarray | None:
        """The unit covariance in time ``S (T+1, T+1)``, ``Cov(x_k(t_i), x_k(t_j)) = a^2 lambda_k S_ij``.

        The default reads it from :meth:`law` for one coefficient with eigenvalue 1 and
        start 0; override it when the law needs coefficients of the run (a given mean).
        ``None`` when the process declares no law.
        """
        try:
            law = self.law(np.zeros((1, 3)), np.asarray(times, dtype=np.float64), np.ones(1))
        except StochShapeError as exc:
            raise InputError(
                f"{self.describe()} cannot give its covariance in time from law() for one coefficient ({exc}); "
                "override Process.time_covariance"
            ) from None
        if law is None:
            return None
        a = self.amplitude_value()
        return np.asarray(law.covariance[0], dtype=np.float64) / (a * a if a > 0 else 1.0)

    def path_statistics(self, paths: np.ndarray, times: np.ndarray) -> PathStatistics | None:
        """Sufficient statistics of observed paths for unit eigenvalues and unit amplitude.

        Parameters
        ----------
        paths : (P, T+1, K, 3) independent paths on one grid, each starting at its own
            ``x(t_0)`` (finite; checked by the caller).
        times : (T+1,) strictly increasing times.

        Returns
        -------
        PathStatistics or None
            ``None`` when the process declares no law. The default builds the law of each
            path from its start (:meth:`law` with unit eigenvalues, divided by ``a^2``)
            and evaluates it densely (:func:`~stochshape.law.gaussian_statistics`,
            ``O(T^3)``); the value of the amplitude does not enter.
        """
        paths = np.asarray(paths, dtype=np.float64)
        t = np.asarray(times, dtype=np.float64)
        K = paths.shape[2]
        ones = np.ones(K)
        means = np.empty_like(paths)
        covariance = None
        for p in range(paths.shape[0]):
            law = self.law(paths[p, 0], t, ones)
            if law is None:
                return None
            means[p] = law.mean
            if covariance is None:
                covariance = np.asarray(law.covariance, dtype=np.float64)
        a = self.amplitude_value()
        if a <= 0:
            raise InputError(
                f"{self.describe()} has amplitude {self.amplitude}=0: its law has no density; give a positive value"
            )
        if covariance is None:
            raise InputError("no coefficient paths were given: pass paths of shape (P, T+1, K, 3) with P >= 1")
        return gaussian_statistics(means, covariance / (a * a), paths)

    def log_likelihood(self, paths: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray) -> float:
        """The exact log-density of observed coefficient paths under this process.

        Parameters
        ----------
        paths : (T+1, K, 3) one path or (P, T+1, K, 3) independent paths.
        times : (T+1,) strictly increasing times.
        eigenvalues : (K,) the covariance's eigenvalues.

        Returns
        -------
        float
            The natural log-density of the observations the law does not fix (for a path
            that starts at a given ``x(t_0)``: of ``x(t_1), ..., x(t_T)`` given ``x(t_0)``);
            ``-inf`` if a coefficient with eigenvalue zero moves. Coefficients with
            eigenvalue zero that do not move are left out.

        Raises
        ------
        InputError
            For arrays of the wrong shape or a process without a law.
        """
        lam = as_eigenvalues(eigenvalues)
        data = as_array(paths, "paths")
        data = data[None] if data.ndim == 3 else data
        t = as_times(times)
        if data.ndim != 4 or data.shape[1:] != (t.size, lam.size, 3):
            raise InputError(
                f"paths must have shape (P, {t.size}, {lam.size}, 3) for these times and eigenvalues, got "
                f"{np.shape(paths)}"
            )
        stats = self.path_statistics(data, t)
        if stats is None:
            raise InputError(f"{self.describe()} declares no Gaussian law: it has no likelihood")
        a = self.amplitude_value()
        scaled = a * a * lam
        active = scaled > 0
        moving = np.max(np.abs(np.diff(data, axis=1)), axis=(0, 1, 3)) > 0
        if np.any(moving & ~active):
            return -np.inf
        return stats.log_likelihood(scaled, active)

    def profiled(self, statistics: PathStatistics) -> Process:
        """This process with the quantities ``statistics`` estimate in closed form put in.

        A fit calls it at the estimate to write the fitted config (a free mean becomes its
        coefficients). The default returns ``self``.
        """
        return self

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
        paths: np.ndarray = self.simulate_paths(x0, times, eigenvalues, [as_generator(rng)])[0]
        return paths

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

    def validate(
        self, x0: np.ndarray, times: np.ndarray, eigenvalues: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Check and convert ``(eigenvalues, x0, times)``; raises :class:`~stochshape.errors.InputError`."""
        lam = as_eigenvalues(eigenvalues)
        x = as_coefficients(x0, lam.size, "x0")
        t = as_times(times)
        self.check_times(t)
        return lam, x, t
