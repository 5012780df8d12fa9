"""Manifold harmonics at mesh scale: the eigen-solve against a bare ``eigsh``, and ``update_every``.

Two ratios, on a mesh of about 35 000 vertices (the shared ``bunny_holes.ply``, repaired;
without the shared set, Spot midpoint-subdivided twice, 46 754 vertices):

* **eigenpairs**: ``ManifoldHarmonics(n_modes=K).bind(v, f)`` (the whole binding: mesh
  checks, centroid and RMS radius, cotangent and mass matrices, the shift-invert solve, the
  normalisation and signs) against a bare ``scipy.sparse.linalg.eigsh(L, K, M=M,
  sigma=SHIFT)`` on the same matrices, built beforehand (default ``K = 256``; target within
  1.5x);
* **update_every**: a 100-step Brownian run with ``update_every = 10`` (the operator
  recomputed on the current shape 9 times) against the same run with the start's operator
  throughout (``update_every = 0``), both from the mesh to the frames in memory, each with
  its own first binding (default ``K = 64``; target within 3x). It also reports, for each
  update, the block solves it made (``-1``: the full solve) and the bound on the step
  covariance's error it met, against the tolerance (``UPDATE_TOLERANCE``).

Each timing is one call after a warm-up of the code paths on a small mesh (these calls
take tens of seconds; ``--repeats`` takes the best of more), measured in turn so that both
sides of a ratio see the same machine.

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_manifold.py [--modes 256] [--run-modes 64] [--steps 100] [--every 10]
        [--repeats 1] [--skip-eigen] [--skip-update]

Each timing is reported as wall-clock and as the process' CPU time; on a shared 2-core
machine the seconds are indicative only, so compare the ratios, measured side by side.
``--mesh small`` (Spot subdivided once, 11 714 vertices) is for quick checks.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from common import MESH_DIR, TEST_MESHES, machine, settle, write_json

import stochshape_plugins.manifold as manifold
from stochshape import Simulator
from stochshape.mesh import Mesh
from stochshape.meshio import load_mesh
from stochshape.shapes import sphere
from stochshape_plugins.manifold import SHIFT, UPDATE_TOLERANCE, ManifoldHarmonics, mesh_operator


def midpoint_subdivision(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle split in four at its edge midpoints (the surface unchanged)."""
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    m01, m12, m20 = len(v) + inverse.reshape(3, len(f))
    a, b, c = f.T
    faces = np.concatenate([np.stack(t, 1) for t in ((a, m01, m20), (b, m12, m01), (c, m20, m12), (m01, m12, m20))])
    return np.vstack([v, 0.5 * (v[unique[:, 0]] + v[unique[:, 1]])]), faces


def bench_mesh() -> tuple[str, np.ndarray, np.ndarray]:
    """The ~35k-vertex mesh: the shared scan with holes, or Spot subdivided twice."""
    path = MESH_DIR / "bunny_holes.ply"
    if path.is_file():
        m = load_mesh(path, repair=True)
        return "bunny_holes (repaired)", m.vertices, m.faces
    m = load_mesh(TEST_MESHES / "spot.obj")
    v, f = midpoint_subdivision(*midpoint_subdivision(m.vertices, m.faces))
    return "spot, subdivided twice", v, f


def timed(func, repeats: int) -> tuple[float, float]:
    """The best wall-clock time of ``repeats`` calls, and the process CPU time of that call."""
    best = (float("inf"), float("inf"))
    for _ in range(repeats):
        settle()
        start, cpu = time.perf_counter(), time.process_time()
        func()
        best = min(best, (time.perf_counter() - start, time.process_time() - cpu))
    return best


def simulator(modes: int, every: int) -> Simulator:
    return Simulator.from_config(
        {
            "basis": {"name": "manifold-harmonics", "n_modes": modes, "update_every": every},
            "parameterisation": {"name": "intrinsic"},
            "covariance": {"name": "bessel", "s": 2.0, "scale": 0.05},
            "process": {"name": "brownian"},
        }
    )


