"""The :class:`Parameterisation` interface: a map from a mesh's vertices to the unit sphere."""

from __future__ import annotations

import abc
from functools import cached_property
from typing import Any, ClassVar, Literal

import numpy as np

from .component import Component
from .geometry import is_closed, row_norms, solid_angles
from .mesh import Mesh, accepting_mesh
from .quality import MapQuality, map_quality, orientation_report

__all__ = ["Parameterisation", "SphericalMap", "UPDATE_RULES"]

#: How a trajectory in coefficient space moves the mesh (see :class:`SphericalMap`).
UPDATE_RULES: tuple[str, ...] = ("additive", "radial")


class SphericalMap:
    """The result of :meth:`Parameterisation.fit`.

    Attributes
    ----------
    points : (V, 3) unit vectors, the image ``omega_i`` of each vertex.
    quality : the map's :class:`~stochshape.quality.MapQuality` report, measured on first
        access (a simulation does not need it); :attr:`folds` and :attr:`bijective` are
        its flip count and bijectivity, measured alone.
    update : how a change ``D = c(t) - c(0)`` of the coefficients moves vertex ``i``:

        * ``"additive"``: ``v_i(t) = v_i + sum_k E[i, k] D_k``; the shape function is the
          mesh itself, ``s(omega_i) = v_i``;
        * ``"radial"`` (the paper's rule for radial projection): the shape function is the
          unit sphere, deformed by the process, and each vertex follows its point of the
          sphere scaled by its distance to :attr:`centre`:
          ``v_i(t) = v_i + r_i sum_k E[i, k] D_k`` with ``r_i = |v_i - centre|``.
    centre : (3,) centre of the radial rule, or ``None`` for the additive rule.
    radii : (V,) ``|v_i - centre|`` of the map's own vertices, if the parameterisation
        measured them (then :meth:`gains` of those vertices reuses them), else ``None``.
    mesh : the :class:`~stochshape.mesh.Mesh` mapped, if the parameterisation was given
        one (its vertices and faces are then the mesh's), whose cached areas the quality
        report reads; else ``None``.
    domain : ``"sphere"`` (points are unit vectors) or ``"mesh"`` (a map of the mesh onto
        itself: points are the vertices, for a basis on that domain).
    solid_angles : ``(F,)`` signed solid angle of each spherical triangle, computed once, on
        first use, for the fold count, the quality report and :attr:`weights`.
    weights : ``(V,)`` the spherical lumped mass of each vertex, normalised to ``4 pi``
        (:func:`~stochshape.encoding.vertex_weights` of kind ``"sphere"``, from
        :attr:`solid_angles`), the weights of the encoding's least squares.
    """

    domain: ClassVar[str] = "sphere"

    def __init__(
        self,
        points: np.ndarray,
        vertices: np.ndarray,
        faces: np.ndarray,
        *,
        update: Literal["additive", "radial"] = "additive",
        centre: np.ndarray | None = None,
        radii: np.ndarray | None = None,
        mesh: Mesh | None = None,
    ) -> None:
        self.points = points
        self.vertices = vertices
        self.faces = faces
        self.update = update
        self.centre = centre
        self.radii = radii
        self.mesh = mesh if mesh is not None and mesh.vertices is vertices and mesh.faces is faces else None

    @cached_property
    def quality(self) -> MapQuality:
        areas = None if self.mesh is None else self.mesh.unit_face_areas
        return map_quality(self.vertices, self.faces, self.points, angles=lambda: self.solid_angles, mesh_areas=areas)

    @cached_property
    def solid_angles(self) -> np.ndarray:
        omega = solid_angles(self.points, self.faces)
        omega.setflags(write=False)
        return omega

    @cached_property
    def weights(self) -> np.ndarray:
        from .encoding import lumped_weights  # encoding imports the bases

        return lumped_weights(self.faces, np.abs(self.solid_angles), len(self.points))

    @property
    def folds(self) -> int:
        """Triangles whose spherical image is flipped or degenerate (the quality report's ``n_flipped``).

        Measured alone, more cheaply than the full :attr:`quality` report.
        """
        return self._orientation[0]

    @property
    def bijective(self) -> bool:
        """No flipped triangle and a total solid angle of ``4 pi``: the map is a bijection."""
        return self._orientation[2]

    @cached_property
    def _orientation(self) -> tuple[int, float | None, bool]:
        return orientation_report(
            self.vertices, self.faces, self.points, exact_total=False, angles=lambda: self.solid_angles
        )

    @cached_property
    def folding(self) -> str | None:
        """Why the map is not one-to-one, as the start of a sentence, or ``None`` if it is.

        A map folds when a spherical triangle is flipped or degenerate, or, for a closed
        mesh, when it does not cover the sphere exactly once (an open mesh covers part of it).
        """
        n, total, bijective = self._orientation
        if n:
            return f"the map folds {n} of {len(self.faces)} triangles"
        if not bijective and is_closed(self.faces, len(self.points)):
            if total is None:
                return "the map does not cover the sphere exactly once"
            return f"the map covers the sphere {total / (4 * np.pi):.3g} times"
        return None

    def gains(self, vertices: np.ndarray) -> np.ndarray | None:
        """Per-vertex factor ``r_i`` of the radial rule, ``(V,)``; ``None`` for the additive rule."""
        if self.update == "additive":
            return None
        if self.radii is not None and vertices is self.vertices:
            return self.radii
        return row_norms(vertices - self.centre)

    def __repr__(self) -> str:
        return f"SphericalMap({len(self.points)} points, update={self.update!r})"


