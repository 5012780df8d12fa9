"""The :class:`Mesh` value: a triangle mesh checked once, at the boundary, then passed through.

Arrays given by a user or read from a file are checked when a :class:`Mesh` is made
(finite float64 vertices ``(V, 3)``, integer faces ``(F, 3)`` indexing them, and none of
the defects of :mod:`stochshape.meshdefects`, or repaired when asked); inside the
package the mesh travels as this value, whose arrays are read-only, so no layer needs to
check them again. Derived quantities (the area-weighted centroid, the RMS radius, the
bounding-box diagonal, the vertex and face areas) are computed once, on first use. Parameterisations
and bases take this value (``fit(mesh)``, ``bind(mesh)``), so a run checks its arrays once.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Iterator
from functools import cached_property
from typing import Any, Literal

import numpy as np

from .errors import MeshError
from .geometry import bounds, face_areas, unit_scale, vertex_areas
from .meshdefects import checked_arrays, repair_mesh, require_no_defects
from .validation import as_faces, as_vertices

__all__ = ["Mesh", "accepting_mesh"]


class Mesh:
    """A triangle mesh: vertex positions and the triangles over them.

    A mesh unpacks as ``vertices, faces = mesh``. Its arrays are read-only float64 and
    int64 copies, so the value cannot change after it was checked. They are laid out by
    column (Fortran order: each coordinate, and each corner of the triangles, contiguous),
    the layout in which the vectorised geometry reads them.

    Parameters
    ----------
    vertices : (V, 3) finite real coordinates, in any unit (at least four vertices).
    faces : (F, 3) vertex indices (0-based) of each triangle.
    source : where the mesh came from (a file path or ``"builtin:NAME"``), for records.
    sha256 : the checksum of the file it was read from, if any.
    repairs : the changes made to the file's mesh when it was loaded with repairs.
    order : the copies' memory layout: ``"F"`` (by column, the default) or ``"K"`` (that of
        the arrays given). A parameterisation or basis given plain arrays converts them with
        ``"K"`` (:meth:`of`), so that its arithmetic, and so its last bits, are those of the
        arrays as given.
    repair : fix the defects below instead of refusing them
        (:func:`~stochshape.meshdefects.repair_mesh`: drop non-finite vertices with their
        faces, merge duplicate vertices, drop degenerate and duplicate faces and unused
        vertices), each change listed in :attr:`repairs`. The repaired mesh may have fewer
        vertices and faces than the arrays given: read them back from the mesh.

    Raises
    ------
    InputError
        If the arrays have the wrong shape or type, or hold complex values or coordinates
        over :data:`~stochshape.validation.MAX_COORDINATE`, or a face indexes a missing
        vertex.
    MeshError
        Unless ``repair``: the subclass naming the first defect that the file loader also
        refuses (:mod:`~stochshape.meshdefects`: NaN or infinite
        coordinates, degenerate or duplicate faces, vertices used by no face, duplicate
        vertices), where it is, and the fix. So a mesh made from arrays and one read from a
        file pass the same checks.
    """

    def __init__(
        self,
        vertices: Any,
        faces: Any,
        *,
        source: str | None = None,
        sha256: str | None = None,
        repairs: tuple[str, ...] = (),
        order: Literal["F", "K"] = "F",
        repair: bool = False,
    ) -> None:
        if repair:
            vertices, faces, changes = repair_mesh(vertices, faces)
            repairs = (*repairs, *changes)
            vertices, faces = as_vertices(vertices), as_faces(faces, len(vertices))
        else:
            name, fix = source or "the mesh arrays", _FIX_FILE if source else _FIX_ARRAYS
            vertices, faces = checked_arrays(vertices, faces, name, fix)
            require_no_defects(vertices, faces, source=name, fix=fix)
        v = np.array(vertices, dtype=np.float64, order=order)
        f = np.array(faces, dtype=np.int64, order=order)
        v.setflags(write=False)
        f.setflags(write=False)
        self.vertices = v
        self.faces = f
        self.source = source
        self.sha256 = sha256
        self.repairs = tuple(repairs)

    @classmethod
    def of(cls, vertices: Any, faces: Any = None, *, order: Literal["F", "K"] = "F") -> Mesh:
        """``vertices`` itself if it is a :class:`Mesh`, else a new mesh from the two arrays (laid out by ``order``).

        The one conversion at a boundary that takes a mesh or its arrays: a :class:`Mesh`
        passes unchecked, arrays are checked here, once.
        """
        if isinstance(vertices, Mesh):
            if faces is not None:
                raise MeshError("give a Mesh alone, or vertices and faces arrays, not a Mesh and faces")
            return vertices
        if faces is None:
            raise MeshError("give the faces (F, 3) with the vertices (V, 3), or a Mesh")
        return cls(vertices, faces, order=order)

    def __iter__(self) -> Iterator[np.ndarray]:
        yield self.vertices
        yield self.faces

    def __len__(self) -> int:
        return 2

    @property
    def n_vertices(self) -> int:
        """``V``."""
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        """``F``."""
        return len(self.faces)

    @cached_property
    def centroid(self) -> np.ndarray:
        """``(3,)`` area-weighted centroid of the surface (the mean of the vertices if it has no area)."""
        return _frozen(self._moments[0])

    @cached_property
    def rms_radius(self) -> float:
        """Root-mean-square distance of the surface from its :attr:`centroid`, area-weighted.

        The length unit in which covariances act (see :mod:`stochshape.simulator`): it
        scales with the mesh and does not depend on its resolution. Raises
        :class:`~stochshape.errors.MeshError` for a mesh of zero size.
        """
        r = self._moments[1]
        if not (r > 0 and math.isfinite(r)):
            raise MeshError(
                f"the mesh has no extent (RMS radius {r!r}): its vertices coincide or its coordinates overflow; "
                "check the file's units and contents"
            )
        return r

    @cached_property
    def _moments(self) -> tuple[np.ndarray, float]:
        """Centroid and RMS radius, computed in coordinates scaled to a unit bounding box (no overflow)."""
        lo, hi = bounds(self.vertices)
        mid = lo + 0.5 * (hi - lo)
        size = float(np.max(hi - lo))
        if not (size > 0 and math.isfinite(size)):
            return mid, 0.0 if size == 0 else math.inf
        u = (self.vertices - mid) / size
        w = vertex_areas(u, self.faces)
        w = w / w.sum() if w.sum() > 0 else np.full(self.n_vertices, 1.0 / self.n_vertices)
        c = w @ u
        r = math.sqrt(float(w @ ((u - c) ** 2).sum(axis=1)))
        return mid + size * c, size * r

    @cached_property
    def vertex_areas(self) -> np.ndarray:
        """``(V,)`` lumped (barycentric) mass of each vertex: a third of the area of its triangles.

        :func:`~stochshape.geometry.vertex_areas` of the mesh, computed once.
        """
        return _frozen(vertex_areas(self.vertices, self.faces))

    @cached_property
    def unit_face_areas(self) -> np.ndarray:
        """``(F,)`` areas of the triangles of the mesh at unit scale (:func:`~stochshape.geometry.unit_scale`).

        The scaling is by a power of two, so these are the areas times an exact constant,
        free of overflow and underflow for coordinates anywhere in double range: the form in
        which a map's quality report and the conformal map's normalised copy read them.
        """
        return _frozen(face_areas(unit_scale(self.vertices), self.faces))

    @cached_property
    def diagonal(self) -> float:
        """Length of the bounding box's diagonal."""
        return float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    def __repr__(self) -> str:
        where = f", source={self.source!r}" if self.source else ""
        return f"Mesh({self.n_vertices} vertices, {self.n_faces} faces{where})"


