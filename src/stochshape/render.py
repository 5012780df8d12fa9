"""Headless rendering of meshes and trajectories to PNG and GIF images.

Pictures are made with numpy and Pillow alone, so they can be produced on a machine
without a screen or a graphics stack:

* the camera is orthographic and looks at the scene from a direction given by an
  elevation and an azimuth in degrees (z is up; azimuth 0 looks from +x towards the
  origin, elevation 90 from straight above);
* faces are flat-shaded with a Lambert term from a headlight (fixed to the camera,
  slightly above the line of sight) plus an ambient term; shading is two-sided, so open
  meshes and meshes with inward normals look right;
* on a closed, consistently oriented mesh the faces turned away from the camera are
  culled; the rest are sorted by depth and painted back to front (painter's algorithm)
  with :meth:`PIL.ImageDraw.ImageDraw.polygon` on an image twice the requested size,
  which is then averaged down for antialiasing.

The framing ``bounds = (centre, radius)`` puts ``centre`` in the middle of the picture
and gives the sphere of radius ``radius`` around it a diameter of :data:`FRAME_FILL`
times the shorter side of the picture. The functions that draw a trajectory compute one
framing for all its frames (see :func:`frame_bounds`), so the pictures share a camera
and motion and growth show. Every file is written atomically
(:func:`stochshape.atomic.atomic_path`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .errors import InputError
from .atomic import atomic_path
from .validation import as_array, as_faces, as_points, int_parameter, real_parameter

__all__ = [
    "FRAME_FILL",
    "AMBIENT",
    "LIGHT",
    "render_mesh",
    "frame_bounds",
    "frame_indices",
    "render_strip",
    "render_grid",
    "render_gif",
]

#: Diameter of the framing sphere as a fraction of the picture's shorter side.
FRAME_FILL = 0.92
#: Share of the brightness that does not depend on the light direction.
AMBIENT = 0.25
#: Headlight direction in camera coordinates (right, up, towards the viewer).
LIGHT = np.array([0.0, 0.35, 1.0]) / np.linalg.norm([0.0, 0.35, 1.0])

_SUPERSAMPLE = 2
_DEFAULT_VIEW = (20.0, 30.0)
_DEFAULT_COLOR = (0.75, 0.78, 0.85)
_LABEL_INK = (40, 40, 40)

Bounds = tuple[np.ndarray, float]


# --------------------------------------------------------------------------- checks


def _size(size: Any, name: str = "size") -> tuple[int, int]:
    if not isinstance(size, Sequence | np.ndarray) or len(size) != 2:
        raise InputError(f"{name} must be a (width, height) pair of pixel counts, got {size!r}")
    w, h = (int_parameter(s, name, low=1, high=16384) for s in size)
    return w, h


def _view(view: Any) -> tuple[float, float]:
    if not isinstance(view, Sequence | np.ndarray) or len(view) != 2:
        raise InputError(f"view must be an (elevation, azimuth) pair in degrees, got {view!r}")
    return real_parameter(view[0], "view elevation"), real_parameter(view[1], "view azimuth")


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


# --------------------------------------------------------------------------- camera and framing


def _camera(view: tuple[float, float]) -> np.ndarray:
    """Rows: the world directions of the screen's right, its up and the way to the viewer."""
    el, az = np.radians(view)
    toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.array([-np.sin(az), np.cos(az), 0.0])
    up = np.cross(toward, right)
    return np.stack([right, up, toward])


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
            raise InputError(f"frames must be an array or a sequence of (V, 3) arrays, got {type(frames).__name__}")
        if parts and np.ndim(parts[0]) == 1:  # one frame given as nested lists
            parts = [parts]
        pts_list = [as_points(p, f"frames[{i}]") for i, p in enumerate(parts)]
        pts = np.concatenate(pts_list) if pts_list else np.empty((0, 3))
    if pts.shape[0] == 0:
        raise InputError("frames hold no vertices; give at least one non-empty (V, 3) array")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = float(np.sqrt(((pts - centre) ** 2).sum(axis=1).max()))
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


# --------------------------------------------------------------------------- the renderer


def _closed_oriented(faces: np.ndarray, n_vertices: int) -> bool:
    """Whether every directed edge appears once and its reverse once (closed and consistently oriented)."""
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(e[:, 0] * n_vertices + e[:, 1])
    rev = np.sort(e[:, 1] * n_vertices + e[:, 0])
    return bool(np.array_equal(key, rev) and not np.any(key[1:] == key[:-1]))


