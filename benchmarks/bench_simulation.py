"""Whole simulations against the matrix-multiply limit: the paper's job and a fine mesh.

For each job, from the config to all the vertices in memory, against the same work done
by hand with the fewest operations (evaluating the basis at the mapped points, then one
bare GEMM of the whole ``(3 frames, K) @ (K, V)`` product), in one run, best of ``--repeat``
rounds that run the two in turn (``ratio``; ``ratio_own_loops`` times each in a loop of its
own, where the two small operations of the bare work repeat on warm memory):

* **paper**: the paper's own job, the 34 834-vertex Stanford bunny (``bunny_holes.ply`` of
  the shared set, repaired: its 1 113 unreferenced vertices dropped), radial projection
  with the paper's radial rule, 25 coefficients (degree 4), Brownian motion, 41 frames;
* **fine**: the 163 842-vertex icosphere, degree 31 (``K = 1024``), 101 frames.

Targets (docs/benchmarks.md): the paper's job within 2.0x and the fine one within 1.3x of
its bare work. Also the synthesis alone at several sizes, in GFLOP/s and as a share of
one bare product of the same data. Run::

    .venv/bin/python benchmarks/bench_simulation.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from common import MESH_DIR, best_in_turn, best_of, dgemm_peak, table, write_json

from stochshape import Mesh, Simulator
from stochshape.meshio import load_mesh
from stochshape.shapes import sphere

PAPER = {
    "basis": {"name": "spherical-harmonics", "max_degree": 4},
    "parameterisation": {"name": "radial", "update": "radial"},
    "covariance": {"name": "bessel", "s": 2.0, "scale": 0.05},
    "process": {"name": "brownian"},
}
FINE = {**PAPER, "basis": {"name": "spherical-harmonics", "max_degree": 31},
        "parameterisation": {"name": "radial"}}


def job(name: str, config: dict, mesh: Mesh, steps: int, repeat: int) -> dict:
    """The whole run against basis evaluation + one bare GEMM of the same shapes."""

    def whole():
        sim = Simulator.from_config(config)  # from the config, registry included
        return sim.run(mesh, steps=steps, seed=0).vertices

    sim = Simulator.from_config(config)
    smap = sim.parameterisation.fit(mesh.vertices, mesh.faces)
    K, V, T1 = sim.basis.size, mesh.n_vertices, steps + 1
    lhs = np.random.default_rng(0).standard_normal((3 * T1, K))

    def bare():
        rows = np.ascontiguousarray(sim.basis.evaluate(smap.points).T)  # (K, V)
        return lhs @ rows

    t_whole, t_bare, t_eval = best_in_turn([whole, bare, lambda: sim.basis.evaluate(smap.points)], repeat)
    alone_whole, alone_bare = best_of(whole, repeat), best_of(bare, repeat)
    return {
        "job": name, "vertices": V, "K": K, "frames": T1, "whole_s": t_whole, "bare_s": t_bare,
        "basis_s": t_eval, "gemm_s": t_bare - t_eval, "ratio": t_whole / t_bare,
        "ratio_own_loops": alone_whole / alone_bare,
    }


def synthesis_rates(repeat: int) -> list[dict]:
    """The synthesis alone against one bare product of the same data, at several sizes."""
    out = []
    for subdivisions, degree, steps in ((5, 15, 100), (6, 15, 100), (6, 31, 100), (7, 31, 100)):
        v, f = sphere(subdivisions)
        sim = Simulator.from_config({**FINE, "basis": {"name": "spherical-harmonics", "max_degree": degree}})
        traj = sim.run(v, f, steps=steps, seed=0)
        K, V, T1 = sim.basis.size, len(v), steps + 1
        lhs = np.random.default_rng(0).standard_normal((3 * T1, K + 3))
        op = np.random.default_rng(1).standard_normal((K + 3, V))
        t_synth = best_of(lambda: traj.frames(0, T1), repeat)
        t_gemm = best_of(lambda: lhs @ op, repeat)
        flops = 2.0 * 3 * T1 * (K + 3) * V
        out.append({"vertices": V, "degree": degree, "frames": T1, "synthesis_s": t_synth, "gemm_s": t_gemm,
                    "GFLOP/s": flops / t_synth / 1e9, "share_of_gemm": t_gemm / t_synth})
    return out


def methods(repeat: int) -> list[dict]:
    """float32 against float64, and the fast transform against the matrix product, by degree.

    Whole runs (from the mesh to all vertices) on the 40 962-vertex icosphere, 101 frames;
    errors relative to the shape's size (its RMS radius) against the float64 matrix run.
    """
    v, f = sphere(6)
    out = []
    for degree in (15, 31, 47, 63):
        sim = Simulator.from_config({**FINE, "basis": {"name": "spherical-harmonics", "max_degree": degree}})
        exact = sim.run(v, f, steps=100, seed=0, synthesis="matrix")
        scale = exact.frame.scale
        row = {"degree": degree, "K": sim.basis.size}
        for label, kw in (("matrix64", {"synthesis": "matrix"}),
                          ("matrix32", {"synthesis": "matrix", "precision": "float32"}),
                          ("transform", {"synthesis": "transform"})):
            row[f"{label}_s"] = best_of(lambda kw=kw: sim.run(v, f, steps=100, seed=0, **kw).vertices, repeat)
            if label != "matrix64":
                err = np.abs(sim.run(v, f, steps=100, seed=0, **kw).vertices - exact.vertices).max() / scale
                row[f"{label}_error"] = float(err)
        out.append(row)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # the bunny's radial map folds; that is not what is measured here
    bunny = load_mesh(MESH_DIR / "bunny_holes.ply", repair=True)
    fine = Mesh(*sphere(7))
    # the paper's run is short: repeated more
    jobs = [job("paper", PAPER, bunny, 40, 6 * args.repeat), job("fine", FINE, fine, 100, args.repeat)]
    rates = synthesis_rates(args.repeat)
    by_method = methods(max(1, args.repeat // 2))
    peak = dgemm_peak()
    print(f"float64 matrix-multiply peak of this machine: {peak:.0f} GFLOP/s\n")
    print(table(jobs, ["job", "vertices", "K", "frames", "whole_s", "basis_s", "gemm_s", "bare_s", "ratio",
                       "ratio_own_loops"]))
    print()
    print(table(rates, ["vertices", "degree", "frames", "synthesis_s", "gemm_s", "GFLOP/s", "share_of_gemm"]))
    print()
    print(table(by_method, ["degree", "K", "matrix64_s", "matrix32_s", "matrix32_error", "transform_s",
                            "transform_error"]))
    path = write_json("simulation", {"peak_gflops": peak, "jobs": jobs, "synthesis": rates, "methods": by_method})
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
