"""Headless rendering of meshes and trajectories to PNG, GIF and MP4 files.

Pictures are made with numpy and Pillow alone, so they can be produced on a machine
without a screen or a graphics stack:

* **Camera** (:mod:`stochshape.render.camera`): orthographic, at ``view = (elevation,
  azimuth)`` degrees about an ``up`` direction. Up is derived from the shape by a
  documented rule (a y-up scan stands upright) unless given as ``"x"``, ``"-y"``, ... or
  three numbers. A trajectory is drawn with one camera and one framing for all its
  frames, derived from its first frame and all its vertices, so motion and growth show.
* **Rasteriser** (:mod:`stochshape.render.raster`): whole-array edge tests of triangles binned
  by size and a depth buffer, on a grid ``supersample`` times finer than the picture in
  each direction, averaged down for antialiasing. Back faces of closed, consistently
  oriented meshes are culled first (they are hidden anyway).
* **Shading** (:mod:`stochshape.render.shading`): two-sided Lambert with a headlight plus an
  ambient term, ``"smooth"`` (per-vertex normals) or ``"flat"``; optionally the surface
  colour shows a per-vertex value on a perceptual colour map, e.g. each vertex's distance
  from its start (``color_by="displacement"``), with a colour bar stating the range.

The framing ``bounds = (centre, radius)`` puts ``centre`` in the middle of the picture
and gives the sphere of radius ``radius`` around it a diameter of :data:`FRAME_FILL`
times the shorter side of the picture (see :func:`frame_bounds`). Texts (``labels`` at
the top left, ``caption`` at the bottom left) are drawn on the finished pictures. Every
file is written atomically (:func:`stochshape.atomic.atomic_path`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..atomic import atomic_path
from ..errors import InputError, InvalidParameterError, StochShapeError
from ..resources import optional_package
from ..validation import as_array, as_faces, as_points, choice_parameter, int_parameter, real_parameter
from .camera import FRAME_FILL, Camera, up_vector, upright, view_angles
from .raster import rasterise
from .shading import (
    AMBIENT,
    LIGHT,
    SHADINGS,
    colormap,
    colormap_index,
    colormap_table,
    face_normals,
    incidence,
    lambert,
    vertex_normals,
)

__all__ = [
    "FRAME_FILL",
    "AMBIENT",
    "LIGHT",
    "COLOR_BY",
    "VideoUnavailableError",
    "render_mesh",
    "colorbar_text",
    "frame_bounds",
    "frame_indices",
    "render_strip",
    "render_grid",
    "render_paths_grid",
    "render_gif",
    "render_video",
    "render_animation",
    "TREE_SHAPES_ALL",
    "TREE_SHAPES_LEAVES",
    "TREE_SHAPE_SIZE",
    "TREE_PLOT_INCHES",
    "tree_rows",
    "plot_tree",
    "render_tree_shapes",
]

#: The choices of ``color_by``: one colour, or each vertex's distance from its first position.
COLOR_BY = ("none", "displacement")

_DEFAULT_VIEW = (20.0, 30.0)
#: Pictures of a trajectory drawn at once (numpy releases the GIL in its array loops).
_WORKERS = min(4, os.cpu_count() or 1)
_DEFAULT_COLOR = (0.75, 0.78, 0.85)
#: GIF palettes: 254 fitted colours, then the background, then the text's ink.
_BACKGROUND_ENTRY = 254
_WHITE = (255, 255, 255)

Bounds = tuple[np.ndarray, float]
Up = str | Sequence[float] | None


class VideoUnavailableError(StochShapeError, ImportError):
    """MP4 output needs the optional package ``imageio-ffmpeg``, which is not installed."""


# --------------------------------------------------------------------------- checks


def _size(size: Any, name: str = "size") -> tuple[int, int]:
    if isinstance(size, str) or not isinstance(size, Sequence | np.ndarray) or len(size) != 2:
        raise InputError(f"{name} must be a (width, height) pair of pixel counts, got {size!r}")
    w, h = (int_parameter(s, name, low=1, high=16384) for s in size)
    return w, h


def _color(color: Any) -> np.ndarray:
    c = as_array(color, "color", shape=(3,))
    if np.any(c < 0) or np.any(c > 1):
        raise InputError(f"color must be three RGB fractions in [0, 1], got {tuple(c.tolist())}")
    return c


def _background(background: Any) -> tuple[int, int, int]:
    b = as_array(background, "background", shape=(3,))
    if np.any(b < 0) or np.any(b > 255) or np.any(b != np.round(b)):
        raise InputError(f"background must be three integer RGB values in [0, 255], got {background!r}")
    return tuple(int(x) for x in b)


def _bounds(bounds: Any) -> Bounds:
    if not isinstance(bounds, Sequence) or len(bounds) != 2:
        raise InputError(f"bounds must be a (centre, radius) pair, got {bounds!r}")
    centre = as_array(bounds[0], "bounds centre", shape=(3,))
    radius = bounds[1]
    if isinstance(radius, bool) or not isinstance(radius, Real) or not math.isfinite(radius) or radius <= 0:
        raise InputError(f"bounds radius must be a finite positive number, got {radius!r}")
    return centre, float(radius)


def _frames(frames: Any, name: str = "frames") -> np.ndarray:
    arr = as_array(frames, name, shape=(None, None, 3))
    if arr.shape[0] == 0 or arr.shape[1] < 3:
        raise InputError(f"{name} must hold at least one frame of at least 3 vertices, got shape {arr.shape}")
    return arr


def _count(n: Any, total: int, name: str = "n") -> int:
    return min(int_parameter(n, name, low=1), total)


def _color_by(color_by: Any) -> str:
    return choice_parameter("none" if color_by is None else color_by, "color_by", COLOR_BY)


def _text(value: Any, name: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise InputError(f"{name} must be a string, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class _Style:
    """Checked drawing options shared by all pictures of one call."""

    color: np.ndarray
    background: tuple[int, int, int]
    shading: str
    supersample: int

    @classmethod
    def check(cls, color: Any, background: Any, shading: Any, supersample: Any) -> _Style:
        return cls(
            _color(color),
            _background(background),
            choice_parameter(shading, "shading", SHADINGS),
            int_parameter(supersample, "supersample", low=1, high=4),
        )


# --------------------------------------------------------------------------- framing


def frame_bounds(frames: Any) -> Bounds:
    """Common framing of a sequence of vertex arrays.

    Parameters
    ----------
    frames : array_like
        A ``(T, V, 3)`` array, one ``(V, 3)`` array, or a sequence of ``(V_i, 3)``
        arrays (the frames may have different vertex counts).

    Returns
    -------
    centre : numpy.ndarray
        Shape ``(3,)``: the middle of the axis-aligned box around all vertices.
    radius : float
        The largest distance of any vertex from ``centre`` (1.0 if all coincide).

    Raises
    ------
    InputError
        If the frames are empty, of the wrong shape, or hold NaN or infinite values.
    """
    if isinstance(frames, np.ndarray) and frames.ndim in (2, 3):
        pts = as_array(frames, "frames", shape=(None,) * (frames.ndim - 1) + (3,)).reshape(-1, 3)
    else:
        try:
            parts = list(frames)
        except TypeError:
            raise InputError(
                f"frames must be an array or a sequence of (V, 3) arrays, got {type(frames).__name__}"
            ) from None
        if parts and np.ndim(parts[0]) == 1:  # one frame given as nested lists
            parts = [parts]
        pts_list = [as_points(p, f"frames[{i}]") for i, p in enumerate(parts)]
        pts = np.concatenate(pts_list) if pts_list else np.empty((0, 3))
    if pts.shape[0] == 0:
        raise InputError("frames hold no vertices; give at least one non-empty (V, 3) array")
    return _box_bounds([pts])


def _box_bounds(parts: Sequence[np.ndarray]) -> Bounds:
    """:func:`frame_bounds` of checked, non-empty ``(n_i, 3)`` arrays."""
    columns = [[p[:, k] for p in parts] for k in range(3)]  # reducing each column is much faster than axis=0
    centre = np.array([0.5 * (min(c.min() for c in cs) + max(c.max() for c in cs)) for cs in columns])
    square = max(float(sum((p[:, k] - centre[k]) ** 2 for k in range(3)).max()) for p in parts)
    radius = float(np.sqrt(square))
    return centre, (radius if radius > 0 else 1.0)


def frame_indices(count: int, n: int) -> np.ndarray:
    """Indices of ``n`` evenly spaced frames out of ``count``, first and last included.

    Fewer are returned when ``count < n`` (then every frame); ``n = 1`` gives the first.

    Parameters
    ----------
    count : int
        Number of frames available (at least 1).
    n : int
        Number of frames wanted (at least 1).

    Returns
    -------
    numpy.ndarray
        Increasing int64 indices into ``range(count)``.
    """
    count = int_parameter(count, "count", low=1)
    n = _count(n, count)
    return np.unique(np.round(np.linspace(0, count - 1, n)).astype(np.int64))


def _camera(first: np.ndarray, every: list[np.ndarray], view: Any, up: Up, bounds: Any) -> Camera:
    """One camera for pictures of a shape: up from ``first`` unless given, framing of ``every``.

    ``first`` and the ``(n_i, 3)`` arrays ``every`` are checked already.
    """
    angles = view_angles(view)
    direction = upright(first) if up is None else up_vector(up)
    centre, radius = _box_bounds(every) if bounds is None else _bounds(bounds)
    return Camera.looking(direction, angles, centre, radius)


# --------------------------------------------------------------------------- one picture


def _closed_oriented(faces: np.ndarray, n_vertices: int) -> bool:
    """Whether every directed edge appears once and its reverse once (closed and consistently oriented)."""
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(e[:, 0] * n_vertices + e[:, 1])
    rev = np.sort(e[:, 1] * n_vertices + e[:, 0])
    return bool(np.array_equal(key, rev) and not np.any(key[1:] == key[:-1]))


def _visible_faces(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, toward: np.ndarray, closed: bool):
    """The faces to rasterise, the sign of each one's normal towards the viewer, and a hint.

    On a closed, consistently oriented mesh the faces turned away from the viewer are
    hidden by the others and are dropped; the sign of the mesh's volume says which way
    its normals point. Faces seen edge-on cover nothing and are dropped too. On an open
    mesh everything else is kept, and the hint (``None`` for a closed mesh) marks the
    faces that would be kept if it were closed (the volume's sign taken as if it were):
    drawn first, they hide most of the others.
    """
    facing = normals @ toward
    orientation = np.sign(np.einsum("ij,ij->", vertices[faces[:, 0]], normals))
    outward = orientation * facing > 0 if orientation != 0 else facing > 0
    keep = outward if closed else facing != 0
    index = np.flatnonzero(keep)
    return index, np.sign(facing[index]), None if closed else outward[index]


class _Mesh:
    """The triangles of a trajectory and what all its pictures reuse (made before any thread runs)."""

    def __init__(self, faces: np.ndarray, n_vertices: int, smooth: bool):
        self.faces = faces
        self.closed = _closed_oriented(faces, n_vertices)
        self.incidence = incidence(faces, n_vertices) if smooth else None  # for vertex normals


def _draw(
    vertices: np.ndarray,
    mesh: _Mesh,
    size: tuple[int, int],
    camera: Camera,
    style: _Style,
    values: np.ndarray | None = None,
) -> Image.Image:
    """Render checked arguments; ``values`` are per-vertex fractions in [0, 1] to colour by."""
    s = style.supersample
    w, h = size[0] * s, size[1] * s
    faces = mesh.faces
    xy, depth = camera.project(vertices, w, h)
    normals = face_normals(vertices, faces)
    index, sign, hint = _visible_faces(vertices, faces, normals, camera.rotation[2], mesh.closed)
    shown = faces if index.size == faces.shape[0] else faces[index]
    fragments = rasterise(xy, depth, shown, w, h, first=hint)
    light = camera.rotation.T @ LIGHT  # world coordinates
    corners = []
    if style.shading == "flat":
        n = normals[index]
        flat = lambert(sign * (n @ light) / np.linalg.norm(n, axis=1))
    else:
        cosine = vertex_normals(vertices, faces, normals, mesh.incidence) @ light
        # Two-sided: a triangle seen from its back is lit with its vertices' normals turned over.
        corners.append(lambert(sign[:, None] * cosine[shown]))
    if values is not None:
        corners.append(values[shown])
    if corners:
        samples, attributes = fragments.interpolate(xy, shown, np.stack(corners))
    else:
        samples, attributes = fragments.covered, np.empty((0, fragments.covered.size))
    if style.shading == "flat":
        brightness = flat[fragments.seen]
    else:
        brightness, attributes = np.clip(attributes[0], 0.0, 1.0), attributes[1:]
    # Average the samples of each pixel: sums per pixel of the covered samples' colours and counts.
    row = samples // w
    pixel = (row // s) * size[0] + (samples - row * w) // s
    count = size[0] * size[1]
    cover = np.bincount(pixel, minlength=count) * (1.0 / (s * s))
    if values is None:
        lit = np.bincount(pixel, weights=brightness, minlength=count) * (255.0 / (s * s))
        image = lit[:, None] * style.color
    else:
        table = colormap_table()  # (3, n): one contiguous row per channel
        index = colormap_index(attributes[0])
        image = np.stack(
            [np.bincount(pixel, weights=brightness * table[k][index], minlength=count) for k in range(3)], axis=1
        ) * (255.0 / (s * s))
    image += (1.0 - cover)[:, None] * np.asarray(style.background, dtype=np.float64)
    rgb = np.rint(image).clip(0, 255).astype(np.uint8).reshape(size[1], size[0], 3)
    return Image.fromarray(rgb, "RGB")


def render_mesh(
    vertices: Any,
    faces: Any,
    *,
    size: tuple[int, int] = (400, 400),
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    bounds: Bounds | None = None,
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    shading: str = "smooth",
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    supersample: int = 2,
) -> Image.Image:
    """Render a triangle mesh to an RGB image.

    Parameters
    ----------
    vertices : array_like
        ``(V, 3)`` vertex positions.
    faces : array_like
        ``(F, 3)`` vertex indices of the triangles.
    size : (int, int), optional
        Width and height of the image in pixels.
    view : (float, float), optional
        Camera elevation (in ``[-90, 90]``) and azimuth in degrees about ``up``.
    up : str or (float, float, float), optional
        The world direction drawn upwards: ``"x"``, ``"y"``, ``"z"``, ``"-x"``, ``"-y"``,
        ``"-z"`` or a vector. By default derived from the shape
        (:func:`stochshape.render.camera.upright`).
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``: ``centre`` is drawn in the middle of the image and
        the sphere of radius ``radius`` around it spans :data:`FRAME_FILL` of the
        shorter side. Defaults to :func:`frame_bounds` of ``vertices``; pass a common
        one to draw several frames with the same camera.
    color : (float, float, float), optional
        Surface colour, RGB fractions in ``[0, 1]``; it is scaled by the shading.
    background : (int, int, int), optional
        Background colour, RGB values in ``[0, 255]``.
    shading : {"smooth", "flat"}, optional
        Lambert term from per-vertex normals interpolated across triangles, or one per
        triangle.
    values : array_like, optional
        ``(V,)`` one number per vertex: the surface shows it on the colour map
        (:func:`stochshape.render.shading.colormap`) instead of ``color``.
    value_range : (float, float), optional
        The values drawn at the two ends of the colour map (default: their minimum and
        maximum).
    supersample : int, optional
        Antialiasing: the picture is rasterised on a grid this many times finer in each
        direction (1 to 4) and averaged down.

    Returns
    -------
    PIL.Image.Image
        An RGB image of the given size.

    Raises
    ------
    InputError
        If the vertices are not a finite ``(V, 3)`` array, the faces not an ``(F, 3)``
        integer array with indices in range, or another argument is malformed.
    InvalidParameterError
        If ``size``, ``view``, ``up``, ``shading`` or ``supersample`` is out of range.
    """
    verts = as_points(vertices, "vertices")
    tris = as_faces(faces, verts.shape[0], "faces")
    style = _Style.check(color, background, shading, supersample)
    camera = _camera(verts, [verts], view, up, bounds)
    fractions = None
    if values is not None:
        vals = as_array(values, "values", shape=(verts.shape[0],))
        lo, hi = (float(vals.min()), float(vals.max())) if value_range is None else _range(value_range)
        fractions = (vals - lo) / (hi - lo) if hi > lo else np.zeros_like(vals)
    mesh = _Mesh(tris, verts.shape[0], style.shading == "smooth")
    return _draw(verts, mesh, _size(size), camera, style, fractions)


def _range(value_range: Any) -> tuple[float, float]:
    if isinstance(value_range, str) or not isinstance(value_range, Sequence | np.ndarray) or len(value_range) != 2:
        raise InputError(f"value_range must be a (low, high) pair, got {value_range!r}")
    lo, hi = (real_parameter(v, "value_range") for v in value_range)
    if not hi > lo:
        raise InputError(f"value_range must have low < high, got {value_range!r}")
    return lo, hi


# --------------------------------------------------------------------------- texts


@lru_cache(maxsize=16)
def _font(height: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """The default font at a size that suits a picture ``height`` pixels tall."""
    try:
        return ImageFont.load_default(size=max(10, round(height / 24)))
    except (TypeError, ImportError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _ink(background: tuple[int, int, int]) -> tuple[int, int, int]:
    """Dark text on a light background, light text on a dark one."""
    return (40, 40, 40) if sum(background) >= 3 * 128 else (230, 230, 230)


def _label(image: Image.Image, text: str, background: tuple[int, int, int] = _WHITE) -> None:
    ImageDraw.Draw(image).text((4, 3), str(text), fill=_ink(background), font=_font(image.height))


def _caption(image: Image.Image, text: str, background: tuple[int, int, int] = _WHITE) -> None:
    draw = ImageDraw.Draw(image)
    font = _font(image.height)
    top = draw.textbbox((0, 0), text, font=font)[3]
    draw.text((4, image.height - top - 4), text, fill=_ink(background), font=font)


def colorbar_text(name: str, low: float, high: float) -> str:
    """The text over a colour bar: what is shown and the values at its two ends, e.g. ``"displacement: 0 to 0.223"``.

    Parameters
    ----------
    name : str
        What the colours show.
    low, high : float
        The values at the two ends of the colour map.

    Returns
    -------
    str
        The text, the name and the range separated by a colon.
    """
    return f"{name}: {low:.3g} to {high:.3g}"


def _colorbar(
    image: Image.Image, high: float, background: tuple[int, int, int] = _WHITE, low: float = 0.0,
    name: str = "displacement",
) -> None:
    """A small colour bar at the bottom right, under the text of :func:`colorbar_text`."""
    draw = ImageDraw.Draw(image)
    font = _font(image.height)
    bar_w, bar_h = max(24, image.width // 4), max(4, image.height // 40)
    x1, y1 = image.width - 6, image.height - 6
    x0, y0 = x1 - bar_w, y1 - bar_h
    ramp = (255.0 * colormap(np.linspace(0.0, 1.0, bar_w))).round().astype(np.uint8)
    image.paste(Image.fromarray(np.repeat(ramp[None], bar_h, axis=0), "RGB"), (x0, y0))
    _spaced(draw, colorbar_text(name, low, high), x1, y0 - 4, font, _ink(background))


def _spaced(
    draw: ImageDraw.ImageDraw, text: str, right: int, bottom: int, font: Any, ink: tuple[int, int, int]
) -> None:
    """Draw ``text`` ending at ``right`` with its baseline box ending at ``bottom``, word by word.

    The words are placed with a gap of a third of the font's height between them: small
    fonts draw a space so narrow that ``"to 0.1"`` reads as ``"to0.1"``.
    """
    words = text.split()
    boxes = [draw.textbbox((0, 0), w, font=font) for w in words]
    height = max(b[3] for b in boxes)
    gap = max(3, round(height / 3))
    width = sum(b[2] - b[0] for b in boxes) + gap * (len(words) - 1)
    x = right - width
    for word, box in zip(words, boxes):
        draw.text((x - box[0], bottom - height), word, fill=ink, font=font)
        x += box[2] - box[0] + gap


def _pick_labels(labels: Sequence[str] | None, total: int, indices: np.ndarray, name: str) -> list[str] | None:
    if labels is None:
        return None
    if isinstance(labels, str):
        raise InputError(f"{name} must be a sequence of strings, not one string ({labels!r})")
    texts = [str(s) for s in labels]
    if len(texts) == total:
        return [texts[i] for i in indices]
    if len(texts) == len(indices):
        return texts
    raise InputError(f"{name} must hold one text per panel ({len(indices)}) or per frame ({total}), got {len(texts)}")


# --------------------------------------------------------------------------- trajectories


@dataclass(frozen=True)
class _Scene:
    """What the pictures of one call share: the camera, the style and the colouring."""

    camera: Camera
    style: _Style
    color_by: str
    high: float  # the value drawn at the top of the colour map (when colouring by one)
    low: float = 0.0  # the value drawn at the bottom
    name: str = "displacement"  # what the colours show, over the colour bar
    values: np.ndarray | None = None  # (T, V) given values per frame and vertex (color_by "values")

    def panels(self, frames: np.ndarray, faces: np.ndarray, indices: np.ndarray, size: tuple[int, int]):
        """The pictures of ``frames[indices]``, in order (drawn by a few threads at once)."""
        mesh = _Mesh(faces, frames.shape[1], self.style.shading == "smooth")

        def draw(i: int) -> Image.Image:
            values = None
            span = self.high - self.low
            if self.values is not None:
                values = (self.values[i] - self.low) / span
            elif self.color_by == "displacement":
                step = frames[i] - frames[0]
                values = (np.sqrt(np.einsum("ij,ij->i", step, step)) - self.low) / span
            return _draw(frames[i], mesh, size, self.camera, self.style, values)

        workers = min(len(indices), _WORKERS)
        if workers <= 1:
            yield from map(draw, indices)
            return
        with ThreadPoolExecutor(workers) as pool:
            yield from pool.map(draw, indices)

    def annotate(self, image: Image.Image, label: str | None, caption: str | None, bar: bool) -> None:
        bg = self.style.background
        if label is not None:
            _label(image, label, bg)
        if caption is not None:
            _caption(image, caption, bg)
        if bar and self.color_by != "none":
            _colorbar(image, self.high, bg, self.low, self.name)


def _scene(
    trajectories: Sequence[np.ndarray],
    picks: Sequence[np.ndarray],
    *,
    view: Any,
    up: Up,
    bounds: Any,
    color_by: Any,
    shading: Any,
    color: Any,
    background: Any,
    supersample: Any,
    values: Any = None,
    value_range: Any = None,
    value_label: Any = None,
) -> _Scene:
    style = _Style.check(color, background, shading, supersample)
    mode = _color_by(color_by)
    camera = _camera(trajectories[0][0], [t.reshape(-1, 3) for t in trajectories], view, up, bounds)
    given = _range(value_range) if value_range is not None else None
    label = _text(value_label, "value_label")
    if values is not None:
        T, V = trajectories[0].shape[:2]
        arr = as_array(values, "values", shape=(T, V))
        if given is None:
            shown = arr[np.unique(np.concatenate(picks))]
            given = (float(shown.min()), float(shown.max()))
            if not given[1] > given[0]:
                given = (given[0], given[0] + 1.0)
        return _Scene(camera, style, "values", given[1], given[0], label or "value", arr)
    if given is not None and mode != "none":
        return _Scene(camera, style, mode, given[1], given[0], label or "displacement")
    high = 1.0
    if mode == "displacement":
        largest = max(float(np.linalg.norm(t[p] - t[0], axis=2).max()) for t, p in zip(trajectories, picks))
        high = largest if largest > 0 else 1.0
    return _Scene(camera, style, mode, high, 0.0, label or "displacement")


def render_strip(
    frames: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int = 6,
    size: tuple[int, int] = (240, 240),
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    labels: Sequence[str] | None = None,
    caption: str | None = None,
    bounds: Bounds | None = None,
    color_by: str | None = None,
    shading: str = "smooth",
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    supersample: int = 2,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str | None = None,
) -> Path:
    """Write a PNG of ``n`` evenly spaced frames of a trajectory, side by side.

    Parameters
    ----------
    frames : array_like
        ``(T, V, 3)`` vertex positions over time.
    faces : array_like
        ``(F, 3)`` triangles shared by all frames.
    path : str or os.PathLike
        The PNG file to write (replaced atomically).
    n : int, optional
        Number of panels; the first and last frames are always among them (fewer
        panels if ``T < n``, see :func:`frame_indices`).
    size : (int, int), optional
        Size of one panel in pixels; the strip is ``(k * width, height)`` for ``k`` panels.
    view, up, bounds
        The camera, shared by all panels (see :func:`render_gif`).
    labels : sequence of str, optional
        Text drawn in the top-left corner of each panel, e.g. ``"t = 0.50"``: either one
        per panel or one per frame (``T`` of them, picked with the frames).
    caption : str, optional
        Text drawn at the bottom left of every panel, e.g. ``"path 0 of 8"``.
    color_by : {None, "none", "displacement"}, optional
        ``"displacement"`` colours each vertex by its distance from its position in the
        first frame, on one scale for all panels (a colour bar in the last panel states
        it, in the mesh's units).
    shading, color, background, supersample
        As for :func:`render_mesh`.
    values : array_like, optional
        ``(T, V)`` one number per frame and vertex (e.g. the standard deviation across
        paths): the surface shows it on the colour map instead of ``color_by``, with a
        colour bar.
    value_range : (float, float), optional
        The values at the two ends of the colour map, for ``values`` or for
        ``"displacement"``: pass one range to several calls so that their colours agree.
        Default: the smallest and largest value drawn (for displacement 0 and the
        largest).
    value_label : str, optional
        What the colours show, written over the colour bar (default ``"displacement"``,
        or ``"value"`` for ``values``); see :func:`colorbar_text`.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed frames, faces, labels, bounds or values.
    InvalidParameterError
        On an out-of-range ``n``, ``size``, ``view``, ``up``, ``color_by`` or ``shading``.
    """
    arr = _frames(frames)
    tris = as_faces(faces, arr.shape[1], "faces")
    indices = frame_indices(arr.shape[0], n)
    texts = _pick_labels(labels, arr.shape[0], indices, "labels")
    note = _text(caption, "caption")
    w, h = _size(size)
    scene = _scene(
        [arr], [indices], view=view, up=up, bounds=bounds, color_by=color_by, shading=shading,
        color=color, background=background, supersample=supersample, values=values,
        value_range=value_range, value_label=value_label,
    )  # fmt: skip
    strip = Image.new("RGB", (w * len(indices), h), scene.style.background)
    for k, panel in enumerate(scene.panels(arr, tris, indices, (w, h))):
        scene.annotate(panel, None if texts is None else texts[k], note, k == len(indices) - 1)
        strip.paste(panel, (k * w, 0))
    with atomic_path(path) as tmp:
        strip.save(tmp, format="PNG")
    return Path(path)


def _rows(rows: Any) -> list[np.ndarray]:
    if isinstance(rows, np.ndarray) and rows.ndim == 3:
        raise InputError("rows must be a sequence of (T, V, 3) trajectories; wrap a single one in a list")
    try:
        trajectories = [_frames(r, f"rows[{i}]") for i, r in enumerate(rows)]
    except TypeError:
        raise InputError(f"rows must be a sequence of (T, V, 3) trajectories, got {type(rows).__name__}") from None
    if not trajectories:
        raise InputError("rows is empty; give at least one trajectory")
    return trajectories


def _grid(
    trajectories: list[np.ndarray],
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int,
    size: Any,
    row_labels: Sequence[str] | None,
    labels: Sequence[str] | None,
    options: dict[str, Any],
) -> Path:
    """Write a grid: one row of evenly spaced frames per trajectory (checked here)."""
    per_row = isinstance(faces, Sequence | np.ndarray) and len(faces) > 0 and all(np.ndim(f) == 2 for f in faces)
    face_list = list(faces) if per_row else [faces] * len(trajectories)
    if len(face_list) != len(trajectories):
        raise InputError(f"faces must be one array or one per row ({len(trajectories)}), got {len(face_list)}")
    tris = [as_faces(f, t.shape[1], f"faces[{i}]") for i, (f, t) in enumerate(zip(face_list, trajectories))]
    if row_labels is not None:
        if isinstance(row_labels, str) or len(row_labels) != len(trajectories):
            raise InputError(f"row_labels must hold one text per row ({len(trajectories)}), got {row_labels!r}")
    w, h = _size(size)
    picks = [frame_indices(t.shape[0], n) for t in trajectories]
    texts = _pick_labels(labels, trajectories[0].shape[0], picks[0], "labels")
    scene = _scene(trajectories, picks, **options)
    columns = max(len(p) for p in picks)
    grid = Image.new("RGB", (w * columns, h * len(trajectories)), scene.style.background)
    for r, (traj, tri, pick) in enumerate(zip(trajectories, tris, picks)):
        for k, panel in enumerate(scene.panels(traj, tri, pick, (w, h))):
            label = row_labels[r] if k == 0 and row_labels is not None else None
            if r == 0 and texts is not None:
                label = texts[k] if label is None else f"{label}, {texts[k]}"
            scene.annotate(panel, label, None, r == 0 and k == len(pick) - 1)
            grid.paste(panel, (k * w, r * h))
    with atomic_path(path) as tmp:
        grid.save(tmp, format="PNG")
    return Path(path)


def render_grid(
    rows: Sequence[Any],
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int = 6,
    size: tuple[int, int] = (200, 200),
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    row_labels: Sequence[str] | None = None,
    labels: Sequence[str] | None = None,
    bounds: Bounds | None = None,
    color_by: str | None = None,
    shading: str = "smooth",
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    supersample: int = 2,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str | None = None,
) -> Path:
    """Write a PNG with one row of evenly spaced frames per trajectory.

    All panels share one camera and one framing, so the rows can be compared (e.g.
    fractional Brownian motions of one shape with different Hurst indices); up is derived
    from the first frame of the first row unless given.

    Parameters
    ----------
    rows : sequence of array_like
        Trajectories, each ``(T_i, V_i, 3)``.
    faces : array_like or sequence of array_like
        One ``(F, 3)`` array for every row, or a sequence of them, one per row.
    path : str or os.PathLike
        The PNG file to write (replaced atomically).
    n : int, optional
        Panels per row (fewer in a row with fewer frames; the row is then padded with
        background).
    size : (int, int), optional
        Size of one panel; the grid is ``(k * width, len(rows) * height)`` where ``k``
        is the largest number of panels in a row.
    view, up
        The camera (see :func:`render_gif`).
    row_labels : sequence of str, optional
        One text per row, drawn in the top-left corner of its first panel.
    labels : sequence of str, optional
        Texts for the columns (one per frame of the first row or one per panel, e.g. the
        times), drawn on the top row after its row label.
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``; defaults to :func:`frame_bounds` of every frame of
        every row.
    color_by, shading, color, background, supersample, values, value_range, value_label
        As for :func:`render_strip`; with ``"displacement"`` each row is measured from
        its own first frame, all on one scale; ``values`` (one ``(T, V)`` array) colour
        every row alike.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed rows, faces, labels or bounds, or when the numbers of rows, face
        arrays and labels disagree.
    InvalidParameterError
        On an out-of-range option.
    """
    options = dict(
        view=view, up=up, bounds=bounds, color_by=color_by, shading=shading, color=color,
        background=background, supersample=supersample, values=values, value_range=value_range,
        value_label=value_label,
    )  # fmt: skip
    return _grid(_rows(rows), faces, path, n=n, size=size, row_labels=row_labels, labels=labels, options=options)


def render_paths_grid(
    paths: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int = 6,
    max_paths: int = 8,
    total: int | None = None,
    size: tuple[int, int] = (200, 200),
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    labels: Sequence[str] | None = None,
    bounds: Bounds | None = None,
    color_by: str | None = None,
    shading: str = "smooth",
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    supersample: int = 2,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str | None = None,
) -> Path:
    """Write a PNG of several sample paths of one trajectory: one row per path.

    Parameters
    ----------
    paths : array_like
        ``(P, T, V, 3)`` vertex positions of ``P`` paths over time (e.g.
        ``Trajectory.vertices`` of a run with several paths).
    faces : array_like
        ``(F, 3)`` triangles shared by all frames.
    path : str or os.PathLike
        The PNG file to write (replaced atomically).
    n : int, optional
        Panels per row (evenly spaced frames, first and last included).
    max_paths : int, optional
        Rows drawn at most: the first ``min(P, max_paths)`` paths. Each row is labelled
        ``"path i of P"``, so a cut is stated in the picture.
    total : int, optional
        The number of paths of the run, when ``paths`` holds only the first of them
        (the rows are then labelled ``"path i of total"``); default ``P``.
    size : (int, int), optional
        Size of one panel.
    view, up, bounds, color_by, shading, color, background, supersample, values, value_range, value_label
        As for :func:`render_grid`.
    labels : sequence of str, optional
        Texts for the columns (one per frame or one per panel, e.g. the times), drawn on
        the top row.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed paths, faces, labels or bounds.
    InvalidParameterError
        On an out-of-range option.
    """
    arr = as_array(paths, "paths", shape=(None, None, None, 3))
    if arr.shape[0] == 0:
        raise InputError("paths is empty; give a (P, T, V, 3) array with at least one path")
    shown = int_parameter(max_paths, "max_paths", low=1)
    rows = [_frames(arr[p], f"paths[{p}]") for p in range(min(arr.shape[0], shown))]
    count = arr.shape[0] if total is None else int_parameter(total, "total", low=arr.shape[0])
    row_labels = [f"path {p} of {count}" for p in range(len(rows))]
    options = dict(
        view=view, up=up, bounds=bounds, color_by=color_by, shading=shading, color=color,
        background=background, supersample=supersample, values=values, value_range=value_range,
        value_label=value_label,
    )  # fmt: skip
    return _grid(rows, faces, path, n=n, size=size, row_labels=row_labels, labels=labels, options=options)


def _animation_frames(
    frames: Any,
    faces: Any,
    *,
    n: int | None,
    size: Any,
    labels: Sequence[str] | None,
    caption: str | None,
    options: dict[str, Any],
) -> list[Image.Image]:
    """The checked, annotated pictures of an animation."""
    arr = _frames(frames)
    tris = as_faces(faces, arr.shape[1], "faces")
    indices = frame_indices(arr.shape[0], arr.shape[0] if n is None else n)
    texts = _pick_labels(labels, arr.shape[0], indices, "labels")
    note = _text(caption, "caption")
    dims = _size(size)
    scene = _scene([arr], [indices], **options)
    images = []
    for k, image in enumerate(scene.panels(arr, tris, indices, dims)):
        scene.annotate(image, None if texts is None else texts[k], note, True)
        images.append(image)
    return images


def _palette(images: list[Image.Image], background: tuple[int, int, int]) -> Image.Image:
    """A palette image fitted to a few of the frames (first, middle, last), with exact
    entries for the background and the text's ink.

    Every other pixel of each is enough to fit the palette, in a quarter of the time.
    """
    picks = sorted({0, len(images) // 2, len(images) - 1})
    sample = np.concatenate([np.asarray(images[i])[::2, ::2] for i in picks], axis=0)
    fitted = Image.fromarray(sample, "RGB").quantize(
        colors=_BACKGROUND_ENTRY, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    colours = fitted.getpalette()[: 3 * _BACKGROUND_ENTRY]
    colours += [0, 0, 0] * (_BACKGROUND_ENTRY - len(colours) // 3) + list(background) + list(_ink(background))
    fitted.putpalette(colours)
    return fitted


def _quantise(image: Image.Image, palette: Image.Image, background: tuple[int, int, int]) -> Image.Image:
    """``image`` on ``palette``, the background exactly (Pillow's lookup is only near)."""
    indexed = image.quantize(palette=palette, dither=Image.Dither.NONE)
    index = np.array(indexed)
    rgb = np.asarray(image)
    index[(rgb[..., 0] == background[0]) & (rgb[..., 1] == background[1]) & (rgb[..., 2] == background[2])] = (
        _BACKGROUND_ENTRY
    )
    out = Image.fromarray(index, "P")
    out.putpalette(palette.getpalette())
    return out


def render_gif(
    frames: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int | None = None,
    size: tuple[int, int] = (320, 320),
    fps: float = 10,
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    bounds: Bounds | None = None,
    labels: Sequence[str] | None = None,
    caption: str | None = None,
    color_by: str | None = None,
    shading: str = "smooth",
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    supersample: int = 2,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str | None = None,
) -> Path:
    """Write an animated GIF of a trajectory that loops forever.

    Parameters
    ----------
    frames : array_like
        ``(T, V, 3)`` vertex positions over time.
    faces : array_like
        ``(F, 3)`` triangles shared by all frames.
    path : str or os.PathLike
        The GIF file to write (replaced atomically).
    n : int, optional
        Number of evenly spaced frames to show (first and last included); every frame
        by default.
    size : (int, int), optional
        Size of the animation in pixels.
    fps : float, optional
        Frames per second, in ``(0, 100]`` (GIF delays are whole hundredths of a
        second, so the rate is rounded).
    view : (float, float), optional
        Camera elevation (in ``[-90, 90]``) and azimuth in degrees about ``up``.
    up : str or (float, float, float), optional
        The world direction drawn upwards (``"x"``, ``"y"``, ``"z"``, ``"-x"``, ..., or
        a vector); by default derived from the first frame
        (:func:`stochshape.render.camera.upright`).
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``; defaults to :func:`frame_bounds` of all frames.
    labels : sequence of str, optional
        Text in the top-left corner of each frame, e.g. ``"t = 0.50"``: one per frame of
        ``frames`` or one per frame shown.
    caption : str, optional
        Text at the bottom left of every frame, e.g. ``"path 0 of 8"``.
    color_by : {None, "none", "displacement"}, optional
        ``"displacement"`` colours each vertex by its distance from its first position,
        on one scale for all frames, with a colour bar in each frame.
    shading, color, background, supersample
        As for :func:`render_mesh`.
    values, value_range, value_label
        As for :func:`render_strip`.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed frames, faces, labels or bounds.
    InvalidParameterError
        If ``fps``, ``n``, ``size``, ``view``, ``up``, ``color_by`` or ``shading`` is out
        of range.

    Notes
    -----
    All frames are quantised to one palette fitted to the first, middle and last frames,
    so colours do not flicker; the background keeps its exact colour. The GIF writer
    merges consecutive identical frames into one longer frame.
    """
    rate = real_parameter(fps, "fps", low=0.0, low_open=True, high=100.0)
    options = dict(
        view=view, up=up, bounds=bounds, color_by=color_by, shading=shading, color=color,
        background=background, supersample=supersample, values=values, value_range=value_range,
        value_label=value_label,
    )  # fmt: skip
    images = _animation_frames(frames, faces, n=n, size=size, labels=labels, caption=caption, options=options)
    bg = _background(background)
    palette = _palette(images, bg)
    quantised = [_quantise(im, palette, bg) for im in images]
    duration = max(10, int(round(1000.0 / rate)))
    with atomic_path(path) as tmp:
        quantised[0].save(tmp, format="GIF", save_all=True, append_images=quantised[1:], duration=duration, loop=0)
    return Path(path)


def _ffmpeg():
    """The ``imageio_ffmpeg`` module, or a :class:`VideoUnavailableError` saying how to get it."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoUnavailableError(
            "writing MP4 needs the optional package imageio-ffmpeg: pip install imageio-ffmpeg "
            "(or pip install 'stochshape[video]'), or write a .gif instead"
        ) from None
    return imageio_ffmpeg


def render_video(
    frames: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int | None = None,
    size: tuple[int, int] = (320, 320),
    fps: float = 10,
    view: tuple[float, float] = _DEFAULT_VIEW,
    up: Up = None,
    bounds: Bounds | None = None,
    labels: Sequence[str] | None = None,
    caption: str | None = None,
    color_by: str | None = None,
    shading: str = "smooth",
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = _WHITE,
    supersample: int = 2,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str | None = None,
) -> Path:
    """Write an MP4 video (H.264) of a trajectory; needs the optional ``imageio-ffmpeg``.

    Takes the arguments of :func:`render_gif`. The frames are padded with background to
    even sizes (H.264 in the widely playable ``yuv420p`` format needs them), and ``fps``
    may lie in ``(0, 240]``.

    Raises
    ------
    VideoUnavailableError
        If ``imageio-ffmpeg`` is not installed (``pip install imageio-ffmpeg``).
    InputError, InvalidParameterError
        As :func:`render_gif`.
    """
    rate = real_parameter(fps, "fps", low=0.0, low_open=True, high=240.0)
    ffmpeg = _ffmpeg()
    options = dict(
        view=view, up=up, bounds=bounds, color_by=color_by, shading=shading, color=color,
        background=background, supersample=supersample, values=values, value_range=value_range,
        value_label=value_label,
    )  # fmt: skip
    images = _animation_frames(frames, faces, n=n, size=size, labels=labels, caption=caption, options=options)
    w, h = images[0].size
    even = (w + w % 2, h + h % 2)
    bg = _background(background)
    with atomic_path(path) as tmp:
        writer = ffmpeg.write_frames(
            str(tmp), even, fps=rate, codec="libx264", macro_block_size=1, output_params=["-f", "mp4"]
        )
        writer.send(None)
        try:
            for image in images:
                canvas = Image.new("RGB", even, bg)
                canvas.paste(image, (0, 0))
                writer.send(np.ascontiguousarray(np.asarray(canvas)))
        finally:
            writer.close()
    return Path(path)


def render_animation(frames: Any, faces: Any, path: str | os.PathLike, **options: Any) -> Path:
    """Write an animation whose format follows the file's suffix: ``.gif`` or ``.mp4``.

    Takes the keyword arguments of :func:`render_gif` (:func:`render_video` for MP4).

    Raises
    ------
    InvalidParameterError
        If the suffix is neither ``.gif`` nor ``.mp4``.
    VideoUnavailableError
        For ``.mp4`` without ``imageio-ffmpeg``.
    """
    suffix = Path(path).suffix.lower()
    writers = {".gif": render_gif, ".mp4": render_video}
    if suffix not in writers:
        raise InvalidParameterError(f"animation files must end in .gif or .mp4, got {os.fspath(path)!r}")
    return writers[suffix](frames, faces, path, **options)


# --------------------------------------------------------------------------- trees

#: A tree figure draws the shape of every node of a tree of up to this many nodes, of its leaves only beyond.
TREE_SHAPES_ALL = 30
#: ... and no shape beyond this many leaves (one row of pixels per leaf: the figure would be too tall to read).
TREE_SHAPES_LEAVES = 80
#: The side of one leaf's shape in a tree figure, pixels (an internal node's is 4/5 of it).
TREE_SHAPE_SIZE = 96
#: Pixels per inch of the tree figures (so that a shape of ``size`` pixels is drawn at its size).
_TREE_DPI = 100
#: The tallest :func:`plot_tree` figure, inches: beyond about 64 leaves the rows close up, beyond about 230 unnamed.
TREE_PLOT_INCHES = 24.0
#: The narrowest row of :func:`plot_tree` (points) at which the nodes are named: the names of a
#: larger tree would overlap, and are left out (they are in the run's ``nodes`` and exports).
_NAMED_ROW_POINTS = 7.0


def tree_rows(tree: Any) -> np.ndarray:
    """The row of every node in a drawing of a tree: leaves ``0, 1, ...`` in file order, a parent amid its children.

    Parameters
    ----------
    tree : :class:`stochshape.trees.Tree` (``names``, ``children``, ``leaves``).

    Returns
    -------
    numpy.ndarray
        ``(N,)`` float rows, in node order (preorder).
    """
    y = np.zeros(len(tree.names))
    for row, leaf in enumerate(tree.leaves):
        y[leaf] = row
    for i in range(len(tree.names) - 1, -1, -1):  # preorder: children after their parent
        if tree.children[i]:
            y[i] = np.mean([y[c] for c in tree.children[i]])
    return y


def _elbows(tree: Any, depth: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``(N - 1, 3, 2)`` the branches as elbows: down the parent's depth to the child's row, then across to it."""
    child = np.arange(1, len(tree.names))
    parent = np.asarray(tree.parent)[child]
    return np.stack([np.c_[depth[parent], rows[parent]], np.c_[depth[parent], rows[child]],
                     np.c_[depth[child], rows[child]]], axis=1)


def plot_tree(tree: Any, path: str | os.PathLike, values: dict[str, str] | None = None) -> Path:
    """A PNG of a tree: depth across, leaves down, every node named (and annotated with ``values``).

    At most :data:`TREE_PLOT_INCHES` tall: the rows of a large tree close up, and once they are
    too narrow for a name the nodes are left unnamed (the title says so).

    Parameters
    ----------
    tree : :class:`stochshape.trees.Tree`
    path : the PNG to write (replaced atomically).
    values : ``{node name: text}`` written after the names of those nodes.

    Returns
    -------
    Path
        ``path``.
    """
    optional_package("matplotlib", "plots", "the figure of a tree")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    y = tree_rows(tree)
    d = tree.depth
    rows = len(tree.leaves)
    height = min(0.35 * rows + 1.5, TREE_PLOT_INCHES)
    fig = Figure(figsize=(6, height))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.add_collection(LineCollection(_elbows(tree, d, y), colors="0.3", linewidths=1 if rows <= 200 else 0.5))
    ax.autoscale_view()
    if (height - 1.5) * 72.0 / max(rows, 1) >= _NAMED_ROW_POINTS:
        for i, name in enumerate(tree.names):
            label = name + (f"  {values[name]}" if values and name in values else "")
            ax.annotate(label, (d[i], y[i]), xytext=(3, 2), textcoords="offset points", fontsize=8)
    else:
        ax.set_title(f"{rows} leaves, {len(tree.names)} nodes: too many to name here", fontsize=9)
    ax.set_xlabel("time from the root")
    ax.set_yticks([])
    ax.invert_yaxis()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return Path(path)


def _transparent(image: Image.Image, background: tuple[int, int, int] = _WHITE) -> np.ndarray:
    """``(H, W, 4)`` the RGB picture with its background see-through, so the branches behind a shape stay visible."""
    rgb = np.asarray(image.convert("RGB"))
    alpha = np.where(np.all(rgb == np.array(background, dtype=np.uint8), axis=-1), 0, 255).astype(np.uint8)
    return np.dstack([rgb, alpha])


def render_tree_shapes(
    tree: Any,
    vertices: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    values: Any = None,
    value_range: tuple[float, float] | None = None,
    value_label: str = "value",
    notes: dict[str, str] | None = None,
    view: tuple[float, float] | None = None,
    up: Up = None,
    size: int = TREE_SHAPE_SIZE,
    title: str | None = None,
    max_nodes: int = TREE_SHAPES_ALL,
    max_leaves: int = TREE_SHAPES_LEAVES,
) -> str:
    """A PNG of a tree with the shape of each node drawn at the node.

    The tree is drawn as by :func:`plot_tree` (depth across, one row per leaf). Each
    internal node's shape is drawn over the node, the leaves' shapes in a column at the
    right, each at the end of a dotted line from its leaf; every shape is framed with one
    camera and one scale (:func:`frame_bounds` of all the shapes drawn), so sizes compare.
    A tree of more than ``max_nodes`` nodes shows its leaves' shapes only (the internal
    nodes are dots), one of more than ``max_leaves`` leaves no shape at all; the caption
    says which.

    Parameters
    ----------
    tree : :class:`stochshape.trees.Tree`
    vertices : array_like
        ``(N, V, 3)`` the shape at every node, in the tree's node order.
    faces : array_like
        ``(F, 3)`` triangles shared by every node.
    path : the PNG to write (replaced atomically).
    values : array_like, optional
        ``(N, V)`` one number per node and vertex, drawn on the colour map (with a colour bar).
    value_range : (float, float), optional
        The values at the colour map's ends (default ``0`` to the largest value).
    value_label : what ``values`` are, for the colour bar.
    notes : ``{node name: text}`` written after those nodes' names.
    view : ``(elevation, azimuth)`` degrees (default: the root shape's largest outline, upright).
    up : the up axis (:func:`render_mesh`).
    size : the side of a leaf's shape, pixels (16 to 512).
    title : the heading of the figure.
    max_nodes, max_leaves : the limits above.

    Returns
    -------
    str
        What the figure shows: ``"every node"``, ``"the leaves"`` or ``"no shape"``.

    Raises
    ------
    InputError
        If ``vertices`` or ``values`` do not have one row per node.
    """
    optional_package("matplotlib", "plots", "the figure of a tree with its shapes")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap, Normalize
    from matplotlib.figure import Figure

    from .camera import silhouette_view

    n_nodes = len(tree.names)
    verts = as_array(vertices, "vertices", shape=(n_nodes, None, 3))
    tris = as_faces(faces, verts.shape[1])
    size = int_parameter(size, "size", low=16, high=512)
    vals = None if values is None else as_array(values, "values", shape=(n_nodes, verts.shape[1]))
    leaves = [int(i) for i in tree.leaves]
    internal = [int(i) for i in tree.internal]
    if len(leaves) > max_leaves:
        shown, drawn = "no shape", []
    elif n_nodes > max_nodes:
        shown, drawn = "the leaves", leaves
    else:
        shown, drawn = "every node", leaves + internal
    d = np.asarray(tree.depth, dtype=np.float64)
    y = tree_rows(tree)
    n_rows = len(leaves)
    small = max(16, int(round(0.8 * size)))
    # a row per leaf: a shape's height, or with no shape 18 pixels, closing up to fit TREE_PLOT_INCHES
    row_px = (size + 12) if drawn else min(18.0, TREE_PLOT_INCHES * _TREE_DPI / n_rows)
    named = row_px >= 10  # else the names would overlap, and are left out
    depth = float(d.max()) if float(d.max()) > 0 else 1.0
    tree_px = max(480, 5 * size)
    name_px = 8 + 7 * max(len(tree.names[i]) for i in leaves)
    column_px = (name_px + 24 + size) if drawn else name_px + 8
    k = (tree_px - small) / depth  # pixels per unit of depth
    margin = (small / 2 + 4) / k
    x_column = depth + (name_px + 16 + size / 2) / k
    x_lo, x_hi = -margin, (x_column + (size / 2 + 8) / k) if drawn else depth + column_px / k
    axes_w, axes_h = (x_hi - x_lo) * k, n_rows * row_px
    top, bottom, side = 46, 62 if vals is not None and drawn else 46, 16
    width, height = axes_w + 2 * side, axes_h + top + bottom
    fig = Figure(figsize=(width / _TREE_DPI, height / _TREE_DPI), dpi=_TREE_DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((side / width, bottom / height, axes_w / width, axes_h / height))
    ax.set_axis_off()
    ax.add_collection(LineCollection(_elbows(tree, d, y), colors="0.35", linewidths=1 if named else 0.5, zorder=1))

    def label(i: int) -> str:
        name = tree.names[i]
        return str(name) + (f"  {notes[name]}" if notes and name in notes else "")

    bounds = frame_bounds(verts[drawn]) if drawn else None
    if drawn:  # one camera for every shape: the up and view of the root's, not each shape's own
        up = upright(verts[0]) if up is None else up_vector(up)
        the_view = view if view is not None else silhouette_view(verts[0], up)
        colour: dict[str, Any] = {}
        if vals is not None:
            high = float(vals[drawn].max()) if value_range is None else float(value_range[1])
            low = 0.0 if value_range is None else float(value_range[0])
            value_range = (low, high if high > low else low + 1.0)
            colour = {"value_range": value_range}

        def draw(i: int) -> np.ndarray:
            side_px = size if i in leaves else small
            extra = dict(colour, values=vals[i]) if vals is not None else {}
            return _transparent(render_mesh(verts[i], tris, size=(side_px, side_px), view=the_view, up=up,
                                            bounds=bounds, **extra))

        with ThreadPoolExecutor(_WORKERS) as pool:
            pictures = dict(zip(drawn, pool.map(draw, drawn)))
        half_row = 1.0 / row_px  # rows per pixel
        for i, picture in pictures.items():
            h = picture.shape[0] / 2
            x = x_column if i in leaves else float(d[i])
            ax.imshow(picture, extent=(x - h / k, x + h / k, y[i] + h * half_row, y[i] - h * half_row),
                      interpolation="nearest", zorder=3)
            if i not in leaves:
                ax.annotate(label(i), (float(d[i]), y[i] - h * half_row), xytext=(0, 1), textcoords="offset points",
                            fontsize=7, ha="center", va="bottom", zorder=4)
    for i in leaves if named else []:
        ax.annotate(label(i), (float(d[i]), y[i]), xytext=(3, 2), textcoords="offset points", fontsize=8)
        if drawn:
            ax.plot([d[i], x_column - size / 2 / k], [y[i], y[i]], color="0.6", lw=0.8, ls=":", zorder=1)
    for i in internal if named else []:
        if i not in drawn:
            ax.plot([d[i]], [y[i]], "o", color="0.35", ms=3, zorder=2)
            ax.annotate(label(i), (float(d[i]), y[i]), xytext=(3, 2), textcoords="offset points", fontsize=7)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(n_rows - 0.5, -0.5)
    ax.set_aspect("auto")
    heading = title or "the tree with the shape at each node"
    fig.text(side / width, 1 - 10 / height, heading, fontsize=10, va="top")
    said = {
        "every node": "every node's shape, drawn at the node (leaves: at the right); depth across, one scale",
        "the leaves": f"the leaves' shapes only ({n_nodes} nodes, more than {max_nodes}); depth across, one scale",
        "no shape": f"no shapes: {len(leaves)} leaves, more than {max_leaves} (export the nodes to see them)"
        + ("" if named else "; too many to name here"),
    }[shown]
    fig.text(side / width, 1 - 28 / height, said, fontsize=8, va="top", color="0.3")
    fig.text(side / width, 6 / height, f"depth from the root: 0 to {depth:.3g}", fontsize=7, va="bottom", color="0.3")
    if vals is not None and drawn and value_range is not None:
        bar = fig.add_axes((0.5, 22 / height, min(0.4, 240 / width), 8 / height))
        cmap = ListedColormap(colormap(np.linspace(0.0, 1.0, 256)))
        fig.colorbar(ScalarMappable(Normalize(*value_range), cmap), cax=bar, orientation="horizontal")
        bar.tick_params(labelsize=7)
        bar.set_title(colorbar_text(value_label, *value_range), fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_TREE_DPI)
    return shown