class Parameterisation(Component, abc.ABC):
    """Maps every vertex of a triangle mesh to a point of the unit sphere.

    Obligations of an implementation:

    * :meth:`fit` takes a :class:`~stochshape.mesh.Mesh`, or ``vertices (V, 3)`` and
      ``faces (F, 3)``, and returns a :class:`SphericalMap` with one unit vector per vertex,
      in vertex order, and a quality report (use :meth:`make_map`, which measures it). It
      starts with ``mesh = Mesh.of(mesh, faces)``: a :class:`~stochshape.mesh.Mesh` passes
      through unchecked (its arrays were checked when it was made, and it caches its
      centroid, RMS radius and areas), and arrays are checked once, there;
    * a mesh the method cannot handle raises :class:`~stochshape.errors.MeshError` naming
      the problem and the fix; bad arrays raise :class:`~stochshape.errors.InputError`;
    * the map does not depend on the mesh's position or scale, so the quality report is
      invariant under rigid motions and uniform scaling.

    An implementation written for the earlier signature ``fit(self, vertices, faces)``
    (both required) keeps working: the class adapts it (:meth:`__init_subclass__`), so
    ``fit(mesh)`` hands it the mesh's arrays. That form is deprecated; it checks the arrays
    again inside the plugin.

    :attr:`domain` is ``"sphere"`` for a map to the sphere; a parameterisation of domain
    ``"mesh"`` maps the mesh onto itself (its :class:`SphericalMap` has that domain and
    the vertices as points) and goes with a basis on that domain.
    """

    kind: ClassVar[str] = "parameterisation"
    domain: ClassVar[str] = "sphere"
    #: ``True`` for a parameterisation that only chooses among the others (``auto``): it adds
    #: no map of its own, so a comparison of maps (:mod:`stochshape.compare`) leaves it out.
    selector: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Adapt a :meth:`fit` of the earlier form ``fit(self, vertices, faces)`` to take a :class:`Mesh` too."""
        super().__init_subclass__(**kwargs)
        if "fit" in cls.__dict__:
            cls.fit = accepting_mesh(cls.__dict__["fit"])  # type: ignore[method-assign]

    @abc.abstractmethod
    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        """Map the mesh to the sphere; see the class docstring for the contract.

        Parameters
        ----------
        mesh : a :class:`~stochshape.mesh.Mesh`, or the vertices ``(V, 3)``.
        faces : the triangles ``(F, 3)`` with vertices; not with a Mesh.
        """

    @staticmethod
    def make_map(
        vertices: np.ndarray,
        faces: np.ndarray,
        points: np.ndarray,
        *,
        update: str = "additive",
        centre: np.ndarray | None = None,
        mesh: Mesh | None = None,
    ) -> SphericalMap:
        """Normalise ``points`` onto the sphere and wrap them in a :class:`SphericalMap`.

        Give the ``mesh`` whose arrays ``vertices`` and ``faces`` are, so that the map reads
        its cached areas.
        """
        pts = np.asarray(points, dtype=np.float64)
        pts = pts / row_norms(pts)[:, None]
        return SphericalMap(
            pts,
            vertices,
            faces,
            update=update,  # type: ignore[arg-type]
            centre=None if centre is None else np.asarray(centre, dtype=np.float64),
            mesh=mesh,
        )

