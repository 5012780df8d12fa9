"""The conformal parameterisation: bijectivity, invariance, distortion bounds and error paths."""

from __future__ import annotations

import math

import igl
import numpy as np
import pytest

from stochshape import InvalidParameterError, Registry, SphericalMap
from stochshape.geometry import face_areas, solid_angles
from stochshape.meshcheck import GenusError, OpenMeshError
from stochshape.meshio import load_mesh
from stochshape.quality import map_quality
from stochshape.shapes import blob, ellipsoid, sphere, torus
from stochshape.testing.data import holed_sphere, rigid_motion
from stochshape_plugins.conformal import Conformal, conformal_map
from stochshape_plugins.conformal.beltrami import beltrami_coefficient, beltrami_stiffness
from stochshape_plugins.conformal.laplacian import stiffness
from stochshape_plugins.conformal.mobius import boost

from conftest import MESH_DIR  # noqa: E402

#: Upper bounds on the mean |angle error| (degrees) of the default map; measured values
#: are 3.17, 1.86, 2.53, 2.78, 2.79, 3.13.
ANGLE_BOUND = {
    "spot.obj": 3.5,
    "blub.obj": 2.2,
    "bunny_closed.obj": 2.9,
    "armadillo.obj": 3.1,
    "hand_closed.obj": 3.1,
    "goathead.obj": 3.5,
}


def shared(name: str) -> tuple[np.ndarray, np.ndarray]:
    path = MESH_DIR / name
    if not path.is_file():
        pytest.skip(f"shared mesh {name} not found in {MESH_DIR}")
    return load_mesh(path)


@pytest.fixture(scope="module")
def spot():
    return shared("spot.obj")


def assert_valid_map(smap: SphericalMap, v: np.ndarray, label: str) -> None:
    assert smap.points.shape == v.shape, label
    assert np.abs(np.linalg.norm(smap.points, axis=1) - 1).max() < 1e-12, label
    q = smap.quality
    assert q.n_flipped == 0, f"{label}: {q.n_flipped} flipped triangles"
    assert q.bijective and abs(q.solid_angle - 4 * math.pi) < 1e-8, f"{label}: {q.summary()}"
    assert smap.update == "additive"


@pytest.mark.parametrize("name", sorted(ANGLE_BOUND))
def test_bijective_on_every_closed_shared_mesh(name):
    v, f = shared(name)
    smap = Conformal().fit(v, f)
    assert_valid_map(smap, v, name)
    assert smap.quality.angle_mean < ANGLE_BOUND[name], smap.quality.summary()


@pytest.mark.parametrize("shape, bound", [(sphere, 0.1), (ellipsoid, 0.8), (blob, 0.5)])
def test_bijective_and_nearly_conformal_on_builtin_shapes(shape, bound):
    v, f = shape()
    smap = Conformal().fit(v, f)
    assert_valid_map(smap, v, shape.__name__)
    assert smap.quality.angle_mean < bound, smap.quality.summary()


def test_much_less_angle_distortion_than_radial_projection():
    v, f = blob()
    radial = (v - v.mean(axis=0)) / np.linalg.norm(v - v.mean(axis=0), axis=1, keepdims=True)
    q_radial = map_quality(v, f, radial)
    q_conf = Conformal().fit(v, f).quality
    assert q_conf.angle_mean < 0.5 * q_radial.angle_mean


def test_registered_and_built_from_the_registry():
    p = Registry().create("parameterisation", "conformal", method="choi", balance=True)
    assert isinstance(p, Conformal)
    assert type(p)(**p.get_params()).get_params() == p.get_params()


def test_quality_invariant_and_points_equivariant_under_a_similarity(spot):
    v, f = spot
    a = Conformal().fit(v, f)
    moved = rigid_motion(v, scale=3.7, seed=4)
    b = Conformal().fit(moved, f)
    for key, x in a.quality.as_dict().items():
        assert b.quality.as_dict()[key] == pytest.approx(x, rel=1e-7, abs=1e-9), key
    # The same similarity: recover its rotation from the vertices and compare the points.
    ca, cb = v - v.mean(axis=0), moved - moved.mean(axis=0)
    u, _, wt = np.linalg.svd(cb.T @ ca)
    rotation = u @ wt
    assert np.abs(b.points - a.points @ rotation.T).max() < 1e-8


def test_inward_wound_mesh_maps_bijectively_relative_to_its_orientation(spot):
    v, f = spot
    inward = f[:, ::-1]
    smap = Conformal().fit(v, inward)
    assert_valid_map(smap, v, "inward spot")
    assert solid_angles(smap.points, inward).sum() == pytest.approx(-4 * math.pi)
    assert np.allclose(smap.points, Conformal().fit(v, f).points, atol=1e-10)


def test_mobius_balancing_centres_the_image(spot):
    v, f = spot
    m = face_areas(v, f)
    m /= m.sum()

    def centroid(points):
        p = points[f].sum(axis=1)
        return np.linalg.norm(m @ (p / np.linalg.norm(p, axis=1, keepdims=True)))

    balanced = Conformal().fit(v, f)
    raw = Conformal(balance=False, align=False).fit(v, f)
    assert centroid(balanced.points) < 1e-9
    assert centroid(raw.points) > 0.1
    assert raw.quality.n_flipped == 0
    # Balancing spreads the area: measured mean |log area ratio| 3.90 -> 2.16 on spot.
    assert balanced.quality.area_log_mean < 0.7 * raw.quality.area_log_mean


