"""The area-preserving parameterisation: bijectivity, area accuracy, invariance, error paths and its parts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stochshape import FoldedMapError, InvalidParameterError, Registry, SphericalMap
from stochshape.geometry import face_areas, solid_angles, vertex_areas
from stochshape.meshcheck import GenusError, OpenMeshError, check_mesh
from stochshape.quality import map_quality
from stochshape.shapes import blob, ellipsoid, sphere, torus
from stochshape.testing.data import holed_sphere, rigid_motion
from stochshape_plugins.area_preserving import AreaPreserving, area_preserving_map
from stochshape_plugins.area_preserving.energy import MIN_DET, EdgeTerms, Energy, corner_terms, reference_cotangents
from stochshape_plugins.area_preserving.hierarchy import build_hierarchy
from stochshape_plugins.area_preserving.local import Stars
from stochshape_plugins.area_preserving.pipeline import verify_embedding
from stochshape_plugins.area_preserving.topology import adjacency, greedy_colouring

pytestmark = pytest.mark.slow  # every map is an iterative solve on a real mesh: about 120 s of CPU for the file

#: The requirement on every closed genus-0 shared mesh: mean |log(area ratio)| at most 0.1, with
#: chord-triangle areas (the quality report's ``area_log_mean``) and with true spherical areas
#: (``area_log_mean_spherical``).
AREA_BOUND = 0.1

#: Fewer steps for the tests of properties other than accuracy.
FAST = {"iterations": 10, "sweeps": 2}


def assert_bijective(smap: SphericalMap, v: np.ndarray, label: str) -> None:
    assert smap.points.shape == v.shape, label
    assert np.abs(np.linalg.norm(smap.points, axis=1) - 1).max() < 1e-12, label
    q = smap.quality
    assert q.n_flipped == 0, f"{label}: {q.n_flipped} flipped triangles"
    assert q.bijective and abs(q.solid_angle - 4 * math.pi) < 1e-8, f"{label}: {q.summary()}"
    assert smap.update == "additive"


@pytest.fixture(scope="module")
def spot(mesh):
    return mesh("spot.obj")


def test_every_closed_genus0_mesh_maps_bijectively_and_preserves_area(mesh, closed_mesh_name):
    """Every closed genus-0 test mesh: the shipped one, and the shared set (the hard cases included) when present."""
    name = closed_mesh_name
    v, f = mesh(name)
    smap = AreaPreserving().fit(v, f)
    assert_bijective(smap, v, name)
    q = smap.quality
    assert q.area_log_mean <= AREA_BOUND, f"{name}: {q.summary()}"
    assert q.area_log_mean_spherical <= AREA_BOUND, f"{name}: {q.summary()}"
    assert q.area_ratio_min > 0


@pytest.mark.parametrize("shape", ["sphere", "ellipsoid", "blob"])
def test_builtin_shapes_map_with_low_area_distortion(shape):
    v, f = {"sphere": sphere, "ellipsoid": ellipsoid, "blob": blob}[shape]()
    p = AreaPreserving()
    smap = p.fit(v, f)
    assert_bijective(smap, v, shape)
    # the finest level corrects areas until they are within the tolerance; the sweeps after only
    # lower the energy further
    assert smap.quality.area_log_mean <= p.tolerance, smap.quality.summary()


def test_less_area_distortion_than_the_conformal_and_radial_maps():
    v, f = ellipsoid()
    registry = Registry()
    ours = AreaPreserving().fit(v, f).quality.area_log_mean
    for name in ("conformal", "radial"):
        other = registry.create("parameterisation", name).fit(v, f).quality.area_log_mean
        assert ours < other, (name, ours, other)


def test_the_conformal_term_keeps_triangles_well_shaped():
    """A near-sphere can be mapped almost conformally within the area tolerance; without the
    conformal term the map fits the areas and lets the triangles shear."""
    v, f = blob()
    with_term = AreaPreserving().fit(v, f).quality
    without = AreaPreserving(conformal_weight=0.0).fit(v, f).quality
    assert with_term.angle_mean < without.angle_mean
    assert max(with_term.area_log_mean, without.area_log_mean) <= AreaPreserving().tolerance


def test_registered_and_built_from_the_registry():
    p = Registry().create("parameterisation", "area-preserving", iterations=5)
    assert isinstance(p, AreaPreserving) and p.iterations == 5
    assert type(p)(**p.get_params()).get_params() == p.get_params()


@pytest.mark.parametrize("params", AreaPreserving.invalid_params)
def test_invalid_parameters(params):
    with pytest.raises(InvalidParameterError):
        AreaPreserving(**params)


def test_parameters_stored_as_given_and_no_work_in_init():
    p = AreaPreserving(conformal_weight=0.2, iterations=7, sweeps=3, tolerance=0.02, align=False)
    assert p.get_params() == {"conformal_weight": 0.2, "iterations": 7, "sweeps": 3, "tolerance": 0.02,
                              "align": False}
    assert set(vars(p)) == set(p.get_params())


def test_genus_one_and_open_meshes_raise_mesh_errors(mesh):
    p = AreaPreserving(**FAST)
    with pytest.raises(GenusError, match="genus 1"):
        p.fit(*torus())
    v, f = sphere(2)
    with pytest.raises(OpenMeshError, match="boundary"):
        p.fit(v, f[1:])
    with pytest.raises(GenusError, match="area-preserving"):
        p.fit(*mesh("bob.obj"))
    with pytest.raises(OpenMeshError, match="area-preserving"):
        p.fit(*holed_sphere(holes=5))


def test_quality_invariant_and_points_equivariant_under_a_similarity(spot):
    v, f = spot
    p = AreaPreserving(**FAST)
    a = p.fit(v, f)
    moved = rigid_motion(v)
    b = p.fit(moved, f)
    qa, qb = a.quality.as_dict(), b.quality.as_dict()
    for key, x in qa.items():
        if isinstance(x, float):
            assert abs(x - qb[key]) <= 1e-7 * (1 + abs(x)), key
        else:
            assert x == qb[key], key
    # the points turn with the mesh: by the rotation part of the similarity (Procrustes, exact here)
    x, y = v - v.mean(axis=0), moved - moved.mean(axis=0)
    U, _, Vt = np.linalg.svd(y.T @ x)
    rotation = U @ Vt
    assert np.abs(y - (np.linalg.norm(y) / np.linalg.norm(x)) * x @ rotation.T).max() < 1e-9
    assert np.abs(b.points - a.points @ rotation.T).max() < 1e-8


def test_deterministic():
    v, f = blob(subdivisions=3)
    p = AreaPreserving(**FAST)
    assert np.array_equal(p.fit(v, f).points, p.fit(v.copy(), f.copy()).points)


def test_inward_wound_mesh_maps_bijectively_relative_to_its_orientation():
    v, f = ellipsoid(subdivisions=3)
    smap = AreaPreserving(**FAST).fit(v, f[:, [0, 2, 1]])
    assert smap.quality.bijective and smap.quality.n_flipped == 0


def test_a_tetrahedron_maps_bijectively():
    """The smallest closed surface is its own base level: no collapses, straight to the finest level."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    smap = AreaPreserving().fit(v, f)
    assert_bijective(smap, v, "tetrahedron")
    # four triangles spanning a quarter of the sphere each: the areas are fitted, loosely
    assert smap.quality.area_ratio_min > 0.5


