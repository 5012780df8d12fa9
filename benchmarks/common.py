"""Helpers shared by the benchmarks: timing and this machine's matrix-multiply throughput."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"


def best_of(func: Callable[[], object], repeat: int = 5) -> float:
    """The best wall time of ``repeat`` calls, in seconds (after one warm-up call)."""
    func()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def dgemm_peak(n: int = 2000) -> float:
    """This machine's float64 matrix-multiply throughput in GFLOP/s (best of a few n x n products)."""
    a = np.random.default_rng(0).standard_normal((n, n))
    return 2 * n**3 / best_of(lambda: a @ a, repeat=3) / 1e9
