"""``stochshape render``: redrawing finished runs, the picture options checked first, and what is drawn."""

import numpy as np
import pytest
from PIL import Image

from stochshape import load
from stochshape.cli import main
from stochshape.render import colorbar_text
from stochshape.render.camera import silhouette_view
from stochshape.render.redraw import PictureOptions, pick_times, plan_pictures
from stochshape.shapes import ellipsoid, sphere

pytestmark = pytest.mark.slow  # whole render commands over finished runs: about 8 s of CPU

#: A small, quick run: degree 4, a few steps.
QUICK = ["--set", "basis.max_degree=4", "--size", "64"]


def _coloured(path, frame=0):
    """Fraction of the pixels of a picture that are neither grey nor white (on the colour map)."""
    with Image.open(path) as image:
        image.seek(frame)
        rgb = np.asarray(image.convert("RGB")).astype(int)
    spread = rgb.max(axis=2) - rgb.min(axis=2)
    return float(np.mean(spread > 30))


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ensemble"
    assert main(["simulate", "--steps", "10", "--n-paths", "10", *QUICK, "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def summary_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "summary"
    args = ["simulate", "--steps", "10", "--n-paths", "6", "--summary-only", *QUICK, "--out", str(out), "--quiet"]
    assert main(args) == 0
    return out


def test_render_redraws_an_ensemble_coloured_by_std(ensemble, tmp_path, capsys):
    assert _coloured(ensemble / "paths.png") == 0  # simulate drew no colour
    out = tmp_path / "pictures"
    args = ["render", str(ensemble), "--view", "40,-60", "--color-by", "std", "--size", "48", "--out", str(out)]
    assert main(args) == 0
    assert "trajectory.png, trajectory.gif, paths.png" in capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir())
    assert names == [".stochshape.json", "paths.png", "trajectory.gif", "trajectory.png"]
    with Image.open(out / "trajectory.png") as strip:
        assert strip.size == (6 * 48, 48)
    assert _coloured(out / "trajectory.png") > 0.1 and _coloured(out / "paths.png") > 0.1
    with Image.open(out / "trajectory.png") as new, Image.open(ensemble / "trajectory.png") as old:
        assert new.size != old.size
    assert not (ensemble / "trajectory.zarr" / "redrawn").exists()


def test_render_in_place_replaces_the_pictures(ensemble, capsys):
    before = (ensemble / "trajectory.png").read_bytes()
    assert main(["render", str(ensemble), "--view", "0,90", "--size", "64", "--quiet"]) == 0
    assert (ensemble / "trajectory.png").read_bytes() != before


def test_summary_only_run_has_pictures_of_its_mean_coloured_by_std(summary_run, tmp_path):
    assert (summary_run / "trajectory.png").is_file() and (summary_run / "trajectory.gif").is_file()
    assert not (summary_run / "paths.png").exists()
    assert _coloured(summary_run / "trajectory.png") > 0.1  # std is the default colour of summaries
    out = tmp_path / "again"
    assert main(["render", str(summary_run), "--view=-30,10", "--color-by", "std", "--out", str(out)]) == 0
    assert _coloured(out / "trajectory.png") > 0.1
    assert main(["render", str(summary_run), "--color-by", "none", "--out", str(out), "--overwrite"]) == 0
    assert _coloured(out / "trajectory.png") == 0
    plan = plan_pictures(load(summary_run), PictureOptions())
    assert plan.caption == "mean of 6 paths" and plan.color_by == "std" and plan.value_range[0] == 0


def test_bad_view_is_refused_before_the_mesh_is_read(tmp_path, capsys):
    out = tmp_path / "never"
    missing = tmp_path / "no-such-mesh.obj"
    assert main(["simulate", str(missing), "--view", "100,0", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    # The view is named, not the missing mesh: nothing was read, and no folder was made.
    assert err.count("\n") == 1 and "--view elevation" in err and "no-such-mesh" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--up", "w"], "--up must be one of"),
        (["--fps", "500"], "--fps must lie in (0, 100] for gif"),
        (["--color-by", "std"], "--color-by std shows the standard deviation across paths"),
    ],
)
def test_other_picture_options_are_refused_before_any_work(tmp_path, capsys, args, message):
    out = tmp_path / "never"
    assert main(["simulate", str(tmp_path / "missing.obj"), *args, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_render_refuses_a_bad_view_and_a_folder_without_a_run(ensemble, tmp_path, capsys):
    assert main(["render", str(ensemble), "--view=-91,0"]) == 1
    assert "--view elevation" in capsys.readouterr().err
    assert main(["render", str(tmp_path)]) == 1
    assert "not a stochshape run folder" in capsys.readouterr().err


def test_strip_frames_are_at_the_requested_times(tmp_path):
    times = np.linspace(0.0, 1.0, 101)
    np.testing.assert_array_equal(pick_times(times, 6), [0, 20, 40, 60, 80, 100])
    np.testing.assert_array_equal(pick_times(np.array([0.0, 0.1, 0.5, 1.0]), 3), [0, 2, 3])
    np.testing.assert_array_equal(pick_times(times, 1), [0])
    out = tmp_path / "run"
    assert main(["simulate", "--steps", "100", "--no-render", "--set", "basis.max_degree=2", "--out", str(out)]) == 0
    plan = plan_pictures(load(out), PictureOptions())
    assert [plan.labels[int(i)] for i in plan.strip] == [f"t = {t:.2f}" for t in (0, 0.2, 0.4, 0.6, 0.8, 1.0)]
    assert len(plan.animation) == 60  # the animation shows fewer frames, the strip is not picked among them


def test_paths_are_labelled_with_the_run_s_number_of_paths(tmp_path):
    out = tmp_path / "run"
    args = ["simulate", "--steps", "2", "--n-paths", "20", "--no-render", "--set", "basis.max_degree=2"]
    assert main([*args, "--out", str(out)]) == 0
    plan = plan_pictures(load(out), PictureOptions())
    assert plan.row_labels == [f"path {p} of 20" for p in range(8)]
    assert plan.caption == "path 0 of 20"


def test_one_colour_range_serves_every_picture_of_a_run(ensemble):
    run = load(ensemble)
    plan = plan_pictures(run, PictureOptions(color_by="displacement"))
    drawn = np.union1d(plan.strip, plan.animation)
    largest = max(np.linalg.norm(run.frame(int(i), 0) - run.frame(0, 0), axis=1).max() for i in drawn)
    assert plan.value_range[0] == 0 and plan.value_range[1] >= largest


def test_colour_bar_text_separates_the_name_from_the_range():
    assert colorbar_text("displacement", 0.0, 0.2234) == "displacement: 0 to 0.223"


def test_default_view_shows_the_largest_outline():
    long, _ = ellipsoid(axes=(3.0, 1.0, 0.8))
    elevation, azimuth = silhouette_view(long, "z")
    assert elevation == 20 and abs(abs(azimuth) - 90) <= 5  # from the side, not along the long axis
    assert silhouette_view(sphere()[0], "z") == (20.0, 30.0)  # nothing to choose: the historical view


@pytest.mark.parametrize("height", [220, 480])
def test_colour_bar_words_are_drawn_apart(height):
    """The gaps between the colour bar's words are clearly wider than any gap inside a word."""
    from stochshape.render import _colorbar

    image = Image.new("RGB", (height, height), (255, 255, 255))
    _colorbar(image, 0.2234, low=0.0, name="displacement")
    pixels = np.asarray(image).astype(int)
    band = pixels[: height - 7 - max(4, height // 40)]  # above the bar
    ink = np.flatnonzero((band.max(axis=2) < 200).any(axis=0))
    gaps = np.sort(np.diff(ink))[::-1]  # blank runs between inked columns, widest first
    words = len(colorbar_text("displacement", 0.0, 0.2234).split())
    assert gaps[words - 2] >= 1.5 * gaps[words - 1], gaps[:words + 2]