def test_info_reports_the_levels_and_the_final_check():
    v, f = blob(subdivisions=3)
    points, info = area_preserving_map(v, f, return_info=True, **FAST)
    assert info["levels"] > 10 and info["volume_sign"] == 1
    assert abs(info["solid_angle"] - 4 * math.pi) < 1e-9
    assert set(info["seconds"]) == {"hierarchy", "embedding"}


def test_a_folded_map_is_never_returned():
    v, f = sphere(2)
    folded = v.copy()
    folded[f[0, 0]] = -folded[f[0, 0]]  # one vertex to the antipode: its triangles turn over
    with pytest.raises(FoldedMapError, match=r"folds \d+ of"):
        verify_embedding(folded, f)
    verify_embedding(v, f)  # the icosphere itself is an embedding


# -- the parts ----------------------------------------------------------------------------------


def _spherical_triangles(rng: np.random.Generator, m: int, spread: float) -> tuple[np.ndarray, ...]:
    """``m`` positively oriented triangles ``(p, a, b)`` of unit vectors about a random centre, ``spread`` apart."""
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    centre = unit(rng.standard_normal(3))
    p, a, b = (unit(centre + spread * rng.standard_normal((m, 3))) for _ in range(3))
    swap = np.einsum("ij,ij->i", p, np.cross(a, b)) < 0
    a[swap], b[swap] = b[swap].copy(), a[swap].copy()
    return p, a, b