def _draw(
    vertices: np.ndarray,
    faces: np.ndarray,
    closed: bool,
    size: tuple[int, int],
    camera: np.ndarray,
    bounds: Bounds,
    color: np.ndarray,
    background: tuple[int, int, int],
) -> Image.Image:
    """Render checked arguments; ``closed`` says whether back faces may be culled."""
    centre, radius = bounds
    w, h = size[0] * _SUPERSAMPLE, size[1] * _SUPERSAMPLE
    p = (vertices - centre) @ camera.T  # camera coordinates: right, up, towards the viewer
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    u, v = b - a, c - a
    normal = np.stack(
        [
            u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
            u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
            u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0],
        ],
        axis=1,
    )
    facing = normal[:, 2]
    if closed:
        # Outward normals on a closed mesh make its signed volume positive; cull what faces away.
        orientation = np.sign(np.einsum("ij,ij->", a, normal))
        keep = orientation * facing > 0 if orientation != 0 else facing != 0
    else:
        keep = facing != 0
    idx = np.flatnonzero(keep)
    depth = p[:, 2][faces[idx]].sum(axis=1)
    idx = idx[np.argsort(depth, kind="stable")]  # farthest first

    n = normal[idx] * np.sign(facing[idx])[:, None]  # two-sided: turn every normal to the viewer
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    light = np.clip(n @ LIGHT, 0.0, 1.0)
    shade = AMBIENT + (1.0 - AMBIENT) * light
    rgb = np.clip(np.round(shade[:, None] * color * 255.0), 0, 255).astype(np.uint8)

    # PIL fills pixel i for coordinates in [i, i + 1), so the picture's centre is at w / 2.
    scale = 0.5 * FRAME_FILL * min(w, h) / radius
    xy = np.empty((p.shape[0], 2))
    xy[:, 0] = 0.5 * w + scale * p[:, 0]
    xy[:, 1] = 0.5 * h - scale * p[:, 1]
    polygons = xy[faces[idx]].reshape(-1, 6).tolist()
    inks = list(map(tuple, rgb.tolist()))

    image = Image.new("RGB", (w, h), background)
    draw = ImageDraw.Draw(image)
    for poly, ink in zip(polygons, inks):
        draw.polygon(poly, fill=ink)
    return image.reduce(_SUPERSAMPLE)


