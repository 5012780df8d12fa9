"""A run conditioned on 5 observed shapes against the same run unconditioned.

Spot (tests/data), spherical harmonics of degree 15 (``K = 256``), 100 steps,
Ornstein–Uhlenbeck, 8 paths with their vertices: :func:`stochshape.conditioning.run_conditioned`
with 5 observations (three exact, two noisy; the shapes of an earlier run) against
:meth:`Simulator.run`. Both include mapping the mesh and synthesising every frame; the
conditioned run also encodes the 5 observed meshes and evaluates the law. Target
(issue 19): within 2x. Run::

    .venv/bin/python benchmarks/bench_conditioning.py [--paths 8] [--steps 100] [--degree 15]
"""

from __future__ import annotations

import argparse

from common import TEST_MESHES, best_in_turn, table, write_json

from stochshape import Simulator
from stochshape.conditioning import Condition, run_conditioned
from stochshape.meshio import load_mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=8)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--degree", type=int, default=15)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    mesh = load_mesh(TEST_MESHES / "spot.obj")
    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": args.degree},
                                 "process": {"name": "ou", "theta": 1.0, "sigma": 1.0}})
    earlier = sim.run(mesh, steps=args.steps, seed=99, allow_folds=True)  # radial map: folds accepted
    picks = [10, 30, 50, 70, 90]
    conds = [Condition(earlier.vertices[i], float(earlier.times[i]), 0.0 if j % 2 == 0 else 0.01)
             for j, i in enumerate(picks)]
    plain = lambda: sim.run(mesh, steps=args.steps, seed=1, n_paths=args.paths, allow_folds=True).vertices  # noqa: E731
    cond = lambda: run_conditioned(sim, mesh, steps=args.steps, seed=1, n_paths=args.paths,  # noqa: E731
                                   conditions=conds, allow_folds=True).vertices
    t_plain, t_cond = best_in_turn([plain, cond], repeat=args.repeats)
    rows = [{"K": sim.basis.size, "steps": args.steps, "paths": args.paths, "observations": len(conds),
             "run_s": t_plain, "conditioned_s": t_cond, "ratio": t_cond / t_plain}]
    print(table(rows, ["K", "steps", "paths", "observations", "run_s", "conditioned_s", "ratio"]))
    print(write_json("conditioning", {"rows": rows}))


if __name__ == "__main__":
    main()