def test_cmcf_method_on_a_smooth_mesh(spot):
    v, f = spot
    points, info = conformal_map(v, f, method="cmcf", return_info=True)
    q = map_quality(v, f, points)
    assert info["converged"] and info["iterations"] < 60
    assert q.bijective and q.n_flipped == 0
    # Measured 2.90 degrees (Choi: 3.17); both near the discrete conformal optimum.
    assert q.angle_mean < 3.2
    assert q.angle_mean < Conformal().fit(v, f).quality.angle_mean + 0.1


def test_intrinsic_delaunay_laplacian_option():
    v, f = shared("blub.obj")  # the most uneven triangles of the set (smallest angle 4.5 degrees)
    smap = Conformal(laplacian="intrinsic-delaunay").fit(v, f)
    assert_valid_map(smap, v, "blub, intrinsic Delaunay")
    assert smap.quality.angle_mean < ANGLE_BOUND["blub.obj"]


def test_info_reports_the_steps(spot):
    v, f = spot
    _, info = conformal_map(v, f, return_info=True)
    assert info["method"] == "choi" and info["laplacian"] == "cotan"
    assert info["fixed"] == round(0.1 * len(v)) and info["folded"] == 0
    assert info["fallbacks"] == [] and 1 <= info["balance_iterations"] <= 20


def test_genus_one_and_open_meshes_are_rejected():
    with pytest.raises(GenusError, match="conformal parameterisation.*genus-0"):
        Conformal().fit(*torus())
    v, f = shared("bob.obj")
    with pytest.raises(GenusError, match="genus 1"):
        Conformal().fit(v, f)
    v, f = holed_sphere(holes=5)
    with pytest.raises(OpenMeshError, match="5 boundary loop.*fill the holes.*radial"):
        Conformal(method="cmcf").fit(v, f)


@pytest.mark.parametrize("params", Conformal.invalid_params)
def test_invalid_parameters(params):
    with pytest.raises(InvalidParameterError):
        Conformal(**params)


def test_deterministic_and_no_work_in_init():
    v, f = sphere(3)
    p = Conformal(method="cmcf", cmcf_iterations=5)
    assert p.get_params()["cmcf_iterations"] == 5
    assert np.array_equal(Conformal().fit(v, f).points, Conformal().fit(v.copy(), f.copy()).points)


def test_unconverged_flow_warns():
    v, f = shared("spot.obj")
    with pytest.warns(RuntimeWarning, match="did not converge in 2 steps"):
        conformal_map(v, f, method="cmcf", cmcf_iterations=2)


# -- the building blocks --------------------------------------------------------------------


def _plane_mesh(seed: int = 0):
    from scipy.spatial import Delaunay

    p = np.random.default_rng(seed).random((150, 2))
    tri = Delaunay(p).simplices.astype(np.int64)
    a, b, c = (p[tri[:, i]] for i in range(3))
    cw = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0] < 0
    tri[cw] = tri[cw][:, ::-1]
    return p, tri


def test_beltrami_coefficient_of_an_affine_map():
    p, tri = _plane_mesh()
    z = p[:, 0] + 1j * p[:, 1]
    k = 0.3 - 0.25j
    g = 2.0 * z + 2.0 * k * np.conj(z)
    mu = beltrami_coefficient(p, tri, np.c_[g.real, g.imag])
    assert np.abs(mu - k).max() < 1e-12


def test_linear_beltrami_stiffness_is_the_surface_cotangent_stiffness():
    """The identity the south-pole step relies on (see the flash module's docstring)."""
    p, tri = _plane_mesh(1)
    surface = np.c_[p, 0.3 * np.sin(3 * p[:, 0]) * np.cos(2 * p[:, 1])]
    mu = beltrami_coefficient(p, tri, surface)
    assert 0.05 < np.abs(mu).max() < 1
    K_beltrami = beltrami_stiffness(p, tri, mu)
    K_cot = stiffness(surface, tri, "cotan")
    assert abs(K_beltrami - K_cot).max() < 1e-9 * abs(K_cot).max()
    assert abs(K_cot + igl.cotmatrix(surface, tri)).max() == 0


def test_boost_maps_the_sphere_to_itself():
    x = np.random.default_rng(2).standard_normal((50, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = boost(x, np.array([0.3, -0.2, 0.5]))
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() < 1e-12
    assert np.abs(boost(x, np.zeros(3)) - x).max() < 1e-15


def test_fallbacks_on_nearly_degenerate_triangles():
    """A flat ellipsoid with angles up to 176.6 degrees: cotangent weights fold, the fallbacks do not."""
    v, f = ellipsoid((6.0, 1.0, 0.1), subdivisions=4)
    folds = {lap: Conformal(laplacian=lap).fit(v, f).quality.n_flipped for lap in ("cotan", "intrinsic-delaunay")}
    # Measured 2306 and 1: the intrinsic Delaunay weights are all non-negative.
    assert folds["cotan"] > 1000 and folds["intrinsic-delaunay"] < folds["cotan"] / 100
    with pytest.warns(RuntimeWarning, match="Tutte's embedding: bijective but not conformal"):
        points, info = conformal_map(v, f, return_info=True)
    assert info["laplacian"] == "uniform" and len(info["fallbacks"]) >= 2
    assert map_quality(v, f, points).bijective
