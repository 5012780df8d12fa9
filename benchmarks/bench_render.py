"""Rendering a 40-frame trajectory of the 34 834-vertex bunny: the GIF and the strip.

The trajectory is ``bunny_holes.ply`` (from the shared meshes; the built-in blob at
40 962 vertices when absent) plus a smooth displacement that grows over ``T`` frames
(default 40): ``v + t * A * sin(2 pi v[:, (1, 2, 0)] / L)`` with ``A`` 4 % and ``L`` 60 %
of the mesh's size. Timed, best of ``--repeats``:

* **new**: :func:`stochshape.render.render_gif` (all frames, 320 x 320) plus
  :func:`~stochshape.render.render_strip` (6 panels of 240 x 240), as the command line
  writes them, with time labels; also drawing one picture at a time (the renderer draws
  a trajectory's pictures on one thread per core, up to 4), with ``color_by="displacement"`` and
  with flat shading;
* **old**: the renderer this one replaced, kept here only for comparison: faces culled,
  sorted by depth and painted back to front, one :meth:`PIL.ImageDraw.ImageDraw.polygon`
  call per triangle, on a twice-larger picture averaged down, z up and fixed.

Run on demand, not part of the test suite::

    .venv/bin/python benchmarks/bench_render.py [--frames 40] [--repeats 3] [--no-old] [--json out.json] [--keep DIR]

``--keep DIR`` also leaves the pictures in ``DIR`` to look at. The cases take turns, round
after round; the table gives the best and median wall-clock seconds and the best CPU
seconds (all threads) of each. On a shared machine compare the ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from common import MESH_DIR
from PIL import Image, ImageDraw

from stochshape import render
from stochshape.atomic import atomic_path
from stochshape.meshio import load_mesh
from stochshape.render import frame_bounds, frame_indices, render_gif, render_strip
from stochshape.shapes import blob


def trajectory(frames: int) -> tuple[np.ndarray, np.ndarray, str]:
    """``(T, V, 3)`` frames of the bunny under a growing smooth displacement, its faces, its name."""
    path = MESH_DIR / "bunny_holes.ply"
    v, f = load_mesh(path, repair=True) if path.is_file() else blob(subdivisions=6)
    size = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    t = np.linspace(0.0, 1.0, frames)[:, None, None]
    wave = np.sin(2 * np.pi * v[:, [1, 2, 0]] / (0.6 * size))
    return v[None] + t * 0.04 * size * wave[None], f, path.name if path.is_file() else "builtin blob"


# --------------------------------------------------------------------------- the old renderer, for comparison


def _old_draw(vertices, faces, size, view, bounds, closed) -> Image.Image:
    """One picture as the replaced renderer made it (painter's algorithm, z up)."""
    el, az = np.radians(view)
    toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.array([-np.sin(az), np.cos(az), 0.0])
    camera = np.stack([right, np.cross(toward, right), toward])
    centre, radius = bounds
    w, h = 2 * size[0], 2 * size[1]
    p = (vertices - centre) @ camera.T
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    facing = normal[:, 2]
    if closed:
        orientation = np.sign(np.einsum("ij,ij->", a, normal))
        keep = orientation * facing > 0
    else:
        keep = facing != 0
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(p[:, 2][faces[idx]].sum(axis=1), kind="stable")]
    n = normal[idx] * np.sign(facing[idx])[:, None]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    light = np.array([0.0, 0.35, 1.0]) / np.linalg.norm([0.0, 0.35, 1.0])
    shade = 0.25 + 0.75 * np.clip(n @ light, 0.0, 1.0)
    rgb = np.clip(np.round(shade[:, None] * np.array([0.75, 0.78, 0.85]) * 255.0), 0, 255).astype(np.uint8)
    scale = 0.5 * 0.92 * min(w, h) / radius
    xy = np.stack([0.5 * w + scale * p[:, 0], 0.5 * h - scale * p[:, 1]], axis=1)
    image = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(image)
    for poly, ink in zip(xy[faces[idx]].reshape(-1, 6).tolist(), map(tuple, rgb.tolist())):
        draw.polygon(poly, fill=ink)
    return image.reduce(2)


