"""The contrast of localised Haar noise on Spot's head: variance inside the region against beyond it.

Spot the cow (the shipped ``tests/data/spot.obj``, 2930 vertices) through radial projection;
the region is the head (the vertices in front, ``z < -0.2``, and above the body, ``y > 0.1``)
covered by discs (:func:`stochshape_plugins.regions.region_from_vertices`, ``cover = 0.15``);
the covariance ``localised`` with ``inside = 1``, ``outside = 0.1`` over ``level-decay``
(``alpha = 2``) in ``healpix-haar``. Printed: the mean vertex variance (three coordinates, at
unit time) on the head divided by its mean on the vertices beyond the fall-off of every disc
(weight ``outside``), exactly (from the basis values and the eigenvalues) and over 300
simulated paths (seed 7); the same with ``inside = outside``; and exactly with ``min_level``
2 (level 3) and 3 (level 4). ``docs/wavelets.md`` ("Contrast") quotes the figures. Run::

    .venv/bin/python benchmarks/bench_localised_contrast.py

A few seconds.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from stochshape import FoldWarning, Registry, Simulator
from stochshape.meshio import load_mesh
from stochshape_plugins.regions import region_from_vertices, region_weight

SPOT = Path(__file__).resolve().parents[1] / "tests" / "data" / "spot.obj"
PATHS, SEED = 300, 7
DIGITS = 3  #: significant digits of the printed ratios


def head(v: np.ndarray) -> np.ndarray:
    """Spot's head: the vertices in front (``-z``) and above the body."""
    return np.flatnonzero((v[:, 2] < -0.2) & (v[:, 1] > 0.1))


def simulator(region: dict, level: int, min_level: int, inside: float) -> Simulator:
    base = {"name": "level-decay", "alpha": 2.0, "scale": 1e-3, "min_level": min_level}
    return Simulator.from_config({
        "basis": {"name": "healpix-haar", "level": level},
        "parameterisation": {"name": "radial"},
        "covariance": {"name": "localised", "base": base, **(region | {"inside": inside})},
        "process": {"name": "brownian"},
    })


def ratios(level: int = 3, min_level: int = 0, inside: float = 1.0, paths: int = 0) -> dict:
    """Head / beyond-the-fall-off variance ratio: ``exact``, and ``sampled`` over ``paths`` paths if any."""
    mesh = load_mesh(SPOT)
    v, f = mesh.vertices, mesh.faces
    region = region_from_vertices(Registry().create("parameterisation", "radial").fit(mesh), head(v), cover=0.15,
                                  inside=1.0, outside=0.1)
    sim = simulator(region, level, min_level, inside)
    smap, rows = sim.map(mesh)
    rows = np.asarray(rows)
    weight = region_weight(smap.points, np.array(region["centres"]), radius=region["radius"],
                           falloff=region["falloff"], inside=1.0, outside=0.1)
    inner, outer = head(v), np.flatnonzero(weight == 0.1)
    exact = (rows**2 * sim.eigenvalues[:, None]).sum(axis=0)
    out = {"discs": len(region["centres"]), "radius": region["radius"], "falloff": region["falloff"],
           "head": inner.size, "beyond": outer.size, "exact": exact[inner].mean() / exact[outer].mean()}
    if paths:
        traj = sim.run(v, f, steps=1, seed=SEED, n_paths=paths)
        delta = traj.increments[:, -1] - traj.increments[:, 0]  # (P, K, 3)
        K, V = rows.shape
        moved = (delta.transpose(0, 2, 1).reshape(-1, K) @ rows).reshape(paths, 3, V)
        sample = moved.var(axis=0, ddof=1).sum(axis=0)
        out["sampled"] = sample[inner].mean() / sample[outer].mean()
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.parse_args(argv)
    warnings.simplefilter("ignore", FoldWarning)  # radial projection folds Spot: the measurement is of the map as it is
    cases = (("healpix-haar level 3, min_level 0", {}), ("inside = outside", {"inside": 0.1}),
             ("min_level 2 (level 3)", {"min_level": 2}), ("min_level 3 (level 4)", {"level": 4, "min_level": 3}))
    for i, (label, kwargs) in enumerate(cases):
        r = ratios(paths=PATHS, **kwargs)
        if i == 0:
            print(f"region: {r['head']} head vertices, {r['discs']} discs of radius {r['radius']:.3f} rad, "
                  f"falloff {r['falloff']:.3f}; {r['beyond']} vertices beyond the fall-off")
        print(f"{label}: head / beyond variance ratio exact {r['exact']:#.{DIGITS}g}, "
              f"over {PATHS} paths {r['sampled']:#.{DIGITS}g}")

if __name__ == "__main__":
    main()
