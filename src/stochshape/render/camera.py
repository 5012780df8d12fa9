"""The orthographic camera of the renderer: which way is up, where it looks from, the framing.

Up and view
-----------
A camera is given by an **up** direction (a unit vector in world coordinates) and a
**view** ``(elevation, azimuth)`` in degrees relative to it: elevation 0 looks
horizontally, 90 straight down from above, -90 from below; azimuth turns the camera
about the up direction, counter-clockwise seen from above. Azimuth 0 looks from the
*reference direction*, the world axis after the one nearest to up in the cycle
``x -> y -> z -> x`` (made perpendicular to up): from ``+x`` when z is up, from ``+z``
when y is up, from ``+y`` when x is up. So z-up with view ``(20, 30)`` is the renderer's
historical camera, and y-up with azimuth 0 looks at the ``x``-``y`` plane, as graphics
programs do.

The upright rule
----------------
When no up is given, :func:`upright` derives it from the shape (the first frame of a
trajectory, so that all frames share one camera). Scans and models are stored with a
world axis up (y for most scanners and graphics formats, z in CAD and science), so the
rule picks one of the six signed axes ``±x, ±y, ±z``; the picture is never tilted.

1. **Standing on a base.** For each signed axis ``u``, take the vertices within
   :data:`BASE_SLAB` (2 %) of the shape's extent along ``u`` from its bottom (the side of
   ``-u``) and measure their *footprint*: the area of their convex hull in the plane
   perpendicular to ``u``, as a fraction of the bounding box's cross-section there. A
   shape that stands on something has a large footprint under it: the cut of a bust,
   the flat bottom of a scan, the polygon between an animal's feet or a figure's soles
   (0.15-0.6 on the shared meshes), while a smooth convex cap gives about 0.06 for any
   slab. The candidates are the axes with a footprint of at least :data:`BASE_MIN`
   (0.1) and at least :data:`BASE_TIE` (75 %) of the largest; among them the one along
   which the shape is tallest wins (a figure's soles over its back, both flat), then the
   larger footprint, then the order ``+z, +y, +x, -z, -y, -x`` (extents compared to
   0.1 %, footprints to 0.01, so that rounding noise decides nothing).
2. **A weak base.** Otherwise, if the largest footprint is at least :data:`WEAK_BASE`
   (1.5) times every footprint under the other two axes, the shape rests on it: a fish
   or a whale is flatter underneath than at its nose and tail (a smooth convex cap gives
   the same footprint on every side, a pointed end less).
3. **Elongated.** Otherwise up is the axis of largest extent, positive sign, if it
   exceeds the next by :data:`ELONGATED` (10 %): a tall ellipsoid stands on its end.
4. **Otherwise** (a sphere, a blob, a cube) up is ``+z``, the framework's convention.

The rule uses the geometry only, so it is deterministic, and its signs come from the
shape (which side carries the base) or are fixed, never from the arbitrary sign of an
eigenvector. An upside-down scan with a base is turned right side up.

Framing
-------
``bounds = (centre, radius)`` puts ``centre`` in the middle of the picture and gives the
sphere of radius ``radius`` around it a diameter of :data:`FRAME_FILL` times the shorter
side of the picture.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError, InvalidParameterError
from ..validation import as_array, real_parameter

__all__ = [
    "FRAME_FILL",
    "BASE_SLAB",
    "BASE_MIN",
    "BASE_TIE",
    "WEAK_BASE",
    "ELONGATED",
    "AXES",
    "Camera",
    "footprints",
    "upright",
    "silhouette_view",
    "up_vector",
    "view_angles",
]

#: Diameter of the framing sphere as a fraction of the picture's shorter side.
FRAME_FILL = 0.92
#: Thickness of the bottom slab whose footprint is measured, as a fraction of the extent.
BASE_SLAB = 0.02
#: Smallest footprint (fraction of the bounding box's cross-section) that counts as a base.
BASE_MIN = 0.1
#: Footprints within this fraction of the largest compete for the base.
BASE_TIE = 0.75
#: How many times the footprints under the other axes a weak base's footprint must be.
WEAK_BASE = 1.5
#: Relative margin by which the largest extent must exceed the next to give the up axis.
ELONGATED = 0.1

#: The named up directions.
AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "-x": (-1.0, 0.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "-z": (0.0, 0.0, -1.0),
}
for _k, _v in list(AXES.items()):
    if not _k.startswith("-"):
        AXES["+" + _k] = _v

_PREFERENCE = ((2, 1), (1, 1), (0, 1), (2, -1), (1, -1), (0, -1))  # (axis, sign): +z, +y, +x, -z, -y, -x


def up_vector(up: Any) -> np.ndarray:
    """Check an ``up`` option and return it as a unit vector.

    Parameters
    ----------
    up : str or array_like
        ``"x"``, ``"y"``, ``"z"``, ``"-x"``, ``"-y"``, ``"-z"`` (``"+x"`` etc. too), or
        three numbers, a nonzero world direction (normalised here).

    Returns
    -------
    numpy.ndarray
        Shape ``(3,)``, unit length.

    Raises
    ------
    InvalidParameterError
        If a string names no axis or the vector is zero.
    InputError
        If it is neither a string nor three finite numbers.
    """
    if isinstance(up, str):
        key = up.strip().lower()
        if key not in AXES:
            raise InvalidParameterError(
                f"up must be one of {', '.join(k for k in AXES if not k.startswith('+'))} or three numbers, got {up!r}"
            )
        return np.array(AXES[key])
    vec = as_array(up, "up", shape=(3,))
    norm = float(np.linalg.norm(vec))
    if norm == 0.0:
        raise InvalidParameterError("up must be a nonzero direction, got (0, 0, 0)")
    return vec / norm


def view_angles(view: Any) -> tuple[float, float]:
    """Check a ``view`` option: an ``(elevation, azimuth)`` pair in degrees.

    Raises
    ------
    InputError
        If it is not a pair.
    InvalidParameterError
        If an angle is not a finite number, or the elevation is outside ``[-90, 90]``.
    """
    if isinstance(view, str) or not isinstance(view, Sequence | np.ndarray) or len(view) != 2:
        raise InputError(f"view must be an (elevation, azimuth) pair in degrees, got {view!r}")
    elevation = real_parameter(view[0], "view elevation", low=-90.0, high=90.0)
    return elevation, real_parameter(view[1], "view azimuth")


def _hull_area(points: np.ndarray) -> float:
    """Area of the convex hull of ``(n, 2)`` points (0 for fewer than 3 or collinear ones)."""
    if points.shape[0] < 3:
        return 0.0
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(points).volume)  # in 2-D, Qhull's "volume" is the area
    except QhullError:
        return 0.0


def footprints(vertices: np.ndarray) -> dict[tuple[int, int], float]:
    """The footprint of the shape under each signed axis (see the module docstring).

    Parameters
    ----------
    vertices : numpy.ndarray
        ``(V, 3)`` positions.

    Returns
    -------
    dict
        ``{(axis, sign): footprint}`` for axis 0, 1, 2 and sign +1 (up is ``+axis``, the
        base at the minimum) or -1; a footprint is a fraction in ``[0, 1]``.
    """
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    result = {}
    for axis in range(3):
        a, b = (k for k in range(3) if k != axis)
        cross = extent[a] * extent[b]
        for sign in (1, -1):
            height = sign * vertices[:, axis]
            slab = vertices[height <= height.min() + BASE_SLAB * extent[axis]]
            area = _hull_area(slab[:, [a, b]]) if cross > 0 else 0.0
            result[axis, sign] = min(1.0, area / cross) if cross > 0 else 0.0
    return result


def upright(vertices: Any) -> np.ndarray:
    """The up direction of a shape by the upright rule of the module docstring.

    Parameters
    ----------
    vertices : array_like
        ``(V, 3)`` positions (for a trajectory, its first frame).

    Returns
    -------
    numpy.ndarray
        ``(3,)``, one of the six signed world axes.

    Raises
    ------
    InputError
        If the vertices are not a finite ``(V, 3)`` array.
    """
    v = as_array(vertices, "vertices", shape=(None, 3))
    if v.shape[0] == 0:
        raise InputError("vertices is empty; give at least one vertex")
    extent = v.max(axis=0) - v.min(axis=0)
    if extent.max() == 0:
        return np.array(AXES["z"])
    foot = footprints(v)
    best = max(foot.values())
    bases = [c for c in _PREFERENCE if foot[c] >= BASE_MIN and foot[c] >= BASE_TIE * best]
    weak = max(_PREFERENCE, key=lambda c: (round(foot[c], 3), -_PREFERENCE.index(c)))
    others = max(f for c, f in foot.items() if c[0] != weak[0])
    if bases:
        # Rounded, so that rounding noise does not decide between equals (a torus's two sides).
        tall = np.round(extent / extent.max(), 3)
        axis, sign = max(bases, key=lambda c: (tall[c[0]], round(foot[c], 2), -_PREFERENCE.index(c)))
    elif foot[weak] > 0 and foot[weak] >= WEAK_BASE * others:
        axis, sign = weak
    else:
        order = np.argsort(-extent, kind="stable")
        axis = int(order[0]) if extent[order[0]] >= (1.0 + ELONGATED) * extent[order[1]] else 2
        sign = 1
    up = np.zeros(3)
    up[axis] = sign
    return up


#: The elevation of the camera of :func:`silhouette_view`, degrees: a little from above, so the top shows too.
SILHOUETTE_ELEVATION = 20.0
#: The azimuths :func:`silhouette_view` tries, degrees apart.
SILHOUETTE_STEP = 5.0
#: Outlines within this fraction of the largest count as equal (the azimuth nearest 30 wins).
SILHOUETTE_TIE = 0.005


def silhouette_view(vertices: Any, up: Any = None) -> tuple[float, float]:
    """The view that shows a shape's largest outline, upright: ``(elevation, azimuth)`` degrees.

    The azimuth, tried every :data:`SILHOUETTE_STEP` degrees, is the one from which the
    shape seen horizontally (elevation 0) has the largest convex outline; the camera
    then looks from :data:`SILHOUETTE_ELEVATION` degrees above the horizon at that
    azimuth, so the top shows too. Outlines within :data:`SILHOUETTE_TIE` of the largest
    count as equal and the azimuth nearest the renderer's historical 30 degrees wins
    among them, so a round shape keeps the camera it had. A long animal is seen from its
    side, a bust from its front or back.

    Parameters
    ----------
    vertices : array_like
        ``(V, 3)`` positions (for a trajectory, its first frame).
    up : str or array_like, optional
        The up direction (see :func:`up_vector`); default :func:`upright` of the vertices.

    Returns
    -------
    (float, float)
        Elevation and azimuth in degrees, for :meth:`Camera.looking` about ``up``.

    Raises
    ------
    InputError, InvalidParameterError
        If the vertices or ``up`` are malformed.
    """
    v = as_array(vertices, "vertices", shape=(None, 3))
    if v.shape[0] == 0:
        raise InputError("vertices is empty; give at least one vertex")
    direction = upright(v) if up is None else up_vector(up)
    sample = v[:: max(1, v.shape[0] // 4000)]
    centre = 0.5 * (sample.min(axis=0) + sample.max(axis=0))
    azimuths = np.arange(-180.0, 180.0, SILHOUETTE_STEP)
    areas = np.array([
        _hull_area((sample - centre) @ Camera.looking(direction, (0.0, float(az)), centre, 1.0).rotation[:2].T)
        for az in azimuths
    ])  # fmt: skip
    if not areas.max() > 0:
        return SILHOUETTE_ELEVATION, 30.0
    near = azimuths[areas >= (1.0 - SILHOUETTE_TIE) * areas.max()]
    distance = np.abs((near - 30.0 + 180.0) % 360.0 - 180.0)
    return SILHOUETTE_ELEVATION, float(near[np.argmin(distance)])


@dataclass(frozen=True)
class Camera:
    """An orthographic camera and its framing.

    Attributes
    ----------
    rotation : numpy.ndarray
        ``(3, 3)``; its rows are the world directions of the screen's right, the
        screen's up and the direction towards the viewer (a right-handed frame).
    centre : numpy.ndarray
        ``(3,)`` world point drawn in the middle of the picture.
    radius : float
        Radius of the sphere around ``centre`` that spans :data:`FRAME_FILL` of the
        picture's shorter side.
    """

    rotation: np.ndarray
    centre: np.ndarray
    radius: float

    @classmethod
    def looking(cls, up: np.ndarray, view: tuple[float, float], centre: np.ndarray, radius: float) -> Camera:
        """The camera at ``view = (elevation, azimuth)`` degrees about the unit vector ``up``."""
        up = np.asarray(up, dtype=np.float64)
        nearest = int(np.argmax(np.abs(up)))
        reference = np.zeros(3)
        reference[(nearest + 1) % 3] = 1.0
        forward = reference - (reference @ up) * up
        forward /= np.linalg.norm(forward)
        side = np.cross(up, forward)
        el, az = np.radians(view)
        toward = np.cos(el) * (np.cos(az) * forward + np.sin(az) * side) + np.sin(el) * up
        right = -np.sin(az) * forward + np.cos(az) * side
        screen_up = np.cross(toward, right)
        return cls(np.stack([right, screen_up, toward]), np.asarray(centre, dtype=np.float64), float(radius))

    def project(self, vertices: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Screen positions and depths of world points on a ``width x height`` sample grid.

        Parameters
        ----------
        vertices : numpy.ndarray
            ``(V, 3)`` world positions.
        width, height : int
            Size of the sample grid.

        Returns
        -------
        xy : numpy.ndarray
            ``(V, 2)`` positions in samples, ``x`` right and ``y`` down (the conventions
            of :mod:`stochshape.render.raster`), ``centre`` at ``(width / 2, height / 2)``.
        depth : numpy.ndarray
            ``(V,)`` distance along the line of sight, in world units, smaller nearer.
        """
        scale = 0.5 * FRAME_FILL * min(width, height) / self.radius
        # One affine map: screen x, screen y (downwards) and depth; a contiguous matrix keeps
        # the product on BLAS.
        rows = self.rotation * np.array([[scale], [-scale], [-1.0]])
        offset = np.array([0.5 * width, 0.5 * height, 0.0]) - rows @ self.centre
        p = np.asarray(vertices, dtype=np.float64) @ np.ascontiguousarray(rows.T)
        p += offset
        return p[:, :2], p[:, 2]
