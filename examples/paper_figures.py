"""Reproduce every figure of the paper's experiments section from the configs in ``examples/configs``.

Usage::

    .venv/bin/python examples/paper_figures.py [OUT] [--small] [--only NAME[,NAME...]] [--seed N]
                                                [--colors N] [--list]

Each figure is one function below and reads its settings from the TOML configs named after
it (``examples/configs/<name>.toml``); the configs hold the science (covariance, process,
time span, and how the paper's lambda maps to our eigenvalues, in their comments), this
script only runs them and draws the pictures. PNG files go into ``OUT`` (default
``out/figures``):

========================================  ==============================================
file                                      paper figure (section) and configs
========================================  ==============================================
``qwiener_sphere.png``                    Q-Wiener from the sphere, four covariances (4.1):
                                          ``qwiener_sphere_no_decay_25``, ``_inverse_l``,
                                          ``_inverse_l2``, ``_no_decay_225``
``radial_projection_framework.png``       the method on a mesh (4.2):
                                          ``radial_projection_framework``
``torus_identity_49.png``                 the torus with ``Q = Id_49`` (4.2)
``meshes_bessel_25.png``                  ``(1 - Delta)^-1`` on several meshes (4.2):
                                          ``meshes_bessel_25_<mesh>``
``ou_relax_to_sphere.png``                Ornstein-Uhlenbeck relaxing to a sphere (4.3)
``fbm_hurst.png``                         fractional Brownian motion, H = 0.3, 0.7, 0.95
                                          (4.3): ``fbm_hurst_<H>``
``reconstruction.png``, ``_maps.png``     harmonics against wavelets at resolution 5
                                          (5.1): ``reconstruction_harmonics_5``,
                                          ``reconstruction_wavelets_5``
``bridge_sphere_to_<mesh>.png``           Brownian bridges between two shapes (the paper's
                                          passage on bridges, left out of its final text)
========================================  ==============================================

``--small`` draws fewer and smaller panels and samples the reconstruction more coarsely
(for the tests); the simulations themselves are the configs' own in both modes, so the
trajectories are the same. ``--only`` takes figure names (``--list`` prints them).
``--colors N`` saves each PNG with an adaptive palette of ``N`` colours (smaller files, as
in ``docs/figures``). Figures whose mesh is in the shared set
(``../shared/data/meshes`` beside the project) are skipped, with a message, when it is
missing; the meshes figure then draws the rows it has.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from stochshape import Registry, Simulator
from stochshape.config import load_config
from stochshape.geometry import gauss_legendre_grid, to_angles
from stochshape.meshio import BUILTIN_PREFIX
from stochshape.render import frame_bounds, render_grid, render_strip
from stochshape.shapes import sphere
from stochshape.simulator import Trajectory, run_config

CONFIG_DIR = Path(__file__).resolve().parent / "configs"

#: The sphere figure's rows: config and the paper's caption for the row.
SPHERE_ROWS: tuple[tuple[str, str], ...] = (
    ("qwiener_sphere_no_decay_25", "lambda = 1, N = 25"),
    ("qwiener_sphere_inverse_l", "lambda = 1/(l+1)"),
    ("qwiener_sphere_inverse_l2", "lambda = 1/(l+1)^2"),
    ("qwiener_sphere_no_decay_225", "lambda = 1, N = 225"),
)
#: The meshes of the meshes figure, one config (and row) each.
MESH_ROWS: tuple[str, ...] = ("spot", "bunny_closed", "goathead", "hand_closed")
FBM_HURSTS: tuple[str, ...] = ("0.3", "0.7", "0.95")
BRIDGE_TARGETS: tuple[str, ...] = ("spot", "bunny_closed")

#: Process parameters that may name a mesh file.
SHAPE_PARAMETERS: tuple[str, ...] = ("target", "mean")

#: Camera (elevation, azimuth) in degrees for the meshes, seen upright (see :func:`upright`).
MESH_VIEWS: dict[str, tuple[float, float]] = {
    "spot": (15.0, 120.0),
    "bunny_closed": (15.0, -60.0),
    "goathead": (15.0, -60.0),
    "hand_closed": (15.0, -60.0),
}
DEFAULT_VIEW = (20.0, 30.0)


class MissingMesh(FileNotFoundError):
    """A config names a mesh file that is not there (the shared set is not installed)."""


@dataclass(frozen=True)
class Style:
    """How large the pictures are: panels per row, panel size in pixels, sampling of the reconstruction."""

    panels: int = 6
    size: int = 160
    display_subdivisions: int = 5  # icosphere on which the spherical signal is shown
    fine_level: int = 8  # HEALPix level of the pixel averages (wavelet projection)
    quadrature_degree: int = 96  # Gauss-Legendre grid of the harmonic projection
    map_width: int = 360  # longitude samples of the reconstruction maps


FULL = Style()
SMALL = Style(panels=3, size=128, display_subdivisions=3, fine_level=7, quadrature_degree=48, map_width=90)


# --------------------------------------------------------------------------- configs and runs


def config_path(name: str) -> Path:
    """The config file of ``name`` (``examples/configs/<name>.toml``)."""
    path = CONFIG_DIR / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml")))
        raise FileNotFoundError(f"no config {str(path)!r}; the configs are: {known}")
    return path


def figure_config(name: str, seed: int | None = None) -> dict[str, dict[str, Any]]:
    """The full config ``name``, with, if given, the seed replaced.

    :func:`stochshape.config.load_config` makes the mesh paths of a config file (``[run]
    shape``, a bridge's ``target``, an OU ``mean``) relative to the file. Raises
    :class:`MissingMesh` when a named mesh file is absent.
    """
    path = config_path(name)
    conf = load_config(path)
    process = conf["process"]
    for spec in [conf["run"]["shape"], *(process.get(k) for k in SHAPE_PARAMETERS)]:
        if isinstance(spec, str) and _is_file_spec(spec) and not Path(spec).is_file():
            raise MissingMesh(
                f"config {name!r} needs the mesh {spec!r}, which is not there; the shared meshes live in "
                "../shared/data/meshes beside the project (see its README), or set the path in the config"
            )
    if seed is not None:
        conf["run"]["seed"] = seed
    return conf


def _is_file_spec(value: str) -> bool:
    return value not in ("start", "sphere") and not value.startswith(BUILTIN_PREFIX)


def simulate(name: str, seed: int | None = None) -> Trajectory:
    """Run the config ``name`` (:func:`stochshape.simulator.run_config`) and return its trajectory."""
    return run_config(figure_config(name, seed))


def simulator(name: str) -> Simulator:
    """The :class:`~stochshape.Simulator` of the config ``name``, without running it."""
    return Simulator.from_config(figure_config(name))


def upright(vertices: np.ndarray, shape: str) -> np.ndarray:
    """Vertices turned for display: mesh files here are y-up, the renderer is z-up.

    Built-in shapes are returned as they are. Display only; nothing is simulated on the
    turned copy.
    """
    if shape.startswith(BUILTIN_PREFIX):
        return vertices
    v = np.asarray(vertices)
    return np.stack([v[..., 0], -v[..., 2], v[..., 1]], axis=-1)


def normalised(frames: np.ndarray) -> np.ndarray:
    """Frames moved and scaled so that their common framing is the unit ball (one row, own camera)."""
    centre, radius = frame_bounds(frames)
    return (frames - centre) / radius


def time_labels(times: np.ndarray, first: str | None = None) -> list[str]:
    """``"t = ..."`` for every frame; the first one may carry a row name instead of ``t = 0``."""
    labels = [f"t = {t:.3g}" for t in times]
    if first is not None:
        labels[0] = first
    return labels


def stack_rows(images: Sequence[Path], path: Path) -> Path:
    """One PNG with the given images one under the other (left-aligned, white padding)."""
    opened = [Image.open(p).convert("RGB") for p in images]
    width = max(im.size[0] for im in opened)
    out = Image.new("RGB", (width, sum(im.size[1] for im in opened)), (255, 255, 255))
    y = 0
    for im in opened:
        out.paste(im, (0, y))
        y += im.size[1]
    out.save(path, format="PNG")
    return path


def strip_rows(
    rows: Sequence[tuple[np.ndarray, np.ndarray, list[str], tuple[float, float]]], path: Path, style: Style
) -> Path:
    """Rows of panels, each row a trajectory with its own framing, camera and labels.

    ``rows`` holds ``(frames (T, V, 3), faces, labels (one per frame), view)``; each row is
    drawn by :func:`stochshape.render.render_strip` and the rows are stacked.
    """
    with tempfile.TemporaryDirectory() as tmp:
        parts = [
            render_strip(frames, faces, Path(tmp) / f"row{i}.png", n=style.panels, size=(style.size, style.size),
                         view=view, labels=labels)
            for i, (frames, faces, labels, view) in enumerate(rows)
        ]
        return stack_rows(parts, path)


# --------------------------------------------------------------------------- the figures


def qwiener_sphere(out: Path, style: Style, seed: int | None) -> list[Path]:
    """Q-Wiener processes from the unit sphere, one row per covariance (paper, section 4.1).

    Each row has its own framing, so the rows compare in shape; the configs choose each
    row's time span so that the displacements have the same size.
    """
    rows = []
    for name, label in SPHERE_ROWS:
        traj = simulate(name, seed)
        rows.append((normalised(traj.vertices), traj.faces, time_labels(traj.times, label), DEFAULT_VIEW))
    return [strip_rows(rows, out / "qwiener_sphere.png", style)]


def radial_projection_framework(out: Path, style: Style, seed: int | None) -> list[Path]:
    """The method on a mesh: the mesh, its radial projection, the deformed sphere, the moved mesh (section 4.2)."""
    name = "radial_projection_framework"
    conf = figure_config(name, seed)
    traj = run_config(conf)
    smap, frame = traj.map, traj.frame
    centre = smap.centre if smap.centre is not None else frame.centre
    change = traj.basis_rows.T @ traj.increments[-1]  # (V, 3): the deformation of the sphere at t_end
    sphere_points = centre + frame.scale * smap.points
    frames = np.stack([traj.start, sphere_points, sphere_points + frame.scale * change, traj.vertices[-1]])
    labels = ["mesh", "radial projection", f"sphere at t = {traj.times[-1]:.3g}", "mesh moved"]
    shape = conf["run"]["shape"]
    path = render_strip(upright(frames, shape), traj.faces, out / f"{name}.png", n=4, size=(style.size, style.size),
                        view=MESH_VIEWS["spot"], labels=labels)
    return [path]


def torus_identity_49(out: Path, style: Style, seed: int | None) -> list[Path]:
    """The torus under ``Q = Id_49`` through radial projection; the sides do not cross (section 4.2)."""
    name = "torus_identity_49"
    traj = simulate(name, seed)
    path = render_strip(traj.vertices, traj.faces, out / f"{name}.png", n=style.panels, size=(style.size, style.size),
                        view=(35.0, 30.0), labels=time_labels(traj.times))
    return [path]


def meshes_bessel_25(out: Path, style: Style, seed: int | None) -> list[Path]:
    """Q-Wiener processes with ``Q = (1 - Delta)^-1`` on 25 coefficients, one row per mesh (section 4.2).

    Rows whose mesh is missing (the shared set) are left out with a message.
    """
    rows = []
    for mesh in MESH_ROWS:
        name = f"meshes_bessel_25_{mesh}"
        try:
            conf = figure_config(name, seed)
        except MissingMesh as exc:
            print(f"meshes_bessel_25: row {mesh!r} left out: {exc}")
            continue
        traj = run_config(conf)
        frames = normalised(upright(traj.vertices, conf["run"]["shape"]))
        rows.append((frames, traj.faces, time_labels(traj.times, mesh), MESH_VIEWS.get(mesh, DEFAULT_VIEW)))
    if not rows:
        raise MissingMesh("meshes_bessel_25: none of the meshes is there")
    return [strip_rows(rows, out / "meshes_bessel_25.png", style)]


def ou_relax_to_sphere(out: Path, style: Style, seed: int | None) -> list[Path]:
    """An Ornstein-Uhlenbeck process relaxing a mesh to the unit sphere (section 4.3)."""
    name = "ou_relax_to_sphere"
    conf = figure_config(name, seed)
    traj = run_config(conf)
    path = render_strip(upright(traj.vertices, conf["run"]["shape"]), traj.faces, out / f"{name}.png",
                        n=style.panels, size=(style.size, style.size), view=MESH_VIEWS["spot"],
                        labels=time_labels(traj.times))
    return [path]


def fbm_hurst(out: Path, style: Style, seed: int | None) -> list[Path]:
    """Fractional Brownian motion from the sphere, one row per Hurst index, one framing (section 4.3)."""
    rows, faces, times = [], None, None
    for hurst in FBM_HURSTS:
        traj = simulate(f"fbm_hurst_{hurst}", seed)
        rows.append(traj.vertices)
        faces, times = traj.faces, traj.times
    path = render_grid(rows, faces, out / "fbm_hurst.png", n=style.panels, size=(style.size, style.size),
                       row_labels=[f"H = {h}" for h in FBM_HURSTS], labels=time_labels(times))
    return [path]


def bridge_figure(target: str) -> Callable[[Path, Style, int | None], list[Path]]:
    """The figure function of the bridge from the unit sphere to ``target``."""

    def bridge(out: Path, style: Style, seed: int | None) -> list[Path]:
        name = f"bridge_sphere_to_{target}"
        conf = figure_config(name, seed)
        traj = run_config(conf)
        frames = upright(traj.vertices, conf["process"]["target"])  # the target is a y-up mesh file
        path = render_strip(frames, traj.faces, out / f"{name}.png", n=style.panels, size=(style.size, style.size),
                            view=MESH_VIEWS.get(target, DEFAULT_VIEW), labels=time_labels(traj.times))
        return [path]

    bridge.__name__ = bridge.__qualname__ = f"bridge_sphere_to_{target}"
    bridge.__doc__ = f"A Brownian bridge in coefficient space from the unit sphere to {target}."
    return bridge


# --------------------------------------------------------------------------- the reconstruction figure


def _cap(points: np.ndarray, direction: Sequence[float], radius: float) -> np.ndarray:
    d = np.asarray(direction, dtype=np.float64)
    return points @ (d / np.linalg.norm(d)) > math.cos(radius)


def step_signal(points: np.ndarray) -> np.ndarray:
    """The spherical signal of the reconstruction figure: piecewise constant, with sharp edges.

    ``f = 1 + 0.3 [raised cap] - 0.2 [sunken cap] + 0.15 [crenellated belt]`` at unit
    vectors ``(n, 3)``: a cap of radius 0.5 rad, one of 0.35 rad, and six blocks round the
    equator (``|z| < 0.25``, ``sin 6 phi > 0``). The paper does not give its own signal; any
    function with jumps shows what the figure shows.
    """
    _, phi = to_angles(points)
    f = 1.0 + 0.3 * _cap(points, (0.3, 0.2, 1.0), 0.5) - 0.2 * _cap(points, (1.0, -1.0, -0.3), 0.35)
    return f + 0.15 * ((np.abs(points[:, 2]) < 0.25) & (np.sin(6.0 * phi) > 0))


@dataclass(frozen=True)
class Reconstruction:
    """The two reconstructions of :func:`step_signal` and their relative ``L^2`` errors."""

    harmonics: Callable[[np.ndarray], np.ndarray]  # the reconstructed function, at unit vectors
    wavelets: Callable[[np.ndarray], np.ndarray]
    harmonics_size: int
    wavelets_size: int
    harmonics_error: float  # ||f - P f|| / ||f - mean f||
    wavelets_error: float


def reconstruct(style: Style = FULL) -> Reconstruction:
    """``L^2`` projections of :func:`step_signal` onto the two configs' bases.

    Harmonics: quadrature on a Gauss-Legendre grid of degree ``style.quadrature_degree``
    (much finer than the basis, so the jumps do not alias). Wavelets: the basis spans the
    functions constant on its pixels, so the projection is the average over each pixel,
    taken from ``4 ** (fine_level - level)`` sub-pixel centres (HEALPix's nested order
    puts a pixel's sub-pixels next to one another). Errors on the sub-pixel centres.
    """
    harmonics = simulator("reconstruction_harmonics_5").basis
    wavelets = simulator("reconstruction_wavelets_5").basis
    points, weights = gauss_legendre_grid(style.quadrature_degree)
    c_harm = harmonics.evaluate(points).T @ (weights * step_signal(points))
    fine_level = max(style.fine_level, wavelets.level)
    fine, _ = Registry().create("basis", "healpix-haar", level=fine_level).quadrature()  # sub-pixel centres
    values = step_signal(fine)
    c_wav = wavelets.analyse(values.reshape(wavelets.size, -1).mean(axis=1))

    def error(coefficients: np.ndarray, basis: Any) -> float:
        residual = basis.synthesise(coefficients, fine) - values
        return float(np.linalg.norm(residual) / np.linalg.norm(values - values.mean()))

    return Reconstruction(
        harmonics=lambda p: harmonics.synthesise(c_harm, p),
        wavelets=lambda p: wavelets.synthesise(c_wav, p),
        harmonics_size=harmonics.size,
        wavelets_size=wavelets.size,
        harmonics_error=error(c_harm, harmonics),
        wavelets_error=error(c_wav, wavelets),
    )


def reconstruction(out: Path, style: Style, seed: int | None) -> list[Path]:
    """Harmonics up to degree 5 against wavelets at level 5 on a spherical signal (section 5.1).

    Two pictures: ``reconstruction.png`` shows each function as the unit sphere displaced
    radially, ``r = f``; ``reconstruction_maps.png`` shows the values and the errors on
    Mollweide maps (matplotlib).
    """
    rec = reconstruct(style)
    vertices, faces = sphere(style.display_subdivisions)
    functions = (step_signal, rec.harmonics, rec.wavelets)
    frames = np.stack([vertices * fn(vertices)[:, None] for fn in functions])
    labels = [
        "signal",
        f"harmonics, {rec.harmonics_size} coef., err {rec.harmonics_error:.2f}",
        f"wavelets, {rec.wavelets_size} coef., err {rec.wavelets_error:.2f}",
    ]
    size = max(style.size, 2 * style.size - 40)  # three panels: a little larger
    strip = render_strip(frames, faces, out / "reconstruction.png", n=3, size=(size, size), view=(25.0, 20.0),
                         labels=labels)
    return [strip, _reconstruction_maps(rec, out / "reconstruction_maps.png", style)]


def _reconstruction_maps(rec: Reconstruction, path: Path, style: Style) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_lon = style.map_width
    lon = np.linspace(-np.pi, np.pi, n_lon + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lon // 2 + 1)
    lon_c, lat_c = 0.5 * (lon[1:] + lon[:-1]), 0.5 * (lat[1:] + lat[:-1])
    glon, glat = np.meshgrid(lon_c, lat_c)
    pts = np.stack([np.cos(glat) * np.cos(glon), np.cos(glat) * np.sin(glon), np.sin(glat)], axis=-1).reshape(-1, 3)
    f = step_signal(pts)
    panels = [
        ("signal", f, "viridis"),
        (f"harmonics, degree 5 ({rec.harmonics_size} coefficients)", rec.harmonics(pts), "viridis"),
        (f"wavelets, level 5 ({rec.wavelets_size} coefficients)", rec.wavelets(pts), "viridis"),
        ("harmonics - signal", rec.harmonics(pts) - f, "RdBu_r"),
        ("wavelets - signal", rec.wavelets(pts) - f, "RdBu_r"),
    ]
    lo, hi = f.min(), f.max()
    err = max(np.abs(panels[3][1]).max(), np.abs(panels[4][1]).max())
    scale = style.map_width / 360
    fig = plt.figure(figsize=(11 * max(scale, 0.5), 4.6 * max(scale, 0.5)), dpi=72 if style.map_width < 360 else 90)
    layout = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2)]
    for (title, values, cmap), (r, c) in zip(panels, layout):
        ax = fig.add_subplot(2, 3, 3 * r + c + 1, projection="mollweide")
        limits = (lo, hi) if cmap == "viridis" else (-err, err)
        mesh = ax.pcolormesh(lon, lat, values.reshape(glat.shape), cmap=cmap, vmin=limits[0], vmax=limits[1],
                             shading="flat", rasterized=True)
        ax.set_title(title, fontsize=8)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.grid(True, linewidth=0.3)
        fig.colorbar(mesh, ax=ax, orientation="horizontal", fraction=0.05, pad=0.04)
    fig.text(0.05, 0.3, f"relative L2 error\nharmonics: {rec.harmonics_error:.3f}\nwavelets: {rec.wavelets_error:.3f}",
             fontsize=9)
    fig.savefig(path, format="png")
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- command line

FIGURES: dict[str, Callable[[Path, Style, int | None], list[Path]]] = {
    "qwiener_sphere": qwiener_sphere,
    "radial_projection_framework": radial_projection_framework,
    "torus_identity_49": torus_identity_49,
    "meshes_bessel_25": meshes_bessel_25,
    "ou_relax_to_sphere": ou_relax_to_sphere,
    "fbm_hurst": fbm_hurst,
    "reconstruction": reconstruction,
    **{f"bridge_sphere_to_{t}": bridge_figure(t) for t in BRIDGE_TARGETS},
}


def config_names() -> list[str]:
    """Every config the figures read (``examples/configs/<name>.toml``), in figure order."""
    return [
        *(name for name, _ in SPHERE_ROWS),
        "radial_projection_framework",
        "torus_identity_49",
        *(f"meshes_bessel_25_{mesh}" for mesh in MESH_ROWS),
        "ou_relax_to_sphere",
        *(f"fbm_hurst_{hurst}" for hurst in FBM_HURSTS),
        "reconstruction_harmonics_5",
        "reconstruction_wavelets_5",
        *(f"bridge_sphere_to_{target}" for target in BRIDGE_TARGETS),
    ]


def make_figures(
    out: Path, *, only: Sequence[str] | None = None, small: bool = False, seed: int | None = None,
    colors: int | None = None, size: int | None = None,
) -> dict[str, list[Path]]:
    """Draw the figures ``only`` (default: all) into ``out``; returns the files written per figure.

    Parameters
    ----------
    out : the folder of the PNG files (made if needed).
    only : figure names (keys of :data:`FIGURES`); all by default.
    small : use :data:`SMALL` (fewer, smaller panels, coarser sampling) instead of :data:`FULL`.
    seed : replace every config's seed.
    colors : save with an adaptive palette of this many colours.
    size : panel size in pixels, instead of the style's.

    A figure whose mesh is missing is skipped with a message (it is absent from the result).
    """
    names = list(FIGURES) if not only else list(only)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise SystemExit(f"unknown figure(s) {', '.join(unknown)}; the figures are: {', '.join(FIGURES)}")
    out.mkdir(parents=True, exist_ok=True)
    style = SMALL if small else FULL
    if size is not None:
        if size < 16:
            raise SystemExit(f"the panel size must be at least 16 pixels, got {size}")
        style = dataclasses.replace(style, size=size)
    written: dict[str, list[Path]] = {}
    for name in names:
        try:
            paths = FIGURES[name](out, style, seed)
        except MissingMesh as exc:
            print(f"skipped {name}: {exc}")
            continue
        if colors is not None:
            for p in paths:
                with Image.open(p) as im:
                    reduced = im.convert("RGB").quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
                reduced.save(p, format="PNG", optimize=True)
        written[name] = paths
    return written


def main(argv: list[str] | None = None) -> dict[str, list[Path]]:
    parser = argparse.ArgumentParser(description="Reproduce the paper's figures from examples/configs as PNG files.")
    parser.add_argument("out", nargs="?", default="out/figures", help="output folder (default out/figures)")
    parser.add_argument("--small", action="store_true", help="fewer, smaller panels (the tests use it)")
    parser.add_argument("--only", action="append", default=None, metavar="NAME",
                        help="draw only these figures (repeat, or separate with commas); see --list")
    parser.add_argument("--seed", type=int, default=None, help="replace every config's seed")
    parser.add_argument("--size", type=int, default=None, metavar="PX",
                        help="panel size in pixels (default 160, 128 with --small)")
    parser.add_argument("--colors", type=int, default=None, metavar="N",
                        help="save with an adaptive palette of N colours (2..256), for small files")
    parser.add_argument("--list", action="store_true", help="print the figure names and exit")
    args = parser.parse_args(argv)
    if args.list:
        print("\n".join(FIGURES))
        return {}
    if args.colors is not None and not 2 <= args.colors <= 256:
        parser.error(f"--colors must be between 2 and 256, got {args.colors}")
    only = [n for item in args.only for n in item.split(",") if n] if args.only else None
    written = make_figures(
        Path(args.out), only=only, small=args.small, seed=args.seed, colors=args.colors, size=args.size
    )
    for paths in written.values():
        for p in paths:
            print(f"wrote {p}")
    return written


if __name__ == "__main__":
    main()
