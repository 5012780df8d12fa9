"""Mesh validation: each defect on a hand-built mesh, and the shared meshes' error paths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from stochshape.errors import InputError, MeshError
from stochshape.meshcheck import (
    DegenerateMeshError,
    DisconnectedMeshError,
    DuplicateVertexError,
    FaceIndexError,
    GenusError,
    MeshReport,
    NonFiniteVertexError,
    NonManifoldError,
    OpenMeshError,
    WindingError,
    check_mesh,
)
from stochshape.shapes import blob, sphere, torus
from stochshape.testing.data import holed_sphere


def tetrahedron() -> tuple[np.ndarray, np.ndarray]:
    """The unit corner tetrahedron with outward faces."""
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


def test_tetrahedron_is_a_closed_genus0_surface():
    v, f = tetrahedron()
    r = check_mesh(v, f, closed_genus0=True)
    assert isinstance(r, MeshReport)
    assert (r.n_vertices, r.n_faces, r.n_edges) == (4, 4, 6)
    assert r.euler_characteristic == 2 and r.genus == 0
    assert r.boundary_loops == 0 and r.components == 1
    assert r.winding_consistent and r.volume_sign == 1
    assert r.is_closed and r.is_manifold and r.is_closed_genus0
    assert r.problems() == []


def test_inward_winding_is_valid_and_reported():
    v, f = tetrahedron()
    r = check_mesh(v, f[:, ::-1], closed_genus0=True)
    assert r.volume_sign == -1 and r.winding_consistent


def test_removed_face_is_a_boundary():
    v, f = tetrahedron()
    r = check_mesh(v, f[1:])
    assert (r.boundary_edges, r.boundary_loops) == (3, 1)
    assert r.genus == 0 and r.euler_characteristic == 1 and r.volume_sign == 0
    with pytest.raises(OpenMeshError, match="1 boundary loop"):
        check_mesh(v, f[1:], closed_genus0=True)


def test_two_tetrahedra_are_two_components():
    v, f = tetrahedron()
    v2 = np.vstack([v, v + 5.0])
    f2 = np.vstack([f, f + 4])
    r = check_mesh(v2, f2)
    assert r.components == 2 and r.euler_characteristic == 4 and r.genus == 0
    with pytest.raises(DisconnectedMeshError, match="2 connected components"):
        check_mesh(v2, f2, closed_genus0=True)


def test_torus_has_genus_one():
    v, f = torus()
    r = check_mesh(v, f)
    assert r.euler_characteristic == 0 and r.genus == 1 and r.is_closed
    with pytest.raises(GenusError, match="genus 1"):
        check_mesh(v, f, closed_genus0=True)


def test_flipped_face_breaks_the_winding():
    v, f = tetrahedron()
    f = f.copy()
    f[0] = f[0, ::-1]
    r = check_mesh(v, f)
    assert not r.winding_consistent and r.inconsistent_edges == 3
    assert r.genus is None and r.volume_sign == 0
    with pytest.raises(WindingError, match="inconsistent winding"):
        check_mesh(v, f, closed_genus0=True)


def test_duplicated_vertex():
    v, f = tetrahedron()
    v = np.vstack([v, v[:1]])  # vertex 4 is a copy of vertex 0
    f = f.copy()
    f[1] = [4, 1, 3]
    r = check_mesh(v, f)
    assert r.duplicate_vertices == 1
    assert r.boundary_loops == 1  # the split vertex opens the surface along one loop through both copies
    with pytest.raises(DuplicateVertexError, match="1 duplicate vertex"):
        check_mesh(v, f, closed_genus0=True)


def test_nan_and_infinite_coordinates_are_always_rejected():
    v, f = tetrahedron()
    for bad in (np.nan, np.inf):
        w = v.copy()
        w[2, 1] = bad
        with pytest.raises(NonFiniteVertexError, match="index 2"):
            check_mesh(w, f)


def test_bad_face_arrays():
    v, f = tetrahedron()
    with pytest.raises(FaceIndexError, match="out of range"):
        check_mesh(v, np.vstack([f, [0, 1, 9]]))
    with pytest.raises(FaceIndexError, match="out of range"):
        check_mesh(v, np.vstack([f, [0, -1, 2]]))
    with pytest.raises(FaceIndexError):
        check_mesh(v, f[:, :2])
    with pytest.raises(FaceIndexError):
        check_mesh(v, f + 0.5)
    with pytest.raises(MeshError):
        check_mesh(v[:, :2], f)


def test_degenerate_faces():
    v, f = tetrahedron()
    r = check_mesh(v, np.vstack([f, [0, 0, 1]]))
    assert r.degenerate_faces == 1
    with pytest.raises(DegenerateMeshError, match="1 degenerate face"):
        check_mesh(v, np.vstack([f, [0, 0, 1]]), closed_genus0=True)
    flat = v.copy()
    flat[2] = [2.0, 0.0, 0.0]  # on the line through vertices 0 and 1: face (0, 2, 1) has zero area
    r = check_mesh(flat, f)
    assert r.degenerate_faces == 1
    with pytest.raises(DegenerateMeshError):
        check_mesh(flat, f, closed_genus0=True)


@pytest.mark.parametrize("scale", [1e150, 1e-150, 1e300, 1e-300])
def test_huge_and_tiny_coordinates_are_measured_like_unit_ones(mesh, scale):
    """Tolerances are relative to the mesh's size and it is measured at an exact power-of-two scale."""
    v, f = mesh("spot.obj")
    reference = check_mesh(v, f, closed_genus0=True).as_dict()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert check_mesh(v * scale, f, closed_genus0=True).as_dict() == reference


