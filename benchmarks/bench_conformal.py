"""The conformal parameterisation against lapy's ``spherical_conformal_map``, and radial projection.

For each closed genus-0 mesh of the shared set, runs side by side:

* **ours**: ``conformal_map(v, f)`` (Choi, Lam & Lui 2015 + Möbius balancing), the whole
  pipeline: mesh checks, the map, balancing, alignment; and its core alone
  (:func:`stochshape_plugins.conformal.flash.choi_map`, the same steps lapy takes);
* **cmcf**: ``conformal_map(v, f, method="cmcf")`` (Kazhdan, Solomon & Ben-Chen 2012);
* **lapy**: ``lapy.conformal.spherical_conformal_map`` (if installed: ``pip install
  lapy``, or the project's ``bench`` extra), which stops on several of these meshes;
* **radial**: the normalised direction from the area-weighted centroid (quality only);

and reports seconds (best of ``--repeats``), the mean angle distortion (degrees),
flipped triangles and bijectivity from :func:`stochshape.quality.map_quality`, and the
ratios ours / lapy. Then seconds against vertex count on spot, loop-subdivided 0, 1 and
2 times (2.9k, 11.7k, 46.9k vertices).

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_conformal.py [--repeats 3] [--no-cmcf] [--json out.json]

Timings are wall-clock on whatever machine runs it; on a shared 2-core machine they
are indicative only, so compare the ratios.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from stochshape.geometry import face_areas
from stochshape.meshio import load_mesh
from stochshape.quality import map_quality
from stochshape_plugins.conformal import conformal_map
from stochshape_plugins.conformal.flash import choi_map

MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
CLOSED_GENUS0 = ["spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead"]


def best_of(fn: Callable[[], np.ndarray], repeats: int) -> tuple[float, np.ndarray]:
    """Best wall-clock seconds over ``repeats`` calls (after a warm-up call), and the last result."""
    out = fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def radial(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Directions from the area-weighted surface centroid."""
    a = face_areas(v, f)
    c = (a[:, None] * v[f].mean(axis=1)).sum(axis=0) / a.sum()
    d = v - c
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def lapy_map():
    """lapy's map as ``fn(v, f) -> points``, or ``None`` when lapy is not installed."""
    try:
        from lapy import TriaMesh
        from lapy.conformal import spherical_conformal_map
    except ImportError:
        return None
    logging.getLogger("lapy").setLevel(logging.ERROR)

    def run(v, f):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            x = spherical_conformal_map(TriaMesh(v, f))
        return x / np.linalg.norm(x, axis=1, keepdims=True)

    return run


def measure(v, f, fn, repeats):
    """``{"seconds", "angle", "flips", "bijective", "area", "error"}`` of one method on one mesh."""
    try:
        seconds, x = best_of(lambda: fn(v, f), repeats)
    except Exception as exc:  # lapy stops on several meshes; record why
        return {"seconds": None, "error": f"{type(exc).__name__}: {exc}"}
    q = map_quality(v, f, x)
    return {
        "seconds": seconds,
        "angle": q.angle_mean,
        "angle_p95": q.angle_p95,
        "flips": q.n_flipped,
        "bijective": q.bijective,
        "area": q.area_log_mean,
        "beltrami": q.beltrami_mean,
        "error": None,
    }


def fmt(r: dict, key: str, spec: str) -> str:
    if r.get("error"):
        return "fails"
    value = r[key]
    return format(value, spec) if not isinstance(value, bool) else ("yes" if value else "no")