def old_gif_and_strip(frames: np.ndarray, faces: np.ndarray, out: Path) -> None:
    """The GIF (all frames, 320 px) and the 6-panel strip (240 px), the replaced way."""
    bounds = frame_bounds(frames)
    view = (20.0, 30.0)
    images = [_old_draw(fr, faces, (320, 320), view, bounds, False) for fr in frames]
    first = images[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    rest = [im.quantize(palette=first, dither=Image.Dither.NONE) for im in images[1:]]
    with atomic_path(out / "old.gif") as tmp:
        first.save(tmp, format="GIF", save_all=True, append_images=rest, duration=100, loop=0)
    picks = frame_indices(len(frames), 6)
    strip = Image.new("RGB", (240 * len(picks), 240), (255, 255, 255))
    for k, i in enumerate(picks):
        strip.paste(_old_draw(frames[i], faces, (240, 240), view, bounds, False), (240 * k, 0))
    with atomic_path(out / "old.png") as tmp:
        strip.save(tmp, format="PNG")


# --------------------------------------------------------------------------- timing


def timed_round_robin(cases: list[tuple[str, Callable[[], object]]], repeats: int) -> dict[str, dict[str, float]]:
    """Wall and CPU seconds of each case, best and median of ``repeats`` rounds.

    The cases take turns (one warm-up call each, then round after round), so that each
    sees the same share of a busy machine's good and bad moments.
    """
    for _, fn in cases:
        fn()
    wall: dict[str, list[float]] = {label: [] for label, _ in cases}
    cpu: dict[str, list[float]] = {label: [] for label, _ in cases}
    for _ in range(repeats):
        for label, fn in cases:
            start, start_cpu = time.perf_counter(), time.process_time()
            fn()
            wall[label].append(time.perf_counter() - start)
            cpu[label].append(time.process_time() - start_cpu)
    return {
        label: {"best": min(wall[label]), "median": float(np.median(wall[label])), "cpu_best": min(cpu[label])}
        for label, _ in cases
    }


def single_threaded(fn: Callable[[], None]) -> Callable[[], None]:
    """``fn`` with the renderer drawing one picture at a time."""

    def run() -> None:
        saved, render._WORKERS = render._WORKERS, 1
        try:
            fn()
        finally:
            render._WORKERS = saved

    return run


def machine() -> str:
    """The processor, its cores and the library versions, in one line."""
    import PIL

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (
        f"{model}, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"numpy {np.__version__}, Pillow {PIL.__version__}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-old", action="store_true", help="skip the replaced renderer (slow)")
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    parser.add_argument("--keep", type=Path, help="leave the pictures in this folder")
    args = parser.parse_args(argv)
    frames, faces, name = trajectory(args.frames)
    labels = [f"t = {t:.2f}" for t in np.linspace(0.0, 1.0, args.frames)]
    out = args.keep or Path(tempfile.mkdtemp(prefix="bench_render_"))
    out.mkdir(parents=True, exist_ok=True)

    def new(tag: str, **options) -> Callable[[], None]:
        def run() -> None:
            render_gif(frames, faces, out / f"{tag}.gif", labels=labels, **options)
            render_strip(frames, faces, out / f"{tag}.png", n=6, labels=labels, **options)

        return run

    cases = [
        ("new: GIF + strip", new("new")),
        ("new: GIF + strip, one thread", single_threaded(new("one_thread"))),
        ("new: GIF alone", lambda: render_gif(frames, faces, out / "gif_only.gif", labels=labels)),
        ("new: strip alone", lambda: render_strip(frames, faces, out / "strip_only.png", n=6, labels=labels)),
        ("new, color_by='displacement'", new("displacement", color_by="displacement")),
        ("new, shading='flat'", new("flat", shading="flat")),
    ]
    if not args.no_old:
        old = ("old (painter's algorithm, one polygon call per face)", lambda: old_gif_and_strip(frames, faces, out))
        cases.append(old)
    results = {
        "mesh": name,
        "vertices": int(frames.shape[1]),
        "faces": int(faces.shape[0]),
        "frames": args.frames,
        "gif": "320 x 320, every frame",
        "strip": "6 panels of 240 x 240",
        "machine": machine(),
        "load_average_before": os.getloadavg()[0],
        "seconds": {},
    }
    results["seconds"] = timed_round_robin(cases, args.repeats)
    results["load_average_after"] = os.getloadavg()[0]
    base = results["seconds"]["new: GIF + strip"]["best"]
    print(f"{name}: {frames.shape[1]} vertices, {faces.shape[0]} faces, {args.frames} frames;", end=" ")
    print("GIF 320 px + strip 6 x 240 px")
    print(f"{'renderer':56s} {'best s':>8s} {'median s':>9s} {'cpu s':>7s} {'x new':>7s}")
    for label, t in results["seconds"].items():
        print(f"{label:56s} {t['best']:8.3f} {t['median']:9.3f} {t['cpu_best']:7.3f} {t['best'] / base:7.2f}")
    print(f"{results['machine']}; load average {results['load_average_before']:.1f} before, "
          f"{results['load_average_after']:.1f} after")
    if args.keep:
        print(f"pictures in {out}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
