"""The pictures of a run folder: what ``stochshape simulate`` draws and ``stochshape render`` redraws.

:class:`PictureOptions` holds the picture options of the command line (frames, view, up,
size, frame rate, colour, animation format); :meth:`PictureOptions.check` refuses a bad
one with one line, and ``simulate`` calls it before any work. :func:`plan_pictures`
decides what is drawn from a finished run (which frames, their labels, the colour range)
and :func:`render_run` draws it:

* ``trajectory.png``: a strip of ``frames`` frames at evenly spaced *times* (the frame of
  the run nearest each, first and last included), read from the run whatever the
  animation shows;
* ``trajectory.gif`` (or ``.mp4``): an animation of at most :data:`GIF_FRAMES` frames;
* ``paths.png`` for an ensemble: the first :data:`GRID_PATHS` paths, each row labelled
  ``path i of P`` with ``P`` the run's number of paths.

A run along a tree (``stochshape simulate --tree``) has nodes, not frames:
:func:`render_tree_run` draws ``tree.png`` (the tree, its nodes named), ``nodes.png`` (a
strip of the nodes' shapes) and ``tree_shapes.png`` (the tree with each node's shape at
the node, :func:`stochshape.render.render_tree_shapes`), of path 0 of an ensemble.

A run with its paths shows path 0; a ``--summary-only`` run shows its mean shape,
coloured by default by the pointwise standard deviation across its paths. Colour
(``color_by``): ``none``; ``displacement``, each vertex's distance from its start;
``std``, the standard deviation of each vertex's position across the paths (the square
root of the trace of its 3 x 3 covariance), which needs several paths. One colour range,
from 0 to the largest value drawn, serves every picture of a run, so the strip, the
animation and the grid agree. Without a view the camera shows the first frame's largest
outline, upright (:func:`stochshape.render.camera.silhouette_view`).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, InvalidParameterError
from ..store import ARRAYS, SUMMARY, Run, load

__all__ = [
    "COLOR_BY",
    "ANIMATIONS",
    "GIF_FRAMES",
    "GRID_PATHS",
    "PictureOptions",
    "PicturePlan",
    "add_picture_arguments",
    "pick_times",
    "plan_pictures",
    "render_run",
    "render_tree_run",
    "render_command",
    "TREE_PICTURES",
    "NODE_STRIP",
]

#: The pictures of a run along a tree.
TREE_PICTURES = ("tree.png", "nodes.png", "tree_shapes.png")
#: Nodes in ``nodes.png``, at most (evenly spaced in node order beyond).
NODE_STRIP = 16

#: The choices of ``--color-by``.
COLOR_BY = ("displacement", "std", "none")
#: The animation formats, and the largest frame rate of each.
ANIMATIONS = {"gif": 100.0, "mp4": 240.0}
#: Frames in the animation, at most.
GIF_FRAMES = 60
#: Paths drawn in ``paths.png``, at most.
GRID_PATHS = 8
#: The largest picture side, pixels.
MAX_SIZE = 16384


@dataclass(frozen=True)
class PictureOptions:
    """The picture options of ``stochshape simulate`` and ``stochshape render``.

    Parameters
    ----------
    frames : panels in the strip.
    view : ``(elevation, azimuth)`` degrees, or ``None`` for the largest outline upright.
    up : ``x``, ``y``, ``z``, ``-x``, ``-y``, ``-z``, or ``None`` (from the shape).
    size : side of one panel, pixels.
    fps : frames per second of the animation.
    color_by : one of :data:`COLOR_BY`, or ``None`` (none; ``std`` for a summary-only run).
    animation : ``gif`` or ``mp4``.
    """

    frames: int = 6
    view: tuple[float, float] | None = None
    up: str | None = None
    size: int = 320
    fps: float = 10.0
    color_by: str | None = None
    animation: str = "gif"

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> PictureOptions:
        """The options of parsed command-line arguments (see :func:`add_picture_arguments`)."""
        return cls(
            frames=args.frames, view=args.view, up=args.up, size=args.size, fps=args.fps,
            color_by=args.color_by, animation=args.animation,
        )  # fmt: skip

    def check(self, *, n_paths: int | None = None, summary_only: bool = False) -> None:
        """Refuse a bad option with one line, before any work.

        Parameters
        ----------
        n_paths : the number of paths of the run (``None`` for a single path).
        summary_only : whether the run keeps summaries only.

        Raises
        ------
        InvalidParameterError
            Naming the option, what was given and what it accepts.
        VideoUnavailableError
            For ``mp4`` without the optional ``imageio-ffmpeg``.
        """
        from . import _ffmpeg
        from .camera import up_vector

        if not (isinstance(self.frames, int) and self.frames >= 1):
            raise InvalidParameterError(f"--frames must be a positive integer, got {self.frames!r}")
        if self.view is not None:
            elevation, azimuth = self.view
            if not (math.isfinite(elevation) and math.isfinite(azimuth)):
                raise InvalidParameterError(f"--view must be two finite angles in degrees, e.g. 20,30; got {self.view}")
            if not -90.0 <= elevation <= 90.0:
                raise InvalidParameterError(
                    f"--view elevation must lie in [-90, 90] degrees, got {elevation:g}; e.g. --view 20,30 "
                    "(90 looks straight down)"
                )
        if self.up is not None:
            try:
                up_vector(self.up)
            except (InvalidParameterError, InputError):
                raise InvalidParameterError(f"--up must be one of x, y, z, -x, -y, -z, got {self.up!r}") from None
        if not (isinstance(self.size, int) and 1 <= self.size <= MAX_SIZE):
            raise InvalidParameterError(f"--size must be a number of pixels in [1, {MAX_SIZE}], got {self.size!r}")
        if self.animation not in ANIMATIONS:
            raise InvalidParameterError(f"--animation must be gif or mp4, got {self.animation!r}")
        top = ANIMATIONS[self.animation]
        if not (math.isfinite(self.fps) and 0 < self.fps <= top):
            raise InvalidParameterError(
                f"--fps must lie in (0, {top:g}] for {self.animation}, got {self.fps:g}"
                + (
                    "; write an mp4 (--animation mp4) for up to 240"
                    if self.animation == "gif" and self.fps > top
                    else ""
                )
            )
        if self.color_by is not None and self.color_by not in COLOR_BY:
            raise InvalidParameterError(f"--color-by must be one of {', '.join(COLOR_BY)}, got {self.color_by!r}")
        if self.color_by == "std" and not summary_only and (n_paths is None or n_paths < 2):
            raise InvalidParameterError(
                "--color-by std shows the standard deviation across paths, and the run has "
                f"{1 if n_paths is None else n_paths}; run an ensemble (--n-paths 2 or more) or colour by displacement"
            )
        if self.animation == "mp4":
            _ffmpeg()


def add_picture_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add the picture options of ``stochshape render`` to a parser (those of :class:`PictureOptions`)."""
    from ..options import positive_int

    parser.add_argument("--frames", type=positive_int, default=6, help="frames in the rendered strip (default 6)")
    add_tree_picture_arguments(parser)
    parser.add_argument("--fps", type=float, default=10.0, help="frames per second of the animation (default 10)")
    parser.add_argument(
        "--color-by", choices=COLOR_BY,
        help="colour by the distance moved from the start, by the standard deviation across paths, or none "
        "(default none; std for a --summary-only run)",
    )
    parser.add_argument("--animation", choices=tuple(ANIMATIONS), default="gif", help="animation format (default gif)")


