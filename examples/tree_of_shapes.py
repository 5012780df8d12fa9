"""A small tree of shapes: simulate it from a mesh, fit the process back, reconstruct the root.

    .venv/bin/python examples/tree_of_shapes.py [OUT] [--mesh PATH] [--seed N]

1. Reads a mesh: by default ``blub.obj`` of the shared set (``../shared/data/meshes``),
   else Spot the cow (``tests/data/spot.obj``), else the built-in blob.
2. Runs Brownian motion (a Bessel covariance, spherical harmonics up to degree 8, the
   conformal map) along an 8-leaf tree from the mesh's shape at the root
   (:func:`stochshape.trees.run_tree`) and saves every node's shape into ``OUT/run``
   (``stochshape.load(OUT / "run").node("A")``), and draws the tree (``OUT/tree.png``) and
   the tree with every node's shape (``OUT/tree_shapes.png``).
3. Forgets everything but the leaves' shapes and the tree, fits the Brownian rate by the
   exact tree likelihood with the root integrated out (:func:`stochshape.trees.fit_tree`,
   ``root="flat"``), and reconstructs the root and the other ancestors
   (:func:`stochshape.trees.reconstruct`).
4. Writes the reconstructed root ``OUT/root.ply`` and prints the fitted rate (truth 1)
   and how far the reconstructed root is from the true one, in posterior sds.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from stochshape import Simulator, load
from stochshape.meshio import load_shape
from stochshape.trees import fit_tree, read_tree, reconstruct, run_tree, tree_law

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("STOCHSHAPE_MESHES", ROOT.parent / "shared" / "data" / "meshes"))
TREE = "(((A:0.4,B:0.4):0.3,(C:0.5,D:0.2):0.2):0.3,((E:0.6,F:0.6):0.2,(G:0.3,H:0.7):0.3):0.2);"


def default_mesh() -> str:
    for path in (SHARED / "blub.obj", ROOT / "tests" / "data" / "spot.obj"):
        if path.is_file():
            return str(path)
    return "builtin:blob"


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=Path("out/tree_of_shapes"))
    parser.add_argument("--mesh", default=None, help="a mesh file or builtin:NAME (default: blub, spot or blob)")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args(argv)
    mesh = load_shape(args.mesh or default_mesh())
    tree = read_tree(TREE)
    sim = Simulator.from_config({
        "basis": {"name": "spherical-harmonics", "max_degree": 8},
        "parameterisation": {"name": "conformal"},
        "covariance": {"name": "bessel", "s": 2.0, "scale": 0.02},
        "process": {"name": "brownian"},
    })
    args.out.mkdir(parents=True, exist_ok=True)
    run = run_tree(sim, mesh, tree=tree, seed=args.seed)
    run.save(args.out / "run", overwrite=True)
    from stochshape.render import plot_tree, render_tree_shapes

    plot_tree(tree, args.out / "tree.png")
    render_tree_shapes(tree, run.vertices, mesh.faces, args.out / "tree_shapes.png", title="Brownian motion on a tree")
    print(f"simulated {mesh.source} ({mesh.n_vertices} vertices) along {len(tree.leaves)} leaves; "
          f"nodes {load(args.out / 'run').nodes}")

    # what an observer has: the leaves' coefficients (in the run's units) and the tree
    leaves = run.paths[tree.leaves]
    fit = fit_tree(tree, leaves, run.prepared.process, sim.eigenvalues, root="flat")
    lo, hi = fit.intervals["rate"]
    law = tree_law(fit.process, tree, np.zeros_like(leaves[0]), fit.rate * sim.eigenvalues)
    rec = reconstruct(law, leaves, root="flat")
    mean, sd = rec.node("root")
    z = (mean - run.paths[0]) / sd[:, None]
    inside = float(np.mean(np.abs(z) <= 1.959964))
    # the root's posterior mean shape, on the mesh (the paths move the mesh from the root)
    rows = np.asarray(run.prepared.basis_rows)  # (K, V), the basis at the mapped vertices
    vertices = mesh.vertices + run.prepared.frame.scale * rows.T @ (mean - run.origin)
    import trimesh

    trimesh.Trimesh(vertices, mesh.faces, process=False).export(args.out / "root.ply")
    print(f"fitted rate {fit.rate:.3f} (95 % interval [{lo:.3f}, {hi:.3f}]; truth 1), loglik {fit.loglik:.1f}")
    print(f"reconstructed root: RMS error {np.sqrt(np.mean(z ** 2)):.2f} posterior sds, "
          f"{100 * inside:.0f} % of coefficients within their 95 % intervals; wrote {args.out / 'root.ply'}")
    return {"rate": fit.rate, "rate_low": lo, "rate_high": hi, "root_inside": inside}


if __name__ == "__main__":
    main()
