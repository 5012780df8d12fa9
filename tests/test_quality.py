"""The map quality report against hand-computed truth."""

import math

import numpy as np
import pytest

from stochshape.geometry import (
    area_centroid,
    bounds,
    corner_angles,
    face_areas,
    row_norms,
    signed_volume,
    solid_angles,
    vertex_areas,
)
from stochshape.quality import map_quality
from stochshape.shapes import sphere, torus

OCTANT = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])


def test_solid_angle_of_an_octant_is_pi_over_2():
    assert solid_angles(OCTANT, np.array([[0, 1, 2]]))[0] == pytest.approx(math.pi / 2, abs=1e-15)
    assert solid_angles(OCTANT, np.array([[0, 2, 1]]))[0] == pytest.approx(-math.pi / 2, abs=1e-15)


def test_corner_angles_and_areas_of_one_triangle():
    v = np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 1.0, 0]])
    f = np.array([[0, 1, 2]])
    np.testing.assert_allclose(corner_angles(v, f)[0], [math.pi / 2, math.atan(0.5), math.atan(2.0)], atol=1e-15)
    np.testing.assert_allclose(vertex_areas(v, f), [1 / 3] * 3, atol=1e-15)


def test_octahedron_identity_map_is_perfect():
    v = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    assert signed_volume(v, f) == pytest.approx(4 / 3)
    q = map_quality(v, f, v)
    assert q.bijective and q.n_flipped == 0 and q.solid_angle == pytest.approx(4 * math.pi)
    assert q.angle_mean < 1e-12 and q.beltrami_mean < 1e-12 and q.area_log_mean < 1e-12
    # stretch the mesh along z: the angles change by a known amount, the map stays bijective
    s = map_quality(v * [1, 1, 2], f, v)
    assert s.bijective
    stretched = np.degrees(math.atan(2.0))  # the angle at the apex vertex of each face, before: 60 deg
    assert s.angle_mean > 1.0 and s.angle_p95 < stretched
    assert 0 < s.beltrami_mean < 1


def test_flipped_triangles_and_inward_winding_are_counted():
    v, f = sphere(2)
    assert map_quality(v, f, v).n_flipped == 0
    inward = f[:, ::-1]
    q = map_quality(v, inward, v)  # judged against the mesh's own (inward) orientation
    assert q.n_flipped == 0 and q.bijective
    pts = v.copy()
    pts[0] = -pts[0]  # fold one vertex over to the far side
    folded = map_quality(v, f, pts)
    assert folded.n_flipped > 0 and not folded.bijective


def test_a_reflection_of_the_sphere_is_a_bijection_and_a_double_cover_is_not():
    v, f = sphere(2)
    mirrored = map_quality(v, f, v * [-1.0, 1.0, 1.0])  # reverses every triangle: a bijection all the same
    assert mirrored.n_flipped == 0 and mirrored.bijective
    assert mirrored.solid_angle == pytest.approx(4 * math.pi)
    # two spheres, the second mapped by the same points: every triangle positive, the sphere covered twice
    twice = map_quality(np.vstack([v, v + 3.0]), np.vstack([f, f + len(v)]), np.vstack([v, v]))
    assert twice.n_flipped == 0 and not twice.bijective
    assert twice.solid_angle == pytest.approx(8 * math.pi)


def test_an_open_mesh_is_measured_against_the_orientation_of_its_image():
    v, f = sphere(2)
    cap = f[(v[f][:, :, 2] > 0.2).all(axis=1)]  # a cap of the sphere, flattened: a plane disk encloses no volume
    for faces in (cap, cap[:, ::-1]):
        q = map_quality(v * [1.0, 1.0, 0.0], faces, v)
        assert q.n_flipped == 0 and not q.bijective and 0 < q.solid_angle < 2 * math.pi


def test_the_fast_geometry_helpers_agree_with_plain_numpy():
    v, f = sphere(3)
    v = v * np.random.default_rng(0).uniform(0.5, 1.5, (len(v), 1)) + [3.0, -1.0, 2.0]
    np.testing.assert_allclose(row_norms(v), np.linalg.norm(v, axis=1), rtol=1e-15)
    lo, hi = bounds(v)
    np.testing.assert_array_equal(lo, v.min(axis=0))
    np.testing.assert_array_equal(hi, v.max(axis=0))
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    areas = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    np.testing.assert_allclose(face_areas(v, f), areas, rtol=1e-12)
    centroid, total = area_centroid(v, f)
    np.testing.assert_allclose(centroid, areas @ ((a + b + c) / 3) / areas.sum(), rtol=1e-12)
    assert total == pytest.approx(areas.sum(), rel=1e-12)


def test_a_closed_mesh_mapped_with_degree_zero_is_judged_by_its_own_winding():
    # two spheres, the second wound inward, each mapped onto the unit sphere by its own points:
    # the image has degree 0 (total solid angle 0), so only the mesh's winding can say which
    # triangles are reversed, and the larger sphere's volume decides it
    va, fa = sphere(2)
    vb, fb = sphere(1)
    faces = np.vstack([fa, fb[:, ::-1] + len(va)])
    points = np.vstack([va, vb])
    for scale_a, scale_b, reversed_faces in ((1.0, 0.5, len(fb)), (0.5, 1.0, len(fa))):
        vertices = np.vstack([va * scale_a, vb * scale_b + [3.0, 0.0, 0.0]])
        q = map_quality(vertices, faces, points)
        assert abs(q.solid_angle) < 1e-9 and not q.bijective
        assert q.n_flipped == reversed_faces

    v, f = torus()  # a torus projected from the centre of its hole, outside the body
    pts = v / np.linalg.norm(v, axis=1, keepdims=True)
    outward = solid_angles(pts, f)
    for winding in (f, f[:, ::-1]):
        assert map_quality(v, winding, pts).n_flipped == np.count_nonzero(outward <= 0)