def add_tree_picture_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add the options of a picture of shapes without time (a tree's): the camera and the panel size."""
    from ..options import positive_int, view_angles

    parser.add_argument(
        "--view", type=view_angles, metavar="ELEV,AZIM",
        help="camera elevation and azimuth, degrees (default: the shape's largest outline, upright)",
    )
    parser.add_argument("--up", metavar="AXIS", help="the up axis: x, y, z, -x, -y or -z (default: from the shape)")
    parser.add_argument("--size", type=positive_int, default=320, metavar="PIXELS", help="panel size (default 320)")


def pick_times(times: np.ndarray, n: int) -> np.ndarray:
    """Indices of the frames nearest ``n`` evenly spaced times from the first to the last.

    Parameters
    ----------
    times : numpy.ndarray
        ``(T,)`` increasing times of the frames.
    n : int
        Number of frames wanted (at least 1); ``n = 1`` gives the first.

    Returns
    -------
    numpy.ndarray
        Increasing, distinct int64 indices (fewer than ``n`` when the run has fewer frames).
    """
    t = np.asarray(times, dtype=np.float64)
    if n <= 1 or t.size == 1:
        return np.zeros(1, dtype=np.int64)
    targets = np.linspace(t[0], t[-1], n)
    right = np.clip(np.searchsorted(t, targets), 1, t.size - 1)
    nearer_left = targets - t[right - 1] <= t[right] - targets
    return np.unique(np.where(nearer_left, right - 1, right).astype(np.int64))


@dataclass
class PicturePlan:
    """What :func:`render_run` draws.

    Attributes
    ----------
    strip, animation : frame indices of the strip and of the animation.
    labels : ``t = ...`` of each frame index drawn.
    caption : text under every frame (``path 0 of P``, ``mean of P paths``), or ``None``.
    row_labels : the labels of the rows of ``paths.png`` (empty for no grid).
    color_by : ``none``, ``displacement`` or ``std``.
    value_range : the colour range shared by every picture, or ``None`` without colour.
    view, up : the camera.
    """

    strip: np.ndarray
    animation: np.ndarray
    labels: dict[int, str]
    caption: str | None
    row_labels: list[str]
    color_by: str
    value_range: tuple[float, float] | None
    view: tuple[float, float]
    up: str | None


class _Source:
    """The frames of a run to draw: path 0 of its arrays, or the mean of its summaries."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.summary_only = not (run.folder / ARRAYS).is_dir() and (run.folder / SUMMARY).is_file()
        if self.summary_only:
            summary = run.summary
            self.mean, self.variance = summary["mean"], summary["variance"]
            self.n_paths = int(summary["n_paths"])
            self.times = summary["times"] if "times" in summary else _config_times(run.config)
            self.faces = summary["faces"] if "faces" in summary else _config_faces(run.config)
            self.n_vertices = int(self.mean.shape[1])
        else:
            self.n_paths = run.n_paths
            self.times, self.faces = run.times, run.faces
            self.n_vertices = len(run.start)

    @property
    def path(self) -> int | None:
        return None if self.n_paths is None else 0

    def frame(self, index: int, path: int | None = None) -> np.ndarray:
        if self.summary_only:
            return np.asarray(self.mean[index])
        return self.run.frame(index, self.path if path is None else path)

    def std(self, index: int) -> np.ndarray:
        """``(V,)`` the standard deviation of each vertex's position across the paths at a frame."""
        if self.summary_only:
            return np.sqrt(np.asarray(self.variance[index]).sum(axis=1))
        every = np.asarray(self.run.vertices[:, index])  # (P, V, 3)
        return np.sqrt(every.var(axis=0, ddof=1).sum(axis=1))

    def values(self, color_by: str, index: int) -> np.ndarray | None:
        if color_by == "std":
            return self.std(index)
        if color_by == "displacement":
            step = self.frame(index) - self.frame(0)
            return np.sqrt(np.einsum("ij,ij->i", step, step))
        return None


def _config_times(config: dict[str, Any]) -> np.ndarray:
    """The time grid of a run's config (for summaries written without their times)."""
    run = config["run"]
    if "times" in run:
        return np.asarray(run["times"], dtype=np.float64)
    return np.linspace(0.0, float(run.get("t_end", 1.0)), int(run["steps"]) + 1)


def _config_faces(config: dict[str, Any]) -> np.ndarray:
    """The triangles of a run's shape, loaded again (for summaries written without them)."""
    from ..meshio import load_shape

    return load_shape(config["run"]["shape"], repair=config["run"].get("repair", False)).faces


def _animation_count(frames: int, vertices: int, memory: float | None) -> int:
    count = min(frames, GIF_FRAMES)
    if memory is not None:
        count = min(count, max(2, int(memory / 2 // (vertices * 3 * 8))))
    return count


def plan_pictures(source: _Source | Run, options: PictureOptions, *, memory: float | None = None) -> PicturePlan:
    """Decide what :func:`render_run` draws from a run (checked options).

    Parameters
    ----------
    source : the run (a :class:`~stochshape.store.Run`).
    options : the picture options.
    memory : bytes the animation's frames may take, twice over (``None``: no limit).

    Returns
    -------
    PicturePlan
    """
    from . import frame_indices
    from .camera import silhouette_view

    src = source if isinstance(source, _Source) else _Source(source)
    T1 = len(src.times)
    strip = pick_times(src.times, min(options.frames, T1))
    animation = frame_indices(T1, _animation_count(T1, src.n_vertices, memory))
    drawn = np.union1d(strip, animation)
    labels = {int(i): f"t = {src.times[int(i)]:.2f}" for i in drawn}
    if src.summary_only:
        caption = f"mean of {src.n_paths} paths"
    else:
        caption = None if src.n_paths is None else f"path 0 of {src.n_paths}"
    shown = 0 if src.summary_only or src.n_paths is None else min(src.n_paths, GRID_PATHS)
    row_labels = [f"path {p} of {src.n_paths}" for p in range(shown)]
    color_by = options.color_by or ("std" if src.summary_only else "none")
    value_range = None
    if color_by != "none":
        high = 0.0
        for i in drawn:
            high = max(high, float(src.values(color_by, int(i)).max()))
        if color_by == "displacement" and shown > 1:  # the grid's rows, each from its own start
            first = src.frame(0, 0)
            for p in range(1, shown):
                start = src.frame(0, p) if not src.summary_only else first
                for i in strip:
                    high = max(high, float(np.linalg.norm(src.frame(int(i), p) - start, axis=1).max()))
        value_range = (0.0, high if high > 0 else 1.0)
    view = options.view if options.view is not None else silhouette_view(src.frame(0), options.up)
    return PicturePlan(strip, animation, labels, caption, row_labels, color_by, value_range, view, options.up)


_VALUE_LABELS = {"displacement": "displacement", "std": "std across paths"}


def render_run(
    run: Run | str | Path,
    out: str | Path | None = None,
    options: PictureOptions | None = None,
    *,
    memory: float | None = None,
    progress: bool = False,
) -> list[str]:
    """Draw the pictures of a finished run (see the module docstring); return the names written.

    Parameters
    ----------
    run : the run, or its folder.
    out : the folder to write into (made if missing; default the run's folder).
    options : the picture options (checked here).
    memory : bytes the animation's frames may take, twice over.
    progress : show a progress bar on standard error.

    Returns
    -------
    list of str
        The file names written into ``out``.

    Raises
    ------
    InvalidParameterError
        On a bad option (:meth:`PictureOptions.check`).
    InputError
        If the folder holds no run.
    """
    from .. import progress as status
    from ..progress import bar as _bar
    from . import render_animation, render_paths_grid, render_strip

    run = run if isinstance(run, Run) else load(run)
    options = options or PictureOptions()
    src = _Source(run)
    options.check(n_paths=src.n_paths, summary_only=src.summary_only)
    folder = Path(run.folder if out is None else out)
    folder.mkdir(parents=True, exist_ok=True)
    status.stage(f"choosing the frames and the colour range of {src.n_paths or 1} path(s)")
    plan = plan_pictures(src, options, memory=memory)
    if memory is not None and len(plan.animation) < min(len(src.times), GIF_FRAMES):
        print(
            f"stochshape: the animation shows {len(plan.animation)} frames, as many as fit in half of --memory",
            file=sys.stderr,
        )
    bar = _bar(2 + bool(plan.row_labels), "rendering", progress)
    common: dict[str, Any] = {"view": plan.view, "up": plan.up, "size": (options.size, options.size)}
    if plan.color_by != "none":
        common.update(value_range=plan.value_range, value_label=_VALUE_LABELS[plan.color_by])

    def pictures(indices: Iterable[int]) -> dict[str, Any]:
        indices = [int(i) for i in indices]
        frames = np.stack([src.frame(i) for i in indices])
        extra: dict[str, Any] = {"labels": [plan.labels[i] for i in indices]}
        if plan.color_by != "none":
            extra["values"] = np.stack([src.values(plan.color_by, i) for i in indices])
        return {"frames": frames, **extra}

    strip = pictures(plan.strip)
    render_strip(strip.pop("frames"), src.faces, folder / "trajectory.png", n=len(plan.strip), caption=plan.caption,
                 **strip, **common)
    bar.update()
    name = f"trajectory.{options.animation}"
    animation = pictures(plan.animation)
    render_animation(animation.pop("frames"), src.faces, folder / name, n=len(plan.animation), fps=options.fps,
                     caption=plan.caption, **animation, **common)
    bar.update()
    written = ["trajectory.png", name]
    if plan.row_labels:
        rows = len(plan.row_labels)
        paths = np.stack([[src.frame(int(i), p) for i in plan.strip] for p in range(rows)])
        grid = dict(common)
        if plan.color_by == "std":
            grid["values"] = strip["values"]
        elif plan.color_by == "displacement":
            grid["color_by"] = "displacement"
        render_paths_grid(paths, src.faces, folder / "paths.png", n=len(plan.strip), max_paths=rows,
                          total=src.n_paths, labels=strip["labels"], **grid)
        bar.update()
        written.append("paths.png")
    bar.close()
    return written


def render_tree_run(
    run: Run | str | Path, out: str | Path | None = None, options: PictureOptions | None = None
) -> list[str]:
    """Draw the pictures of a run along a tree (see the module docstring); return the names written.

    Colour (``options.color_by``): ``displacement``, each vertex's distance from its place
    in the root's shape; ``std``, the standard deviation of each vertex's position across
    the paths of an ensemble, at each node. ``options.size`` is the side of a panel of
    ``nodes.png``; the shapes of ``tree_shapes.png`` are
    :data:`~stochshape.render.TREE_SHAPE_SIZE` pixels (or ``size``, if smaller).

    Parameters
    ----------
    run : the run, or its folder.
    out : the folder to write into (made if missing; default the run's folder).
    options : the picture options (checked here; ``frames``, ``fps`` and ``animation`` do not apply).

    Returns
    -------
    list of str
        :data:`TREE_PICTURES`.

    Raises
    ------
    InputError
        If the run is not along a tree.
    """
    from ..export import tree_nodes
    from ..trees import read_tree
    from . import TREE_SHAPE_SIZE, plot_tree, render_strip, render_tree_shapes

    run = run if isinstance(run, Run) else load(run)
    names = tree_nodes(run)
    if names is None:
        raise InputError(f"the run in {str(run.folder)!r} is not along a tree; draw it with render_run")
    options = options or PictureOptions()
    options.check(n_paths=run.n_paths)
    folder = Path(run.folder if out is None else out)
    folder.mkdir(parents=True, exist_ok=True)
    tree = read_tree(str(run._group.attrs["tree"]))
    every = np.asarray(run.vertices[...])  # (N, V, 3) or (P, N, V, 3)
    verts = every if run.n_paths is None else every[0]
    values, label = None, ""
    if options.color_by == "displacement":
        values, label = np.linalg.norm(verts - verts[0], axis=-1), "distance from the root's shape"
    elif options.color_by == "std":
        values, label = np.sqrt(every.var(axis=0, ddof=1).sum(axis=-1)), "std across paths"
    plot_tree(tree, folder / "tree.png")
    common: dict[str, Any] = {"up": options.up}
    if options.view is not None:
        common["view"] = options.view
    picks = np.unique(np.linspace(0, len(names) - 1, min(len(names), NODE_STRIP)).round().astype(int))
    strip: dict[str, Any] = {}
    if values is not None:
        strip = {"values": values[picks], "value_range": (0.0, float(values.max()) or 1.0), "value_label": label}
    render_strip(verts[picks], run.faces, folder / "nodes.png", n=len(picks), labels=[names[i] for i in picks],
                 size=(options.size, options.size), **strip, **common)
    suffix = "" if run.n_paths is None else f" (path 0 of {run.n_paths})"
    render_tree_shapes(tree, verts, run.faces, folder / "tree_shapes.png", values=values, value_label=label,
                       size=min(options.size, TREE_SHAPE_SIZE), title=f"the tree with the shape at each node{suffix}",
                       **common)
    return list(TREE_PICTURES)


def render_command(args: argparse.Namespace) -> int:
    """Run ``stochshape render RUN``: redraw a finished run's pictures without simulating."""
    from .. import progress as status
    from ..ensemble import DEFAULT_MEMORY
    from ..progress import wanted as _progress

    options = PictureOptions.from_args(args)
    options.check(summary_only=True)  # the checks that need no run, before opening it
    from ..runfolder import RunFolder, adding_files

    run = load(args.run)
    from ..export import tree_nodes

    if tree_nodes(run) is not None:  # a run along a tree: the tree with its shapes
        if args.out is None:
            with adding_files(run.folder, TREE_PICTURES) as folder:
                written = render_tree_run(run, folder, options)
        else:
            with RunFolder(args.out, overwrite=args.overwrite, command="render", inputs=[args.run]) as out:
                written = render_tree_run(run, out.path, options)
        print(f"wrote {', '.join(written)} to {args.out if args.out is not None else args.run}")
        return 0
    with status.reporting(_progress(args)):
        status.stage(f"reading {args.run}")
        if args.out is None:  # in place: only the run's own pictures are replaced
            names = ["trajectory.png", f"trajectory.{options.animation}", "paths.png"]
            with adding_files(run.folder, names) as folder:
                written = render_run(run, folder, options, memory=DEFAULT_MEMORY, progress=_progress(args))
        else:
            with RunFolder(args.out, overwrite=args.overwrite, command="render", inputs=[args.run]) as out:
                written = render_run(run, out.path, options, memory=DEFAULT_MEMORY, progress=_progress(args))
    print(f"wrote {', '.join(written)} to {args.out if args.out is not None else args.run}")
    return 0
