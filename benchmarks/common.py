"""Helpers shared by the benchmarks: timing, this machine's matrix-multiply throughput, results."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: The shared meshes: the folder named by ``STOCHSHAPE_MESHES``, by default ``../shared/data/meshes``.
MESH_DIR = Path(os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"))
#: The meshes shipped with the tests (Spot, Bob).
TEST_MESHES = Path(__file__).resolve().parents[1] / "tests" / "data"
#: Where the benchmarks write their JSON results.
RESULTS = Path(os.environ.get("STOCHSHAPE_BENCHMARKS", Path(__file__).resolve().parents[1] / "out" / "benchmarks"))


def machine() -> dict[str, object]:
    """What the numbers were measured on."""
    return {
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def write_json(name: str, data: dict) -> Path:
    """Write ``data`` (and the machine) to ``RESULTS/name.json``; return the path."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({"machine": machine(), **data}, indent=2) + "\n")
    return path


def table(rows: list[dict], columns: list[str]) -> str:
    """A Markdown table of ``rows`` (dicts) in the order of ``columns``."""
    def cell(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def best_of(func: Callable[[], object], repeat: int = 5) -> float:
    """The best wall time of ``repeat`` calls, in seconds (after one warm-up call)."""
    func()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def best_in_turn(funcs: list[Callable[[], object]], repeat: int = 5) -> list[float]:
    """The best wall time of each function over ``repeat`` rounds that call each in turn, in seconds.

    Functions compared in a ratio see the same machine this way: a drift of its speed
    during the measurement (other tenants, memory bandwidth) reaches all of them alike.
    """
    for func in funcs:
        func()
    times = [[] for _ in funcs]
    for _ in range(repeat):
        for func, kept in zip(funcs, times):
            start = time.perf_counter()
            func()
            kept.append(time.perf_counter() - start)
    return [min(kept) for kept in times]


def dgemm_peak(n: int = 2000) -> float:
    """This machine's float64 matrix-multiply throughput in GFLOP/s (best of a few n x n products)."""
    a = np.random.default_rng(0).standard_normal((n, n))
    return 2 * n**3 / best_of(lambda: a @ a, repeat=3) / 1e9
