"""Checks of a triangle mesh before it is mapped to the sphere.

:func:`check_mesh` measures a mesh's topology and its defects in one vectorised pass and
returns a :class:`MeshReport`. With ``closed_genus0=True`` (what a spherical
parameterisation such as the conformal map needs) it raises the error of the first
problem found, a subclass of :class:`~stochshape.errors.MeshError` whose message names
the problem, the fix, and any further problems:

======================================  ============================================
error                                   raised when
======================================  ============================================
:class:`NonFiniteVertexError`           a coordinate is NaN or infinite (always)
:class:`FaceIndexError`                 a face indexes a vertex that does not exist
                                        (always)
:class:`DegenerateMeshError`            a face repeats a vertex or has zero area, or
                                        a vertex is used by no face
:class:`DuplicateVertexError`           two referenced vertices coincide
:class:`NonManifoldError`               an edge has more than two faces, or the faces
                                        around a vertex form more than one fan
:class:`DisconnectedMeshError`          the mesh has several connected components
:class:`WindingError`                   two faces sharing an edge traverse it in the
                                        same direction
:class:`OpenMeshError`                  the mesh has boundary edges (holes)
:class:`GenusError`                     the closed surface has genus above 0
======================================  ============================================

Conventions: topology (edges, Euler characteristic, boundaries, components, genus) is
computed over the faces with three distinct vertex indices and over the vertices those
faces use, so an unreferenced vertex does not change the Euler characteristic. For an
orientable manifold with ``C`` components, ``b`` boundary loops and Euler characteristic
``chi = V - E + F``, the total genus is ``g = (2 C - chi - b) / 2``.
"""

from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import MeshError
from .geometry import signed_volume, unit_scale
from .mesh import Mesh
from .meshdefects import (
    DegenerateMeshError,
    DuplicateVertexError,
    FaceIndexError,
    NonFiniteVertexError,
    _count_duplicates,
    _degenerate,
    _duplicate_face_mask,
    _faces,
    _repeated_index,
    checked_arrays,
    repair_mesh,
    require_no_defects,
)

__all__ = [
    "MeshReport",
    "check_mesh",
    "describe_defects",
    "require_no_defects",
    "repair_mesh",
    "NonFiniteVertexError",
    "FaceIndexError",
    "DegenerateMeshError",
    "DuplicateVertexError",
    "NonManifoldError",
    "DisconnectedMeshError",
    "WindingError",
    "OpenMeshError",
    "GenusError",
]


class NonManifoldError(MeshError):
    """An edge shared by more than two faces, or a vertex whose faces form several fans."""


class DisconnectedMeshError(MeshError):
    """The mesh has more than one connected component."""


class WindingError(MeshError):
    """Neighbouring faces are wound in opposite directions (inconsistent orientation)."""


class OpenMeshError(MeshError):
    """The mesh has boundary edges: it is not a closed surface."""


class GenusError(MeshError):
    """The closed surface has handles (genus above 0)."""