@pytest.mark.parametrize("kind", ["solid", "flat"])
@pytest.mark.parametrize("conformal", [0.0, 0.3])
def test_energy_gradient_matches_finite_differences(kind, conformal):
    rng = np.random.default_rng(3)
    m = 8
    p, a, b = _spherical_triangles(rng, m, 0.6)  # spread enough that some fall under the height barrier's floor
    tau = np.full(m, 0.2)
    w = rng.random(m) + 0.5
    cot = rng.random((m, 3)) + 0.2
    energy = Energy(targets=tau, kind=kind, guard=0.7, conformal=conformal, cot=cot)
    terms = corner_terms(p, a, b, tau, w, energy, cot, gradient=True)
    assert np.all(np.isfinite(terms.energy))
    h = 1e-6
    numeric = np.zeros((m, 3))
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = h
        plus = corner_terms(p + dp, a, b, tau, w, energy, cot).energy
        minus = corner_terms(p - dp, a, b, tau, w, energy, cot).energy
        numeric[:, i] = (plus - minus) / (2 * h)
    scale = np.abs(numeric).max(axis=1, keepdims=True) + 1e-12
    assert np.abs((numeric - terms.grad) / scale).max() < 1e-5


def test_energy_is_infinite_for_reversed_triangles_and_zero_at_the_target():
    p = np.array([[0.0, 0.0, 1.0]])
    a = np.array([[0.1, 0.0, 1.0]]) / np.linalg.norm([0.1, 0.0, 1.0])
    b = np.array([[0.0, 0.1, 1.0]]) / np.linalg.norm([0.0, 0.1, 1.0])
    tau = np.array([0.5 * np.linalg.norm(np.cross(a - p, b - p))])
    cot = reference_cotangents(np.vstack([p, a, b]), np.array([[0, 1, 2]]))
    energy = Energy(targets=tau, kind="flat", guard=0.0, conformal=1.0, cot=cot)
    exact = corner_terms(p, a, b, tau, np.ones(1), energy, cot).energy
    assert abs(exact[0]) < 1e-6  # right area, right shape: only O(size^2) curvature effects remain
    reversed_ = corner_terms(p, b, a, tau, np.ones(1), energy, cot)
    assert reversed_.det[0] < -MIN_DET and np.isinf(reversed_.energy[0])


@pytest.mark.parametrize("kind", ["flat", "solid"])
def test_corner_terms_are_the_same_numbers_with_kept_edges_and_beside_invalid_triangles(kind):
    """Edge terms computed once, and a batch holding a reversed triangle, change no valid triangle's numbers."""
    rng = np.random.default_rng(4)
    m = 12
    p, a, b = _spherical_triangles(rng, m, 0.3)
    tau, w, cot = np.full(m, 0.05), rng.random(m) + 0.5, rng.random((m, 3)) + 0.2
    energy = Energy(targets=tau, kind=kind, guard=0.7, conformal=0.1, cot=cot)
    plain = corner_terms(p, a, b, tau, w, energy, cot, gradient=True)
    kept = corner_terms(p, a, b, tau, w, energy, cot, gradient=True, edges=EdgeTerms.of(a, b, cot))
    a2, b2 = a.copy(), b.copy()
    a2[3], b2[3] = b[3], a[3]  # one reversed triangle: the batch takes the masked path
    mixed = corner_terms(p, a2, b2, tau, w, energy, cot, gradient=True)
    valid = np.arange(m) != 3
    assert np.isfinite(plain.energy).all() and np.isinf(mixed.energy[3]) and not mixed.grad[3].any()
    for other, rows in ((kept, slice(None)), (mixed, valid)):
        np.testing.assert_array_equal(other.energy[rows], plain.energy[rows])
        np.testing.assert_array_equal(other.grad[rows], plain.grad[rows])
        for (c1, v1), (c2, v2) in zip(other.hess, plain.hess):
            np.testing.assert_array_equal(c1[rows], c2[rows])
            np.testing.assert_array_equal(v1[rows], v2[rows])
        np.testing.assert_array_equal(np.broadcast_to(other.iso, (m,))[rows], np.broadcast_to(plain.iso, (m,))[rows])


