"""The conformal parameterisation against lapy's ``spherical_conformal_map``, and radial projection.

For each closed genus-0 mesh of the shared set (the six friendly ones and the three with
long thin parts: human_man, scorpion, stuffedtoy), runs side by side:

* **ours**: ``conformal_map(v, f)`` (Choi, Lam & Lui 2015 + Möbius balancing), the whole
  pipeline: mesh checks, the map, balancing, the fold checks and repair, alignment; and its
  core alone (:func:`stochshape_plugins.conformal.flash.choi_map`, the same steps lapy takes);
  a mesh it refuses (:class:`~stochshape.errors.FoldedMapError`) is reported as such;
* **cmcf**: ``conformal_map(v, f, method="cmcf")`` (Kazhdan, Solomon & Ben-Chen 2012);
* **lapy**: ``lapy.conformal.spherical_conformal_map`` (if installed: ``pip install
  lapy``, or the project's ``bench`` extra), which stops on several of these meshes;
* **radial**: the normalised direction from the area-weighted centroid (quality only);

and reports seconds (best of ``--repeats``), the mean angle distortion (degrees), the mean
|log area ratio|, flipped triangles and bijectivity from
:func:`stochshape.quality.map_quality`, and the ratios ours / lapy. Then seconds against
vertex count on spot, loop-subdivided 0, 1 and 2 times (2.9k, 11.7k, 46.9k vertices).

``--crowding`` adds the measurements behind the refusals (see :mod:`.folds` of the
plugin): for the balanced cotangent map of each mesh, how many spherical triangles are
smaller than the orientation test can resolve and how many of the folds are among them,
how many separate clusters they form, and the best a Möbius boost can do (a random search
over 2400 boosts); and how often :func:`stochshape.geometry.solid_angles` gets the sign of a
tiny, positively oriented triangle wrong.

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_conformal.py [--repeats 3] [--no-cmcf] [--crowding] [--json out.json]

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

from stochshape.errors import FoldedMapError
from stochshape.geometry import face_areas, solid_angles
from stochshape.meshio import load_mesh
from stochshape.quality import map_quality
from stochshape_plugins.conformal import conformal_map
from stochshape_plugins.conformal.flash import choi_map

MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
CLOSED_GENUS0 = [
    "spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead", "human_man", "scorpion", "stuffedtoy",
]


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
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the Tutte fallback's warning, if any, is in the numbers
            seconds, x = best_of(lambda: fn(v, f), repeats)
    except FoldedMapError as exc:  # the conformal map refuses crowded meshes; time the refusal
        start = time.perf_counter()
        try:
            fn(v, f)
        except FoldedMapError:
            pass
        return {"seconds": time.perf_counter() - start, "error": f"refuses: {exc}", "refused": True}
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
    if r.get("refused"):
        return format(r["seconds"], spec) if key == "seconds" else "refuses"
    if r.get("error"):
        return "fails"
    value = r[key]
    return format(value, spec) if not isinstance(value, bool) else ("yes" if value else "no")


def ratio(a: dict, b: dict, key: str) -> str:
    if a.get("error") or b.get("error") or not b[key]:
        return "-"
    return f"{a[key] / b[key]:.2f}"


def orientation_noise(seed: int = 1, n: int = 20000) -> dict[float, float]:
    """Fraction of tiny positively oriented equilateral triangles that ``solid_angles`` calls folded, by area."""
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((n, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    t1 = np.cross(c, rng.standard_normal((n, 3)))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(c, t1)
    out = {}
    for h in (1e-7, 1e-8, 3e-9, 1e-9, 1e-10):
        corners = [c + h * (np.cos(a) * t1 + np.sin(a) * t2) for a in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)]
        pts = np.concatenate([p / np.linalg.norm(p, axis=1, keepdims=True) for p in corners])
        faces = np.arange(3 * n).reshape(3, n).T
        out[float(np.sqrt(3) / 4 * h * h)] = float(np.mean(solid_angles(pts, faces) <= 0))
    return out


def crowding(results: dict, boosts: int = 2400) -> None:
    """Print the measurements behind the refusals (see the module docstring)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from stochshape_plugins.conformal.folds import ORIENTATION_FLOOR, count_folds
    from stochshape_plugins.conformal.mobius import balance
    from stochshape_plugins.conformal.pipeline import normalised_copy

    print("\n## Orientation test on tiny triangles (solid_angles <= 0 on positively oriented ones)\n")
    print("| spherical area | wrong sign |")
    print("|---:|---:|")
    for area, wrong in orientation_noise().items():
        print(f"| {area:.1e} | {100 * wrong:.1f} % |")
    print(f"\n## Crowding of the balanced cotangent map (floor: spherical area {ORIENTATION_FLOOR:.0e})\n")
    print("| mesh | folds | tiny triangles | folds among them | clusters of tiny triangles "
          "| fewest tiny after any boost |")
    print("|---|---:|---:|---:|---:|---:|")
    rng = np.random.default_rng(0)
    for name in CLOSED_GENUS0:
        v, f = load_mesh(MESH_DIR / f"{name}.obj")
        x, areas, _ = normalised_copy(v, f)
        p, _ = balance(choi_map(x, f), f, areas)
        count = count_folds(p, f, areas)
        a = face_areas(p, f)
        tiny = np.flatnonzero(a < ORIENTATION_FLOOR)
        clusters = 0
        if len(tiny):
            rows = np.repeat(np.arange(len(tiny)), 3)
            incidence = sp.coo_matrix((np.ones(len(rows)), (rows, f[tiny].ravel())), shape=(len(tiny), len(v))).tocsr()
            clusters = connected_components(incidence @ incidence.T, directed=False)[0]
        # A boost x -> c + (1 - |c|^2)(x + c) / |x + c|^2 scales areas by ((1 - |c|^2) / |x + c|^2)^2.
        log_area = np.log(np.maximum(a, 1e-300))
        centres = p[f].mean(axis=1)
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        best = len(tiny)
        for radius in np.repeat([0.3, 0.6, 0.9, 0.99, 0.999, 0.9999], boosts // 6):
            c = rng.standard_normal(3)
            c *= radius / np.linalg.norm(c)
            moved = log_area + 2 * np.log((1 - c @ c) / np.einsum("ij,ij->i", centres + c, centres + c))
            best = min(best, int(np.count_nonzero(moved < np.log(ORIENTATION_FLOOR))))
        results.setdefault("crowding", {})[name] = {
            "folds": count.folded, "tiny": count.tiny, "tiny_folded": count.tiny_folded,
            "clusters": int(clusters), "best_boost": best,
        }
        print(f"| {name} | {count.folded} | {count.tiny} | {count.tiny_folded} | {clusters} | {best} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-cmcf", action="store_true", help="skip conformalized mean-curvature flow")
    parser.add_argument("--crowding", action="store_true", help="also measure the crowding behind the refusals")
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
    print("| mesh | map | flips | bijective | angle mean | angle p95 | mean abs mu | area mean abs log | seconds |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|")
    for name, r in results["meshes"].items():
        for m in ("radial", "ours"):
            q = r[m]
            label = "conformal" if m == "ours" else m
            if q.get("error"):
                print(f"| {name} | {label} | {fmt(q, 'flips', 'd')} | - | - | - | - | - | {fmt(q, 'seconds', '.3f')} |")
                continue
            print(
                f"| {name} | {label} | {q['flips']} | {fmt(q, 'bijective', '')} "
                f"| {q['angle']:.2f} | {q['angle_p95']:.2f} | {q['beltrami']:.3f} | {q['area']:.2f} "
                f"| {q['seconds']:.3f} |"
            )
    for name, r in results["meshes"].items():
        if r["ours"].get("refused"):
            print(f"\nconformal on {name}: {r['ours']['error']}")
    if args.crowding:
        crowding(results)

    print("\n## Seconds against vertex count (spot, loop-subdivided)\n")
    print(
        "| vertices | ours s | core s | lapy s | ours/lapy | ours angle | lapy angle | ours flips "
        "| cmcf s | cmcf angle |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    v0, f0 = load_mesh(MESH_DIR / "spot.obj")
    mesh = trimesh.Trimesh(v0, f0, process=False)
    for _level in range(3):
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