def ratio(a: dict, b: dict, key: str) -> str:
    if a.get("error") or b.get("error") or not b[key]:
        return "-"
    return f"{a[key] / b[key]:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-cmcf", action="store_true", help="skip conformalized mean-curvature flow")
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    args = parser.parse_args()
    if not MESH_DIR.is_dir():
        raise SystemExit(f"the shared meshes are not at {MESH_DIR}")
    lapy = lapy_map()
    methods: dict[str, Callable] = {
        "ours": lambda v, f: conformal_map(v, f),
        "core": lambda v, f: choi_map(v, f),
    }
    if not args.no_cmcf:
        methods["cmcf"] = lambda v, f: conformal_map(v, f, method="cmcf")
    if lapy is not None:
        methods["lapy"] = lapy
    methods["radial"] = radial
    results: dict = {"meshes": {}, "scaling": {}}

    print("## Closed genus-0 shared meshes\n")
    print("| mesh | V | ours s | core s | lapy s | ours/lapy time | ours angle | lapy angle | angle ratio "
          "| ours flips | lapy flips | ours bijective | cmcf s | cmcf angle | radial angle | radial flips |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|")
    for name in CLOSED_GENUS0:
        v, f = load_mesh(MESH_DIR / f"{name}.obj")
        row = {m: measure(v, f, fn, 1 if m in ("cmcf", "radial") else args.repeats) for m, fn in methods.items()}
        results["meshes"][name] = {"vertices": len(v), **row}
        la = row.get("lapy", {"error": "not installed"})
        cm = row.get("cmcf", {"error": "skipped"})
        print(
            f"| {name} | {len(v)} | {fmt(row['ours'], 'seconds', '.3f')} | {fmt(row['core'], 'seconds', '.3f')} "
            f"| {fmt(la, 'seconds', '.3f')} | {ratio(row['ours'], la, 'seconds')} "
            f"| {fmt(row['ours'], 'angle', '.2f')} | {fmt(la, 'angle', '.2f')} | {ratio(row['ours'], la, 'angle')} "
            f"| {fmt(row['ours'], 'flips', 'd')} | {fmt(la, 'flips', 'd')} | {fmt(row['ours'], 'bijective', '')} "
            f"| {fmt(cm, 'seconds', '.2f')} | {fmt(cm, 'angle', '.2f')} "
            f"| {fmt(row['radial'], 'angle', '.2f')} | {fmt(row['radial'], 'flips', 'd')} |",
            flush=True,
        )
    failures = {n: r["lapy"]["error"] for n, r in results["meshes"].items() if r.get("lapy", {}).get("error")}
    for name, err in failures.items():
        print(f"\nlapy on {name}: {err}")

    print("\n## Quality report, radial and conformal (ours)\n")
    print("| mesh | map | flips | bijective | angle mean | angle p95 | mean abs mu | area mean abs log |")
    print("|---|---|---:|---|---:|---:|---:|---:|")
    for name, r in results["meshes"].items():
        for m in ("radial", "ours"):
            q = r[m]
            print(
                f"| {name} | {'conformal' if m == 'ours' else m} | {q['flips']} | {fmt(q, 'bijective', '')} "
                f"| {q['angle']:.2f} | {q['angle_p95']:.2f} | {q['beltrami']:.3f} | {q['area']:.2f} |"
            )

    print("\n## Seconds against vertex count (spot, loop-subdivided)\n")
    print(
        "| vertices | ours s | core s | lapy s | ours/lapy | ours angle | lapy angle | ours flips "
        "| cmcf s | cmcf angle |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    v0, f0 = load_mesh(MESH_DIR / "spot.obj")
    mesh = trimesh.Trimesh(v0, f0, process=False)
    for level in range(3):
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        row = {
            m: measure(v, f, fn, 1 if m == "cmcf" or len(v) > 20000 else args.repeats)
            for m, fn in methods.items()
            if m != "radial"
        }
        results["scaling"][len(v)] = row
        la = row.get("lapy", {"error": "not installed"})
        cm = row.get("cmcf", {"error": "skipped"})
        print(
            f"| {len(v)} | {fmt(row['ours'], 'seconds', '.3f')} | {fmt(row['core'], 'seconds', '.3f')} "
            f"| {fmt(la, 'seconds', '.3f')} | {ratio(row['ours'], la, 'seconds')} "
            f"| {fmt(row['ours'], 'angle', '.2f')} | {fmt(la, 'angle', '.2f')} | {fmt(row['ours'], 'flips', 'd')} "
            f"| {fmt(cm, 'seconds', '.2f')} | {fmt(cm, 'angle', '.2f')} |",
            flush=True,
        )
        mesh = mesh.subdivide_loop(1)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str))


if __name__ == "__main__":
    main()
