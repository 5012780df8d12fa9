"""The area-preserving parameterisation beside the conformal map and radial projection.

For each closed genus-0 mesh of the shared set (the three hard cases included), runs side by
side, each fitted through the registry with its default parameters:

* **area-preserving**: :class:`stochshape_plugins.area_preserving.AreaPreserving`;
* **conformal**: the conformal map (Choi, Lam & Lui 2015, Möbius-balanced);
* **radial**: radial projection from the area-weighted centroid;

and reports seconds (best of ``--repeats``, the repeats of the three maps interleaved so that
they see the same load), flipped triangles, the mean angle error (degrees) and the mean
``|log(area ratio)|`` from :func:`stochshape.quality.map_quality`, as a Markdown table.

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_area_preserving.py [--repeats 3] [--meshes spot,scorpion] [--json out.json]

Timings are wall-clock on whatever machine runs it; on a shared 2-core machine they are
indicative only.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

from stochshape import Registry
from stochshape.meshio import load_mesh

MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
CLOSED_GENUS0 = ["spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead", "human_man", "scorpion",
                 "stuffedtoy"]
MAPS = ("area-preserving", "conformal", "radial")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--meshes", default=",".join(CLOSED_GENUS0))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    registry = Registry()
    maps = {name: registry.create("parameterisation", name) for name in MAPS}
    rows = []
    print("| mesh | V | map | flips | mean angle error (deg) | mean abs log area ratio | seconds |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for mesh in args.meshes.split(","):
        v, f = load_mesh(MESH_DIR / f"{mesh}.obj")
        best = {name: float("inf") for name in MAPS}
        result = {}
        for _ in range(args.repeats):
            for name, p in maps.items():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    start = time.perf_counter()
                    result[name] = p.fit(v, f)
                    best[name] = min(best[name], time.perf_counter() - start)
        for name in MAPS:
            q = result[name].quality
            row = {"mesh": mesh, "vertices": len(v), "map": name, "flips": q.n_flipped, "bijective": q.bijective,
                   "angle_mean": q.angle_mean, "area_log_mean": q.area_log_mean, "seconds": best[name]}
            rows.append(row)
            print(f"| {mesh} | {len(v)} | {name} | {q.n_flipped} | {q.angle_mean:.2f} | {q.area_log_mean:.3f} | "
                  f"{best[name]:.2f} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
