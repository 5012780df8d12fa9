"""The HEALPix grid and the wavelet bases on its faces (``healpix-haar``, ``wavelet``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import pywt

from stochshape import InputError, InvalidParameterError, Registry, Simulator
from stochshape.shapes import blob
from stochshape_plugins import healpix
from stochshape_plugins.wavelets import (
    FILTER_TOLERANCE,
    FaceWaveletBasis,
    HealpixHaar,
    HealpixWavelet,
    filter_error,
)

#: (basis, label) pairs checked for orthonormality and reconstruction.
BASES = [
    (HealpixHaar(level=0), "haar-0"),
    (HealpixHaar(level=1), "haar-1"),
    (HealpixHaar(level=3), "haar-3"),
    (HealpixHaar(level=4), "haar-4"),
    (HealpixWavelet(level=3), "db4-3"),
    (HealpixWavelet(wavelet="db8", level=3), "db8-3"),
    (HealpixWavelet(wavelet="coif3", level=2), "coif3-2"),
]
IDS = [label for _, label in BASES]


def unit_points(n: int, seed: int) -> np.ndarray:
    p = np.random.default_rng(seed).standard_normal((n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


# -- the HEALPix grid ---------------------------------------------------------------------


@pytest.mark.parametrize("nside", [1, 2, 8, 64])
def test_pixel_centres_locate_to_their_own_pixel(nside):
    centres = healpix.pixel_centres(nside)
    assert centres.shape == (12 * nside**2, 3)
    np.testing.assert_allclose(np.linalg.norm(centres, axis=1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(healpix.point_to_pixel(centres, nside), np.arange(12 * nside**2))


@pytest.mark.parametrize("nside", [1, 4, 16])
def test_centres_lie_on_the_healpix_rings(nside):
    """Górski et al. 2005: 4 nside - 1 rings, z = 1 - i^2 / (3 nside^2) in the caps, 4/3 - 2 i / (3 nside) between."""
    z = np.sort(np.unique(np.round(healpix.pixel_centres(nside)[:, 2], 12)))[::-1]
    i = np.arange(1, 4 * nside)
    expected = np.where(i < nside, 1 - i**2 / (3 * nside**2), 4 / 3 - 2 * i / (3 * nside))
    expected = np.where(i > 3 * nside, -(1 - (4 * nside - i) ** 2 / (3 * nside**2)), expected)
    assert z.size == 4 * nside - 1
    np.testing.assert_allclose(z, expected, atol=1e-12)
    # 4 i pixels on polar ring i, 4 nside on each equatorial ring
    counts = np.unique(np.round(healpix.pixel_centres(nside)[:, 2], 12), return_counts=True)[1][::-1]
    np.testing.assert_array_equal(counts, 4 * np.minimum(np.minimum(i, 4 * nside - i), nside))


def test_base_faces_are_where_healpix_puts_them():
    centres = healpix.pixel_centres(1)
    theta = np.arccos(centres[:, 2])
    phi = np.mod(np.arctan2(centres[:, 1], centres[:, 0]), 2 * np.pi)
    np.testing.assert_allclose(centres[:, 2], [2 / 3] * 4 + [0] * 4 + [-2 / 3] * 4, atol=1e-15)
    np.testing.assert_allclose(phi, np.pi / 4 * np.array([1, 3, 5, 7, 0, 2, 4, 6, 1, 3, 5, 7]), atol=1e-14)
    assert np.all(np.isfinite(theta))


@pytest.mark.slow
def test_pixels_have_equal_area():
    """Count an exactly equal-area sampling (a midpoint grid in (z, phi), area element dz dphi) per pixel."""
    nside, nz, nphi = 4, 1200, 2400
    z = -1 + (np.arange(nz) + 0.5) * 2 / nz
    phi = (np.arange(nphi) + 0.5) * 2 * np.pi / nphi
    Z, P = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1 - Z**2)
    pts = np.stack([s * np.cos(P), s * np.sin(P), Z], axis=-1).reshape(-1, 3)
    pix = healpix.point_to_pixel(pts, nside)
    n_pix = 12 * nside**2
    share = np.bincount(pix, minlength=n_pix) / pts.shape[0]
    # Each cell counts whole for the pixel of its midpoint. A pixel is bounded by curves
    # phi(z) that are monotone and smooth, two crossing each row of cells it spans, and in
    # one row a crossing misplaces at most half a cell (rounding phi to the midpoints) plus
    # a term of order dz^3 from the curve's bend: so the pixel's counted area is off by at
    # most (rows + 2) * dz * dphi, the 2 for the rows its corners cut.
    dz, dphi = 2 / nz, 2 * np.pi / nphi
    top, bottom = np.full(n_pix, -1.0), np.full(n_pix, 1.0)
    np.maximum.at(top, pix, pts[:, 2])
    np.minimum.at(bottom, pix, pts[:, 2])
    rows = (top - bottom) / dz + 1  # the rows of midpoints in the pixel
    bound = (rows + 2) * dz * dphi / (4 * np.pi / n_pix)  # relative to the pixel's area, 4 pi / n_pix
    assert np.all(np.abs(share * n_pix - 1.0) <= bound), np.max(np.abs(share * n_pix - 1.0) / bound)
    assert healpix.pixel_area(nside) == pytest.approx(4 * np.pi / 192, rel=1e-15)


@pytest.mark.parametrize("nside", [1, 2, 8, 32])
def test_points_fall_in_a_pixel_whose_centre_is_near(nside):
    pts = unit_points(50_000, seed=nside)
    face, ix, iy = healpix.locate(pts, nside)
    assert face.min() >= 0 and face.max() < 12 and ix.max() < nside and iy.max() < nside
    pix = healpix.nest_index(face, ix, iy, nside)
    centres = healpix.pixel_centres(nside)
    dist = np.arccos(np.clip(np.einsum("ij,ij->i", pts, centres[pix]), -1, 1))
    # the largest distance from each pixel's centre to its corners
    f, x, y = healpix.nest_to_xy(np.arange(12 * nside**2), nside)
    corner = np.zeros(12 * nside**2)
    for da in (0, 1):
        for db in (0, 1):
            c = healpix.from_face_coordinates(f, (x + da) / nside, (y + db) / nside)
            corner = np.maximum(corner, np.arccos(np.clip(np.einsum("ij,ij->i", c, centres), -1, 1)))
    assert np.all(dist <= corner[pix] * (1 + 1e-9)), f"worst: {np.max(dist / corner[pix]):.4f} of the corner distance"
    assert corner.max() * nside < 1.1  # pixels shrink like 1 / nside


def test_face_coordinates_round_trip_and_nesting():
    pts = unit_points(100_000, seed=3)
    face, a, b = healpix.face_coordinates(pts)
    np.testing.assert_allclose(healpix.from_face_coordinates(face, a, b), pts, atol=1e-13)
    for nside in (2, 8, 1024):
        fine = healpix.point_to_pixel(pts, nside)
        coarse = healpix.point_to_pixel(pts, nside // 2)
        np.testing.assert_array_equal(fine // 4, coarse)
    # the poles and the seams between faces
    special = np.array([[0, 0, 1.0], [0, 0, -1.0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    f, a, b = healpix.face_coordinates(special)
    np.testing.assert_allclose(healpix.from_face_coordinates(f, a, b), special, atol=1e-15)


def test_nest_index_interleaves_bits():
    rng = np.random.default_rng(5)
    nside = 2**20
    ix, iy = rng.integers(0, nside, 200), rng.integers(0, nside, 200)
    slow = [
        sum((((x >> i) & 1) << (2 * i)) | (((y >> i) & 1) << (2 * i + 1)) for i in range(20)) for x, y in zip(ix, iy)
    ]
    pix = healpix.nest_index(np.full(200, 7), ix, iy, nside)
    np.testing.assert_array_equal(pix, 7 * nside**2 + np.array(slow))
    f, x2, y2 = healpix.nest_to_xy(pix, nside)
    assert np.all(f == 7) and np.array_equal(x2, ix) and np.array_equal(y2, iy)


def test_bad_nside_is_rejected():
    for bad in (0, 3, 2.5, 2**21):
        with pytest.raises(InputError, match="power of two"):
            healpix.pixel_area(bad)


# -- orthonormality and reconstruction ----------------------------------------------------


@pytest.mark.parametrize(("basis", "label"), BASES, ids=IDS)
def test_gram_matrix_is_the_identity(basis, label):
    pts, w = basis.quadrature()
    assert w.sum() == pytest.approx(4 * np.pi, rel=1e-14)
    E = basis.evaluate(pts)
    err = np.abs(E.T @ (E * w[:, None]) - np.eye(basis.size)).max()
    assert err < 1e-12, f"{label}: max |G - I| = {err:.3g}"


def test_haar_is_orthonormal_in_L2_not_only_on_its_grid():
    """On the pixel centres of a finer grid (each coarse pixel split in 16) the Gram matrix is still I."""
    basis = HealpixHaar(level=2)
    fine = healpix.pixel_centres(16)
    E = basis.evaluate(fine)
    gram = E.T @ E * (4 * np.pi / fine.shape[0])
    assert np.abs(gram - np.eye(basis.size)).max() < 1e-12


@pytest.mark.parametrize(("basis", "label"), BASES, ids=IDS)
def test_analysis_inverts_synthesis(basis, label):
    rng = np.random.default_rng(11)
    c = rng.standard_normal((basis.size, 3))
    pts, _ = basis.quadrature()
    values = basis.synthesise(c, pts)
    np.testing.assert_allclose(basis.analyse(values), c, rtol=0, atol=1e-12)
    # pywt's inverse transform (behind synthesise) gives the values of point evaluation at the pixel centres
    np.testing.assert_allclose(basis.evaluate(pts) @ c, values, rtol=0, atol=1e-12 * np.abs(values).max())
    # and the transform round trip the other way: any values on the grid are in the span
    v = rng.standard_normal(basis.size)
    np.testing.assert_allclose(basis.grid_values(basis.analyse(v)), v, rtol=0, atol=1e-12)
    # the inherited quadrature analysis agrees with pywt's
    np.testing.assert_allclose(super(FaceWaveletBasis, basis).analyse(values), c, rtol=0, atol=1e-12)


@pytest.mark.parametrize("wavelet", ["haar", "db4"])
def test_level_limited_data_is_reconstructed(wavelet):
    """Coefficients that vanish above level j come back exactly, with zeros above j."""
    basis = HealpixWavelet(wavelet=wavelet, level=4)
    pts = basis.quadrature()[0]
    rng = np.random.default_rng(2)
    for j in range(4):
        c = np.where(basis.levels <= j, rng.standard_normal(basis.size), 0.0)
        back = basis.analyse(basis.synthesise(c, pts))
        np.testing.assert_allclose(back, c, rtol=0, atol=1e-12)


def test_haar_bases_nest():
    """The level-j Haar basis is the first 12 * 4**j elements of every finer one (not so for smooth filters)."""
    fine = HealpixHaar(level=4)
    rng = np.random.default_rng(2)
    for j in range(4):
        coarse = HealpixHaar(level=j)
        c = rng.standard_normal(coarse.size)
        back = fine.analyse(coarse.synthesise(c, fine.quadrature()[0]))
        assert np.all(fine.levels[: coarse.size] <= j) and np.all(fine.levels[coarse.size :] > j)
        np.testing.assert_allclose(back[: coarse.size], c, rtol=0, atol=1e-12)
        assert np.abs(back[coarse.size :]).max() < 1e-12


def test_haar_coefficients_are_scaled_face_and_pixel_sums():
    """Closed forms, independent of pywt.

    Level 0 is sqrt(A / A_face) * sum over the face; a diagonal detail is a signed sum.
    """
    basis = HealpixHaar(level=2)
    v = np.random.default_rng(4).standard_normal(basis.size)
    c = basis.analyse(v)
    A = 4 * np.pi / basis.size
    nested = v.reshape(12, 16)  # nested order: each face's 16 pixels are consecutive
    np.testing.assert_allclose(c[:12], nested.sum(axis=1) * A / math.sqrt(4 * np.pi / 12), atol=1e-14)
    # level-1 details of face 0: the four quadrants are nested pixels 0-3, 4-7, 8-11, 12-15 in (ix, iy) order
    quad = nested[0].reshape(4, 4).sum(axis=1)  # quadrant (qx, qy) = bits (ix, iy) of the child index 0..3
    q = {(0, 0): quad[0], (1, 0): quad[1], (0, 1): quad[2], (1, 1): quad[3]}
    # pywt's diagonal band is + on quadrants (0, 0) and (1, 1), - on the others; |e| = 1 / sqrt(A_face)
    diagonal = (q[(0, 0)] + q[(1, 1)] - q[(1, 0)] - q[(0, 1)]) * A / math.sqrt(4 * np.pi / 12)
    assert c[12 + 2] == pytest.approx(diagonal, abs=1e-14)  # face 0's level-1 elements are k = 12, 13, 14


def test_closed_form_haar_table_equals_pywt_table():
    for level in range(5):
        basis = HealpixHaar(level=level)
        generic = FaceWaveletBasis._table.func(basis)  # built from pywt.waverec2 of unit vectors
        assert abs(basis._table - generic).max() < 1e-15


def test_matches_pywt_on_one_face():
    basis = HealpixWavelet(wavelet="db4", level=3)
    rng = np.random.default_rng(6)
    v = rng.standard_normal(basis.size)
    image = v[healpix.face_image_order(8)].reshape(12, 8, 8)[5] * math.sqrt(basis.pixel_area)
    with pytest.warns(UserWarning, match="boundary effects"):  # full depth: every coefficient wraps
        coeffs = pywt.wavedec2(image, "db4", mode="periodization", level=3)
    arr = np.concatenate([coeffs[0].ravel()] + [band.ravel() for bands in coeffs[1:] for band in bands])
    c = basis.analyse(v)
    np.testing.assert_allclose(c[basis._local_to_global[5]], arr, atol=1e-14)


# -- evaluation at arbitrary points -------------------------------------------------------


@pytest.mark.parametrize(("basis", "label"), BASES[2:5], ids=IDS[2:5])
def test_evaluation_is_constant_on_pixels(basis, label):
    pts = unit_points(3000, seed=9)
    E = basis.evaluate(pts)
    centres = basis.quadrature()[0][basis.pixel_index(pts)]
    np.testing.assert_array_equal(E, basis.evaluate(centres))
    np.testing.assert_array_equal(basis.evaluate_sparse(pts).toarray(), E)
    c = np.random.default_rng(1).standard_normal((basis.size, 2))
    np.testing.assert_allclose(basis.synthesise(c, pts), E @ c, atol=1e-12)
    # each point lies in the support of 1 + 3 level Haar elements
    if basis.wavelet_name == "haar":
        assert np.all(np.count_nonzero(E, axis=1) == 1 + 3 * basis.level)


# -- levels, frequencies and locations ----------------------------------------------------


@pytest.mark.parametrize("level", [0, 1, 3])
def test_levels_frequencies_and_counts(level):
    basis = HealpixHaar(level=level)
    assert basis.size == 12 * 4**level
    counts = np.bincount(basis.levels)
    np.testing.assert_array_equal(counts, [12] + [36 * 4 ** (j - 1) for j in range(1, level + 1)])
    np.testing.assert_array_equal(basis.frequencies, 2.0**basis.levels)


def test_haar_locations_are_the_centres_of_the_supports():
    basis = HealpixHaar(level=3)
    loc = basis.locations
    np.testing.assert_allclose(np.linalg.norm(loc, axis=1), 1.0, atol=1e-15)
    # every element is non-zero at its own location
    E = basis.evaluate(loc)
    assert np.all(np.abs(np.diag(E)) > 0)
    # level 0 at the face centres; level j >= 1 at the centres of the pixels of nside 2^(j-1), three each
    np.testing.assert_allclose(loc[:12], healpix.pixel_centres(1), atol=1e-14)
    for j in range(1, 4):
        at = loc[basis.levels == j]
        pix = healpix.point_to_pixel(at, 2 ** (j - 1))
        np.testing.assert_array_equal(np.bincount(pix, minlength=12 * 4 ** (j - 1)), 3)
        np.testing.assert_allclose(at, healpix.pixel_centres(2 ** (j - 1))[pix], atol=1e-13)


def test_smooth_wavelet_locations_are_where_the_energy_is():
    basis = HealpixWavelet(wavelet="db4", level=4)
    pts, w = basis.quadrature()
    S = basis.evaluate_sparse(pts)
    energy = S.multiply(S).toarray() * w[:, None]  # (Q, K), each column sums to 1
    k = np.flatnonzero(basis.levels == 4)
    near = np.einsum("qk,qk->k", energy[:, k], (pts @ basis.locations[k].T > math.cos(0.15)).astype(float))
    assert np.median(near) > 0.9, f"median energy within 0.15 rad of the location: {np.median(near):.3f}"
    np.testing.assert_array_equal(np.argmax(energy, axis=0) // 256, basis.faces)


# -- fitting at mesh vertices -------------------------------------------------------------


def test_fit_at_mapped_mesh_vertices(mesh, registry):
    v, f = mesh("spot.obj")
    points = registry.create("parameterisation", "radial").fit(v, f).points
    basis = HealpixHaar(level=2)  # 192 elements for 2930 vertices
    c = np.random.default_rng(8).standard_normal((basis.size, 3))
    values = basis.synthesise(c, points)
    fitted = basis.fit(points, values, ridge=1e-12)
    np.testing.assert_allclose(basis.synthesise(fitted, points), values, atol=1e-8)
    seen = np.asarray((basis.evaluate_sparse(points) != 0).sum(axis=0)).ravel() > 0
    np.testing.assert_allclose(fitted[seen], c[seen], atol=1e-6)


# -- parameters ---------------------------------------------------------------------------


def test_sym8_is_rejected_with_the_reason():
    assert filter_error("sym8") > 1e-13 > FILTER_TOLERANCE > filter_error("db8")
    with pytest.raises(InvalidParameterError, match="db8"):
        HealpixWavelet(wavelet="sym8")
    for bad in ("bior2.2", "morl", "db99"):
        with pytest.raises(InvalidParameterError, match="orthogonal"):
            HealpixWavelet(wavelet=bad)


def test_parameters_are_stored_and_heavy_work_waits():
    basis = HealpixWavelet(wavelet="db8", level=2)
    assert basis.get_params() == {"wavelet": "db8", "level": 2}
    assert "_table" not in vars(basis) and "_grid" not in vars(basis)
    assert HealpixHaar().level == 3 and HealpixWavelet().get_params() == {"wavelet": "db4", "level": 3}


@pytest.mark.parametrize("name", ["healpix-haar", "wavelet"])
def test_changing_the_basis_name_is_all_a_config_needs(name):
    registry = Registry()
    sim = Simulator.from_config({"basis": {"name": name}}, registry)
    traj = sim.run(*blob(subdivisions=3), steps=3, seed=1)
    assert traj.coefficients.shape == (4, 768, 3)
    assert np.all(np.isfinite(traj.vertices))
