"""Reconstruction error of every registered basis on the shared meshes and test functions.

Usage::

    python examples/compare_reconstruction.py [--out out/compare] [--budgets 16,64,256,1024,4096]

Encodes the closed genus-0 meshes of ``../shared/data/meshes`` (and the analytic test
functions of :func:`stochshape.compare.sphere_functions`) in every registered basis, with
every parameterisation that accepts each mesh (a basis of the mesh itself, such as
``manifold-harmonics``, with the map of the mesh onto itself, ``intrinsic``; for ``auto``,
which only chooses among the maps, the map it chose), and writes ``results.csv``,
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
from stochshape.compare.report import describe_outputs, write_results
from stochshape.errors import StochShapeError
from stochshape.meshio import load_mesh
from stochshape.runfolder import RunFolder

MESH_DIR = Path(os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"))
CLOSED_GENUS0 = ("spot.obj", "blub.obj", "bunny_closed.obj", "armadillo.obj", "hand_closed.obj", "goathead.obj")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/compare"))
    parser.add_argument("--budgets", default=",".join(map(str, BUDGETS)))
    parser.add_argument("--meshes", type=Path, default=MESH_DIR, help="folder of the shared meshes")
    args = parser.parse_args()
    missing = [name for name in CLOSED_GENUS0 if not (args.meshes / name).is_file()]
    if missing:
        parser.exit(1, f"{parser.prog}: error: {str(args.meshes)!r} does not hold {', '.join(missing)}; give the "
                       "folder of the shared meshes with --meshes (or STOCHSHAPE_MESHES)\n")
    try:
        budgets = [int(k) for k in args.budgets.split(",")]
    except ValueError:
        parser.exit(2, f"{parser.prog}: error: --budgets must be comma-separated integers, got {args.budgets!r}\n")
    try:
        with RunFolder(args.out, command="compare", inputs=[args.meshes / n for n in CLOSED_GENUS0]) as folder:
            meshes = {name.removesuffix(".obj"): load_mesh(args.meshes / name) for name in CLOSED_GENUS0}
            result = compare_reconstruction(meshes, budgets=budgets, progress=True)
            paths = write_results(result, folder.path)
    except StochShapeError as exc:
        parser.exit(1, f"{parser.prog}: error: {exc}\n")
    print(f"{len(result.rows)} measurements, {len(result.skipped)} skips (reasons in skipped.csv and summary.md)")
    print(f"wrote {describe_outputs(paths)} to {args.out}")


if __name__ == "__main__":
    main()
