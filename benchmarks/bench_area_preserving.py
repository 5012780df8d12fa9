"""The area-preserving parameterisation beside the conformal map and radial projection.

For each closed genus-0 mesh of the shared set (the three hard cases included), runs side by
side, each fitted through the registry with its default parameters:

* **area-preserving**: :class:`stochshape_plugins.area_preserving.AreaPreserving`;
* **conformal**: the conformal map (Choi, Lam & Lui 2015, Möbius-balanced);
* **radial**: radial projection from the area-weighted centroid;

and prints, as a Markdown table with a row per mesh and the three maps side by side (the
*Results* table of docs/parameterisations.md), flipped triangles, the mean angle error
(degrees) and the mean ``|log(area ratio)|`` from :func:`stochshape.quality.map_quality`, with
chord-triangle and (area-preserving) spherical, solid-angle, areas, and CPU seconds (best of
``--repeats``, the repeats of the three maps interleaved so that they see the same load; the
``--json`` file has wall-clock seconds too).

``--scale`` times the area-preserving map alone on the three scan-size meshes instead (the best
wall-clock time of ``--repeats``, which is what the targets are about: on two CPUs the map makes
two factorisations at once, so its CPU time is more than its wall-clock time):

* ``bunny, holes closed``: the paper's scan, the shared ``bunny_holes.ply`` (loaded with
  ``repair=True``, which drops its unused vertices), each of its five holes closed by a fan
  of triangles about the centroid of its boundary loop: 34 839 vertices, closed, genus 0;
* ``hand_closed x4``: the shared ``hand_closed.obj`` after one midpoint subdivision
  (``trimesh.remesh.subdivide``), 31 966 vertices;
* ``blob-7``: the built-in blob at 7 subdivisions (``stochshape.shapes.blob(7)``), an icosphere
  of 163 842 vertices with a smooth radial bump field.

``--moves`` fits the area-preserving map to the scan-size meshes with its compiled vertex moves
(numba) and with their numpy path, in turn, and prints the best wall-clock time of each and
whether the two maps are the same bit for bit.

``--conformal-weights 0,0.1,0.5`` runs the area-preserving map alone once per weight and prints
a row per mesh, a cell per weight (the trade-off table of docs/parameterisations.md).
``--scale`` prints a row per mesh and map (docs/benchmarks.md). ``--cycles`` prints, per mesh, how
many correction cycles the area-preserving map's finest level ran and the mean ``|log area
ratio|`` it started them at (from the stages the map names, :mod:`stochshape.progress`).
``--meshes`` takes names of shared meshes and built-in shapes (``builtin:blob``); ``--mesh-dir``
names the folder of the shared meshes (by default ``../shared/data/meshes`` beside the project).

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_area_preserving.py [--repeats 3] [--meshes spot,scorpion] [--json out.json]
    .venv/bin/python benchmarks/bench_area_preserving.py --scale [--repeats 1]
    .venv/bin/python benchmarks/bench_area_preserving.py --moves [--repeats 3]
    .venv/bin/python benchmarks/bench_area_preserving.py --conformal-weights 0,0.1,0.5 --repeats 1
    .venv/bin/python benchmarks/bench_area_preserving.py --cycles

On a shared 2-core machine wall-clock timings are indicative only; CPU time is steadier.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import time
import warnings
from pathlib import Path

import numpy as np

from stochshape import Registry
from stochshape.errors import MeshError
from stochshape.meshio import BUILTIN_PREFIX, load_mesh, load_shape
from stochshape.progress import reporting
from stochshape.shapes import blob

MESH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
CLOSED_GENUS0 = ["spot", "blub", "bunny_closed", "armadillo", "hand_closed", "goathead", "human_man", "scorpion",
                 "stuffedtoy"]
MAPS = ("area-preserving", "conformal", "radial")


def closed_holes(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh with each boundary loop closed by a fan about the loop's centroid (one new vertex per hole)."""
    directed = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    keys = {(a, b) for a, b in directed.tolist()}
    nxt = {a: b for a, b in directed.tolist() if (b, a) not in keys}  # boundary half-edges, in face order
    vertices, faces = [v], [f]
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        while nxt[loop[-1]] != start:
            loop.append(nxt.pop(loop[-1]))
        nxt.pop(loop[-1])
        centre = len(v) + len(vertices) - 1
        vertices.append(v[loop].mean(axis=0, keepdims=True))
        # the fan runs against the boundary's direction, so that it is oriented as the mesh
        faces.append(np.array([[b, a, centre] for a, b in zip(loop, loop[1:] + loop[:1])], dtype=f.dtype))
    return np.vstack(vertices), np.vstack(faces)


