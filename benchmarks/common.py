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


def settle(quiet: float = 0.001, step: float = 0.01, most: float = 2.0) -> None:
    """Wait until this process stops using the CPU (at most ``most`` seconds).

    OpenBLAS's worker threads busy-wait for about 0.1 s after each multi-threaded product
    before they sleep (measured here: 106 ms of CPU time during a 300 ms sleep after one
    bare product of the paper's job). On two cores that spinning takes a core from
    whatever runs next, so a timing started right after a product would charge the
    product's leftover to the next function.
    """
    deadline = time.perf_counter() + most
    while time.perf_counter() < deadline:
        used = time.process_time()
        time.sleep(step)
        if time.process_time() - used < quiet:
            return


def best_in_turn(funcs: list[Callable[[], object]], repeat: int = 5) -> list[float]:
    """The best wall time of each function over ``repeat`` rounds that call each in turn, in seconds.

    Functions compared in a ratio see the same machine this way: a drift of its speed
    during the measurement (other tenants, memory bandwidth) reaches all of them alike.
    Each is timed in its steady state, as in a loop of its own: on a settled process
    (:func:`settle`, so none pays for the BLAS threads another left spinning), right after
    an untimed call of itself (so each finds its own data, memory and threads warm).
    """
    times = [[] for _ in funcs]
    for _ in range(repeat):
        for func, kept in zip(funcs, times):
            settle()
            func()
            start = time.perf_counter()
            func()
            kept.append(time.perf_counter() - start)
    return [min(kept) for kept in times]


def dgemm_peak(n: int = 2000) -> float:
    """This machine's float64 matrix-multiply throughput in GFLOP/s (best of a few n x n products)."""
    a = np.random.default_rng(0).standard_normal((n, n))
    return 2 * n**3 / best_of(lambda: a @ a, repeat=3) / 1e9
