"""Coefficient paths observed at known times: checked once, shared by every likelihood."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import InputError
from ..validation import as_array, as_times

__all__ = ["Observations", "as_observations", "MIN_TIMES", "EVEN_GRID_RTOL"]

#: The fewest time points a fit accepts: two increments per series.
MIN_TIMES = 3

#: Relative tolerance on the steps of an even grid (:attr:`Observations.even`).
EVEN_GRID_RTOL = 1e-9


@dataclass(frozen=True)
class Observations:
    """Independent coefficient paths on one time grid.

    Attributes
    ----------
    paths : (P, T+1, K, 3) coefficient paths: path ``p``, time ``i``, basis element ``k``,
        coordinate ``c``.
    times : (T+1,) strictly increasing observation times, in the units the fitted rates
        (a rate, a ``scale`` per unit time) refer to.
    """

    paths: np.ndarray
    times: np.ndarray

    @property
    def n_paths(self) -> int:
        return self.paths.shape[0]

    @property
    def n_steps(self) -> int:
        """``T``, the number of increments per series."""
        return self.paths.shape[1] - 1

    @property
    def size(self) -> int:
        """``K``, the number of basis coefficients."""
        return self.paths.shape[2]

    @cached_property
    def steps(self) -> np.ndarray:
        """(T,) time steps ``t_{i+1} - t_i``."""
        return np.diff(self.times)

    @cached_property
    def increments(self) -> np.ndarray:
        """(P, T, K, 3) increments ``x(t_{i+1}) - x(t_i)``."""
        return np.diff(self.paths, axis=1)

    @cached_property
    def even(self) -> bool:
        """Whether the grid is even (every step within :data:`EVEN_GRID_RTOL` of the mean step)."""
        h = (self.times[-1] - self.times[0]) / self.n_steps
        return bool(np.max(np.abs(self.steps - h)) <= EVEN_GRID_RTOL * h)

    @cached_property
    def moving(self) -> np.ndarray:
        """(K,) bool: coefficients that move (some increment above rounding, ``1e-12`` of the data's size)."""
        size = float(np.max(np.abs(self.paths)))
        spread = np.max(np.abs(self.increments), axis=(0, 1, 3))  # (K,)
        return spread > 1e-12 * max(size, np.finfo(float).tiny)


def as_observations(coefficients: np.ndarray, times: np.ndarray) -> Observations:
    """Check coefficient paths against their times.

    Parameters
    ----------
    coefficients : (T+1, K, 3) one path, or (P, T+1, K, 3) ``P`` independent paths on the
        same grid (what ``Simulator.run(...).coefficients`` returns).
    times : (T+1,) strictly increasing times, at least :data:`MIN_TIMES` of them.

    Raises
    ------
    InputError
        For NaN or infinite values, shapes that do not match, fewer than
        :data:`MIN_TIMES` times, times that do not increase, or paths that never move.
    """
    c = as_array(coefficients, "coefficients")
    if c.ndim == 3:
        c = c[None]
    if c.ndim != 4 or c.shape[-1] != 3:
        raise InputError(
            "coefficients must have shape (T+1, K, 3) for one path or (P, T+1, K, 3) for P paths "
            f"(time, basis element, coordinate), got {np.shape(coefficients)}"
        )
    t = as_times(times)
    if t.size != c.shape[1]:
        raise InputError(
            f"times has {t.size} entries but the coefficients have {c.shape[1]} time points (axis "
            f"{np.ndim(coefficients) - 3}); give one time per observed frame"
        )
    if t.size < MIN_TIMES:
        raise InputError(
            f"a fit needs at least {MIN_TIMES} time points (two increments per series), got {t.size}; "
            "observe the shapes at more times"
        )
    obs = Observations(paths=np.ascontiguousarray(c), times=t)
    if not obs.moving.any():
        raise InputError(
            "the coefficient paths are constant (no increment exceeds rounding): there is no motion to fit; "
            "check that the frames differ, or that the coefficients are the run's and not its start shape"
        )
    return obs
