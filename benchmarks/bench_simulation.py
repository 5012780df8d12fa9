"""A simulation of 100 frames at degree 15 on a ~35 000-vertex mesh, step by step.

Reports the time of each stage (map, basis evaluation, process, synthesis, and the
least-squares encoding of the start shape, which a run with Brownian motion skips: its
increments do not depend on the start), the synthesis product's share of the total and
its throughput as a fraction of this machine's float64 matrix-multiply peak. Uses ``bunny_holes.ply`` (34 834 vertices) from
the shared meshes when present, else the built-in blob at 40 962 vertices. Run:
``python benchmarks/bench_simulation.py``.
"""

from __future__ import annotations

import numpy as np

from common import MESH_DIR, best_of, dgemm_peak
from stochshape import Mesh, Simulator
from stochshape.meshio import load_mesh
from stochshape.random import path_generators
from stochshape.shapes import blob

CONFIG = {
    "basis": {"name": "spherical-harmonics", "max_degree": 15},
    "parameterisation": {"name": "radial"},
    "covariance": {"name": "bessel", "s": 1.0, "scale": 0.01},
    "process": {"name": "brownian"},
}


def main(steps: int = 100) -> None:
    path = MESH_DIR / "bunny_holes.ply"
    v, f = load_mesh(path, repair=True) if path.is_file() else blob(subdivisions=6)
    sim = Simulator.from_config(CONFIG)

    def full():
        return sim.run(v, f, steps=steps, seed=0).vertices

    total = best_of(full, repeat=5)
    smap = sim.parameterisation.fit(v, f)
    x0, _, Et = sim.encode(v, f, allow_folds=True)
    t = np.linspace(0, 1, steps + 1)
    traj = sim.run(v, f, steps=steps, seed=0)
    stages = {
        "map (radial)": best_of(lambda: sim.parameterisation.fit(v, f)),
        "basis evaluation": best_of(lambda: sim.basis.evaluate(smap.points)),
        "start-shape encoding (least squares)": best_of(lambda: sim.encode(v, f, allow_folds=True)) - best_of(lambda: sim.map(Mesh(v, f))),
        "process": best_of(lambda: sim.process.simulate_paths(x0, t, sim.eigenvalues, path_generators(0, 1))),
        "synthesis (frames)": best_of(lambda: traj.frames(0, steps + 1)),
    }
    synth = stages["synthesis (frames)"]
    K, V = Et.shape
    flops = 2.0 * K * V * 3 * (steps + 1)
    peak = dgemm_peak()
    print(f"mesh: {path.name if path.is_file() else 'builtin blob'}, {V} vertices; K = {K}; {steps + 1} frames")
    print(f"total run + vertices: {total:.3f} s")
    for name, secs in stages.items():
        print(f"  {name:38s} {secs:.3f} s")
    print(f"synthesis share of the total: {synth / total:.0%}")
    print(
        f"synthesis throughput: {flops / synth / 1e9:.1f} GFLOP/s = {flops / synth / 1e9 / peak:.0%} "
        f"of this machine's DGEMM peak ({peak:.1f} GFLOP/s)"
    )


if __name__ == "__main__":
    main()
