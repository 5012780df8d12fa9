"""Radial projection: centres, flips on non-star-shaped meshes, the update rules."""

import numpy as np
import pytest

from stochshape import InvalidParameterError, MeshError
from stochshape.shapes import ellipsoid, sphere, torus


def test_centres(registry):
    v, f = ellipsoid(subdivisions=3)
    shifted = v + [3.0, -1.0, 2.0]
    for centre in ("centroid", "volume", "vertices"):
        p = registry.create("parameterisation", "radial", centre=centre)
        np.testing.assert_allclose(p.centre_of(shifted, f), [3.0, -1.0, 2.0], atol=1e-12, err_msg=centre)
    explicit = registry.create("parameterisation", "radial", centre=[3.0, -1.0, 2.0])
    m = explicit.fit(shifted, f)
    np.testing.assert_allclose(m.points, v / np.linalg.norm(v, axis=1, keepdims=True), atol=1e-14)


def test_volume_centre_of_a_cube(registry):
    """A unit cube's centre of mass from its subdivided surface."""
    import trimesh

    box = trimesh.creation.box(extents=(1, 1, 1))
    box = box.subdivide().subdivide()
    v = np.asarray(box.vertices)
    f = np.asarray(box.faces)
    p = registry.create("parameterisation", "radial", centre="volume")
    np.testing.assert_allclose(p.centre_of(v + 0.5, f), [0.5, 0.5, 0.5], atol=1e-12)


def test_torus_flips_are_reported(registry):
    q = registry.create("parameterisation", "radial").fit(*torus()).quality
    assert q.n_flipped > 0 and not q.bijective


def test_update_rules(registry):
    v, f = sphere(2)
    add = registry.create("parameterisation", "radial").fit(2 * v, f)
    rad = registry.create("parameterisation", "radial", update="radial").fit(2 * v, f)
    assert add.gains(2 * v) is None
    np.testing.assert_allclose(rad.gains(2 * v), 2.0, atol=1e-12)


def test_errors(registry):
    v, f = sphere(1)
    with pytest.raises(MeshError, match="projection centre"):
        registry.create("parameterisation", "radial", centre=v[0].tolist()).fit(v, f)
    with pytest.raises(InvalidParameterError, match="centre"):
        registry.create("parameterisation", "radial", centre=[1.0, 2.0])
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    with pytest.raises(MeshError, match="encloses no volume"):
        registry.create("parameterisation", "radial", centre="volume").fit(square, [[0, 1, 2], [0, 2, 3]])
