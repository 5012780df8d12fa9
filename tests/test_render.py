"""Tests of the headless renderer: framing, shading, symmetry, files and input checks."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from stochshape import render
from stochshape.errors import InputError
from stochshape.render import (
    AMBIENT,
    FRAME_FILL,
    LIGHT,
    frame_bounds,
    frame_indices,
    render_gif,
    render_grid,
    render_mesh,
    render_strip,
    _visible_faces,
)
from stochshape.shading import face_normals
from stochshape.shapes import blob, sphere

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
    kept, sign = _visible_faces(v, f, normals, toward, closed=True)
    assert 0.4 * len(f) < len(kept) < 0.6 * len(f)
    assert np.all(normals[kept] @ toward > 0) and np.all(sign > 0)
    everything, _ = _visible_faces(v, f, normals, toward, closed=False)
    # An open mesh shows its inside: only the faces seen edge-on (covering nothing) are dropped.
    assert len(everything) == np.count_nonzero(normals @ toward)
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