def recording_updates() -> list[tuple[int, float]]:
    """Record ``(block solves, bound)`` of every update of the operator made from now on."""
    record: list[tuple[int, float]] = []
    solve = manifold.update_eigenpairs

    def recorded(*args, **kwargs):
        update = solve(*args, **kwargs)
        record.append((update.iterations, update.bound))
        return update

    manifold.update_eigenpairs = recorded
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=256, help="eigenpairs of the eigen-solve comparison")
    parser.add_argument("--run-modes", type=int, default=64, help="modes of the update_every comparison")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--skip-eigen", action="store_true")
    parser.add_argument("--skip-update", action="store_true")
    parser.add_argument("--mesh", choices=("bench", "small"), default="bench", help="the 35k mesh, or 11 714 vertices")
    args = parser.parse_args()

    if args.mesh == "small":
        m = load_mesh(TEST_MESHES / "spot.obj")
        name, (v, f) = "spot, subdivided once", midpoint_subdivision(m.vertices, m.faces)
    else:
        name, v, f = bench_mesh()
    print(f"mesh: {name}, {len(v)} vertices; machine: {machine()}")
    sv, sf = sphere(3)  # warm the code paths on a small mesh
    ManifoldHarmonics(n_modes=8).bind(sv, sf)
    _ = simulator(8, 2).run(sv, sf, steps=4, seed=0).vertices
    results: dict[str, object] = {"mesh": name, "vertices": len(v)}

    if not args.skip_eigen:
        mesh = Mesh(v, f)
        L, m = mesh_operator((v - mesh.centroid) / mesh.rms_radius, f)
        M = sp.diags(m).tocsc()
        bare = timed(lambda: spla.eigsh(L, k=args.modes, M=M, sigma=SHIFT, which="LM"), args.repeats)
        ours = timed(lambda: ManifoldHarmonics(n_modes=args.modes).bind(v, f), args.repeats)
        results["eigen"] = {
            "modes": args.modes, "bind_s": ours[0], "bare_eigsh_s": bare[0], "ratio": ours[0] / bare[0],
            "bind_cpu_s": ours[1], "bare_eigsh_cpu_s": bare[1], "cpu_ratio": ours[1] / bare[1],
        }
        print(
            f"K = {args.modes}: bind {ours[0]:.2f} s (CPU {ours[1]:.2f} s), bare eigsh {bare[0]:.2f} s "
            f"(CPU {bare[1]:.2f} s), ratio {ours[0] / bare[0]:.2f} (CPU {ours[1] / bare[1]:.2f})"
        )

    if not args.skip_update:
        def run(every: int):
            return lambda: simulator(args.run_modes, every).run(v, f, steps=args.steps, seed=1).vertices

        fixed = timed(run(0), args.repeats)
        updates = recording_updates()
        moving = timed(run(args.every), args.repeats)
        updates = updates[: len(updates) // args.repeats]
        results["update"] = {
            "updates": [{"block_solves": n, "bound": b} for n, b in updates], "tolerance": UPDATE_TOLERANCE,
            "modes": args.run_modes, "steps": args.steps, "every": args.every, "fixed_s": fixed[0],
            "update_s": moving[0], "ratio": moving[0] / fixed[0], "fixed_cpu_s": fixed[1], "update_cpu_s": moving[1],
            "cpu_ratio": moving[1] / fixed[1],
        }
        print(
            f"{args.steps} steps, K = {args.run_modes}: update_every={args.every} {moving[0]:.2f} s "
            f"(CPU {moving[1]:.2f} s), fixed {fixed[0]:.2f} s (CPU {fixed[1]:.2f} s), ratio {moving[0] / fixed[0]:.2f} "
            f"(CPU {moving[1] / fixed[1]:.2f})"
        )
        print(
            f"updates (block solves, -1 = full solve; bound on the step covariance's error, tolerance "
            f"{UPDATE_TOLERANCE:g}): " + ", ".join(f"({n}, {b:.2g})" for n, b in updates)
        )
    print(f"wrote {write_json('manifold', results)}")


if __name__ == "__main__":
    main()
