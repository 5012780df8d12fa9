"""Reconstruction error of every registered basis on the shared meshes and test functions.

Usage::

    python examples/compare_reconstruction.py [--out out/compare] [--budgets 16,64,256,1024,4096]

Encodes the closed genus-0 meshes of ``../shared/data/meshes`` (and the analytic test
functions of :func:`stochshape.compare.sphere_functions`) in every registered basis, with
every parameterisation that accepts each mesh, and writes ``results.csv``,
``skipped.csv`` (every combination left out, with its reason), ``summary.md`` and
``summary.tex`` (a table per error measure), ``errors.{png,pdf,svg}`` (relative L2 error
against K, a panel per input and map) and ``figures/<input>.{png,pdf,svg}`` (every
measure of one input). This is the same function as ``stochshape compare``; bases
installed later by plugins take part without changes.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from stochshape.compare import BUDGETS, compare_reconstruction
from stochshape.compare_report import describe_outputs, write_results
from stochshape.meshio import load_mesh

MESH_DIR = Path(os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"))
CLOSED_GENUS0 = ("spot.obj", "blub.obj", "bunny_closed.obj", "armadillo.obj", "hand_closed.obj", "goathead.obj")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    parser.add_argument("--budgets", default=",".join(map(str, BUDGETS)))
    parser.add_argument("--meshes", type=Path, default=MESH_DIR, help="folder of the shared meshes")
    args = parser.parse_args()
    meshes = {name.removesuffix(".obj"): load_mesh(args.meshes / name) for name in CLOSED_GENUS0}
    result = compare_reconstruction(meshes, budgets=[int(k) for k in args.budgets.split(",")], progress=True)
    paths = write_results(result, args.out)
    print(f"{len(result.rows)} measurements, {len(result.skipped)} skips (reasons in skipped.csv and summary.md)")
    print(f"wrote {describe_outputs(paths)} to {args.out}")


if __name__ == "__main__":
    main()