def test_the_solid_angle_of_a_triangle_of_unit_vectors_is_bounded_below_by_its_determinant():
    # what orientation_report's fold count stands on: |Omega| >= 2 atan(1/4) |det| >= SOLID_ANGLE_PER_DET |det|,
    # for triangles of every size, the largest (corners spread over the sphere) included, and libigl's triple
    # products within TRIPLE_PRODUCT_ERROR of the solid angle's numerator
    from stochshape.geometry import TRIPLE_PRODUCT_ERROR, triple_products
    from stochshape.quality import SOLID_ANGLE_PER_DET

    rng = np.random.default_rng(5)
    for spread in (1e-6, 1e-2, 0.3, 1.0, 10.0):
        centre = rng.standard_normal((20000, 1, 3))
        corners = centre + spread * rng.standard_normal((20000, 3, 3))
        pts = (corners / np.linalg.norm(corners, axis=2, keepdims=True)).reshape(-1, 3)
        faces = np.arange(len(pts)).reshape(-1, 3)
        a, b, c = pts[0::3], pts[1::3], pts[2::3]
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        approx = triple_products(pts, faces)
        assert np.abs(approx - det).max() < TRIPLE_PRODUCT_ERROR / 10, spread
        ratio = np.abs(solid_angles(pts, faces)) / np.abs(det)
        assert ratio.min() >= 2 * math.atan(0.25) * (1 - 1e-9) > SOLID_ANGLE_PER_DET, spread


def test_the_fold_count_settled_by_the_bound_is_the_exact_one(registry, mesh):
    from stochshape.quality import orientation_report

    radial = registry.create("parameterisation", "radial")
    cases = []
    for name in ("spot.obj", "bob.obj"):  # folds under radial projection; Bob's image has degree 0
        v, f = mesh(name)
        cases += [(v, f, radial.fit(v, f).points), (v, f[:, ::-1], radial.fit(v, f).points)]
    v, f = sphere(3)
    rng = np.random.default_rng(0)
    pts = v + 0.2 * rng.standard_normal(v.shape)  # many small folds
    cases += [(v, f, pts / row_norms(pts)[:, None]), (v, f, -pts / row_norms(pts)[:, None])]
    patch = f[np.all(v[f][:, :, 2] > 0.8, axis=1)]  # an open cap, total below 2 pi: the bound cannot settle it
    cases.append((v, patch, pts / row_norms(pts)[:, None]))
    # the coarse upper half of a sphere beside a fine patch wound the other way: most triangles are the
    # patch's, but the half sphere's solid angle decides the orientation, so counting signs is not enough
    vc, fc = sphere(1)
    vf, ff = sphere(4)
    fine = ff[np.all(vf[ff][:, :, 2] < -0.9, axis=1)][:, ::-1]
    upper = fc[np.all(vc[fc][:, :, 2] > -1e-9, axis=1)]
    assert len(fine) > len(upper)
    both = np.vstack([vc, vf])
    cases.append((both, np.vstack([upper, fine + len(vc)]), both))
    # degenerate triangles (a corner repeated: det exactly 0, flipped) among many good ones
    degenerate = np.vstack([f, f[:50, [0, 0, 1]]])
    cases.append((v, degenerate, pts / row_norms(pts)[:, None]))
    settled = 0
    for vertices, faces, points in cases:
        n, total, bijective = orientation_report(vertices, faces, points)
        quick = orientation_report(vertices, faces, points, exact_total=False)
        assert quick[0] == n and quick[2] == bijective
        assert quick[1] is None or quick[1] == total
        settled += quick[1] is None
    assert settled >= 4  # the quick path was taken, not only the exact one


def test_the_fold_count_does_not_trust_signs_within_the_rounding_of_the_triple_products(monkeypatch):
    # libigl's triple products may differ from the exact report's in the last bits: shifted by less than
    # TRIPLE_PRODUCT_ERROR, degenerate triangles (det exactly 0, flipped) must still be counted
    from stochshape import quality
    from stochshape.geometry import TRIPLE_PRODUCT_ERROR, triple_products

    v, f = sphere(3)
    pts = v + 0.2 * np.random.default_rng(0).standard_normal(v.shape)
    pts /= row_norms(pts)[:, None]
    faces = np.vstack([f, f[:50, [0, 0, 1]]])
    exact = quality.orientation_report(v, faces, pts)
    for shift in (0.5, -0.5):
        monkeypatch.setattr(
            quality, "triple_products", lambda p, t, shift=shift: triple_products(p, t) + shift * TRIPLE_PRODUCT_ERROR
        )
        assert quality.orientation_report(v, faces, pts, exact_total=False)[0] == exact[0]


def test_spherical_area_distortion_uses_solid_angles_with_the_maps_orientation():
    v, f = sphere(2)
    q = map_quality(v, f, v)
    assert q.area_log_mean < 1e-12  # the chord triangles are the mesh's own
    omega = solid_angles(v, f)
    a = face_areas(v, f)
    expected = float(np.abs(np.log((omega / omega.sum()) / (a / a.sum()))).mean())
    assert 0 < q.area_log_mean_spherical == pytest.approx(expected, rel=1e-12)
    assert q.area_log_mean_spherical < 0.05  # chord and spherical areas differ by O(size^2)
    inward = map_quality(v, f[:, [0, 2, 1]], v)
    assert inward.area_log_mean_spherical == pytest.approx(q.area_log_mean_spherical, rel=1e-12)
    octahedron = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    faces = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    assert map_quality(octahedron, faces, octahedron).area_log_mean_spherical < 1e-12
