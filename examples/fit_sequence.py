"""Fit a mesh sequence end to end: Spot the cow under a known Ornstein–Uhlenbeck process.

    .venv/bin/python examples/fit_sequence.py [OUT] [--mesh PATH] [--steps N] [--seed N]

1. Simulates the future of a mesh (default Spot the cow, ``tests/data/spot.obj``) under a
   known OU process (``theta = 2``, ``mean = "start"``) with a power-law covariance
   (``alpha = 3``, ``scale = 1e-3``) in spherical harmonics up to degree 6, through a
   conformal map, and keeps only the frames: vertex positions ``(T+1, V, 3)`` and their times.
2. Encodes the frames back into coefficients through one map of the first frame
   (:func:`stochshape.inference.encode_sequence`), as one would for a measured sequence.
3. Fits ``brownian``, ``ou`` and ``fbm`` with the power-law family and ranks them by AIC
   and BIC (:func:`stochshape.inference.compare_models`).
4. Writes the report of the best model by BIC into ``OUT`` (default ``out/fit_sequence``):
   ``fit.json``, ``fit.md`` (with the comparison) and ``fit_variance.png``, and prints the
   estimates next to the truth.

``docs/fitting.md`` shows the report of the default run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stochshape import Simulator
from stochshape.inference import compare_models, encode_sequence, write_report
from stochshape.meshio import load_shape

#: Spot the cow, shipped with the repository's tests (public domain).
DEFAULT_MESH = Path(__file__).resolve().parents[1] / "tests" / "data" / "spot.obj"

TRUTH = {"process.theta": 2.0, "covariance.alpha": 3.0, "covariance.scale": 1e-3}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=Path("out/fit_sequence"), help="output folder")
    parser.add_argument(
        "--mesh", default=str(DEFAULT_MESH), help="mesh file or builtin:NAME (default: Spot the cow)"
    )
    parser.add_argument("--degree", type=int, default=6, help="largest harmonic degree (default 6: K = 49)")
    parser.add_argument("--steps", type=int, default=200, help="time steps (default 200)")
    parser.add_argument("--t-end", type=float, default=4.0, help="end time (default 4)")
    parser.add_argument("--seed", type=int, default=7, help="random seed (default 7)")
    args = parser.parse_args(argv)

    vertices, faces = load_shape(args.mesh)
    config = {
        "basis": {"name": "spherical-harmonics", "max_degree": args.degree},
        "parameterisation": {"name": "conformal"},
        "covariance": {"name": "power-law", "alpha": TRUTH["covariance.alpha"], "scale": TRUTH["covariance.scale"]},
        "process": {"name": "ou", "theta": TRUTH["process.theta"], "sigma": 1.0, "mean": "start"},
    }
    sim = Simulator.from_config(config)
    traj = sim.run(vertices, faces, steps=args.steps, t_end=args.t_end, seed=args.seed)
    frames, times = traj.vertices, traj.times  # what a measured sequence gives: meshes and times
    print(f"{Path(args.mesh).name}: {len(vertices)} vertices, {len(frames)} frames to t = {times[-1]:g}")

    seq = encode_sequence(frames, faces, times, basis=config["basis"], parameterisation=config["parameterisation"])
    q = seq.quality
    print(f"map: {q.summary()}")
    print(
        f"encoding residual (RMS / bounding-box diagonal): {seq.residual[0]:.4f} at t_0, "
        f"{seq.residual[-1]:.4f} at the end"
    )

    comparison = compare_models(seq.coefficients, seq.times, covariance={"name": "power-law"}, basis=sim.basis)
    print(comparison.to_markdown())
    best = comparison.results[comparison.best_bic]
    print(f"\nbest by BIC: {comparison.best_bic}; estimates (truth):")
    for key, value in best.params.items():
        truth = f" (true {TRUTH[key]:g})" if key in TRUTH else ""
        print(f"  {key} = {value:.4g} +/- {best.stderr[key]:.2g}{truth}")
    paths = write_report(best, args.out, comparison=comparison, title=f"{Path(args.mesh).name} under a known OU")
    print("wrote " + ", ".join(str(p) for p in paths.values()))


if __name__ == "__main__":
    main()
