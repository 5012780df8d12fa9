"""Harmonics through each map on the hard meshes: how closely they reconstruct a mesh at equal budgets.

:func:`stochshape.compare.compare_reconstruction` with spherical harmonics alone and the
``conformal``, ``area-preserving`` and ``radial`` maps (``allow_folds=True``, so that radial
projection, which folds every mesh here, is measured too; a map that refuses a mesh is a skip
whatever ``allow_folds`` says), budgets 16-1024, linear truncation. Printed:

* the default: spot (friendly) and the three hard meshes (``human_man``, ``scorpion``,
  ``stuffedtoy``) at ``K = 64, 256, 1024``: the RMS vertex distance relative to the
  bounding-box diagonal and, in brackets, the relative L2 error on the sphere, a column per
  map, the smallest RMS distance in bold; then the Chamfer distances at ``K = 256``; then the
  built-in blob at 642 vertices (``stochshape.shapes.blob(3)``) at ``K = 64`` with each map's
  mean angle error;
* ``--folds``: the armadillo with 4096 harmonics (degree 63) through the radial and the
  conformal maps, 2000 surface samples: relative L2 error and Chamfer distance.

``docs/compare.md`` shows both ("The area-preserving map on the hard meshes" and point 6 of
its Results). Run::

    .venv/bin/python benchmarks/bench_hard_meshes.py [--meshes spot,human_man,scorpion,stuffedtoy]
    .venv/bin/python benchmarks/bench_hard_meshes.py --folds

A few minutes each on a 2-core machine.
"""

from __future__ import annotations

import argparse
import types
import warnings

from common import MESH_DIR

from stochshape import Registry, hookimpl
from stochshape.compare import compare_reconstruction
from stochshape.mesh import Mesh
from stochshape.meshio import load_mesh
from stochshape.shapes import blob

MESHES = ("spot", "human_man", "scorpion", "stuffedtoy")
MAPS = ("conformal", "area-preserving", "radial")
BUDGETS = (16, 64, 256, 1024)
SHOWN = (64, 256, 1024)


def registry(maps=MAPS) -> Registry:
    """A registry of spherical harmonics and ``maps`` alone (the installed plugins' classes)."""
    full = Registry()
    plugin = types.ModuleType("bench_hard_meshes_components")
    plugin.register_bases = hookimpl(lambda: [full.get("basis", "spherical-harmonics")])  # type: ignore[attr-defined]
    plugin.register_bases.__name__ = "register_bases"  # type: ignore[attr-defined]
    plugin.register_parameterisations = hookimpl(  # type: ignore[attr-defined]
        lambda: [full.get("parameterisation", m) for m in maps])
    plugin.register_parameterisations.__name__ = "register_parameterisations"  # type: ignore[attr-defined]
    return Registry([plugin], entry_points=False)


def compare(meshes: dict, budgets=BUDGETS, maps=MAPS, samples: int = 20000):
    """The comparison of ``meshes`` (``{name: mesh}``) in harmonics through ``maps``, folds allowed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return compare_reconstruction({n: (m.vertices, m.faces) for n, m in meshes.items()}, {}, budgets=budgets,
                                      registry=registry(maps), surface_samples=samples, allow_folds=True)


def linear(result) -> dict:
    """``{(mesh, map, K): row}`` of the linear truncations."""
    return {(r.input, r.parameterisation, r.K): r for r in result.rows if r.mode == "linear"}


def table_rows(result, meshes, shown=SHOWN, maps=MAPS) -> list[str]:
    """The rows of the hard-mesh table: ``| mesh | K | map ... |``, RMS (relative L2), the best RMS in bold."""
    rows = linear(result)
    out = []
    for mesh in meshes:
        for K in shown:
            measured = {m: rows[(mesh, m, K)] for m in maps if (mesh, m, K) in rows}
            best = min(measured, key=lambda m: measured[m].rms) if measured else None
            cells = []
            for m in maps:
                if m not in measured:
                    cells.append("refuses")
                    continue
                rms = f"{measured[m].rms:.3f}"
                cells.append(f"{f'**{rms}**' if m == best else rms} ({measured[m].rel_l2:.3f})")
            out.append(f"| {mesh} | {K} | " + " | ".join(cells) + " |")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--meshes", default=",".join(MESHES))
    parser.add_argument("--folds", action="store_true", help="the armadillo, 4096 harmonics, radial and conformal")
    args = parser.parse_args(argv)
    if args.folds:
        result = compare({"armadillo": load_mesh(MESH_DIR / "armadillo.obj")}, budgets=(4096,),
                         maps=("conformal", "radial"), samples=2000)
        print("| map | mode | relative L2 | RMS | Chamfer |\n|---|---|---:|---:|---:|")
        for r in result.rows:
            print(f"| {r.parameterisation} | {r.mode} | {r.rel_l2:#.2g} | {r.rms:#.2g} | {r.chamfer:#.2g} |")
        return
    names = args.meshes.split(",")
    result = compare({n: load_mesh(MESH_DIR / f"{n}.obj") for n in names})
    print("| mesh | K | " + " | ".join(MAPS) + " |\n|---|---:|" + "---:|" * len(MAPS))
    print("\n".join(table_rows(result, names)))
    rows = linear(result)
    print("\nChamfer distance at K = 256 (relative to the diagonal):")
    for n in names:
        print(f"{n}: " + ", ".join(f"{m} {rows[(n, m, 256)].chamfer:.2g}" for m in MAPS if (n, m, 256) in rows))
    shape = Mesh(*blob(3))
    small = compare({"blob": shape}, budgets=(64,))
    rows = linear(small)
    full = Registry()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        angles = {m: full.create("parameterisation", m).fit(shape.vertices, shape.faces).quality.angle_mean
                  for m in MAPS}
    print(f"\nbuilt-in blob ({len(shape.vertices)} vertices), K = 64, RMS / diagonal and mean angle error (deg):")
    print(", ".join(f"{m} {rows[('blob', m, 64)].rms:.2g}, {angles[m]:.1f}" for m in MAPS))


if __name__ == "__main__":
    main()
