"""Mesh files come in exactly as written; what is wrong with them is an error naming it, where, and the fix."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from stochshape import InputError, MeshError
from stochshape.meshcheck import (
    DegenerateMeshError,
    DuplicateVertexError,
    FaceIndexError,
    NonFiniteVertexError,
    repair_mesh,
)
from stochshape.meshio import load_mesh, load_shape, read_mesh
from stochshape.shapes import sphere


def write_obj(path, vertices, faces, *, base=1):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, dtype=float).tolist()]
    lines += ["f " + " ".join(str(int(i) + base) for i in face) for face in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def ico():
    return sphere(1)  # 42 vertices, 80 faces


def test_a_clean_file_loads_exactly_as_written(tmp_path, ico):
    v, f = ico
    path = write_obj(tmp_path / "ico.obj", v, f)
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.vertices, v)
    np.testing.assert_array_equal(mesh.faces, f)
    assert mesh.repairs == () and mesh.source == str(path)
    assert mesh.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_tiny_mesh_is_not_merged(tmp_path, ico):
    """Tolerances are relative to the mesh's size: a mesh 1e-6 across keeps every vertex."""
    v, f = ico
    mesh = load_mesh(write_obj(tmp_path / "tiny.obj", 1e-6 * v, f))
    assert mesh.n_vertices == len(v)
    np.testing.assert_array_equal(mesh.vertices, 1e-6 * v)


def test_a_nan_vertex_is_an_error_that_names_it(tmp_path, ico):
    v, f = ico
    v = v.copy()
    v[3] = np.nan
    path = write_obj(tmp_path / "nan.obj", v, f)
    with pytest.raises(NonFiniteVertexError, match=r"1 vertex/vertices have NaN.*first: vertex 3.*--repair"):
        load_mesh(path)
    repaired = load_mesh(path, repair=True)
    assert repaired.n_vertices == len(v) - 1
    assert repaired.n_faces == len(f) - np.count_nonzero((f == 3).any(axis=1))
    assert any("NaN" in line for line in repaired.repairs)


def test_zero_based_indices_are_an_error_and_a_repair(tmp_path, ico):
    v, f = ico
    path = write_obj(tmp_path / "zero.obj", v, f, base=0)
    with pytest.raises(FaceIndexError, match=r"line \d+: a face uses vertex index 0.*0-based.*--repair"):
        load_mesh(path)
    repaired = load_mesh(path, repair=True)
    np.testing.assert_array_equal(repaired.faces, f)
    assert repaired.repairs == ("read the OBJ face indices as 0-based (the file uses index 0)",)


def test_out_of_range_indices_name_the_line(tmp_path, ico):
    v, f = ico
    path = write_obj(tmp_path / "range.obj", v, np.vstack([f, [[0, 1, 99]]]))
    with pytest.raises(FaceIndexError, match=r"line 123: face 80 indexes vertex 100 but the file defines 42"):
        load_mesh(path)


DEFECTS = [
    ("unreferenced", DegenerateMeshError, r"1 vertex/vertices are used by no face \(first: vertex 42\)"),
    ("duplicate_vertex", DuplicateVertexError, r"1 vertex/vertices lie at the position of another.*42 at vertex 0"),
    ("degenerate", DegenerateMeshError, r"1 degenerate face\(s\).*first: face 80"),
    ("duplicate_face", DegenerateMeshError, r"1 face\(s\) repeat the three vertices.*first: face 80"),
    ("nan", NonFiniteVertexError, r"1 vertex/vertices have NaN.*first: vertex 3"),
]


def defective(change):
    """The icosphere with one defect, and the icosphere a repair gives back."""
    v, f = sphere(1)
    clean = (v, f)
    if change == "unreferenced":
        v = np.vstack([v, [[5.0, 5.0, 5.0]]])
    elif change == "duplicate_vertex":  # a copy of vertex 0 used by one face instead of it
        v = np.vstack([v, v[:1]])
        f = f.copy()
        first = np.flatnonzero((f == 0).any(axis=1))[0]
        f[first] = np.where(f[first] == 0, 42, f[first])
    elif change == "degenerate":
        f = np.vstack([f, [[0, 1, 1]]])
    elif change == "duplicate_face":
        f = np.vstack([f, f[5:6, [1, 2, 0]]])
    else:  # NaN at vertex 3: the repair drops it and its faces
        v = v.copy()
        v[3] = np.nan
        keep = ~(f == 3).any(axis=1)
        clean = (np.delete(sphere(1)[0], 3, axis=0), np.where(f[keep] > 3, f[keep] - 1, f[keep]))
    return v, f, clean