@pytest.mark.parametrize("kind", ["flat", "solid"])
@pytest.mark.parametrize("conformal", [0.0, 0.2])
def test_the_compiled_vertex_moves_are_the_numpy_moves_bit_for_bit(monkeypatch, kind, conformal):
    """newton_moves compiled (numba, one or two threads) gives the positions of its numpy path, folds included."""
    pytest.importorskip("numba")
    from stochshape import speed
    from stochshape_plugins.area_preserving import compiled, local

    y, x = np.random.default_rng(0).standard_normal((2, 10000))
    if not np.array_equal(np.arctan2(y, x), [math.atan2(*yx) for yx in zip(y, x)]):
        pytest.skip("numpy's arctan2 is not the C library's on this machine: the two paths agree to rounding only")
    a, b = np.random.default_rng(1).standard_normal((2, 10000, 3))
    if not np.array_equal(np.einsum("ij,ij->i", a, b), (a[:, 0] * b[:, 0] + a[:, 2] * b[:, 2]) + a[:, 1] * b[:, 1]):
        pytest.skip("numpy's einsum adds three columns in another order on this machine: the paths agree to rounding")

    v, f = sphere(3)
    rng = np.random.default_rng(11)
    start = local.unit(v / np.linalg.norm(v, axis=1, keepdims=True) + 0.04 * rng.standard_normal(v.shape))
    stars = Stars.of(f, len(v))
    energy = Energy(targets=np.full(len(f), 1.0 / len(f)), kind=kind, guard=0.7, conformal=conformal,
                    cot=reference_cotangents(v, f), weight=rng.random(len(f)) + 0.5)
    tau = energy.targets * (4 * np.pi if kind == "solid" else energy.total_measure(start, f))
    folded = int((corner_terms(*(start[f[:, k]] for k in range(3)), tau, energy.weight, energy, energy.cot).det
                  <= MIN_DET).sum())
    assert folded > 0  # some vertices start with infinite energy

    def moved(iterations: int) -> tuple[np.ndarray, list[int]]:
        pos = start.copy()
        return pos, [local.newton_moves(pos, stars, c, energy, tau, iterations=iterations) for c in stars.classes]

    kernel = compiled.newton_kernel()
    assert kernel is not None
    for iterations in (1, 3):
        fast = {}
        for threads in (1, 2):  # every colour class in halves, on two threads or one after the other
            monkeypatch.setattr(local, "THREADED_MOVES", 1)
            monkeypatch.setattr(speed, "default_threads", lambda threads=threads: threads)
            fast[threads] = moved(iterations)
        monkeypatch.setattr(compiled, "newton_kernel", lambda: None)
        plain = moved(iterations)
        monkeypatch.setattr(compiled, "newton_kernel", lambda: kernel)
        assert sum(plain[1]) > 0 and not np.array_equal(plain[0], start)
        for threads in (1, 2):
            assert fast[threads][1] == plain[1]
            np.testing.assert_array_equal(fast[threads][0], plain[0])


