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


LABELS = ("manifold-harmonics", *(f"SH, {m}" for m in MAPS))
AT = 0.2  #: the distance (in diagonals) of the printed table


def models(degree: int) -> dict[str, tuple[dict, str]]:
    """``{label: (basis config, parameterisation)}`` of the four laws compared, all with ``(degree + 1)^2`` elements."""
    out = {"manifold-harmonics": ({"name": "manifold-harmonics", "n_modes": (degree + 1) ** 2}, "intrinsic")}
    return out | {f"SH, {m}": ({"name": "spherical-harmonics", "max_degree": degree}, m) for m in MAPS}


def mesh_curves(mesh, degree: int, n_sources: int, labels=LABELS) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The geodesic distances from the mesh's sources and ``{label: curves(...)}`` of each law that maps the mesh."""
    v, f = mesh.vertices, mesh.faces
    sources = np.random.default_rng(0).choice(len(v), size=min(n_sources, len(v)), replace=False)
    dist = geodesic_distances(v, f, sources) / mesh.diagonal
    out = {}
    for label, (basis, param) in models(degree).items():
        if label not in labels:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rows = vertex_rows(simulator(basis, param), v, f)
        except StochShapeError as exc:
            print(f"{Path(mesh.source).name if mesh.source else f'{len(v)} vertices'}, {label}: left out ({exc})")
            continue
        out[label] = curves(rows, dist, sources)
    return dist, out


def at_distance(c: np.ndarray) -> str:
    """``median (5-95 %)`` of a law's correlation in the bin of :data:`AT`, as the table prints it."""
    b = np.searchsorted(0.5 * (BINS[1:] + BINS[:-1]), AT)
    return f"{c[1, b]:.3f} ({c[0, b]:.2f}-{c[2, b]:.2f})"


def table_row(name: str, laws: dict[str, np.ndarray]) -> str:
    """One row of the printed table (docs/model.md): the mesh, then each law's :func:`at_distance`, "-" if left out."""
    return "| " + " | ".join([name.removesuffix(".obj"), *(at_distance(laws[lb]) if lb in laws else "-"
                                                          for lb in LABELS)]) + " |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/correlation_distance.png"))
    parser.add_argument("--meshes", default="spot.obj,goathead.obj,bunny_closed.obj,hand_closed.obj")
    parser.add_argument("--degree", type=int, default=15)
    parser.add_argument("--sources", type=int, default=24)
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in args.meshes.split(",") if (MESH_DIR / n).is_file()]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False, sharey=True)
    centres = 0.5 * (BINS[1:] + BINS[:-1])
    rows = []
    for ax, name in zip(axes[0], names):
        mesh = load_mesh(MESH_DIR / name)
        _, laws = mesh_curves(mesh, args.degree, args.sources)
        for label, c in laws.items():
            line, = ax.plot(centres, c[1], label=label, lw=2 if label == "manifold-harmonics" else 1.2)
            ax.fill_between(centres, c[0], c[2], color=line.get_color(), alpha=0.12)
        rows.append(table_row(name, laws))
        ax.set_title(f"{name} ({len(mesh.vertices)} vertices)")
        ax.set_xlabel("geodesic distance / bounding-box diagonal")
        ax.axhline(0.0, color="0.7", lw=0.8)
    axes[0, 0].set_ylabel("displacement correlation")
    axes[0, -1].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    print(f"Correlation at a distance of {AT:g} diagonals, median (5-95 %):")
    print("| mesh | " + " | ".join(LABELS) + " |")
    print("|---|" + "---|" * len(LABELS))
    print("\n".join(rows))


if __name__ == "__main__":
    main()