@pytest.mark.parametrize("scale", [1e200, 1e-200])
def test_defects_are_found_at_any_scale(scale):
    v, f = tetrahedron()
    assert check_mesh(v * scale, f, closed_genus0=True).is_closed_genus0
    flat = v.copy()
    flat[2] = [2.0, 0.0, 0.0]  # face (0, 2, 1) has zero area
    with pytest.raises(DegenerateMeshError, match="1 degenerate face"):
        check_mesh(flat * scale, f, closed_genus0=True)
    doubled = np.vstack([v, v[:1] * (1 + 1e-14)])  # a copy of vertex 0, within the relative tolerance
    split = f.copy()
    split[1] = [4, 1, 3]
    with pytest.raises(DuplicateVertexError, match="1 duplicate vertex"):
        check_mesh(doubled * scale, split, closed_genus0=True)
    assert check_mesh(v * scale, f[:, ::-1]).volume_sign == -1


def test_unreferenced_vertex():
    v, f = tetrahedron()
    r = check_mesh(np.vstack([v, [[3.0, 3.0, 3.0]]]), f)
    assert r.unreferenced_vertices == 1 and r.euler_characteristic == 2 and r.components == 1
    with pytest.raises(DegenerateMeshError, match="used by no face"):
        check_mesh(np.vstack([v, [[3.0, 3.0, 3.0]]]), f, closed_genus0=True)


def test_non_manifold_edge():
    v, f = tetrahedron()
    v = np.vstack([v, [[0.5, -1.0, 0.5]]])
    f = np.vstack([f, [0, 1, 4]])  # a third face on edge (0, 1)
    r = check_mesh(v, f)
    assert r.non_manifold_edges == 1 and r.genus is None
    with pytest.raises(NonManifoldError, match="1 non-manifold edge"):
        check_mesh(v, f, closed_genus0=True)


def test_non_manifold_vertex():
    v, f = tetrahedron()
    w = np.vstack([v, -v[1:]])  # a second tetrahedron through vertex 0, mirrored
    g = np.vstack([f, np.where(f == 0, 0, f + 3)[:, ::-1]])
    r = check_mesh(w, g)
    assert r.non_manifold_vertices == 1 and r.non_manifold_edges == 0
    assert r.components == 1
    with pytest.raises(NonManifoldError, match="1 non-manifold vertex"):
        check_mesh(w, g, closed_genus0=True)


def test_duplicate_faces_are_counted():
    v, f = tetrahedron()
    r = check_mesh(v, np.vstack([f, f[:1]]))
    assert r.duplicate_faces == 1 and r.non_manifold_edges == 3