@dataclass(frozen=True)
class MeshReport:
    """Topology and defects of a triangle mesh, as measured by :func:`check_mesh`.

    Attributes
    ----------
    n_vertices, n_faces : sizes of the arrays as given.
    n_edges : distinct undirected edges of the non-degenerate faces.
    unreferenced_vertices : vertices used by no face.
    duplicate_vertices : referenced vertices lying within the duplicate tolerance of an
        earlier one (how many a merge would remove).
    degenerate_faces : faces that repeat a vertex index or have zero area (twice the area
        at most ``1e-12`` times the squared longest edge).
    duplicate_faces : faces over the same three vertices as an earlier face.
    non_manifold_edges : edges shared by more than two faces.
    non_manifold_vertices : vertices whose faces form more than one edge-connected fan
        (a "bow tie"), not counting vertices on non-manifold edges.
    boundary_edges, boundary_loops : edges with a single face, and the connected chains
        they form (the holes).
    components : connected components of the referenced vertices.
    euler_characteristic : ``V - E + F`` over the referenced vertices and non-degenerate faces.
    genus : total genus ``(2 C - chi - b) / 2``, or ``None`` when it is undefined (the mesh
        is non-manifold or not orientable).
    inconsistent_edges : manifold edges whose two faces traverse them in the same direction.
    winding_consistent : ``inconsistent_edges == 0``.
    volume_sign : sign of the enclosed signed volume (+1: outward normals, -1: inward),
        or 0 when the mesh is open or inconsistently wound.
    """

    n_vertices: int
    n_faces: int
    n_edges: int
    unreferenced_vertices: int
    duplicate_vertices: int
    degenerate_faces: int
    duplicate_faces: int
    non_manifold_edges: int
    non_manifold_vertices: int
    boundary_edges: int
    boundary_loops: int
    components: int
    euler_characteristic: int
    genus: int | None
    inconsistent_edges: int
    winding_consistent: bool
    volume_sign: int

    @property
    def is_manifold(self) -> bool:
        """No non-manifold edge or vertex and no degenerate face."""
        return self.non_manifold_edges == 0 and self.non_manifold_vertices == 0 and self.degenerate_faces == 0

    @property
    def is_closed(self) -> bool:
        """No boundary edge."""
        return self.boundary_edges == 0

    @property
    def is_closed_genus0(self) -> bool:
        """A single closed, consistently wound, manifold genus-0 surface without defects."""
        return not self.problems()

    def as_dict(self) -> dict:
        """The report as a plain dict."""
        return asdict(self)

    def problems(self, purpose: str = "a spherical parameterisation") -> list[tuple[type[MeshError], str]]:
        """What stands between this mesh and a closed genus-0 surface.

        Returns ``(error class, message)`` pairs in the order :func:`check_mesh` raises
        them; empty for a valid closed genus-0 mesh. ``purpose`` names the caller in the
        messages (for example ``"the conformal parameterisation"``).
        """
        out: list[tuple[type[MeshError], str]] = []
        if self.degenerate_faces:
            out.append((
                DegenerateMeshError,
                f"mesh has {self.degenerate_faces} degenerate face(s) (a repeated vertex or zero area); "
                f"{purpose} needs proper triangles: remove them or collapse their short edges "
                "(e.g. trimesh's Trimesh.update_faces(mesh.nondegenerate_faces()) then merge_vertices())",
            ))
        if self.unreferenced_vertices:
            out.append((
                DegenerateMeshError,
                f"mesh has {self.unreferenced_vertices} vertex/vertices used by no face; {purpose} maps "
                "every vertex through the faces: remove them (igl.remove_unreferenced, or load with "
                "trimesh.load(..., process=True))",
            ))
        if self.duplicate_vertices:
            seam = ""
            if self.boundary_loops:
                seam = f" (they split the surface along {self.boundary_loops} boundary loop(s))"
            out.append((
                DuplicateVertexError,
                f"mesh has {self.duplicate_vertices} duplicate vertex/vertices at the position of another{seam}; "
                "merge them (trimesh's Trimesh.merge_vertices(), or igl.remove_duplicate_vertices)",
            ))
        if self.non_manifold_edges or self.non_manifold_vertices:
            out.append((
                NonManifoldError,
                f"mesh has {self.non_manifold_edges} non-manifold edge(s) (shared by more than two faces) and "
                f"{self.non_manifold_vertices} non-manifold vertex/vertices (several fans of faces meet there); "
                f"{purpose} needs a manifold surface: remove duplicate and dangling faces, or split the mesh "
                "there (igl.split_nonmanifold)",
            ))
        if self.components > 1:
            out.append((
                DisconnectedMeshError,
                f"mesh has {self.components} connected components; {purpose} maps one surface: map each "
                "component on its own (trimesh's Trimesh.split()) or keep the largest",
            ))
        if not self.winding_consistent:
            out.append((
                WindingError,
                f"mesh has inconsistent winding: {self.inconsistent_edges} edge(s) are traversed in the same "
                "direction by both of their faces; orient the faces consistently (igl.bfs_orient, or "
                "trimesh.repair.fix_winding)",
            ))
        if self.boundary_edges:
            out.append((
                OpenMeshError,
                f"mesh has {self.boundary_loops} boundary loop(s) ({self.boundary_edges} boundary edges); "
                f"{purpose} needs a closed surface: fill the holes (e.g. trimesh.repair.fill_holes, or a "
                "watertight remesh), or use --basis manifold-harmonics, the basis of the mesh itself, which needs "
                "no map",
            ))
        elif self.genus is not None and self.genus != 0:
            out.append((
                GenusError,
                f"mesh has genus {self.genus} (Euler characteristic {self.euler_characteristic}); "
                f"{purpose} needs a genus-0 surface (a topological sphere): close the handles "
                "(a genus-reducing remesh), or use --basis manifold-harmonics, the basis of the mesh itself, which "
                "needs no map",
            ))
        return out

    def require_closed_genus0(self, purpose: str = "a spherical parameterisation") -> None:
        """Raise the error of the first problem (see :meth:`problems`); the message lists the rest."""
        found = self.problems(purpose)
        if found:
            cls, message = found[0]
            if len(found) > 1:
                message += "; also: " + "; ".join(m.split(";")[0] for _, m in found[1:])
            raise cls(message)


