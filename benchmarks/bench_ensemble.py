"""An ensemble on a Dask cluster of 1 and of 2 workers: scaling, and summaries that agree.

200 paths of the armadillo (shared set; the conformal map) at degree 31 (``K = 1024``),
100 steps, Brownian motion, summaries only (per-frame mean and variance of every vertex,
per-degree energy), on local clusters of one process per worker and one BLAS thread each.
Target (docs/benchmarks.md): 2 workers at least 1.6x faster than 1, and the two runs'
summaries equal to 1e-12 relative. The cluster's start is not timed. Run::

    .venv/bin/python benchmarks/bench_ensemble.py [--paths 200] [--steps 100] [--degree 31]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from common import MESH_DIR, table, write_json

from stochshape import Simulator
from stochshape.ensemble import run_paths
from stochshape.meshio import load_mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=200)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--degree", type=int, default=31)
    args = parser.parse_args()
    from distributed import Client, LocalCluster

    mesh = load_mesh(MESH_DIR / "armadillo.obj")
    sim = Simulator.from_config({
        "basis": {"name": "spherical-harmonics", "max_degree": args.degree},
        "parameterisation": {"name": "conformal"},
    })
    prepared = sim.prepare(mesh, steps=args.steps, seed=0, n_paths=args.paths, hold_basis=False)
    rows, summaries = [], {}
    for workers in (1, 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        try:
            client.scatter(prepared, broadcast=True)  # warm the workers' imports
            start = time.perf_counter()
            summaries[workers] = run_paths(prepared, n_paths=args.paths, summary_only=True, client=client)
            rows.append({"workers": workers, "seconds": time.perf_counter() - start})
        finally:
            client.close()
            cluster.close()
    rows[1]["speed-up"] = rows[0]["seconds"] / rows[1]["seconds"]
    a, b = (summaries[w].arrays(mesh.vertices) for w in (1, 2))
    agreement = max(
        float(np.max(np.abs(a[k] - b[k])) / np.max(np.abs(a[k]))) for k in ("mean", "variance", "level_energy")
    )
    print(
        f"{args.paths} paths of {mesh.n_vertices} vertices, degree {args.degree}, {args.steps} steps, "
        "summaries only\n"
    )
    print(table(rows, ["workers", "seconds", "speed-up"]))
    print(f"\nlargest relative difference between the two runs' summaries: {agreement:.2g}")
    print(f"\nwrote {write_json('ensemble', {'runs': rows, 'summary_agreement': agreement})}")


if __name__ == "__main__":
    main()