@pytest.mark.parametrize("change, error, message", DEFECTS)
def test_defects_are_errors_and_repairs_say_what_changed(tmp_path, change, error, message):
    v, f, (cv, cf) = defective(change)
    path = write_obj(tmp_path / f"{change}.obj", v, f)
    with pytest.raises(error, match=message + ".*--repair"):
        load_mesh(path)
    repaired = load_mesh(path, repair=True)
    assert len(repaired.repairs) == 1
    np.testing.assert_array_equal(repaired.vertices, cv)
    np.testing.assert_array_equal(repaired.faces, cf)


@pytest.mark.parametrize("change, error, message", DEFECTS)
def test_the_array_api_refuses_and_repairs_what_the_file_loader_does(tmp_path, change, error, message):
    """A Mesh, a run, a map and a basis given the arrays: the file loader's errors, and its repair."""
    from stochshape import Mesh, Registry, Simulator

    v, f, _ = defective(change)
    fix = r".*stochshape.Mesh\(vertices, faces, repair=True\)"
    registry = Registry()
    calls = [
        lambda: Mesh(v, f),
        lambda: Simulator.from_config({"parameterisation": {"name": "radial"}}).run(v, f, steps=2),
        lambda: registry.create("parameterisation", "radial").fit(v, f),
        lambda: registry.create("basis", "manifold-harmonics", n_modes=4).bind(v, f),
    ]
    for call in calls:
        with pytest.raises(error, match=message + fix):
            call()
    from_arrays = Mesh(v, f, repair=True)
    from_file = load_mesh(write_obj(tmp_path / f"{change}.obj", v, f), repair=True)
    np.testing.assert_array_equal(from_arrays.vertices, from_file.vertices)
    np.testing.assert_array_equal(from_arrays.faces, from_file.faces)
    assert from_arrays.repairs == from_file.repairs


def test_repair_of_a_clean_mesh_changes_nothing(ico):
    v, f = ico
    rv, rf, changes = repair_mesh(v, f)
    assert changes == [] and np.array_equal(rv, v) and np.array_equal(rf, f)


def test_polygons_become_triangle_fans_and_negative_indices_count_back(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf -5/1/1 -4//2 -1\nf 2 3 5\nf 3 4 5\nf 4 1 5\n"
    )
    v, f = read_mesh(path)
    assert v.shape == (5, 3)
    np.testing.assert_array_equal(f[:3], [[0, 1, 2], [0, 2, 3], [0, 1, 4]])


@pytest.mark.parametrize(
    "content, message",
    [
        (b"ply\nformat ascii 1.0\nelement vertex 3\n", "holds PLY data"),
        (b"solid cube\nfacet normal 0 0 1\n", "holds ASCII STL data"),
        (b"\x00\x01\x02binary", "holds binary data"),
        (b"v 0 0 0\nv 1 0 0\n", "holds no faces"),
        (b"v 0 0\nf 1 2 3\n", "line 1: a vertex needs three coordinates"),
        (b"v 0 0 zero\n", "line 1: vertex coordinates are not numbers"),
        (b"v 0 0 0\nf 1 a 3\n", "line 2: face corner 'a' is not a vertex index"),
    ],
)
def test_files_that_are_not_obj_say_what_they_are(tmp_path, content, message):
    path = tmp_path / "mesh.obj"
    path.write_bytes(content)
    with pytest.raises(MeshError, match=message):
        load_mesh(path)


def test_paths_that_are_not_mesh_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_mesh(tmp_path / "missing.obj")
    with pytest.raises(InputError, match="is a folder, not a mesh file"):
        load_mesh(tmp_path)
    with pytest.raises(InputError, match="not a regular file"):
        load_mesh("/dev/null")
    (tmp_path / "empty.obj").write_text("   \n")
    with pytest.raises(InputError, match="is empty"):
        load_mesh(tmp_path / "empty.obj")
    (tmp_path / "mesh.xyz").write_text("1 2 3\n")
    with pytest.raises(InputError, match="cannot tell the format"):
        load_mesh(tmp_path / "mesh.xyz")
    with pytest.raises(InputError, match="the shape must be 'builtin:NAME' or the path of a mesh file, got ''"):
        load_shape("")


def test_ply_keeps_unreferenced_vertices_and_reports_them(tmp_path, ico):
    import trimesh

    v, f = ico
    path = tmp_path / "extra.ply"
    trimesh.Trimesh(np.vstack([v, [[3.0, 3.0, 3.0]]]), f, process=False).export(path)
    with pytest.raises(DegenerateMeshError, match="used by no face"):
        load_mesh(path)
    assert load_mesh(path, repair=True).n_vertices == len(v)