#: The reports of :class:`~stochshape.mesh.Mesh` values, by tolerance: a mesh cannot change, so
#: the map, the fold warning's remedy and the manifold basis share one measurement.
_REPORTS: weakref.WeakKeyDictionary[Mesh, dict[float, MeshReport]] = weakref.WeakKeyDictionary()


def check_mesh(
    vertices: Mesh | np.ndarray,
    faces: np.ndarray | None = None,
    *,
    closed_genus0: bool = False,
    duplicate_tolerance: float = 1e-12,
    purpose: str = "a spherical parameterisation",
) -> MeshReport:
    """Measure a triangle mesh's topology and defects.

    Parameters
    ----------
    vertices : (V, 3) vertex coordinates, or a :class:`~stochshape.mesh.Mesh`, whose
        arrays were checked when it was made and are not checked again, and whose report is
        measured once (later calls return the same report).
    faces : (F, 3) vertex indices of each triangle (not with a Mesh).
    closed_genus0 : raise (see the module docstring) unless the mesh is a single closed,
        consistently wound, manifold surface of genus 0 without degenerate faces,
        unreferenced or duplicate vertices.
    duplicate_tolerance : two vertices closer than this fraction of the bounding-box
        diagonal count as duplicates.
    purpose : what the mesh is checked for, named in error messages.

    Returns
    -------
    MeshReport

    Raises
    ------
    NonFiniteVertexError
        If a coordinate is NaN or infinite (whatever ``closed_genus0``).
    FaceIndexError
        If ``faces`` is not an ``(F, 3)`` integer array indexing existing vertices.
    MeshError
        With ``closed_genus0=True``, the subclass of the first problem found.

    Notes
    -----
    The mesh is measured at an exact power-of-two scale (largest coordinate in ``[0.5, 1)``)
    and every tolerance is relative to its size, so the report is the same for the mesh
    scaled by any power of two, and coordinates anywhere in double range (``1e-150`` or
    ``1e150``) are measured without overflow or underflow.

    Cost is ``O(F log F)`` (sorting the half-edges and the faces) plus a sort of the
    vertices; about 50 ms for 15 000 vertices on a 2-core machine.
    """
    if isinstance(vertices, Mesh):
        mesh = Mesh.of(vertices, faces)
        report = _REPORTS.get(mesh, {}).get(duplicate_tolerance)
        if report is None:
            report = _measure(unit_scale(mesh.vertices), mesh.faces, duplicate_tolerance)
            _REPORTS.setdefault(mesh, {})[duplicate_tolerance] = report
    else:
        v = unit_scale(_vertices(vertices))
        report = _measure(v, _faces(faces, len(v)), duplicate_tolerance)
    if closed_genus0:
        report.require_closed_genus0(purpose)
    return report


# -- input checks -----------------------------------------------------------------------------


def _vertices(vertices: np.ndarray) -> np.ndarray:
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise NonFiniteVertexError(f"vertices must be a numeric (V, 3) array: {exc}") from None
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise MeshError(f"vertices must be a non-empty (V, 3) array, got shape {v.shape}")
    finite = np.isfinite(v).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise NonFiniteVertexError(
            f"{bad.size} vertex/vertices have NaN or infinite coordinates (first: index {int(bad[0])}); "
            "repair or remove them before mapping the mesh"
        )
    return v


# -- measurement ------------------------------------------------------------------------------


