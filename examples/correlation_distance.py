"""Displacement correlation against surface distance: manifold harmonics and spherical harmonics under each map.

Usage::

    python examples/correlation_distance.py [--out docs/figures/correlation_distance.png] [--meshes spot,goathead,...]
        [--degree 15] [--sources 24]

For each mesh, the exact correlation of two vertices' displacements (one coordinate) of a
Brownian run with the Bessel covariance ``(1 - Delta)^(-2)``,
``C_ij / sqrt(C_ii C_jj)`` with ``C = G E diag(lambda) E^T G`` (``E`` the basis at the
vertices, ``G`` the update rule's gains), is computed for

* ``manifold-harmonics`` with ``K = (degree + 1)^2`` modes (the intrinsic map), and
* ``spherical-harmonics`` to ``degree`` under the ``radial``, ``conformal`` and
  ``area-preserving`` maps (additive rule),

from ``--sources`` random source vertices to every vertex, against the surface distance
between them (exact geodesic distances on the mesh, libigl's ``exact_geodesic``, in units
of the bounding-box diagonal).
The figure shows, per mesh and basis, the median correlation in distance bins with its
5-95 % band. A law of the shape itself falls off with distance the same way everywhere on
it; a law of a map depends on where the map puts each part. Maps that refuse a mesh are
left out of its panel with the reason printed.
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import numpy as np

from stochshape import Simulator
from stochshape.errors import StochShapeError
from stochshape.meshio import load_mesh

MESH_DIR = Path(os.environ.get("STOCHSHAPE_MESHES", Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"))
MAPS = ("radial", "conformal", "area-preserving")
BINS = np.linspace(0.0, 0.6, 25)


def simulator(basis: dict, parameterisation: str) -> Simulator:
    return Simulator.from_config(
        {
            "basis": basis,
            "parameterisation": {"name": parameterisation},
            "covariance": {"name": "bessel", "s": 2.0, "scale": 1.0},
            "process": {"name": "brownian"},
        }
    )


def vertex_rows(sim: Simulator, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``(V, K)`` rows ``g_i E[i, :] sqrt(lambda)``: their inner products are the vertex covariance."""
    prepared = sim.prepare(v, f, steps=1, allow_folds=True)
    E = np.asarray(prepared.basis_rows).T
    gains = prepared.map.gains(v)
    g = prepared.frame.scale if gains is None else gains[:, None]
    return g * E * np.sqrt(prepared.simulator.eigenvalues)


def geodesic_distances(v: np.ndarray, f: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Exact geodesic distances on the mesh from each source to every vertex, ``(S, V)``.

    libigl's ``exact_geodesic`` (the MMP algorithm: shortest paths across the triangles,
    not only along their edges).
    """
    import igl

    vv, ff = np.ascontiguousarray(v, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64)
    none, every = np.array([], dtype=np.int64), np.arange(len(v), dtype=np.int64)
    return np.stack([igl.exact_geodesic(vv, ff, np.array([s], dtype=np.int64), none, every, none) for s in sources])


def curves(rows: np.ndarray, dist: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Per distance bin: 5 %, median and 95 % of the correlation, ``(3, bins)``."""
    norm = np.sqrt((rows**2).sum(axis=1))
    corr = (rows[sources] @ rows.T) / (norm[sources, None] * norm[None, :])
    which = np.digitize(dist.ravel(), BINS) - 1
    out = np.full((3, len(BINS) - 1), np.nan)
    for b in range(len(BINS) - 1):
        sel = corr.ravel()[which == b]
        if sel.size > 20:
            out[:, b] = np.percentile(sel, [5, 50, 95])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/correlation_distance.png"))
    parser.add_argument("--meshes", default="spot.obj,goathead.obj,bunny_closed.obj,hand_closed.obj")
    parser.add_argument("--degree", type=int, default=15)
    parser.add_argument("--sources", type=int, default=24)
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in args.meshes.split(",") if (MESH_DIR / n).is_file()]
    K = (args.degree + 1) ** 2
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False, sharey=True)
    centres = 0.5 * (BINS[1:] + BINS[:-1])
    summary = []
    for ax, name in zip(axes[0], names):
        mesh = load_mesh(MESH_DIR / name)
        v, f = mesh.vertices, mesh.faces
        sources = np.random.default_rng(0).choice(len(v), size=min(args.sources, len(v)), replace=False)
        dist = geodesic_distances(v, f, sources) / mesh.diagonal
        models = {"manifold-harmonics": ({"name": "manifold-harmonics", "n_modes": K}, "intrinsic")}
        models |= {f"SH, {m}": ({"name": "spherical-harmonics", "max_degree": args.degree}, m) for m in MAPS}
        for label, (basis, param) in models.items():
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rows = vertex_rows(simulator(basis, param), v, f)
            except StochShapeError as exc:
                print(f"{name}, {label}: left out ({exc})")
                continue
            c = curves(rows, dist, sources)
            line, = ax.plot(centres, c[1], label=label, lw=2 if label == "manifold-harmonics" else 1.2)
            ax.fill_between(centres, c[0], c[2], color=line.get_color(), alpha=0.12)
            at = np.searchsorted(centres, 0.2)
            summary.append((name, label, float(c[1, at]), float(c[0, at]), float(c[2, at])))
        ax.set_title(f"{name} ({len(v)} vertices)")
        ax.set_xlabel("geodesic distance / bounding-box diagonal")
        ax.axhline(0.0, color="0.7", lw=0.8)
    axes[0, 0].set_ylabel("displacement correlation")
    axes[0, -1].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    print("| mesh | basis | median at 0.2 | 5-95 % |")
    print("|---|---|---|---|")
    for name, label, med, lo, hi in summary:
        print(f"| {name} | {label} | {med:.3f} | {lo:.2f}-{hi:.2f} |")


if __name__ == "__main__":
    main()
