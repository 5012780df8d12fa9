"""The default run's displacement on real meshes: how far ``stochshape simulate MESH`` moves each mesh.

For each mesh, the default run (:data:`stochshape.config.DEFAULT_CONFIG`: Brownian motion
with the Bessel covariance ``0.05 (1 - Delta)^-2`` in spherical harmonics to degree 15, to
``t = 1``, in the mesh's own units) through radial projection (``--parameterisation
radial``, which maps every mesh here, Bob and the bunny with holes included), as a Markdown
table: the bounding-box diagonal, the RMS radius (the unit the covariance acts in), the
root-mean-square over the vertices of the *exact* standard deviation of a vertex's
displacement at ``t = 1`` relative to the diagonal (computed from the basis and the
eigenvalues, no sampling), and the RMS displacement of one run (seed 0) relative to it.
``docs/parameterisations.md`` ("The default run on real meshes") shows the table. Run::

    .venv/bin/python benchmarks/bench_default_run.py [--meshes spot,bob,builtin:blob]

A name is a closed shared mesh (``spot`` is ``spot.obj`` of the shared folder), ``bob`` (the
shipped genus-1 mesh), ``bunny_holes`` (the shared scan, repaired on loading) or
``builtin:NAME``. Takes about a minute.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from common import MESH_DIR, TEST_MESHES

from stochshape import Simulator
from stochshape.config import DEFAULT_CONFIG
from stochshape.mesh import Mesh
from stochshape.meshio import BUILTIN_PREFIX, load_mesh, load_shape

MESHES = ("spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead", "human_man", "scorpion",
          "stuffedtoy", "bob", "bunny_holes", "builtin:blob")
#: How the table names the meshes that are not closed genus-0 shared ones.
LABELS = {"bob": "bob (genus 1)", "bunny_holes": "bunny_holes (repaired)"}
HEADER = ("| mesh | diagonal (mesh units) | RMS radius | expected RMS displacement / diagonal | one run, seed 0 |\n"
          "|---|---:|---:|---:|---:|")


def load(name: str, mesh_dir=MESH_DIR) -> Mesh:
    """The mesh a name of :data:`MESHES` stands for."""
    if name.startswith(BUILTIN_PREFIX):
        return load_shape(name)
    if name == "bob":
        return load_mesh(TEST_MESHES / "bob.obj")
    if name == "bunny_holes":
        return load_mesh(mesh_dir / "bunny_holes.ply", repair=True)
    return load_mesh(mesh_dir / f"{name}.obj")


def simulator() -> Simulator:
    """The default run's simulator with radial projection."""
    return Simulator.from_config({"parameterisation": {"name": "radial"}})


def expected_rms_displacement(sim: Simulator, mesh: Mesh) -> float:
    """Root-mean-square over the vertices of the exact standard deviation of ``|v_i(1) - v_i|``.

    Brownian motion: coordinate ``j`` of vertex ``i`` moves by ``g_i sum_k E[k, i] c_kj(1)`` with
    ``Var c_kj(1) = lambda_k``; ``g_i`` the RMS radius under the additive rule, the distance from
    the map's centre otherwise.
    """
    smap, rows = sim.map(mesh)
    rows = np.asarray(rows)
    if smap.update == "additive":
        gain2 = np.full(mesh.n_vertices, mesh.rms_radius**2)
    else:
        gain2 = np.linalg.norm(mesh.vertices - smap.centre, axis=1) ** 2
    return float(np.sqrt((3 * gain2 * (rows**2 * sim.eigenvalues[:, None]).sum(axis=0)).mean()))


def one_run_rms_displacement(sim: Simulator, mesh: Mesh) -> float:
    """RMS over the vertices of ``|v_i(1) - v_i|`` in the default run (its steps, ``t_end`` and seed)."""
    run = DEFAULT_CONFIG["run"]
    traj = sim.run(mesh, steps=run["steps"], t_end=run["t_end"], seed=run["seed"])
    moved = np.asarray(traj.vertices[-1]) - mesh.vertices
    return float(np.sqrt((moved**2).sum(axis=1).mean()))


def row(name: str, mesh: Mesh, sim: Simulator | None = None) -> str:
    """The table's row of one mesh."""
    sim = simulator() if sim is None else sim
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # radial projection folds every real mesh here, and says so
        expected = expected_rms_displacement(sim, mesh)
        sample = one_run_rms_displacement(sim, mesh)
    d = mesh.diagonal
    return (f"| {LABELS.get(name, name)} | {d:#.3g} | {mesh.rms_radius:#.3g} | {100 * expected / d:.1f} % | "
            f"{100 * sample / d:.1f} % |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--meshes", default=",".join(MESHES))
    args = parser.parse_args(argv)
    sim = simulator()
    print(HEADER)
    for name in args.meshes.split(","):
        print(row(name, load(name), sim), flush=True)


if __name__ == "__main__":
    main()