def _measure(v: np.ndarray, f: np.ndarray, duplicate_tolerance: float) -> MeshReport:
    n_v, n_f = len(v), len(f)
    repeated = _repeated_index(f)
    degenerate = _degenerate(v, f)

    good = f[~repeated]
    referenced = np.zeros(n_v, dtype=bool)
    referenced[good.ravel()] = True
    n_ref = int(referenced.sum())

    dup_faces = int(np.count_nonzero(_duplicate_face_mask(good)))

    # Half-edges h = 3 * face + corner, from corner k to corner k + 1.
    src = good.ravel()
    dst = good[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    key = lo * n_v + hi
    order = np.argsort(key)
    skey = key[order]
    starts = np.flatnonzero(np.r_[True, skey[1:] != skey[:-1]])
    group_size = np.diff(np.r_[starts, len(skey)])
    n_edges = int(len(starts))
    non_manifold_edges = int(np.count_nonzero(group_size > 2))
    boundary = order[starts[group_size == 1]]
    n_boundary = int(len(boundary))

    # Pairs of half-edges over the same undirected edge (consecutive in sorted order).
    same = np.flatnonzero(skey[1:] == skey[:-1])
    h1, h2 = order[same], order[same + 1]
    pair_manifold = np.repeat(group_size == 2, group_size)[same]
    inconsistent = int(np.count_nonzero(pair_manifold & (src[h1] == src[h2])))

    # Fans around vertices: connect the corners of two faces that share an edge at that edge's ends.
    def corner(h: np.ndarray, vertex: np.ndarray) -> np.ndarray:
        base = 3 * (h // 3)
        return np.where(src[h] == vertex, h, base + (h % 3 + 1) % 3)

    n_corners = len(src)
    u, w = lo[h1], hi[h1]
    rows = np.r_[corner(h1, u), corner(h1, w)]
    cols = np.r_[corner(h2, u), corner(h2, w)]
    graph = sp.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n_corners, n_corners))
    n_fans, fan = connected_components(graph, directed=False)
    # A fan's corners all sit at one vertex, so counting fans per vertex needs no sort.
    fan_vertex = np.empty(n_fans, dtype=np.int64)
    fan_vertex[fan] = src
    fan_count = np.bincount(fan_vertex, minlength=n_v)
    on_bad_edge = np.zeros(n_v, dtype=bool)
    bad_groups = np.flatnonzero(group_size > 2)
    on_bad_edge[lo[order[starts[bad_groups]]]] = True
    on_bad_edge[hi[order[starts[bad_groups]]]] = True
    non_manifold_vertices = int(np.count_nonzero((fan_count > 1) & ~on_bad_edge))

    # Boundary loops: connected chains of boundary edges.
    loops = 0
    if n_boundary:
        bv = np.unique(np.r_[src[boundary], dst[boundary]])
        remap = np.full(n_v, -1, dtype=np.int64)
        remap[bv] = np.arange(len(bv))
        bgraph = sp.coo_matrix(
            (np.ones(n_boundary, dtype=np.int8), (remap[src[boundary]], remap[dst[boundary]])),
            shape=(len(bv), len(bv)),
        )
        loops = int(connected_components(bgraph, directed=False)[0])

    # Components of the referenced vertices.
    egraph = sp.coo_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(n_v, n_v))
    n_comp_all = int(connected_components(egraph, directed=False)[0]) if n_v else 0
    components = n_comp_all - (n_v - n_ref)

    chi = n_ref - n_edges + int(len(good))
    genus: int | None = None
    if non_manifold_edges == 0 and non_manifold_vertices == 0 and inconsistent == 0:
        twice = 2 * components - chi - loops
        genus = twice // 2 if twice % 2 == 0 and twice >= 0 else None

    duplicates = _count_duplicates(v[referenced], duplicate_tolerance)

    volume_sign = 0
    if n_boundary == 0 and inconsistent == 0 and len(good):
        vol = signed_volume(v, good)
        volume_sign = int(np.sign(vol))

    return MeshReport(
        n_vertices=n_v,
        n_faces=n_f,
        n_edges=n_edges,
        unreferenced_vertices=n_v - n_ref,
        duplicate_vertices=duplicates,
        degenerate_faces=int(np.count_nonzero(degenerate)),
        duplicate_faces=dup_faces,
        non_manifold_edges=non_manifold_edges,
        non_manifold_vertices=non_manifold_vertices,
        boundary_edges=n_boundary,
        boundary_loops=loops,
        components=components,
        euler_characteristic=chi,
        genus=genus,
        inconsistent_edges=inconsistent,
        winding_consistent=inconsistent == 0,
        volume_sign=volume_sign,
    )


def describe_defects(
    vertices: Mesh | np.ndarray,
    faces: np.ndarray | None = None,
    *,
    source: str = "the mesh",
    fix: str = "repair it with stochshape.meshcheck.repair_mesh",
    duplicate_tolerance: float = 1e-12,
) -> MeshReport:
    """Check a mesh for defects that no method should silently accept; raise on the first.

    The defects, in the order checked: NaN or infinite coordinates
    (:class:`NonFiniteVertexError`), faces that index missing vertices
    (:class:`FaceIndexError`), then those of :func:`require_no_defects`. Each message
    names ``source``, how many there are, the first one, and ``fix``. Topology (holes,
    genus, manifoldness) is measured but not judged: that is for the method that needs it.

    Returns
    -------
    MeshReport of the mesh when it has none of the defects.

    A :class:`~stochshape.mesh.Mesh` (given alone) was refused on these defects when it
    was made: it is only measured.
    """
    if isinstance(vertices, Mesh):
        v, f = Mesh.of(vertices, faces)
    else:
        v, f = checked_arrays(vertices, faces, source, fix)
        require_no_defects(v, f, source=source, fix=fix, duplicate_tolerance=duplicate_tolerance)
    return _measure(v, f, duplicate_tolerance)