def test_gauss_newton_steps_on_an_earlier_call_s_factorisation_are_those_of_a_fresh_one():
    """A factorisation handed on (its analysis reused, as the finest level's cycles do) changes no step's numbers."""
    from stochshape_plugins.area_preserving.gauss_newton import Assembler, gauss_newton
    from stochshape_plugins.area_preserving.multilevel import level_energy

    v, f = sphere(2)
    pos = v / np.linalg.norm(v, axis=1, keepdims=True)
    areas = face_areas(pos, f) * (1.0 + 0.4 * np.sin(3.0 * pos[f].mean(axis=1)[:, 0]))
    energy = level_energy(areas, f, None, 0.0, final=True)
    assembler = Assembler(f, len(pos))
    info: dict = {}
    start = gauss_newton(pos, f, energy, iterations=2, assembler=assembler, info=info)
    assert info["factor"] is not None and len(info["steps"]) == 2
    handed_on = gauss_newton(start, f, energy, iterations=4, assembler=assembler, factor=info["factor"])
    fresh = gauss_newton(start, f, energy, iterations=4, assembler=assembler)
    assert not np.array_equal(fresh, start)
    np.testing.assert_array_equal(handed_on, fresh)


def test_a_level_numbered_on_its_own_is_coloured_as_within_the_whole_mesh():
    """Stars.of with ``ids`` colours a coarse level's own numbering exactly as the input's numbering would."""
    v, f = blob(subdivisions=3)
    rnd = build_hierarchy(v, f, vertex_areas(v, f)).rounds[5]
    ids = np.unique(rnd.faces)
    local = np.searchsorted(ids, rnd.faces)
    whole = Stars.of(rnd.faces, len(v))
    part = Stars.of(local, len(ids), ids=ids)
    assert len(whole.classes) == len(part.classes) > 1
    for big, small in zip(whole.classes, part.classes):
        np.testing.assert_array_equal(ids[small], big)
    other = Stars.of(local, len(ids))  # numbered without ids, the level is coloured otherwise
    assert [ids[c].tolist() for c in other.classes] != [c.tolist() for c in whole.classes]


def test_hierarchy_rounds_are_independent_and_keep_a_closed_genus0_surface():
    v, f = blob(subdivisions=3)
    mass = vertex_areas(v, f)
    h = build_hierarchy(v, f, mass)
    assert len(np.unique(h.base_faces)) == 4 and len(h.base_faces) == 4
    for rnd in h.rounds:
        # no two removed vertices within graph distance 2 of each other
        adj = adjacency(rnd.faces, len(v))
        near = (adj + adj @ adj)[rnd.removed][:, rnd.removed]
        near.setdiag(0)
        assert near.count_nonzero() == 0
        assert adj[rnd.removed, rnd.partner].min() == 1  # each merged into a neighbour
        used = np.unique(rnd.faces)
        report = check_mesh(v[used], np.searchsorted(used, rnd.faces))
        assert report.euler_characteristic == 2 and report.boundary_edges == 0
        assert report.non_manifold_edges == 0 and report.winding_consistent
        assert abs(rnd.targets.sum() - mass.sum()) < 1e-12 * mass.sum()
    assert abs(h.base_targets.sum() - mass.sum()) < 1e-12 * mass.sum()


def test_greedy_colouring_is_proper():
    v, f = sphere(3)
    adj = adjacency(f, len(v))
    colour = greedy_colouring(adj)
    rows, cols = adj.nonzero()
    assert np.all(colour[rows] != colour[cols])
    assert colour.max() < 12


def test_solid_angles_of_the_result_sum_to_4pi_with_positive_triangles():
    v, f = ellipsoid(subdivisions=3)
    points = area_preserving_map(v, f, **FAST)
    omega = solid_angles(points, f)
    assert omega.min() > 0 and abs(omega.sum() - 4 * math.pi) < 1e-9
    # areas as fractions of the total, against the mesh's
    a0 = face_areas(v, f)
    assert np.corrcoef(np.abs(omega), a0)[0, 1] > 0.9


def test_the_map_names_its_stages_only_while_progress_is_on(capsys):
    from stochshape import progress

    v, f = blob(subdivisions=2)
    with progress.reporting(True):
        area_preserving_map(v, f, **FAST)
    shown = capsys.readouterr().err
    for stage in ("simplifying the mesh", "embedding level 1 of", "correcting areas, cycle 1", "checking the embedding"):
        assert f"area-preserving map of {len(v)} vertices: {stage}" in shown, shown
    with progress.reporting(False):
        area_preserving_map(v, f, **FAST)
    assert capsys.readouterr().err == ""
