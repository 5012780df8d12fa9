"""Tests of the headless renderer: framing, shading, symmetry, files and input checks."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from PIL import Image

from stochshape import render
from stochshape.errors import InputError, InvalidParameterError, StochShapeError
from stochshape.render import (
    AMBIENT,
    FRAME_FILL,
    LIGHT,
    VideoUnavailableError,
    _visible_faces,
    frame_bounds,
    frame_indices,
    render_animation,
    render_gif,
    render_grid,
    render_mesh,
    render_paths_grid,
    render_strip,
)
from stochshape.render.camera import Camera, up_vector, upright
from stochshape.render.raster import rasterise
from stochshape.render.shading import colormap, face_normals
from stochshape.shapes import blob, ellipsoid, sphere, torus

WHITE = (255, 255, 255)
UNIT = (np.zeros(3), 1.0)


@pytest.fixture(scope="module")
def ball():
    return sphere(4)


@pytest.fixture(scope="module")
def small_ball():
    return sphere(2)


def pixels(image: Image.Image) -> np.ndarray:
    return np.asarray(image.convert("RGB")).astype(np.int64)


def covered(image: Image.Image) -> np.ndarray:
    """Mask of the pixels that differ from the white background."""
    return np.any(pixels(image) != 255, axis=2)


def growing(base: np.ndarray, count: int) -> np.ndarray:
    """A (count, V, 3) trajectory of a shape scaled from 0.5 to 1."""
    return np.stack([s * base for s in np.linspace(0.5, 1.0, count)])


# --------------------------------------------------------------------------- one frame


def test_sphere_silhouette_is_a_centred_disc_of_the_framed_radius(ball):
    v, f = ball
    size = 200
    mask = covered(render_mesh(v, f, size=(size, size), bounds=UNIT))
    r = 0.5 * FRAME_FILL * size  # 92 px: the documented framing
    # The inscribed polyhedron loses a little area, the polygon fill gains a little: 3 %.
    assert mask.sum() == pytest.approx(np.pi * r**2, rel=0.03)
    ys, xs = np.nonzero(mask)
    assert xs.mean() == pytest.approx((size - 1) / 2, abs=0.25)
    assert ys.mean() == pytest.approx((size - 1) / 2, abs=0.25)
    dist = np.hypot(xs + 0.5 - size / 2, ys + 0.5 - size / 2)
    assert dist.max() < r + 1.5  # nothing outside the disc
    yy, xx = np.mgrid[0:size, 0:size]
    inner = np.hypot(xx + 0.5 - size / 2, yy + 0.5 - size / 2) < r - 2
    assert mask[inner].all()  # and no holes inside it


def test_non_square_picture_keeps_the_disc_round(small_ball):
    v, f = small_ball
    mask = covered(render_mesh(v, f, size=(300, 120), bounds=UNIT))
    ys, xs = np.nonzero(mask)
    width, height = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
    assert abs(width - height) <= 2
    assert height == pytest.approx(FRAME_FILL * 120, abs=3)
    assert xs.mean() == pytest.approx(149.5, abs=0.5)


def test_bounds_fix_the_framing_and_default_framing_fits_the_mesh(small_ball):
    v, f = small_ball
    full = covered(render_mesh(v, f, size=(120, 120), bounds=UNIT)).sum()
    half = covered(render_mesh(0.5 * v, f, size=(120, 120), bounds=UNIT)).sum()
    fitted = covered(render_mesh(0.5 * v + 3.0, f, size=(120, 120))).sum()
    assert half / full == pytest.approx(0.25, rel=0.06)
    assert fitted / full == pytest.approx(1.0, rel=0.03)


def test_shading_is_brightest_where_the_normal_faces_the_light(ball):
    v, f = ball
    size = 200
    image = pixels(render_mesh(v, f, size=(size, size), bounds=UNIT, color=(1.0, 1.0, 1.0)))
    grey = image.sum(axis=2) / 3.0
    r = 0.5 * FRAME_FILL * size
    c = size / 2
    # LIGHT is (right, up, towards the viewer); on a sphere the normal is the position.
    spot = (int(c + r * LIGHT[0]), int(c - r * LIGHT[1]))  # (x, y) in pixels
    assert grey[spot[1], spot[0]] > 245  # full Lambert term with a white surface
    assert grey[spot[1], spot[0]] > grey[int(c), int(c)] + 3  # centre: normal off the light by ~19 deg
    below = grey[int(c + 0.8 * r), int(c)]  # normal far below the light
    side = grey[int(c), int(c + 0.8 * r)]
    assert below < side < grey[int(c), int(c)]
    yy, xx = np.mgrid[0:size, 0:size]
    interior = np.hypot(xx + 0.5 - c, yy + 0.5 - c) < r - 2
    assert grey[interior].min() > 0.9 * AMBIENT * 255  # the ambient term keeps the far side visible
    # The brightest facet is the one around the light spot.
    y, x = np.unravel_index(np.argmax(np.where(covered(Image.fromarray(image.astype(np.uint8))), grey, 0)), grey.shape)
    assert np.hypot(x - spot[0], y - spot[1]) < 0.15 * r


def test_view_symmetric_about_a_plane_gives_a_mirror_symmetric_picture(ball):
    v, f = ball
    x, y, z = v.T
    # Camera at azimuth 0 has the world's y axis pointing right on screen.
    symmetric = v * (1 + 0.3 * x * z + 0.2 * y**2)[:, None]
    skewed = v * (1 + 0.3 * x * z + 0.2 * y * z)[:, None]
    a = pixels(render_mesh(symmetric, f, size=(120, 120), view=(25.0, 0.0), up="z"))
    b = pixels(render_mesh(skewed, f, size=(120, 120), view=(25.0, 0.0), up="z"))
    assert np.abs(a - a[:, ::-1]).mean() < 0.5
    assert np.abs(b - b[:, ::-1]).mean() > 5.0  # the check can tell


def test_inward_normals_render_like_outward_ones(small_ball):
    v, f = small_ball
    a = pixels(render_mesh(v, f, size=(100, 100)))
    b = pixels(render_mesh(v, f[:, ::-1], size=(100, 100)))
    assert np.abs(a - b).max() <= 1


def test_open_mesh_shows_its_inside_shaded(ball):
    v, f = ball
    cap = f[v[f].mean(axis=1)[:, 2] > 0.2]  # an open cap around the north pole
    below = pixels(render_mesh(v, cap, size=(100, 100), view=(-90.0, 0.0), bounds=UNIT))
    mask = np.any(below != 255, axis=2)
    assert mask.sum() > 0.5 * np.pi * (0.5 * FRAME_FILL * 100 * np.sqrt(1 - 0.2**2)) ** 2
    # Seen from inside straight on, the middle faces the headlight: bright, not just ambient.
    assert below[50, 50].mean() > 0.9 * 255 * 0.78


def test_silhouette_is_antialiased(small_ball):
    v, f = small_ball
    values = np.unique(pixels(render_mesh(v, f, size=(60, 60), color=(0.0, 0.0, 0.0))))
    assert values[0] == 0 and values[-1] == 255
    assert np.any((values > 20) & (values < 235))  # partly covered edge pixels


def test_back_faces_of_closed_meshes_are_culled_without_changing_the_picture(small_ball, monkeypatch):
    v, f = small_ball
    normals = face_normals(v, f)
    toward = np.array([0.0, 0.0, 1.0])
    kept, sign, hint = _visible_faces(v, f, normals, toward, closed=True)
    assert 0.4 * len(f) < len(kept) < 0.6 * len(f)
    assert np.all(normals[kept] @ toward > 0) and np.all(sign > 0) and hint is None
    everything, _, hint = _visible_faces(v, f, normals, toward, closed=False)
    # An open mesh shows its inside: only the faces seen edge-on (covering nothing) are dropped.
    assert len(everything) == np.count_nonzero(normals @ toward)
    assert np.array_equal(everything[hint], kept)  # drawn first: what culling would keep
    culled = pixels(render_mesh(v, f, size=(60, 60)))
    monkeypatch.setattr(render, "_closed_oriented", lambda faces, n: False)
    drawn_all = pixels(render_mesh(v, f, size=(60, 60)))
    assert np.array_equal(culled, drawn_all)  # the depth buffer hides what culling drops


def test_nearer_faces_are_painted_over_farther_ones():
    # A large square in the plane z = 0 and a small tilted one above it (z about 1).
    s = 2.0
    big = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], float)
    small = np.array([[-0.5, -0.5, 0.6], [0.5, -0.5, 0.6], [0.5, 0.5, 1.4], [-0.5, 0.5, 1.4]])
    v = np.vstack([big, small])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    kw = dict(size=(80, 80), bounds=(np.zeros(3), 3.0), color=(1.0, 1.0, 1.0), background=(0, 0, 0))
    top = pixels(render_mesh(v, f, view=(90.0, 0.0), **kw))
    bottom = pixels(render_mesh(v, f, view=(-90.0, 0.0), **kw))
    corner = top[20, 20]  # only the big square there: faces the light squarely
    assert top[40, 40].mean() < corner.mean() - 20  # tilted small square in front
    assert bottom[40, 40].mean() == pytest.approx(bottom[20, 20].mean(), abs=1)  # hidden behind


# --------------------------------------------------------------------------- framing helpers


def test_frame_bounds_cover_all_frames(small_ball):
    v, _ = small_ball
    centre, radius = frame_bounds(np.stack([v, v + [2.0, 0.0, 0.0]]))
    np.testing.assert_allclose(centre, [1.0, 0.0, 0.0], atol=1e-12)
    assert radius == pytest.approx(2.0, abs=1e-9)
    centre2, radius2 = frame_bounds([v[:10], 3 * v])  # different vertex counts
    np.testing.assert_allclose(centre2, 0.0, atol=1e-12)
    assert radius2 == pytest.approx(3.0)


def test_frame_indices_are_even_and_keep_the_ends():
    np.testing.assert_array_equal(frame_indices(10, 4), [0, 3, 6, 9])
    np.testing.assert_array_equal(frame_indices(101, 6), [0, 20, 40, 60, 80, 100])
    np.testing.assert_array_equal(frame_indices(3, 6), [0, 1, 2])
    np.testing.assert_array_equal(frame_indices(1, 6), [0])


# --------------------------------------------------------------------------- files


def test_strip_has_one_panel_per_picked_frame_with_shared_framing(tmp_path, small_ball):
    v, f = small_ball
    frames = growing(v, 11)
    path = render_strip(frames, f, tmp_path / "strip.png", n=4, size=(60, 50))
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size == (240, 50)
        mask = covered(im)
    areas = [mask[:, 60 * k : 60 * (k + 1)].sum() for k in range(4)]
    assert all(a < b for a, b in zip(areas, areas[1:]))  # the shape grows, the camera stays
    assert areas[-1] / areas[0] == pytest.approx(4.0, rel=0.1)


def test_strip_labels_are_drawn_and_checked(tmp_path, small_ball):
    v, f = small_ball
    frames = growing(v, 5)
    plain = pixels(Image.open(render_strip(frames, f, tmp_path / "a.png", n=5, size=(80, 80))))
    times = [f"t = {t:.2f}" for t in np.linspace(0, 1, 5)]
    labelled = pixels(Image.open(render_strip(frames, f, tmp_path / "b.png", n=5, size=(80, 80), labels=times)))
    corner = (slice(0, 14), slice(0, 40))
    for k in range(5):
        panel = (corner[0], slice(80 * k, 80 * k + 40))
        assert labelled[panel].min() < plain[panel].min() - 20  # dark text over light shading
    assert np.array_equal(plain[20:], labelled[20:])  # the shapes are untouched
    with pytest.raises(InputError, match="one text per panel"):
        render_strip(frames, f, tmp_path / "c.png", n=3, labels=["a", "b"])


def test_grid_has_a_row_per_trajectory(tmp_path):
    v2, f2 = sphere(2)
    v3, f3 = sphere(3)
    rows = [growing(v2, 7), growing(v3, 9), growing(v2, 2)]
    path = render_grid(rows, [f2, f3, f2], tmp_path / "grid.png", n=3, size=(40, 30), row_labels=["a", "b", "c"])
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size == (120, 90)
        mask = covered(im)
    assert mask[60:90, 80:120].sum() == 0  # the two-frame row has only two panels
    assert mask[0:30, 80:120].sum() > 0
    same = render_grid([rows[0], rows[2]], f2, tmp_path / "one_faces.png", n=2, size=(20, 20))
    with Image.open(same) as im:
        assert im.size == (40, 40)
    with pytest.raises(InputError, match="one per row"):
        render_grid(rows, [f2, f3], tmp_path / "bad.png")
    with pytest.raises(InputError, match="row_labels"):
        render_grid(rows, [f2, f3, f2], tmp_path / "bad.png", row_labels=["a"])
    assert not (tmp_path / "bad.png").exists()


def test_gif_has_the_frames_size_rate_and_loops(tmp_path, small_ball):
    v, f = small_ball
    frames = growing(v, 7)
    path = render_gif(frames, f, tmp_path / "run.gif", size=(64, 48), fps=10)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (64, 48)
        assert im.n_frames == 7
        assert im.info["loop"] == 0 and im.info["duration"] == 100
    with Image.open(render_gif(frames, f, tmp_path / "short.gif", n=3, fps=4)) as im:
        assert im.n_frames == 3 and im.size == (320, 320) and im.info["duration"] == 250


@pytest.mark.parametrize("existing", [False, True])
def test_failed_write_leaves_no_partial_file(tmp_path, small_ball, monkeypatch, existing):
    v, f = small_ball
    target = tmp_path / "out.png"
    if existing:
        target.write_bytes(b"previous")

    def broken_save(self, fp, *args, **kwargs):
        with open(fp, "wb") as fh:
            fh.write(b"\x89PNG partial")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    for write in (render_strip, render_gif):
        with pytest.raises(OSError, match="disk full"):
            write(growing(v, 3), f, target, n=2, size=(20, 20))
    assert [p.name for p in tmp_path.iterdir()] == (["out.png"] if existing else [])
    if existing:
        assert target.read_bytes() == b"previous"


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        ("nan", None, "NaN"),
        ("flat", None, "shape"),
        (None, "out_of_range", "out of range"),
        (None, "fractional", "integer"),
        (None, "pairs", r"\(F, 3\)"),
    ],
)
def test_bad_mesh_raises_input_error(small_ball, vertices, faces, message):
    v, f = small_ball
    v, f = v.copy(), f.copy()
    if vertices == "nan":
        v[5, 1] = np.nan
    elif vertices == "flat":
        v = v[:, :2]
    if faces == "out_of_range":
        f[3, 2] = len(v)
    elif faces == "fractional":
        f = f + 0.5
    elif faces == "pairs":
        f = f[:, :2]
    with pytest.raises(InputError, match=message):
        render_mesh(v, f, size=(20, 20))


def test_other_bad_arguments_raise_input_error(tmp_path, small_ball):
    v, f = small_ball
    with pytest.raises(InputError, match="radius"):
        render_mesh(v, f, bounds=(np.zeros(3), -1.0))
    with pytest.raises(InputError, match="centre"):
        render_mesh(v, f, bounds=(np.zeros(2), 1.0))
    with pytest.raises(InputError, match="color"):
        render_mesh(v, f, color=(0.5, 2.0, 0.5))
    with pytest.raises(InputError, match="frames"):
        render_strip(v, f, tmp_path / "s.png")  # one frame, not a trajectory
    with pytest.raises(InputError, match="NaN"):
        render_gif(np.stack([v, np.full_like(v, np.nan)]), f, tmp_path / "s.gif")
    with pytest.raises(InputError, match="no vertices"):
        frame_bounds([])
    assert list(tmp_path.iterdir()) == []


def test_blob_renders_with_default_framing():
    v, f = blob(3)
    mask = covered(render_mesh(v, f, size=(100, 100)))
    ys, xs = np.nonzero(mask)
    # The framing sphere holds the whole blob, so it stays inside the picture with a margin.
    assert xs.min() >= 3 and ys.min() >= 3 and xs.max() <= 96 and ys.max() <= 96
    assert mask.mean() > 0.3


# --------------------------------------------------------------------------- the rasteriser against a reference


def reference_raster(xy, depth, faces, width, height):
    """Sample by sample: the nearest triangle whose interior (or owned edge) holds the centre.

    The tie rule is the documented one: a triangle owns the edges that run with dy > 0, or
    dy = 0 and dx > 0, when its boundary is walked counter-clockwise in the y-down screen.
    """
    out = np.full(height * width, -1)
    best = np.full(height * width, np.inf)
    for t, tri in enumerate(faces):
        p = [np.asarray(xy[k], float) for k in tri]
        z = [depth[k] for k in tri]
        area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0])
        if area == 0:
            continue
        if area < 0:
            p[1], p[2], z[1], z[2] = p[2], p[1], z[2], z[1]
        for j in range(height):
            for i in range(width):
                s = (i + 0.5, j + 0.5)
                e = []
                for k in range(3):
                    a, b = p[k], p[(k + 1) % 3]
                    dx, dy = b[0] - a[0], b[1] - a[1]
                    value = dx * (s[1] - a[1]) - dy * (s[0] - a[0])
                    owns = dy > 0 or (dy == 0 and dx > 0)
                    if not (value > 0 or (value == 0 and owns)):
                        break
                    e.append(value)
                else:
                    zs = (e[1] * z[0] + e[2] * z[1] + e[0] * z[2]) / abs(area)
                    if zs < best[j * width + i] - 1e-12:
                        best[j * width + i], out[j * width + i] = zs, t
    return out


def test_one_triangle_covers_exactly_the_pixels_whose_centres_lie_inside():
    xy = np.array([[1.0, 1.0], [9.0, 2.0], [3.0, 8.0]])
    covered_ = rasterise(xy, np.zeros(3), np.array([[0, 1, 2]]), 10, 10).triangle.reshape(10, 10) == 0
    # By hand: the inner sides of the lines through (1,1)-(9,2), (9,2)-(3,8) and (3,8)-(1,1).
    yy, xx = np.mgrid[0:10, 0:10] + 0.5
    e1, e2, e3 = 8 * (yy - 1) - (xx - 1), -6 * (yy - 2) - 6 * (xx - 9), -2 * (yy - 8) + 7 * (xx - 3)
    inside = (e1 > 0) & (e2 > 0) & (e3 > 0)
    # The line x + y = 11 passes through 6 centres; that edge runs downwards (dy > 0) when the
    # boundary is walked counter-clockwise, so by the tie rule the triangle owns them.
    on_edge = (e1 > 0) & (e2 == 0) & (e3 > 0)
    assert inside.sum() == 24 and on_edge.sum() == 6
    assert np.array_equal(covered_, inside | on_edge)
    reversed_ = rasterise(xy, np.zeros(3), np.array([[0, 2, 1]]), 10, 10).triangle.reshape(10, 10) == 0
    assert np.array_equal(covered_, reversed_)
    shifted = rasterise(xy + [0.0, 0.25], np.zeros(3), np.array([[0, 1, 2]]), 10, 10).triangle.reshape(10, 10) == 0
    e1, e2, e3 = 8 * (yy - 1.25) - (xx - 1), -6 * (yy - 2.25) - 6 * (xx - 9), -2 * (yy - 8.25) + 7 * (xx - 3)
    assert np.array_equal(shifted, (e1 > 0) & (e2 > 0) & (e3 > 0))  # no centre on an edge: strictly inside


def test_a_shared_edge_through_pixel_centres_gives_every_pixel_to_exactly_one_triangle():
    xy = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])  # the diagonal hits 8 centres
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    alone = [rasterise(xy, np.zeros(4), faces[[k]], 8, 8).triangle >= 0 for k in range(2)]
    assert np.all(alone[0] ^ alone[1])  # no gap, no pixel twice
    both = rasterise(xy, np.zeros(4), faces, 8, 8).triangle
    assert np.array_equal(both, np.where(alone[0], 0, 1))


def test_depth_buffer_shows_the_nearer_triangle_per_pixel_even_where_triangles_cross():
    # Two triangles over the same square; A tilts through B, so each is in front on one side.
    xy = np.array([[0.0, 0.0], [12.0, 0.0], [0.0, 12.0], [0.0, 0.0], [12.0, 0.0], [0.0, 12.0]])
    depth = np.array([-1.0, 1.0, -1.0, 0.0, 0.0, 0.0])  # A's depth is x / 6 - 1 (up to 1), B's 0
    for faces in (np.array([[0, 1, 2], [3, 4, 5]]), np.array([[3, 4, 5], [0, 1, 2]])):
        seen = rasterise(xy, depth, faces, 12, 12).triangle.reshape(12, 12)
        a = int(np.flatnonzero(faces[:, 0] == 0)[0])
        cols = np.arange(12) + 0.5
        for j in range(12):
            row = seen[j][cols + j + 0.5 < 12]  # the pixels inside the triangles
            nearer_a = (cols / 6 - 1 < 0)[: row.size]
            assert np.array_equal(row == a, nearer_a)


def test_rasteriser_matches_the_reference_on_random_triangles():
    rng = np.random.default_rng(7)
    width, height = 23, 17
    for grid in (16, 2):  # positions on the snapping grid, and on half samples (many exact ties)
        xy = np.round(rng.uniform(-4, 27, (90, 2)) * grid) / grid
        depth = rng.uniform(0, 1, 90)
        faces = np.arange(90).reshape(30, 3)
        got = rasterise(xy, depth, faces, width, height).triangle
        assert np.array_equal(got, reference_raster(xy, depth, faces, width, height))
        first = rng.random(30) < 0.5  # drawing some first, skipping what they hide: the same picture
        assert np.array_equal(rasterise(xy, depth, faces, width, height, first=first).triangle, got)


def test_interpolation_reproduces_linear_functions_and_barycentric_weights_sum_to_one():
    xy = np.array([[0.5, 0.5], [14.0, 2.0], [4.0, 11.0]])
    faces = np.array([[0, 1, 2]])
    fragments = rasterise(xy, np.zeros(3), faces, 16, 12)
    linear = 2.0 * xy[:, 0] - 3.0 * xy[:, 1] + 1.0
    samples, values = fragments.interpolate(xy, faces, linear[faces])
    sy, sx = np.divmod(samples, 16)
    np.testing.assert_allclose(values, 2.0 * (sx + 0.5) - 3.0 * (sy + 0.5) + 1.0, atol=1e-9)
    _, _, weights = fragments.barycentric(xy, faces)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    assert np.all(weights > -1e-12)


def test_render_mesh_without_supersampling_fills_the_reference_pixels():
    v = np.array([[0.1, -0.6, 0.0], [0.7, 0.5, 0.0], [-0.8, 0.2, 0.0]])
    f = np.array([[0, 1, 2]])
    kw = dict(size=(21, 17), bounds=UNIT, view=(90.0, 0.0), up="z", supersample=1)
    mask = covered(render_mesh(v, f, **kw))
    camera = Camera.looking(np.array([0.0, 0.0, 1.0]), (90.0, 0.0), np.zeros(3), 1.0)
    xy, depth = camera.project(v, 21, 17)
    assert np.array_equal(mask.ravel(), reference_raster(xy, depth, f, 21, 17) >= 0)


# --------------------------------------------------------------------------- which way is up


def extent(mask: np.ndarray) -> tuple[int, int]:
    """Width and height in pixels of the drawn part of a picture."""
    ys, xs = np.nonzero(mask)
    return xs.max() - xs.min() + 1, ys.max() - ys.min() + 1


def test_a_tall_ellipsoid_along_y_stands_upright_by_default():
    v, f = ellipsoid((0.5, 1.5, 0.5), subdivisions=3)
    width, height = extent(covered(render_mesh(v, f, size=(120, 120))))
    assert height > 2.2 * width
    width, height = extent(covered(render_mesh(v, f, size=(120, 120), up="z")))  # the old z-up camera
    assert width > 2 * height


def test_upright_rule():
    v, f = sphere(3)
    np.testing.assert_array_equal(upright(v), [0, 0, 1])  # no base, not elongated: z
    np.testing.assert_array_equal(upright(v * [3.0, 1.0, 1.0]), [1, 0, 0])  # elongated along x
    np.testing.assert_array_equal(upright(v * [1.0, 1.0, 1.5]), [0, 0, 1])
    dome = v.copy()
    dome[:, 2] = np.minimum(dome[:, 2], 0.3)  # cut flat at the top: it stands on the cut, upside down
    np.testing.assert_array_equal(upright(dome), [0, 0, -1])
    np.testing.assert_array_equal(upright(dome[:, [2, 0, 1]]), [-1, 0, 0])  # the rule follows the axes
    np.testing.assert_array_equal(upright(-dome[:, [1, 2, 0]]), [0, 1, 0])
    # A figure with flat soles and a flat back stands on its soles (the taller axis).
    slab = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-2.0, 2.0) for z in (-0.2, 0.2)])
    np.testing.assert_array_equal(upright(slab), [0, 1, 0])


def test_up_and_view_override_the_default_camera():
    v, f = ellipsoid((0.5, 1.5, 0.5), subdivisions=3)
    v[:, 1] = np.where(v[:, 1] > 0, 1.4 * v[:, 1], v[:, 1])  # an egg: pointed end up (+y)
    by_name = pixels(render_mesh(v, f, size=(60, 60), up="y"))
    by_vector = pixels(render_mesh(v, f, size=(60, 60), up=(0.0, 2.0, 0.0)))
    default = pixels(render_mesh(v, f, size=(60, 60)))
    assert np.array_equal(by_name, by_vector) and np.array_equal(by_name, default)
    # Up = -y turns the picture half round the line of sight: the silhouette is upside down.
    flipped = covered(render_mesh(v, f, size=(60, 60), up="-y"))
    upright_ = np.any(by_name != 255, axis=2)
    assert np.mean(flipped != upright_[::-1, ::-1]) < 0.01 < np.mean(flipped != upright_)
    top = covered(render_mesh(v, f, size=(60, 60), view=(90.0, 0.0)))  # from above the up axis: a disc
    width, height = extent(top)
    assert abs(width - height) <= 2


def test_camera_frame_is_right_handed_and_azimuth_zero_looks_along_the_reference_axis():
    for up, reference in (("z", [1, 0, 0]), ("y", [0, 0, 1]), ("x", [0, 1, 0]), ("-y", [0, 0, 1])):
        camera = Camera.looking(up_vector(up), (0.0, 0.0), np.zeros(3), 1.0)
        np.testing.assert_allclose(camera.rotation @ camera.rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(camera.rotation) == pytest.approx(1.0)
        np.testing.assert_allclose(camera.rotation[2], reference, atol=1e-12)
        np.testing.assert_allclose(camera.rotation[1], up_vector(up), atol=1e-12)


# --------------------------------------------------------------------------- shading and colour


def test_smooth_shading_has_no_facet_steps_that_flat_shading_has(small_ball):
    v, f = small_ball
    flat = pixels(render_mesh(v, f, size=(120, 120), bounds=UNIT, shading="flat")).sum(axis=2)
    smooth = pixels(render_mesh(v, f, size=(120, 120), bounds=UNIT, shading="smooth")).sum(axis=2)
    yy, xx = np.mgrid[0:120, 0:120]
    inner = np.hypot(xx + 0.5 - 60, yy + 0.5 - 60) < 0.5 * FRAME_FILL * 120 - 6
    def step(g):
        return np.abs(np.diff(g, axis=1))[inner[:, 1:] & inner[:, :-1]].max()
    assert step(smooth) < 0.5 * step(flat)


def test_colormap_is_a_lightness_ramp_inside_the_gamut():
    c = colormap(np.linspace(0.0, 1.0, 64))
    assert c.shape == (64, 3) and c.min() >= 0.0 and c.max() <= 1.0
    luma = c @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(luma) > 0)  # reads correctly in grey
    assert c[0, 2] > c[0, 0] and c[-1, 0] > c[-1, 2]  # blue-violet to yellow
    np.testing.assert_array_equal(colormap(np.array([-1.0, 2.0])), c[[0, -1]])


def test_displacement_colouring_differs_from_shading_and_states_its_range(tmp_path, small_ball):
    v, f = small_ball
    frames = np.stack([v * [1.0, 1.0 + 0.5 * t, 1.0] for t in np.linspace(0, 1, 5)])  # stretched along y
    plain = pixels(Image.open(render_strip(frames, f, tmp_path / "plain.png", n=5, size=(80, 80))))
    path = render_strip(frames, f, tmp_path / "c.png", n=5, size=(80, 80), color_by="displacement")
    coloured = pixels(Image.open(path))
    assert np.abs(plain - coloured).mean() > 10
    first, last = coloured[30:50, 30:50], coloured[30:50, 4 * 80 + 30 : 4 * 80 + 50]
    def hue(patch):
        return (patch / np.maximum(patch.sum(axis=2, keepdims=True), 1)).std(axis=(0, 1)).max()
    assert hue(first) < 0.01 < hue(last)  # no displacement yet: one colour, only the shading varies
    assert first[..., 2].mean() > first[..., 0].mean()  # zero is the blue end
    bar = coloured[70:80, 4 * 80 + 40 : 5 * 80]
    assert bar[..., 0].max() - bar[..., 0].min() > 100  # the colour bar in the last panel
    with pytest.raises(InvalidParameterError, match="color_by"):
        render_strip(frames, f, tmp_path / "x.png", color_by="speed")


def test_values_colour_a_single_mesh(small_ball):
    v, f = small_ball
    low = pixels(render_mesh(v, f, size=(40, 40), values=np.zeros(len(v)), value_range=(0.0, 1.0)))
    high = pixels(render_mesh(v, f, size=(40, 40), values=np.ones(len(v)), value_range=(0.0, 1.0)))
    assert low[20, 20, 2] > low[20, 20, 0] and high[20, 20, 0] > high[20, 20, 2]
    with pytest.raises(InputError, match="value_range"):
        render_mesh(v, f, values=np.zeros(len(v)), value_range=(1.0, 1.0))
    with pytest.raises(InputError, match="values"):
        render_mesh(v, f, values=np.zeros(3))


# --------------------------------------------------------------------------- animations, labels, paths


def gif_frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(pixels(im))
        return out


def test_gif_frames_differ_and_labels_change_only_their_corner(tmp_path, small_ball):
    v, f = small_ball
    frames = growing(v, 4)
    plain = gif_frames(render_gif(frames, f, tmp_path / "a.gif", size=(80, 80)))
    times = [f"t = {t:.2f}" for t in np.linspace(0, 1, 4)]
    labelled = gif_frames(render_gif(frames, f, tmp_path / "b.gif", size=(80, 80), labels=times))
    assert all(np.abs(a - b).mean() > 1 for a, b in zip(plain, plain[1:]))  # the shape grows
    for a, b in zip(plain, labelled):
        assert np.abs(a[:14, :40] - b[:14, :40]).max() > 60  # text in the corner
        assert np.abs(a[20:] - b[20:]).mean() < 1  # the rest alike, up to the palette
    captioned = gif_frames(render_gif(frames, f, tmp_path / "c.gif", size=(80, 80), caption="path 0 of 8"))
    assert np.abs(captioned[0][-16:, :50] - plain[0][-16:, :50]).max() > 60
    with pytest.raises(InputError, match="one text per panel"):
        render_gif(frames, f, tmp_path / "d.gif", labels=["a", "b"])
    with pytest.raises(InputError, match="caption"):
        render_gif(frames, f, tmp_path / "d.gif", caption=3)


def test_paths_grid_has_a_labelled_row_per_path_up_to_the_limit(tmp_path, small_ball):
    v, f = small_ball
    paths = np.stack([growing(v, 5) * (1 + 0.1 * p) for p in range(5)])
    grid = render_paths_grid(paths, f, tmp_path / "paths.png", n=3, size=(50, 40), max_paths=3)
    with Image.open(grid) as im:
        assert im.size == (150, 120)
        image = pixels(im)
    for row in range(3):
        assert image[row * 40 : row * 40 + 14, :40].min() < 100  # "path r of 5"
    with pytest.raises(InputError, match="paths"):
        render_paths_grid(paths[0], f, tmp_path / "bad.png")
    with pytest.raises(InvalidParameterError, match="max_paths"):
        render_paths_grid(paths, f, tmp_path / "bad.png", max_paths=0)


def test_mp4_needs_imageio_ffmpeg_and_says_how_to_get_it(tmp_path, small_ball, monkeypatch):
    v, f = small_ball
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(VideoUnavailableError, match="pip install imageio-ffmpeg"):
        render_animation(growing(v, 3), f, tmp_path / "run.mp4")
    assert isinstance(VideoUnavailableError("x"), StochShapeError)
    assert list(tmp_path.iterdir()) == []


def test_mp4_has_the_frames_and_an_even_size(tmp_path, small_ball):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    v, f = small_ball
    path = render_animation(growing(v, 6), f, tmp_path / "run.mp4", size=(63, 48), fps=12, labels=list("abcdef"))
    reader = ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (64, 48)
    assert sum(1 for _ in reader) == 6


def test_bad_options_raise_clear_errors(tmp_path, small_ball):
    v, f = small_ball
    with pytest.raises(InvalidParameterError, match="view elevation"):
        render_mesh(v, f, view=(120.0, 0.0))
    with pytest.raises(InputError, match="view"):
        render_mesh(v, f, view="top")
    with pytest.raises(InvalidParameterError, match="up must be one of"):
        render_mesh(v, f, up="w")
    with pytest.raises(InvalidParameterError, match="nonzero"):
        render_mesh(v, f, up=(0, 0, 0))
    with pytest.raises(InputError, match="up"):
        render_mesh(v, f, up=(0, 1))
    with pytest.raises(InvalidParameterError, match="shading"):
        render_mesh(v, f, shading="phong")
    with pytest.raises(InvalidParameterError, match="supersample"):
        render_mesh(v, f, supersample=0)
    with pytest.raises(InvalidParameterError, match="size"):
        render_strip(growing(v, 2), f, tmp_path / "s.png", size=(0, 10))
    with pytest.raises(InvalidParameterError, match="fps"):
        render_gif(growing(v, 2), f, tmp_path / "s.gif", fps=0)
    with pytest.raises(InvalidParameterError, match=r"\.gif or \.mp4"):
        render_animation(growing(v, 2), f, tmp_path / "s.avi")
    assert list(tmp_path.iterdir()) == []


def test_upright_rule_weak_bases_and_ties():
    v, f = ellipsoid((3.0, 1.0, 1.0), subdivisions=4)
    flat_bottom = v.copy()
    flat_bottom[:, 1] = np.maximum(flat_bottom[:, 1], -0.97)  # a fish, a little flatter underneath
    np.testing.assert_array_equal(upright(v), [1, 0, 0])  # a plain ellipsoid: elongated, on its end
    np.testing.assert_array_equal(upright(flat_bottom), [0, 1, 0])  # rests on its flatter side
    torus_v, _ = torus()
    np.testing.assert_array_equal(upright(torus_v), [0, 0, 1])  # two equal flat sides: the preferred sign
    np.testing.assert_array_equal(upright(np.zeros((4, 3))), [0, 0, 1])


def test_large_and_clipped_triangles_match_a_whole_grid_reference():
    # Spans of 150 to 700 samples (tested in float64) reaching past every edge of the grid.
    rng = np.random.default_rng(3)
    width, height = 257, 190
    xy = np.round(rng.uniform(-300, 560, (18, 2)) * 16) / 16
    depth = rng.uniform(0, 1, 18)
    faces = np.arange(18).reshape(6, 3)
    yy, xx = np.mgrid[0:height, 0:width] + 0.5
    best, want = np.full((height, width), np.inf), np.full((height, width), -1)
    for t, tri in enumerate(faces):
        p, z = xy[tri], depth[tri]
        area = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0])
        sign = np.sign(area)
        inside, e = np.ones_like(xx, dtype=bool), []
        for k in range(3):
            a, b = p[k], p[(k + 1) % 3]
            dx, dy = sign * (b[0] - a[0]), sign * (b[1] - a[1])
            value = dx * (yy - a[1]) - dy * (xx - a[0])
            inside &= (value > 0) | ((value == 0) & ((dy > 0) | ((dy == 0) & (dx > 0))))
            e.append(value)
        zs = (e[1] * z[0] + e[2] * z[1] + e[0] * z[2]) / abs(area)
        nearer = inside & (zs < best)
        best[nearer], want[nearer] = zs[nearer], t
    got = rasterise(xy, depth, faces, width, height).triangle.reshape(height, width)
    assert np.array_equal(got, want) and 0 < np.mean(want >= 0) < 1