def render_mesh(
    vertices: Any,
    faces: Any,
    *,
    size: tuple[int, int] = (400, 400),
    view: tuple[float, float] = _DEFAULT_VIEW,
    bounds: Bounds | None = None,
    color: tuple[float, float, float] = _DEFAULT_COLOR,
    background: tuple[int, int, int] = (255, 255, 255),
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
        Camera elevation and azimuth in degrees.
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``: ``centre`` is drawn in the middle of the image and
        the sphere of radius ``radius`` around it spans :data:`FRAME_FILL` of the
        shorter side. Defaults to :func:`frame_bounds` of ``vertices``; pass a common
        one to draw several frames with the same camera.
    color : (float, float, float), optional
        Surface colour, RGB fractions in ``[0, 1]``; it is scaled by the shading.
    background : (int, int, int), optional
        Background colour, RGB values in ``[0, 255]``.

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
        If ``size`` or ``view`` holds an out-of-range or non-numeric number.
    """
    verts = as_points(vertices, "vertices")
    tris = as_faces(faces, verts.shape[0], "faces")
    frame = frame_bounds(verts) if bounds is None else _bounds(bounds)
    return _draw(
        verts,
        tris,
        _closed_oriented(tris, verts.shape[0]),
        _size(size),
        _camera(_view(view)),
        frame,
        _color(color),
        _background(background),
    )


def _label(image: Image.Image, text: str) -> None:
    ImageDraw.Draw(image).text((4, 3), str(text), fill=_LABEL_INK, font=ImageFont.load_default())


def _panels(
    frames: np.ndarray,
    faces: np.ndarray,
    indices: np.ndarray,
    size: tuple[int, int],
    view: tuple[float, float],
    bounds: Bounds,
) -> list[Image.Image]:
    closed = _closed_oriented(faces, frames.shape[1])
    camera = _camera(view)
    color = _color(_DEFAULT_COLOR)
    return [_draw(frames[i], faces, closed, size, camera, bounds, color, (255, 255, 255)) for i in indices]


def render_strip(
    frames: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int = 6,
    size: tuple[int, int] = (240, 240),
    view: tuple[float, float] = _DEFAULT_VIEW,
    labels: Sequence[str] | None = None,
    bounds: Bounds | None = None,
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
    view : (float, float), optional
        Camera elevation and azimuth in degrees.
    labels : sequence of str, optional
        Text drawn in the top-left corner of each panel, e.g. ``"t = 0.50"``: either one
        per panel or one per frame (``T`` of them, picked with the frames).
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``; defaults to :func:`frame_bounds` of all frames.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed frames, faces, labels or bounds.
    """
    arr = _frames(frames)
    tris = as_faces(faces, arr.shape[1], "faces")
    indices = frame_indices(arr.shape[0], n)
    texts = _pick_labels(labels, arr.shape[0], indices, "labels")
    w, h = _size(size)
    frame = frame_bounds(arr) if bounds is None else _bounds(bounds)
    panels = _panels(arr, tris, indices, (w, h), _view(view), frame)
    strip = Image.new("RGB", (w * len(panels), h), (255, 255, 255))
    for k, panel in enumerate(panels):
        if texts is not None:
            _label(panel, texts[k])
        strip.paste(panel, (k * w, 0))
    with atomic_path(path) as tmp:
        strip.save(tmp, format="PNG")
    return Path(path)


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


def render_grid(
    rows: Sequence[Any],
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int = 6,
    size: tuple[int, int] = (200, 200),
    view: tuple[float, float] = _DEFAULT_VIEW,
    row_labels: Sequence[str] | None = None,
    bounds: Bounds | None = None,
) -> Path:
    """Write a PNG with one row of evenly spaced frames per trajectory.

    All panels share one framing, so the rows can be compared (e.g. fractional Brownian
    motions of one shape with different Hurst indices).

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
    view : (float, float), optional
        Camera elevation and azimuth in degrees.
    row_labels : sequence of str, optional
        One text per row, drawn in the top-left corner of its first panel.
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``; defaults to :func:`frame_bounds` of every frame of
        every row.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed rows, faces, labels or bounds, or when the numbers of rows, face
        arrays and labels disagree.
    """
    if isinstance(rows, np.ndarray) and rows.ndim == 3:
        raise InputError("rows must be a sequence of (T, V, 3) trajectories; wrap a single one in a list")
    try:
        trajectories = [_frames(r, f"rows[{i}]") for i, r in enumerate(rows)]
    except TypeError:
        raise InputError(f"rows must be a sequence of (T, V, 3) trajectories, got {type(rows).__name__}") from None
    if not trajectories:
        raise InputError("rows is empty; give at least one trajectory")
    per_row = isinstance(faces, Sequence | np.ndarray) and len(faces) > 0 and all(np.ndim(f) == 2 for f in faces)
    face_list = list(faces) if per_row else [faces] * len(trajectories)
    if len(face_list) != len(trajectories):
        raise InputError(f"faces must be one array or one per row ({len(trajectories)}), got {len(face_list)}")
    tris = [as_faces(f, t.shape[1], f"faces[{i}]") for i, (f, t) in enumerate(zip(face_list, trajectories))]
    if row_labels is not None:
        if isinstance(row_labels, str) or len(row_labels) != len(trajectories):
            raise InputError(f"row_labels must hold one text per row ({len(trajectories)}), got {row_labels!r}")
    w, h = _size(size)
    cam_view = _view(view)
    frame = frame_bounds([t.reshape(-1, 3) for t in trajectories]) if bounds is None else _bounds(bounds)
    picks = [frame_indices(t.shape[0], n) for t in trajectories]
    columns = max(len(p) for p in picks)
    grid = Image.new("RGB", (w * columns, h * len(trajectories)), (255, 255, 255))
    for r, (traj, tri, pick) in enumerate(zip(trajectories, tris, picks)):
        for k, panel in enumerate(_panels(traj, tri, pick, (w, h), cam_view, frame)):
            if k == 0 and row_labels is not None:
                _label(panel, row_labels[r])
            grid.paste(panel, (k * w, r * h))
    with atomic_path(path) as tmp:
        grid.save(tmp, format="PNG")
    return Path(path)


def render_gif(
    frames: Any,
    faces: Any,
    path: str | os.PathLike,
    *,
    n: int | None = None,
    size: tuple[int, int] = (320, 320),
    fps: float = 10,
    view: tuple[float, float] = _DEFAULT_VIEW,
    bounds: Bounds | None = None,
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
        Camera elevation and azimuth in degrees.
    bounds : (array_like, float), optional
        Framing ``(centre, radius)``; defaults to :func:`frame_bounds` of all frames.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        On malformed frames, faces or bounds.
    InvalidParameterError
        If ``fps``, ``n`` or ``size`` is out of range.

    Notes
    -----
    All frames are quantised to the palette of the first, so colours do not flicker.
    The GIF writer merges consecutive identical frames into one longer frame.
    """
    arr = _frames(frames)
    tris = as_faces(faces, arr.shape[1], "faces")
    indices = frame_indices(arr.shape[0], arr.shape[0] if n is None else n)
    rate = real_parameter(fps, "fps", low=0.0, low_open=True, high=100.0)
    frame = frame_bounds(arr) if bounds is None else _bounds(bounds)
    images = _panels(arr, tris, indices, _size(size), _view(view), frame)
    first = images[0].quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    rest = [im.quantize(palette=first, dither=Image.Dither.NONE) for im in images[1:]]
    duration = max(10, int(round(1000.0 / rate)))
    with atomic_path(path) as tmp:
        first.save(tmp, format="GIF", save_all=True, append_images=rest, duration=duration, loop=0)
    return Path(path)
