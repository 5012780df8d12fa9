"""Radial projection: each vertex goes to its direction from a centre.

The map is defined for any mesh (any genus, open or closed) but is injective only on
meshes that are star-shaped about the centre. Scanned and modelled shapes with limbs, ears
or fins rarely are, so the quality report's flipped-triangle count matters. It is the map the paper
uses (its section 4.2), and its ``"radial"`` update rule reproduces the paper's figures.
"""

from __future__ import annotations

import numpy as np

from stochshape import MeshError, Parameterisation, SphericalMap, hookimpl
from stochshape.errors import InvalidParameterError
from stochshape.geometry import area_centroid, bounds, face_normals, row_norms
from stochshape.mesh import Mesh
from stochshape.parameterisation import UPDATE_RULES
from stochshape.validation import as_array, choice_parameter

CENTRES = ("centroid", "volume", "vertices")


class Radial(Parameterisation):
    """``omega_i = (v_i - c) / |v_i - c|`` for a centre ``c``.

    Parameters
    ----------
    centre : ``"centroid"`` (area-weighted centroid of the surface, the default),
        ``"volume"`` (centre of mass of the enclosed solid, for closed meshes),
        ``"vertices"`` (mean of the vertices) or explicit coordinates ``[x, y, z]``.
    update : ``"additive"`` (vertices move by the change of the shape function) or
        ``"radial"`` (the paper's rule: the process deforms the unit sphere and each vertex
        follows its point, scaled by its distance to the centre); see
        :class:`~stochshape.parameterisation.SphericalMap`.
    """

    name = "radial"
    check_params = ({}, {"update": "radial"}, {"centre": "volume"})
    invalid_params = ({"update": "sideways"}, {"centre": "middle"}, {"centre": [0.0, 0.0]}, {"centre": [0, 0, np.nan]})

    def __init__(self, *, centre: str | list[float] = "centroid", update: str = "additive") -> None:
        if isinstance(centre, str):
            choice_parameter(centre, "centre", CENTRES)
        else:
            try:
                as_array(centre, "centre", shape=(3,))
            except Exception as exc:
                raise InvalidParameterError(
                    f"centre must be one of {', '.join(map(repr, CENTRES))} or three coordinates; {exc}"
                ) from None
        choice_parameter(update, "update", UPDATE_RULES)
        self.centre = centre
        self.update = update

    def centre_of(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> np.ndarray:
        """The centre ``(3,)`` of the projection for this mesh (a :class:`~stochshape.mesh.Mesh`, or its two arrays)."""
        mesh = Mesh.of(mesh, faces, order="K")  # arrays are checked here, once
        vertices, faces = mesh.vertices, mesh.faces
        if not isinstance(self.centre, str):
            return np.asarray(self.centre, dtype=np.float64)
        if self.centre == "vertices":
            return vertices.mean(axis=0)
        if self.centre == "centroid":
            centroid, area = area_centroid(vertices, faces, mass=mesh.vertex_areas)
            if not area > 0:
                raise MeshError("the mesh has zero area; radial projection needs a non-degenerate surface")
            return centroid
        tri = vertices[faces]  # (F, 3, 3)
        # volume: signed tetrahedra from the origin, each with centroid at 1/4 of the sum
        o = vertices.mean(axis=0)
        vol = np.einsum("ij,ij->i", face_normals(vertices - o, faces), tri[:, 0] - o) / 6.0
        if abs(vol.sum()) <= 1e-12 * np.ptp(vertices, axis=0).max() ** 3:
            raise MeshError(
                "the mesh encloses no volume, so centre='volume' is undefined; use centre='centroid' "
                "or give the centre's coordinates"
            )
        return o + (vol[:, None] * (tri.sum(axis=1) - 3 * o)).sum(axis=0) / (4.0 * vol.sum())

    def fit(self, mesh: Mesh | np.ndarray, faces: np.ndarray | None = None) -> SphericalMap:
        mesh = Mesh.of(mesh, faces, order="K")  # arrays are checked here, once
        v, f = mesh.vertices, mesh.faces
        c = self.centre_of(mesh)
        d = v - c
        r = row_norms(d)
        lo, hi = bounds(v)
        scale = np.linalg.norm(hi - lo)
        at_centre = np.flatnonzero(r <= 1e-12 * scale)
        if at_centre.size:
            raise MeshError(
                f"{at_centre.size} vertex(es) (first: {int(at_centre[0])}) lie at the projection centre "
                f"{c.tolist()}; choose another centre"
            )
        # unit vectors by construction: make_map would normalise them a second time
        return SphericalMap(d / r[:, None], v, f, update=self.update, centre=c, radii=r, mesh=mesh)


@hookimpl
def register_parameterisations():
    return [Radial]