_FIX_FILE = "load it with --repair (Python: load_mesh(path, repair=True))"
_FIX_ARRAYS = "make the mesh with stochshape.Mesh(vertices, faces, repair=True)"


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def accepting_mesh(method: Callable[..., Any]) -> Callable[..., Any]:
    """A method of the earlier form ``method(self, vertices, faces, ...)`` that also takes a :class:`Mesh` alone.

    Parameterisations and bases now take a :class:`Mesh` (``fit(mesh)``, ``bind(mesh)``), or
    the two arrays. A method whose second argument ``faces`` is required is of the earlier
    form: the wrapper hands it the arrays of a :class:`Mesh` given alone. Any other method
    (one with ``faces=None``, which takes the :class:`Mesh` itself) is returned unchanged.
    """
    if getattr(method, "__isabstractmethod__", False) or not _requires_faces(method):
        return method

    @functools.wraps(method)
    def adapted(self: Any, mesh: Any, faces: Any = None, *args: Any, **kwargs: Any) -> Any:
        if isinstance(mesh, Mesh) and faces is None:
            return method(self, mesh.vertices, mesh.faces, *args, **kwargs)
        return method(self, mesh, faces, *args, **kwargs)

    return adapted


def _requires_faces(method: Callable[..., Any]) -> bool:
    """Whether ``method(self, vertices, faces, ...)`` has a second positional argument without a default."""
    try:
        params = list(inspect.signature(method).parameters.values())[1:]
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 and positional[1].default is inspect.Parameter.empty
