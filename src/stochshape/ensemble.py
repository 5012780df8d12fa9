"""Running the paths of a prepared run into a store or into summaries, in bounded memory.

:func:`run_paths` simulates paths ``first, ..., first + n - 1`` of a
:class:`~stochshape.simulator.PreparedRun` a block of paths at a time, and writes each
block of frames and vertices as it is made: into the Zarr arrays of a run folder
(:mod:`stochshape.store`), or into per-frame, per-vertex summaries (``--summary-only``), so
that neither memory nor disk holds every path. Blocks run in this process, or on a Dask
cluster (``client``): every path is made by the same code from its own generator, with
one BLAS thread per product, so it is the same bits wherever it runs.

**Memory.** What a run holds at once is the mesh's arrays, one operator block per thread
(:mod:`stochshape.synthesis`), the summaries when asked for, and the coefficient paths of
one block of paths. :func:`plan_block` sizes the block of paths to the budget (default
:data:`DEFAULT_MEMORY`) and refuses, with one line, a run whose smallest step does not fit.

**Summaries** (:class:`Summary`): per frame and vertex, the mean and the variance (with
``n - 1``) of the vertex positions over the paths, accumulated path by path with
Welford's update and merged across blocks with Chan, Golub and LeVeque's pairwise formula
(no cancellation however far the paths drift), and per level the mean energy of the
increments, ``sum_{k at level l} |c_k(t) - c_k(0)|^2``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import interrupts
from .errors import InvalidParameterError
from .resources import format_bytes, require_memory
from .simulator import PATH_BLOCK, PreparedRun

__all__ = ["DEFAULT_MEMORY", "Summary", "plan_block", "run_paths", "estimate_disk"]

#: The memory a streamed run plans to use, by default (``--memory``).
DEFAULT_MEMORY = 2**30


@dataclass
class Summary:
    """Summaries of an ensemble of paths, mergeable across blocks.

    Attributes
    ----------
    n : number of paths summarised.
    mean : (T+1, 3, V) mean displacement from the start (Welford's running mean).
    m2 : (T+1, 3, V) sum of squared deviations from the mean.
    level_energy : (T+1, L) summed over the paths, per level ``l``, of the energy of the
        increments ``sum_{k: level k = l} sum_c (c_kc(t) - c_kc(0))^2``.
    """

    n: int
    mean: np.ndarray
    m2: np.ndarray
    level_energy: np.ndarray

    def merge(self, other: Summary) -> Summary:
        """The summary of both sets of paths (Chan, Golub & LeVeque's pairwise update)."""
        if other.n == 0:
            return self
        if self.n == 0:
            return other
        n = self.n + other.n
        delta = other.mean - self.mean
        mean = self.mean + delta * (other.n / n)
        m2 = self.m2 + other.m2 + delta**2 * (self.n * other.n / n)
        return Summary(n, mean, m2, self.level_energy + other.level_energy)

    def arrays(self, start: np.ndarray) -> dict[str, np.ndarray]:
        """The arrays of ``summary.npz``: ``mean``, ``variance`` (T+1, V, 3), ``level_energy`` (T+1, L), ``n_paths``."""
        return {
            "mean": start[None] + self.mean.transpose(0, 2, 1),
            "variance": (self.m2 / (self.n - 1)).transpose(0, 2, 1),
            "level_energy": self.level_energy / self.n,
            "n_paths": np.array(self.n),
        }


def _empty_summary(prepared: PreparedRun) -> Summary:
    T1, V = len(prepared.times), prepared.mesh.n_vertices
    levels = int(np.max(prepared.simulator.basis.levels)) + 1
    return Summary(0, np.zeros((T1, 3, V)), np.zeros((T1, 3, V)), np.zeros((T1, levels)))


def _block_memory(prepared: PreparedRun, threads: int, summary_only: bool) -> tuple[float, float]:
    """Bytes held whatever the block of paths, and bytes per path in a block."""
    T1, V, K = len(prepared.times), prepared.mesh.n_vertices, prepared.simulator.basis.size
    layout = prepared.layout
    item = prepared.synthesis.dtype.itemsize
    fixed = 8.0 * V * 3 * 6  # vertices, points, the start, gains and their copies
    if not callable(prepared.basis_rows):
        fixed += 8.0 * K * V
    out = 2.0 * item * 3 * layout.frame_block * layout.vertex_block  # a block of vertices, and its copy
    if prepared.synthesis.method == "transform":  # no operator: the frames' complex coefficients instead
        per_thread = out + 16.0 * K * 3 * layout.frame_block
    else:
        per_thread = out + 8.0 * (2 * K + 3) * layout.vertex_block  # basis rows and operator
    fixed += threads * per_thread
    if summary_only:
        fixed += 2 * 3 * 8.0 * T1 * 3 * V  # mean and m2, and one merge's temporaries
    per_path = 8.0 * T1 * K * 3 * 3 + item * T1 * 3 * (K + 3)  # paths, coefficients, noise; products' rows
    return fixed, per_path


def plan_block(prepared: PreparedRun, n_paths: int, memory: float, threads: int, summary_only: bool) -> int:
    """Paths per block for a memory budget; raises :class:`~stochshape.errors.ResourceError` if one does not fit."""
    fixed, per_path = _block_memory(prepared, threads, summary_only)
    fits = int((memory - fixed) // per_path)
    if fits < 1:
        need = fixed + per_path
        raise_budget(need, memory, prepared, summary_only)
    return max(1, min(n_paths, PATH_BLOCK, fits))


def raise_budget(need: float, memory: float, prepared: PreparedRun, summary_only: bool) -> None:
    from .errors import ResourceError

    what = "the summaries of" if summary_only else "one path of"
    raise ResourceError(
        f"{what} {len(prepared.times)} frames x {prepared.mesh.n_vertices} vertices in "
        f"{prepared.simulator.basis.size} coefficients needs {format_bytes(need)} of memory at a time, more than the "
        f"budget of {format_bytes(memory)}; raise --memory, or take fewer frames, vertices or coefficients"
    )


def estimate_disk(prepared: PreparedRun, n_paths: int, summary_only: bool) -> float:
    """Bytes the arrays of a run take on disk, at most (uncompressed)."""
    T1, V, K = len(prepared.times), prepared.mesh.n_vertices, prepared.simulator.basis.size
    if summary_only:
        return 8.0 * (2 * T1 * V * 3) + 8.0 * V * 9
    return (
        n_paths * T1 * V * 3 * prepared.synthesis.dtype.itemsize
        + 2 * n_paths * T1 * K * 3 * 8.0
        + 8.0 * V * 9
        + 8.0 * len(prepared.mesh.faces) * 3
    )


def _level_energy(increments: np.ndarray, levels: np.ndarray, n_levels: int) -> np.ndarray:
    """``(T+1, L)`` summed over paths of the increments' energy per level; ``increments (P, T+1, K, 3)``."""
    energy = (increments**2).sum(axis=(0, 3))  # (T+1, K)
    out = np.zeros((increments.shape[1], n_levels))
    np.add.at(out.T, levels, energy.T)
    return out


class _Writer:
    """Writes blocks of vertices (and summaries) of paths ``first, ...`` of a block."""

    def __init__(self, group, offset: int | None, summary: Summary | None, start: np.ndarray, tick: Callable | None):
        self.vertices = None if group is None or "vertices" not in group else group["vertices"]
        self.offset = offset  # index of the block's first path in the store; None for a single path
        self.summary = summary
        self.start = start
        self.tick = tick

    def __call__(self, p: int, fa: int, fb: int, a: int, b: int, block: np.ndarray) -> None:
        if self.vertices is not None:
            data = block.transpose(0, 2, 1)
            if self.offset is None:
                self.vertices[fa:fb, a:b] = data
            else:
                self.vertices[self.offset + p, fa:fb, a:b] = data
        if self.summary is not None:  # Welford's update, one path at a time (p = 0, 1, ... per region)
            d = block - self.start[a:b].T
            mean = self.summary.mean[fa:fb, :, a:b]
            delta = d - mean
            mean += delta / (p + 1)
            self.summary.m2[fa:fb, :, a:b] += delta * (d - mean)
        if self.tick is not None:
            self.tick()


def run_block(
    prepared: PreparedRun,
    first: int,
    count: int,
    *,
    store: str | Path | None,
    offset: int | None,
    summary_only: bool,
    threads: int | None = None,
    tick: Callable[[], None] | None = None,
) -> Summary | None:
    """Simulate paths ``first .. first + count - 1`` and write them (``store``) or summarise them.

    ``offset`` is the index of the block's first path in the store's arrays (``None`` for
    a single-path run). Runs on a worker as well as here; returns the block's
    :class:`Summary` with ``summary_only``.
    """
    import zarr

    if threads is not None:
        prepared.synthesis.threads = threads
    paths = prepared.paths(first, count)
    group = None if store is None else zarr.open_group(Path(store), mode="r+")
    if group is not None:
        where = slice(None) if offset is None else slice(offset, offset + count)
        data = paths[0] if offset is None else paths
        group["paths"][where] = data
        if "coefficients" in group:  # created only when the map lets the start be encoded
            group["coefficients"][where] = data + (prepared.start_coefficients() - prepared.x0)
    summary = _empty_summary(prepared) if summary_only else None
    writer = _Writer(group, offset, summary, prepared.mesh.vertices, tick)
    prepared.synthesis.stream(paths, prepared.x0, writer)
    if summary is not None:
        basis = prepared.simulator.basis
        summary.n = count
        levels = np.asarray(basis.levels)
        summary.level_energy = _level_energy(paths - prepared.x0, levels, summary.level_energy.shape[1])
    return summary


def run_paths(
    prepared: PreparedRun,
    *,
    n_paths: int | None,
    first_path: int = 0,
    store: str | Path | None = None,
    summary_only: bool = False,
    memory: float = DEFAULT_MEMORY,
    client: Any = None,
    progress: bool = False,
) -> Summary | None:
    """Simulate the paths of a run into the Zarr group ``store``, or into summaries.

    Parameters
    ----------
    prepared : the run (:meth:`stochshape.Simulator.prepare`).
    n_paths : number of paths; ``None`` for one path stored without the path axis.
    first_path : index of the first path (a job array splits one ensemble this way).
    store : folder of the run's Zarr group (:func:`stochshape.store.create_store`), or
        ``None`` with ``summary_only``.
    summary_only : keep only the summaries (:class:`Summary`), not the paths.
    memory : the budget in bytes, per process.
    client : a ``dask.distributed.Client`` to run the blocks of paths on, or ``None``.
    progress : show a progress bar (tqdm) on standard error.

    Returns
    -------
    The merged :class:`Summary` with ``summary_only``, else ``None``.
    """
    P = 1 if n_paths is None else n_paths
    if summary_only and P < 2:
        raise InvalidParameterError("summaries need at least 2 paths (the variance is over paths); raise --n-paths")
    threads = 1 if client is not None else prepared.synthesis.threads
    block = plan_block(prepared, P, memory, threads, summary_only)
    if client is not None:  # smaller blocks keep every worker busy
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        block = max(1, min(block, math.ceil(P / (4 * workers))))
    require_memory(memory, "this run's budget (--memory)", "lower --memory")
    starts = list(range(0, P, block))
    bar = _bar(P * len(prepared.layout.frame_ranges()) * len(prepared.layout.vertex_ranges()), progress)
    total = _empty_summary(prepared) if summary_only else None
    try:
        if client is None:
            for a in starts:
                interrupts.check()
                part = run_block(
                    prepared, first_path + a, min(block, P - a), store=store,
                    offset=None if n_paths is None else a, summary_only=summary_only,
                    tick=None if bar is None else bar.update,
                )
                if total is not None:
                    total = total.merge(part)
        else:
            total = _run_on_cluster(
                client, prepared, starts, block, P, first_path, n_paths, store, summary_only, bar, total
            )
    finally:
        if bar is not None:
            bar.close()
    return total


def _run_on_cluster(client, prepared, starts, block, P, first_path, n_paths, store, summary_only, bar, total):
    from distributed import as_completed

    shared = client.scatter(prepared, broadcast=True)
    futures = [
        client.submit(
            run_block, shared, first_path + a, min(block, P - a), store=None if store is None else str(store),
            offset=None if n_paths is None else a, summary_only=summary_only, threads=1, pure=False,
        )
        for a in starts
    ]
    per_block = len(prepared.layout.frame_ranges()) * len(prepared.layout.vertex_ranges())
    parts = {}
    for future in as_completed(futures):
        interrupts.check()
        i = futures.index(future)
        parts[i] = future.result()
        if bar is not None:
            bar.update(min(block, P - starts[i]) * per_block)
    if total is not None:  # merged in path order, whatever order the blocks finished in
        for i in range(len(starts)):
            total = total.merge(parts[i])
    return total


def _bar(total: int, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="block", desc="simulating", leave=False)