def test_errors_belong_to_the_hierarchy_and_list_other_problems():
    errors = (OpenMeshError, GenusError, NonManifoldError, DegenerateMeshError, DisconnectedMeshError, WindingError)
    for cls in errors:
        assert issubclass(cls, MeshError) and issubclass(cls, InputError)
    v, f = tetrahedron()
    v2 = np.vstack([v, v + 5.0])
    f2 = np.vstack([f[1:], f + 4])  # two components, one of them open
    with pytest.raises(DisconnectedMeshError, match="also: mesh has 1 boundary loop"):
        check_mesh(v2, f2, closed_genus0=True, purpose="the conformal parameterisation")


def test_builtin_genus0_shapes_pass():
    for v, f in (sphere(3), blob(3)):
        assert check_mesh(v, f, closed_genus0=True).genus == 0


def test_shared_closed_meshes_pass(mesh, closed_mesh_name):
    v, f = mesh(closed_mesh_name)
    r = check_mesh(v, f, closed_genus0=True)
    assert r.euler_characteristic == 2 and r.genus == 0 and r.volume_sign == 1


def test_bob_is_rejected_for_its_genus(mesh):
    v, f = mesh("bob.obj")
    with pytest.raises(GenusError, match=r"genus 1 \(Euler characteristic 0\).*--basis manifold-harmonics"):
        check_mesh(v, f, closed_genus0=True, purpose="the conformal parameterisation")


def test_a_mesh_with_holes_is_rejected_as_open():
    v, f = holed_sphere(holes=5)
    r = check_mesh(v, f)
    assert (r.boundary_loops, r.euler_characteristic, r.genus) == (5, -3, 0)
    with pytest.raises(OpenMeshError, match="5 boundary loop.*fill the holes.*--basis manifold-harmonics"):
        check_mesh(v, f, closed_genus0=True)


def test_unreferenced_vertices_are_reported_before_the_holes():
    v, f = holed_sphere(holes=5)
    v = np.vstack([v, np.full((3, 3), 2.0) + np.arange(3)[:, None]])
    r = check_mesh(v, f)
    assert r.unreferenced_vertices == 3 and r.boundary_loops == 5
    with pytest.raises(DegenerateMeshError, match="3 vertex/vertices used by no face.*also: .*5 boundary loop"):
        check_mesh(v, f, closed_genus0=True)


# -- the duplicate-vertex search (numpy only) finds what a k-d tree finds -------------------------


def _tree_pairs(points, radius):
    from scipy.spatial import cKDTree

    return {tuple(p) for p in cKDTree(points).query_pairs(radius, output_type="ndarray").tolist()}


@pytest.mark.parametrize(
    "layout",
    ["random", "grid", "far from the origin", "exact copies", "chains"],
)
def test_the_sorted_near_pair_search_finds_every_pair_a_kd_tree_finds(layout):
    from stochshape.meshdefects import _near_pairs

    rng = np.random.default_rng(7)
    if layout == "grid":  # many points share each coordinate, the worst case for a sort along an axis
        g = np.arange(12.0)
        pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    else:
        pts = rng.standard_normal((3000, 3))
    if layout == "far from the origin":
        pts = pts + 1e6
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    radius = 1e-12 * diag
    # plant 40 near-duplicates: at 0.5 radius (found), 1.5 radius (not) and, for chains, 0.9 radius twice in a row
    i = rng.choice(len(pts), 40, replace=False)
    step = {"chains": 0.9, "exact copies": 0.0}.get(layout, 0.5)
    direction = rng.standard_normal((40, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    extra = [pts[i] + step * radius * direction, pts[i] + 1.5 * radius * direction[::-1]]
    if layout == "chains":
        extra.append(pts[i] + 1.8 * radius * direction)
    pts = np.vstack([pts, *extra])
    found = {tuple(p) for p in _near_pairs(pts, radius).tolist()}
    assert found == _tree_pairs(pts, radius)
    assert len(found) >= 40


def test_a_mesh_value_is_measured_once():
    """A Mesh cannot change: its report is measured once and shared (the map, the fold remedy, the basis)."""
    from stochshape import Mesh

    mesh = Mesh(*torus())
    first = check_mesh(mesh)
    assert check_mesh(mesh) is first and first.genus == 1
    assert check_mesh(mesh, duplicate_tolerance=1e-6) is not first
    assert check_mesh(Mesh(*torus())) is not first  # another value: measured afresh
