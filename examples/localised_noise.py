"""Noise on Spot the cow's head only: HEALPix Haar wavelets next to spherical harmonics.

Writes two PNG files into an output folder (default ``out/localised``)::

    .venv/bin/python examples/localised_noise.py [OUT] [--mesh PATH] [--seed N] [--steps N] [--level J]

* ``localised_noise.png``: two rows of a Brownian motion of the mesh (the area-preserving
  map, additive rule), five frames from ``t = 0`` to ``t = 1``. Top: ``healpix-haar`` with the
  ``localised`` covariance, whose region is the cow's head (its vertices in front of and
  above the body, covered by discs on the sphere with :func:`region_from_vertices`).
  Bottom: ``spherical-harmonics`` with the same base law (``level-decay``), scaled to the
  same variance on the head: harmonics have no locations, so ``localised`` refuses them
  (the script prints the error) and their noise moves the whole cow.
* ``localised_paths.png``: the start shape and four independent paths at ``t = 1`` under
  the localised covariance: the head differs from path to path, the body hardly moves.

It also prints the mean vertex variance on the head divided by that away from it, for
both runs, computed exactly from the basis values (``Var v_i = t sum_k lambda_k E_ik^2``):
18.4 for the wavelets, 1.0 for harmonics (docs/wavelets.md).

Haar noise is constant on each HEALPix pixel, so the head creases along pixel edges: its
samples lie in ``H^s`` only for ``s < 1/2`` (see ``docs/wavelets.md``). The map is the
area-preserving one: HEALPix pixels have equal areas on the sphere, so through this map they
have equal areas on the cow, and the head keeps its share of the surface (radial projection
folds Spot; the conformal map shrinks the head to a few pixels).

The mesh is ``spot.obj`` of the shared test meshes (``../shared/data/meshes`` beside the
project) unless ``--mesh`` names another; the head selection below fits Spot only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stochshape import IncompatibleComponentsError, Mesh, Registry, Simulator
from stochshape.meshio import load_mesh
from stochshape.render import render_grid, render_strip
from stochshape_plugins.regions import region_from_vertices, region_weight

#: Spot the cow, shipped with the repository's tests (public domain).
DEFAULT_MESH = Path(__file__).resolve().parents[1] / "tests" / "data" / "spot.obj"

#: The base law of both runs; for harmonics its scale is recomputed (see calibrated_scale).
BASE = {"name": "level-decay", "alpha": 2.0, "scale": 0.004, "min_level": 1}
HARMONIC_BASIS = {"name": "spherical-harmonics", "max_degree": 15}
#: Equal-area pixels on the sphere are equal areas of the cow (see the module docstring).
PARAMETERISATION = {"name": "area-preserving"}
#: Spot is y-up with its head towards -z; the renderer stands it up by itself (it stands on
#: its hooves). Azimuth 0 looks from +z when y is up, so -55 degrees shows the head from the front left.
VIEW = (15.0, -55.0)


def head_vertices(vertices: np.ndarray) -> np.ndarray:
    """Indices of Spot's head: in front of the body (``z < -0.2``) and above it (``y > 0.1``)."""
    return np.flatnonzero((vertices[:, 2] < -0.2) & (vertices[:, 1] > 0.1))


def exact_variance(sim: Simulator, basis_rows: np.ndarray) -> np.ndarray:
    """Per-vertex variance of one coordinate at ``t = 1`` in the shape's units: ``sum_k lambda_k E_ki^2``, ``(V,)``."""
    return (basis_rows**2 * sim.eigenvalues[:, None]).sum(axis=0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Localised noise on Spot's head, wavelets next to harmonics.")
    parser.add_argument("out", nargs="?", default="out/localised", help="output folder (default out/localised)")
    parser.add_argument("--mesh", default=str(DEFAULT_MESH), help="mesh file (default: Spot the cow)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=40, help="time steps on [0, 1] (default 40)")
    parser.add_argument("--level", type=int, default=4, help="finest Haar level, K = 12 * 4**level (default 4)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    vertices, faces = load_mesh(args.mesh)
    registry = Registry()
    head = head_vertices(vertices)
    smap = registry.create("parameterisation", **PARAMETERISATION).fit(vertices, faces)
    region = region_from_vertices(smap, head, cover=0.15, inside=1.0, outside=0.1)
    weight = region_weight(smap.points, np.array(region["centres"]), radius=region["radius"],
                           falloff=region["falloff"], inside=1.0, outside=0.1)
    away = np.flatnonzero(weight == 0.1)
    print(f"head: {head.size} vertices, {len(region['centres'])} discs of radius {region['radius']:.3f} rad; "
          f"{away.size} vertices beyond the fall-off")

    local = {
        "basis": {"name": "healpix-haar", "level": args.level},
        "parameterisation": PARAMETERISATION,
        "covariance": {"name": "localised", "base": BASE, **region},
        "process": {"name": "brownian"},
    }
    sim_local = Simulator.from_config(local, registry)
    traj_local = sim_local.run(vertices, faces, steps=args.steps, seed=args.seed)
    var_local = exact_variance(sim_local, traj_local.basis_rows)

    try:
        Simulator.from_config({**local, "basis": HARMONIC_BASIS}, registry)
    except IncompatibleComponentsError as exc:
        print(f"spherical harmonics cannot carry it: {exc}")

    # the same base law in harmonics, scaled to the wavelet run's variance on the head
    unit = {**local, "basis": HARMONIC_BASIS, "covariance": BASE}
    sim_probe = Simulator.from_config(unit, registry)
    _, rows = sim_probe.map(Mesh(vertices, faces))
    scale = BASE["scale"] * var_local[head].mean() / exact_variance(sim_probe, rows)[head].mean()
    sim_global = Simulator.from_config({**unit, "covariance": {**BASE, "scale": scale}}, registry)
    traj_global = sim_global.run(vertices, faces, steps=args.steps, seed=args.seed)
    var_global = exact_variance(sim_global, traj_global.basis_rows)

    for label, var in (("healpix-haar + localised", var_local), ("spherical harmonics", var_global)):
        print(f"{label}: variance on the head / away from it = {var[head].mean() / var[away].mean():.1f}")

    rows = [traj_local.vertices, traj_global.vertices]
    path = render_grid(rows, faces, out / "localised_noise.png", n=5, view=VIEW,
                       row_labels=["Haar wavelets, localised", "spherical harmonics"])
    print(f"wrote {path}")

    paths = sim_local.run(vertices, faces, steps=1, seed=args.seed + 1, n_paths=4)
    finals = np.concatenate([vertices[None], paths.vertices[:, -1]])
    path = render_strip(finals, faces, out / "localised_paths.png", n=5, view=VIEW,
                        labels=["start"] + [f"path {i + 1}, t = 1" for i in range(4)])
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
