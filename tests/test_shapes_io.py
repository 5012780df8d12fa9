"""Built-in shapes, mesh reading, and writes that leave no partial file."""

import numpy as np
import pytest

from stochshape import InputError, InvalidParameterError, MeshError
from stochshape.atomic import atomic_path, save_npz
from stochshape.geometry import signed_volume
from stochshape.meshio import load_mesh, load_shape
from stochshape.shapes import BUILTIN_SHAPES, builtin, ellipsoid


@pytest.mark.parametrize("name", sorted(BUILTIN_SHAPES))
def test_builtin_shapes_are_closed_and_outward(name):
    v, f = builtin(name)
    assert v.dtype == np.float64 and f.dtype == np.int64
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2), "every edge is shared by exactly two faces"
    assert signed_volume(v, f) > 0
    euler = len(v) - len(edges) // 2 + len(f)
    assert euler == (0 if name == "torus" else 2)


def test_ellipsoid_volume():
    v, f = ellipsoid(axes=(1.0, 2.0, 3.0), subdivisions=5)
    assert signed_volume(v, f) == pytest.approx(4 / 3 * np.pi * 6, rel=2e-3)


def test_bad_shape_parameters():
    with pytest.raises(InvalidParameterError):
        builtin("cube")
    with pytest.raises(InvalidParameterError):
        ellipsoid(axes=(1.0, -1.0, 1.0))
    for wrong in (2, "abc", (1.0, 2.0), [[1.0, 1.0, 1.0]]):  # the subdivisions given first, and other shapes
        with pytest.raises(InvalidParameterError, match="three semi-axis lengths"):
            ellipsoid(wrong)


def test_load_mesh(mesh_file, tmp_path):
    v, f = load_mesh(mesh_file("spot.obj"))
    assert v.shape == (2930, 3) and f.shape == (5856, 3)
    assert load_shape("builtin:sphere").vertices.shape == (2562, 3)
    with pytest.raises(InputError, match="does not exist"):
        load_mesh(tmp_path / "nothing.obj")
    junk = tmp_path / "junk.obj"
    junk.write_text("this is not a mesh\n")
    with pytest.raises(MeshError):
        load_mesh(junk)


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "result.npz"
    save_npz(target, a=np.arange(3))
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("interrupted")
    np.testing.assert_array_equal(np.load(target)["a"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz"]
