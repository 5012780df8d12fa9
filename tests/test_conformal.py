"""The conformal parameterisation: bijectivity or a clear refusal, invariance, distortion bounds, error paths."""

from __future__ import annotations

import math
import re
import warnings

import igl
import numpy as np
import pytest

from stochshape import FoldedMapError, InvalidParameterError, Registry, SphericalMap
from stochshape.geometry import face_areas, solid_angles
from stochshape.meshcheck import GenusError, OpenMeshError
from stochshape.quality import map_quality
from stochshape.shapes import blob, ellipsoid, sphere, torus
from stochshape.testing.data import holed_sphere, rigid_motion
from stochshape_plugins.conformal import Conformal, conformal_map
from stochshape_plugins.conformal.beltrami import beltrami_coefficient, beltrami_stiffness
from stochshape_plugins.conformal.folds import ORIENTATION_FLOOR, count_folds
from stochshape_plugins.conformal.laplacian import positive_stiffness, stiffness
from stochshape_plugins.conformal.mobius import boost
from stochshape_plugins.conformal.untangle import untangle

#: The documented target (docs/parameterisations.md, "The target"): the default map's mean
#: |angle error| (degrees) on a closed genus-0 mesh it maps is below this, and below that of
#: Tutte's embedding of the same mesh (:func:`angle_bound`).
ANGLE_TARGET = 4.0

#: The closed genus-0 shared meshes whose thin parts crowd the conformal map below what double
#: precision can orient: the map refuses them (FoldedMapError naming 'area-preserving').
REFUSED = ("human_man.obj", "scorpion.obj")



@pytest.fixture(scope="module")
def spot(mesh):
    return mesh("spot.obj")


def tutte_angle_error(v: np.ndarray, f: np.ndarray) -> float:
    """Mean |angle error| of Tutte's embedding of the mesh (uniform weights, the same pipeline)."""
    return Conformal(laplacian="uniform").fit(v, f).quality.angle_mean


def angle_bound(v: np.ndarray, f: np.ndarray) -> float:
    """The target for the mesh: the documented 4 degrees, or Tutte's error on it if smaller."""
    return min(ANGLE_TARGET, tutte_angle_error(v, f))


def tetrahedron() -> tuple[np.ndarray, np.ndarray]:
    """A regular tetrahedron with outward faces."""
    v = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    f = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    return v, f


def assert_valid_map(smap: SphericalMap, v: np.ndarray, label: str) -> None:
    assert smap.points.shape == v.shape, label
    assert np.abs(np.linalg.norm(smap.points, axis=1) - 1).max() < 1e-12, label
    q = smap.quality
    assert q.n_flipped == 0, f"{label}: {q.n_flipped} flipped triangles"
    assert q.bijective and abs(q.solid_angle - 4 * math.pi) < 1e-8, f"{label}: {q.summary()}"
    assert smap.update == "additive"


