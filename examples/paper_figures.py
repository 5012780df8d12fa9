"""Reproduce the paper's Ornstein–Uhlenbeck and fractional Brownian motion figures.

Writes two PNG files into an output folder (default ``out/figures``)::

    .venv/bin/python examples/paper_figures.py [OUT] [--mesh SPEC] [--seed N]

* ``ou.png`` (the paper's OU figure, section 4.3): a mesh relaxing to the unit sphere under
  an Ornstein–Uhlenbeck process on its spherical-harmonic coefficients,
  ``dc = -theta (c - s) dt + sigma sqrt(lambda_k) dB`` with ``s`` the sphere's
  coefficients. The mesh is the built-in bumpy blob by default, radially projected and
  moved by the additive rule (so that the shape function is the mesh itself and relaxing
  it to the sphere's coefficients makes it round). On a mesh that is not star-shaped
  (``--mesh ../shared/data/meshes/spot.obj``) the radial map folds, and the part of the
  mesh that the degree-15 basis cannot represent is carried along unchanged.
* ``fbm.png`` (the paper's fractional Q-Wiener figure): three rows of fractional
  Brownian motion from the unit sphere, Hurst index 0.3, 0.7 and 0.95 (top to bottom),
  with the paper's radial rule and the same seed (so the same normal draws) in every row. Rough, jittery
  deformations for small ``H``; smooth, persistent ones for ``H`` near 1.

Covariance: the Bessel potential ``scale (1 - Delta)^{-s}``. The parameters below are
chosen to make the figures readable; the paper does not give all of its own.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stochshape import Simulator
from stochshape.meshio import load_shape
from stochshape.render import render_grid, render_strip

OU_CONFIG = {
    "basis": {"name": "spherical-harmonics", "max_degree": 15},
    "parameterisation": {"name": "radial", "update": "additive"},
    "covariance": {"name": "bessel", "s": 2.0, "scale": 1.0},
    "process": {"name": "ou", "theta": 1.5, "sigma": 0.1, "mean": "sphere"},
}
OU_RUN = {"steps": 60, "t_end": 3.0}

FBM_HURSTS = (0.3, 0.7, 0.95)
FBM_CONFIG = {
    "basis": {"name": "spherical-harmonics", "max_degree": 10},
    "parameterisation": {"name": "radial", "update": "radial"},
    "covariance": {"name": "bessel", "s": 1.5, "scale": 0.05},
}
FBM_RUN = {"steps": 100, "t_end": 1.0}


def ou_figure(out: Path, mesh: str, seed: int) -> Path:
    """The OU relaxation of ``mesh`` to the unit sphere, six frames in a strip."""
    vertices, faces = load_shape(mesh)
    sim = Simulator.from_config(OU_CONFIG)
    traj = sim.run(vertices, faces, seed=seed, **OU_RUN)
    labels = [f"t = {t:.1f}" for t in traj.times]
    return render_strip(traj.vertices, faces, out / "ou.png", n=6, labels=labels)


def fbm_figure(out: Path, seed: int) -> Path:
    """Fractional Brownian motion from the unit sphere: one row per Hurst index."""
    vertices, faces = load_shape("builtin:sphere")
    rows = []
    for hurst in FBM_HURSTS:
        sim = Simulator.from_config({**FBM_CONFIG, "process": {"name": "fbm", "hurst": hurst}})
        rows.append(sim.run(vertices, faces, seed=seed, **FBM_RUN).vertices)
    labels = [f"H = {h}" for h in FBM_HURSTS]
    return render_grid(rows, faces, out / "fbm.png", n=6, row_labels=labels)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Reproduce the paper's OU and fBM figures as PNG files.")
    parser.add_argument("out", nargs="?", default="out/figures", help="output folder (default out/figures)")
    parser.add_argument("--mesh", default="builtin:blob", help="shape of the OU figure: builtin:NAME or a mesh file")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for path in (ou_figure(out, args.mesh, args.seed), fbm_figure(out, args.seed)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
