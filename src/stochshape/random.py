"""Seeds and generators: how a seed becomes the randomness of each path.

Path ``i`` of an ensemble run with seed ``s`` draws from
``numpy.random.default_rng(SeedSequence(s, spawn_key=(i,)))``, the ``i``-th child that
``SeedSequence(s).spawn(n)`` would give for any ``n > i``. A single run is path 0. So a
path is the same whether it is run alone, in a batch of 10 or of 10 000.
"""

from __future__ import annotations

from numbers import Integral

import numpy as np

from .errors import InvalidParameterError

__all__ = ["path_generators", "as_generator"]


def path_generators(seed: int, n_paths: int, start: int = 0) -> list[np.random.Generator]:
    """Generators of paths ``start, ..., start + n_paths - 1`` for ``seed``."""
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise InvalidParameterError(f"seed must be a non-negative integer, got {seed!r}")
    return [
        np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(i,)))
        for i in range(start, start + n_paths)
    ]


def as_generator(rng: np.random.Generator | int) -> np.random.Generator:
    """A generator from a generator (returned as is) or a seed (path 0 of that seed)."""
    if isinstance(rng, np.random.Generator):
        return rng
    return path_generators(rng, 1)[0]