def test_every_closed_genus0_shared_mesh_maps_bijectively_or_refuses(mesh, closed_mesh_name):
    """No folded map is ever returned: a bijection of conformal quality, or FoldedMapError naming the remedy."""
    name = closed_mesh_name
    v, f = mesh(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if name in REFUSED:
            with pytest.raises(FoldedMapError, match="crowd.*'area-preserving' parameterisation") as err:
                Conformal().fit(v, f)
        else:
            smap = Conformal().fit(v, f)
    # Neither numpy's warnings nor a fallback's claim of bijectivity reach the caller.
    assert not caught, [str(w.message) for w in caught]
    if name in REFUSED:
        message = str(err.value)
        folded, total = map(int, re.search(r"(\d+) of (\d+) triangles fold", message).groups())
        assert total == len(f) and folded > 100, message
        assert float(re.search(r"smallest area ratio ([0-9.]+(?:e[-+]?\d+)?)", message).group(1)) < 1e-15, message
    else:
        assert_valid_map(smap, v, name)
        assert smap.quality.angle_mean < angle_bound(v, f), smap.quality.summary()


def test_crowded_meshes_refuse_with_cmcf_too(mesh):
    v, f = mesh("scorpion.obj")
    with pytest.raises(FoldedMapError, match="crowd.*'area-preserving'"):
        conformal_map(v, f, method="cmcf", cmcf_iterations=20)


def test_stuffed_toy_is_repaired_not_tutte(mesh):
    """Its few folds (near-degenerate triangles) are untangled locally: conformal quality, not Tutte's 15 degrees."""
    v, f = mesh("stuffedtoy.obj")
    points, info = conformal_map(v, f, return_info=True)
    q = map_quality(v, f, points)
    assert q.n_flipped == 0 and q.bijective
    assert info["laplacian"] != "uniform" and info["repaired"] is not None
    assert info["repaired"][0] > 0 and info["folded"] == 0
    assert q.angle_mean < angle_bound(v, f)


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
    # Balancing spreads the area (on spot, mean |log area ratio| from about 3.9 to 2.2).
    assert balanced.quality.area_log_mean < 0.7 * raw.quality.area_log_mean


def test_cmcf_method_on_a_smooth_mesh(spot):
    v, f = spot
    points, info = conformal_map(v, f, method="cmcf", return_info=True)
    q = map_quality(v, f, points)
    assert info["converged"] and info["iterations"] < 60
    assert q.bijective and q.n_flipped == 0
    # The flow reaches the discrete conformal optimum as the default (FLASH) map does.
    assert q.angle_mean < angle_bound(v, f)
    assert q.angle_mean < Conformal().fit(v, f).quality.angle_mean + 0.1


def test_intrinsic_delaunay_laplacian_option(spot):
    v, f = spot  # uneven triangles (smallest angle 10.2 degrees)
    smap = Conformal(laplacian="intrinsic-delaunay").fit(v, f)
    assert_valid_map(smap, v, "spot, intrinsic Delaunay")
    assert smap.quality.angle_mean < angle_bound(*spot)


def test_info_reports_the_steps(spot):
    v, f = spot
    _, info = conformal_map(v, f, return_info=True)
    assert info["method"] == "choi" and info["laplacian"] == "cotan"
    assert info["fixed"] == round(0.1 * len(v)) and info["folded"] == 0
    assert info["fallbacks"] == [] and 1 <= info["balance_iterations"] <= 20
    assert info["repaired"] is None


def test_genus_one_and_open_meshes_are_rejected(mesh):
    with pytest.raises(GenusError, match="conformal parameterisation.*genus-0"):
        Conformal().fit(*torus())
    v, f = mesh("bob.obj")
    with pytest.raises(GenusError, match="genus 1"):
        Conformal().fit(v, f)
    v, f = holed_sphere(holes=5)
    with pytest.raises(OpenMeshError, match="5 boundary loop.*fill the holes.*--basis manifold-harmonics"):
        Conformal(method="cmcf").fit(v, f)


@pytest.mark.parametrize("params", Conformal.invalid_params)
def test_invalid_parameters(params):
    with pytest.raises(InvalidParameterError):
        Conformal(**params)


def test_deterministic_and_no_work_in_init(monkeypatch):
    import stochshape_plugins.conformal as plugin

    v, f = sphere(3)
    calls = []
    real = plugin.conformal_map
    monkeypatch.setattr(plugin, "conformal_map", lambda *a, **k: calls.append(1) or real(*a, **k))
    p = Conformal(method="cmcf", cmcf_iterations=5)
    assert calls == [] and p.get_params()["cmcf_iterations"] == 5  # the constructor maps nothing
    assert np.array_equal(Conformal().fit(v, f).points, Conformal().fit(v.copy(), f.copy()).points)
    assert len(calls) == 2


def test_unconverged_flow_warns_or_refuses(spot):
    """A flow stopped early warns when its map does not fold, and raises (naming the fix) when it does."""
    v, f = spot
    with pytest.warns(RuntimeWarning, match="did not converge in 2 steps"):
        points = conformal_map(v, f, method="cmcf", cmcf_iterations=2)
    assert map_quality(v, f, points).bijective
    with pytest.raises(FoldedMapError, match="did not converge in 1 steps.*folds.*raise cmcf_iterations"):
        conformal_map(v, f, method="cmcf", cmcf_iterations=1)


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


def test_near_degenerate_triangles_are_repaired_or_refused():
    """A flat ellipsoid with angles up to 176.6 degrees: cotangent weights fold it, the fallbacks do not."""
    v, f = ellipsoid((6.0, 1.0, 0.1), subdivisions=4)
    # The cotangent Laplacian folds thousands of triangles, beyond the local repair.
    with pytest.raises(FoldedMapError, match=r"folds \d+ of 5120 .*near-degenerate.*176\.6 degrees.*'area-preserving'"):
        Conformal(laplacian="cotan").fit(v, f)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback to Tutte's embedding here: no warning at all
        points, info = conformal_map(v, f, return_info=True)
    q = map_quality(v, f, points)
    assert info["laplacian"] == "intrinsic-delaunay" and q.bijective
    # Not the 4-degree target (a mesh of near-degenerate triangles), but better than the
    # uniform weights that ignore their shapes.
    assert q.angle_mean < tutte_angle_error(v, f)


def test_tutte_fallback_warning_agrees_with_the_quality_report():
    """When only Tutte's embedding is fold-free, the warning's claims are those of the map's report."""
    v, f = ellipsoid((8.0, 1.0, 0.02), subdivisions=3)  # angles up to 178.5 degrees, 642 vertices
    with pytest.warns(RuntimeWarning, match="Tutte's embedding: bijective") as caught:
        smap = Conformal().fit(v, f)
    message = str(caught[0].message)
    q = smap.quality
    assert q.bijective and q.n_flipped == 0 and "no folded triangle" in message
    claimed = float(re.search(r"mean angle error ([0-9.]+) degrees", message).group(1))
    assert claimed == pytest.approx(q.angle_mean, abs=0.01)
    assert "178.5 degrees" in message


@pytest.mark.parametrize("method", ["choi", "cmcf"])
def test_no_numpy_warning_on_a_tetrahedron(method):
    v, f = tetrahedron()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        points = conformal_map(v, f, method=method)
        q = map_quality(v, f, points)
    assert q.bijective
    # The regular tetrahedron's balanced map is the regular spherical tetrahedron.
    assert q.angle_mean < 1e-6


@pytest.mark.parametrize("scale", [1e150, 1e-150, 1e300, 1e-300])
def test_huge_and_tiny_coordinates(spot, scale):
    """The map is scale-invariant and is computed on a normalised copy: no overflow, no underflow."""
    v, f = spot
    reference = conformal_map(v, f)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        points = conformal_map(v * scale, f)
    assert np.abs(points - reference).max() < 1e-9
    assert map_quality(v, f, points).bijective


def test_fold_count_is_the_quality_reports(spot):
    """count_folds uses map_quality's definition, inward-wound meshes and tiny triangles included."""
    v, f = spot
    radial = (v - v.mean(axis=0)) / np.linalg.norm(v - v.mean(axis=0), axis=1, keepdims=True)
    for faces, orientation in ((f, 1.0), (f[:, ::-1], -1.0)):
        count = count_folds(radial, faces, face_areas(v, faces), orientation)
        q = map_quality(v, faces, radial)
        assert count.folded == q.n_flipped > 600  # radial projection folds 678 triangles of spot
        assert count.area_ratio_min == pytest.approx(q.area_ratio_min, rel=1e-12)
        assert count.solid_angle == pytest.approx(q.solid_angle, rel=1e-12)
    shrunk = radial.copy()
    shrunk[f[0]] = radial[f[0, 0]] + 1e-9 * (radial[f[0]] - radial[f[0, 0]])  # one triangle of area ~1e-20
    count = count_folds(shrunk / np.linalg.norm(shrunk, axis=1, keepdims=True), f, face_areas(v, f))
    assert count.tiny >= 1 and face_areas(shrunk, f)[0] < ORIENTATION_FLOOR


def test_untangle_repairs_a_local_fold_and_moves_nothing_else():
    v, f = sphere(3)
    points = v / np.linalg.norm(v, axis=1, keepdims=True)
    # Push one vertex across its neighbours: the triangles around it fold.
    i = 100
    ring = np.unique(f[np.any(f == i, axis=1)])
    far = ring[ring != i][0]
    points[i] = points[i] + 2.5 * (points[far] - points[i])
    points[i] /= np.linalg.norm(points[i])
    assert np.count_nonzero(solid_angles(points, f) <= 0) > 0
    result = untangle(points, f, positive_stiffness(v, f))
    assert result is not None
    repaired, rings = result
    assert np.count_nonzero(solid_angles(repaired, f) <= 0) == 0 and rings >= 1
    moved = np.flatnonzero(np.abs(repaired - points).max(axis=1) > 0)
    assert i in moved and len(moved) < 0.1 * len(v)  # a local patch, not the whole map
    assert np.abs(np.linalg.norm(repaired, axis=1) - 1).max() < 1e-12


def test_positive_stiffness_has_positive_weights_and_matches_cotan_elsewhere():
    v, f = ellipsoid(axes=(1.0, 1.0, 0.2), subdivisions=4)  # a flat ellipsoid: obtuse triangles, negative weights
    K = stiffness(v, f, "cotan").tocoo()
    P = positive_stiffness(v, f, floor=1e-3).tocsr()
    edge = K.row != K.col
    cot, pos = -K.data[edge], -np.asarray(P[K.row[edge], K.col[edge]]).ravel()
    floor = 1e-3 * np.abs(cot).mean()
    assert (cot < 0).sum() > 1000 and pos.min() == pytest.approx(floor)
    keep = cot >= floor
    assert np.array_equal(pos[keep], cot[keep])  # weights above the floor are the cotangent weights
    assert np.abs(np.asarray(P.sum(axis=1))).max() < 1e-9