def scale_meshes(mesh_dir: Path = MESH_DIR) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The three scan-size meshes of ``--scale`` (see the module's notes)."""
    import trimesh

    bunny = load_mesh(mesh_dir / "bunny_holes.ply", repair=True)
    v, f = load_mesh(mesh_dir / "hand_closed.obj")
    return {"bunny, holes closed": closed_holes(bunny.vertices, bunny.faces),
            "hand_closed x4": trimesh.remesh.subdivide(v, f), "blob-7": blob(7)}


def load(name: str, mesh_dir: Path = MESH_DIR):
    """A mesh of ``--meshes``: ``NAME`` is ``NAME.obj`` of the shared folder, ``builtin:NAME`` a built-in shape."""
    return load_shape(name) if name.startswith(BUILTIN_PREFIX) else load_mesh(mesh_dir / f"{name}.obj")


def timed_fit(p, v: np.ndarray, f: np.ndarray):
    """Fit ``p`` to the mesh; returns the map, wall-clock and CPU seconds."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start, cpu = time.perf_counter(), time.process_time()
        smap = p.fit(v, f)
        return smap, time.perf_counter() - start, time.process_time() - cpu


HEADER = ("| mesh | V | map | flips | mean angle error (deg) | mean abs log area ratio, chord | ... spherical | "
          "wall s | CPU s |\n|---|---:|---|---:|---:|---:|---:|---:|---:|")
#: The table of the default run (docs/parameterisations.md, "Results"): one row per mesh, the three maps side by side.
MAPS_HEADER = ("| mesh | V | area-preserving flips | angle | chord | spherical | CPU s | conformal flips | angle | "
               "chord | CPU s | radial flips | angle | chord |\n"
               "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")


def weights_header(weights: list[float]) -> str:
    """The header of the ``--conformal-weights`` table (docs/parameterisations.md, "Area against angles")."""
    cells = " | ".join(f"w={w:g}: flips, angle, chord, spherical, CPU s" for w in weights)
    return f"| mesh | V | {cells} |\n|---|---:|{'---|' * len(weights)}"


def report(mesh: str, n: int, name: str, smap, wall: float, cpu: float, rows: list) -> None:
    q = smap.quality
    rows.append({"mesh": mesh, "vertices": n, "map": name, "flips": q.n_flipped, "bijective": q.bijective,
                 "angle_mean": q.angle_mean, "area_log_mean": q.area_log_mean,
                 "area_log_mean_spherical": q.area_log_mean_spherical, "seconds": wall, "cpu_seconds": cpu})
    print(f"| {mesh} | {n} | {name} | {q.n_flipped} | {q.angle_mean:.2f} | {q.area_log_mean:.3f} | "
          f"{q.area_log_mean_spherical:.3f} | {wall:.2f} | {cpu:.2f} |", flush=True)


def fit_maps(registry: Registry, v: np.ndarray, f: np.ndarray, repeats: int) -> dict:
    """``{map: (map, wall s, CPU s)}`` of :data:`MAPS` (best CPU time of ``repeats``, interleaved), or
    ``{map: "ErrorName"}`` where the map refuses the mesh."""
    maps = {name: registry.create("parameterisation", name) for name in MAPS}
    best: dict = {}
    refused: dict = {}
    for _ in range(repeats):
        for name, p in maps.items():
            try:
                smap, wall, cpu = timed_fit(p, v, f)
            except MeshError as exc:  # the conformal map refuses the meshes it would fold
                refused[name] = type(exc).__name__
                continue
            if name not in best or cpu < best[name][2]:
                best[name] = (smap, wall, cpu)
    return {name: best.get(name, refused.get(name)) for name in MAPS}


def maps_row(mesh: str, n: int, fits: dict) -> str:
    """One row of :data:`MAPS_HEADER` from :func:`fit_maps`."""
    cells = [mesh, str(n)]
    for name in MAPS:
        fit = fits[name]
        if isinstance(fit, str):
            cells += [f"refuses (`{fit}`)", "", ""] + ([""] if name == "area-preserving" else []) + \
                     ([] if name == "radial" else [""])
            continue
        q, cpu = fit[0].quality, fit[2]
        cells += [str(q.n_flipped), f"{q.angle_mean:.2f}", f"{q.area_log_mean:.3f}"]
        if name == "area-preserving":
            cells.append(f"{q.area_log_mean_spherical:.3f}")
        if name != "radial":  # radial projection takes under 0.01 s
            cells.append(f"{cpu:.2f}")
    return "| " + " | ".join(cells) + " |"


def weights_row(mesh: str, n: int, fits: list) -> str:
    """One row of :func:`weights_header`: ``fits`` the ``(map, wall s, CPU s)`` of each weight, in order."""
    cells = [mesh, str(n)]
    for smap, _, cpu in fits:
        q = smap.quality
        cells.append(f"{q.n_flipped}, {q.angle_mean:.1f}, {q.area_log_mean:.3f}, {q.area_log_mean_spherical:.3f}, "
                     f"{cpu:.1f}")
    return "| " + " | ".join(cells) + " |"


def record(mesh: str, n: int, name: str, fit, rows: list) -> None:
    """Append one map's figures (or its refusal) to ``rows``, the ``--json`` output."""
    if isinstance(fit, str):
        rows.append({"mesh": mesh, "vertices": n, "map": name, "refused": fit})
        return
    smap, wall, cpu = fit
    q = smap.quality
    rows.append({"mesh": mesh, "vertices": n, "map": name, "flips": q.n_flipped, "bijective": q.bijective,
                 "angle_mean": q.angle_mean, "area_log_mean": q.area_log_mean,
                 "area_log_mean_spherical": q.area_log_mean_spherical, "seconds": wall, "cpu_seconds": cpu})


CYCLES_HEADER = ("| mesh | V | finest-level cycles | mean abs log area ratio at the first cycle |\n"
                 "|---|---:|---:|---:|")


def finest_level(p, v: np.ndarray, f: np.ndarray) -> tuple[int, float | None]:
    """The finest level's correction cycles of the map and the mean ``|log area ratio|`` it started them at.

    Read from the stages the map names as it goes (:func:`stochshape.progress.stage`, ``correcting
    areas, cycle N (mean |log area ratio| X, ...)``); ``(0, None)`` if it needed none.
    """
    text = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stderr(text), reporting(True):
        warnings.simplefilter("ignore")
        p.fit(v, f)
    cycles = re.findall(r"correcting areas, cycle (\d+) \(mean \|log area ratio\| ([\d.]+)", text.getvalue())
    return (int(cycles[-1][0]), float(cycles[0][1])) if cycles else (0, None)


def moves_in_turn(p, v: np.ndarray, f: np.ndarray, repeats: int) -> dict:
    """The map with compiled vertex moves and with their numpy path, in turn: the best ``(map, wall s)`` of each."""
    from stochshape_plugins.area_preserving import compiled

    original = compiled.newton_kernel
    if original() is None:
        raise SystemExit("--moves needs numba (pip install -e '.[fast]')")
    best: dict = {}
    try:
        for _ in range(repeats):
            for label, choose in (("compiled", original), ("numpy", lambda: None)):
                compiled.newton_kernel = choose
                smap, wall, _cpu = timed_fit(p, v, f)
                if label not in best or wall < best[label][1]:
                    best[label] = (smap, wall)
    finally:
        compiled.newton_kernel = original
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--meshes", default=",".join(CLOSED_GENUS0))
    parser.add_argument("--mesh-dir", type=Path, default=MESH_DIR, help="folder of the shared meshes")
    parser.add_argument("--scale", action="store_true", help="the area-preserving map on the scan-size meshes")
    parser.add_argument("--conformal-weights", help="comma-separated conformal weights of the area-preserving map")
    parser.add_argument("--cycles", action="store_true",
                        help="the area-preserving map's finest-level cycles and where they started")
    parser.add_argument("--moves", action="store_true",
                        help="the scan-size maps with the compiled vertex moves and with their numpy path")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    registry = Registry()
    rows: list = []
    if args.moves:
        print("| mesh | V | compiled moves, wall s | numpy moves, wall s | ratio | the same map bit for bit |\n"
              "|---|---:|---:|---:|---:|---|")
        for mesh, (v, f) in scale_meshes(args.mesh_dir).items():
            best = moves_in_turn(registry.create("parameterisation", "area-preserving"), v, f, args.repeats)
            same = np.array_equal(best["compiled"][0].points, best["numpy"][0].points)
            rows.append({"mesh": mesh, "vertices": len(v), "compiled_s": best["compiled"][1],
                         "numpy_s": best["numpy"][1], "same": same})
            print(f"| {mesh} | {len(v)} | {best['compiled'][1]:.2f} | {best['numpy'][1]:.2f} | "
                  f"{best['numpy'][1] / best['compiled'][1]:.2f} | {'yes' if same else 'no'} |", flush=True)
    elif args.scale:
        print(HEADER)
        for mesh, (v, f) in scale_meshes(args.mesh_dir).items():
            p = registry.create("parameterisation", "area-preserving")
            best = None
            for _ in range(args.repeats):  # the best wall-clock time: the map factors two systems at once on two CPUs
                smap, wall, cpu = timed_fit(p, v, f)
                best = (smap, wall, cpu) if best is None or wall < best[1] else best
            report(mesh, len(v), "area-preserving", *best, rows)
    elif args.cycles:
        print(CYCLES_HEADER)
        for mesh in args.meshes.split(","):
            v, f = load(mesh, args.mesh_dir)
            n, start = finest_level(registry.create("parameterisation", "area-preserving"), v, f)
            rows.append({"mesh": mesh, "vertices": len(v), "cycles": n, "start": start})
            print(f"| {mesh} | {len(v)} | {n} | {'-' if start is None else f'{start:.3f}'} |", flush=True)
    elif args.conformal_weights:
        weights = [float(w) for w in args.conformal_weights.split(",")]
        print(weights_header(weights))
        for mesh in args.meshes.split(","):
            v, f = load(mesh, args.mesh_dir)
            fits = []
            for w in weights:
                p = registry.create("parameterisation", "area-preserving", conformal_weight=w)
                best = None
                for _ in range(args.repeats):
                    smap, wall, cpu = timed_fit(p, v, f)
                    best = (smap, wall, cpu) if best is None or cpu < best[2] else best
                fits.append(best)
                record(mesh, len(v), f"area-preserving, conformal_weight {w:g}", best, rows)
            print(weights_row(mesh, len(v), fits), flush=True)
    else:
        print(MAPS_HEADER)
        for mesh in args.meshes.split(","):
            v, f = load(mesh, args.mesh_dir)
            fits = fit_maps(registry, v, f, args.repeats)
            for name, fit in fits.items():
                record(mesh, len(v), name, fit, rows)
            print(maps_row(mesh, len(v), fits), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
