"""Bad inputs found before any work, in one line each: scheduler, sizes, config types, fit indexes, scales."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from stochshape import ConfigError, DistortionWarning, InputError, Mesh, Simulator
from stochshape.cli import main
from stochshape.config import load_config
from stochshape.shapes import ellipsoid

SMALL = ["--set", "basis.max_degree=3", "--no-render", "--steps", "2"]


def cli(capsys, *args: str) -> tuple[int, str]:
    status = main(list(args))
    captured = capsys.readouterr()
    return status, captured.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_a_scheduler_that_is_not_an_address_is_one_line(tmp_path, capsys):
    status, err = cli(capsys, "simulate", "no-such-mesh.obj", *SMALL, "--scheduler", "not-an-address",
                      "--out", str(tmp_path / "o"))
    assert status == 1  # named before the (missing) mesh is looked at
    assert "--scheduler 'not-an-address' is not a Dask scheduler address" in one_line(err)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_an_unreachable_scheduler_is_refused_within_seconds_before_the_mesh_is_loaded(tmp_path, capsys):
    started = time.monotonic()
    status, err = cli(capsys, "simulate", "no-such-mesh.obj", *SMALL, "--scheduler", "tcp://127.0.0.1:9",
                      "--out", str(tmp_path / "o"))
    assert status == 1 and time.monotonic() - started < 20
    assert "no Dask scheduler answered at --scheduler 'tcp://127.0.0.1:9' within 5 s" in one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".o.lock"]


@pytest.mark.parametrize("value", ["inf", "nan", "1e400", "0"])
def test_a_memory_budget_that_is_not_a_finite_size(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as info:
        main(["simulate", *SMALL, "--memory", value, "--out", str(tmp_path / "o")])
    assert info.value.code == 2
    assert "argument --memory: must be a positive" in one_line(capsys.readouterr().err)


def test_export_with_summary_only_is_refused(tmp_path, capsys):
    status, err = cli(capsys, "simulate", *SMALL, "--n-paths", "2", "--summary-only", "--export", "ply",
                      "--out", str(tmp_path / "o"))
    assert status == 1 and "which --summary-only does not keep" in one_line(err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "line, message",
    [("n_paths = 0", "[run] n_paths must be a positive integer, got 0"),
     ("n_paths = [1]", "[run] n_paths must be a positive integer, got [1]"),
     ("steps = 2.5", "[run] steps must be a positive integer, got 2.5"),
     ("seed = -1", "[run] seed must be a non-negative integer, got -1"),
     ("t_end = 'soon'", "[run] t_end must be a positive finite number, got 'soon'"),
     ("repair = 'yes'", "[run] repair must be true or false"),
     ("precision = 64", "[run] precision must be a non-empty string, got 64")],
)
def test_run_table_types_are_checked_when_the_config_is_read(tmp_path, capsys, line, message):
    conf = tmp_path / "run.toml"
    conf.write_text(f"[run]\n{line}\n")
    status, err = cli(capsys, "simulate", "--config", str(conf), "--no-render", "--out", str(tmp_path / "o"))
    assert status == 1 and message in one_line(err)
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_config(conf)


def test_fit_of_a_bad_frames_index_is_one_line(tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "frames.csv").write_text("frame;time;file\n0;0.0;frame_0000.ply\n")
    status, err = cli(capsys, "fit", str(folder), "--out", str(tmp_path / "f"))
    assert status == 1 and "line 2 of" in one_line(err) and "is frame,time,file (commas)" in err
    (folder / "frames.csv").write_text("frame,time,file\n0,soon,frame_0000.ply\n")
    status, err = cli(capsys, "fit", str(folder), "--out", str(tmp_path / "f"))
    assert status == 1 and "has the time 'soon', not a number" in one_line(err)
    assert not (tmp_path / "f").exists()


def test_a_mesh_whose_size_overflows_is_one_line(tmp_path, capsys):
    v, f = ellipsoid(subdivisions=1)
    path = tmp_path / "huge.obj"
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in (v * 1e150).tolist())
                    + "".join(f"f {a} {b} {c}\n" for a, b, c in (f + 1).tolist()))
    status, err = cli(capsys, "simulate", str(path), *SMALL, "--out", str(tmp_path / "o"))
    assert status == 1 and "e+150 in size, so the mesh's areas and volumes overflow" in one_line(err)
    with pytest.raises(InputError, match="areas and volumes overflow"):
        Mesh(v * 1e150, f)


def test_a_covariance_scale_that_overflows_is_refused_before_simulating(tmp_path, capsys):
    status, err = cli(capsys, "simulate", *SMALL, "--set", "covariance.scale=1e300", "--out", str(tmp_path / "o"))
    assert status == 1 and "lower covariance.scale" in one_line(err) and "beyond the 1e+100" in err
    assert not (tmp_path / "o").exists()
    assert main(["simulate", *SMALL, "--set", "covariance.scale=10.0", "--out", str(tmp_path / "ok")]) == 0


@pytest.mark.slow
def test_the_area_preserving_map_warns_when_it_ends_above_its_tolerance():
    v, f = ellipsoid(subdivisions=2)
    sim = Simulator.from_config({"parameterisation": {"name": "area-preserving", "tolerance": 1e-5,
                                                      "iterations": 2}})
    with pytest.warns(DistortionWarning, match=r"ends at a mean \|log area ratio\| of [0-9.e-]+, above its "
                                               r"tolerance 1e-05 \(angle error mean [0-9.]+ deg\)"):
        smap = sim.parameterisation.fit(v, f)
    assert smap.quality.area_log_mean > 1e-5
    with warnings.catch_warnings():
        warnings.simplefilter("error", DistortionWarning)
        quality = Simulator.from_config({"parameterisation": {"name": "area-preserving"}}).parameterisation.fit(
            v, f).quality
    assert quality.area_log_mean <= 0.05
    assert np.isfinite(quality.angle_mean)


def test_the_comparison_example_without_the_shared_meshes_is_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "compare_reconstruction.py"
    done = subprocess.run([sys.executable, str(script), "--meshes", str(tmp_path / "nowhere"), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "does not hold spot.obj" in one_line(done.stderr) and "--meshes (or STOCHSHAPE_MESHES)" in done.stderr
    assert not (tmp_path / "o").exists()


def test_workers_and_a_scheduler_together_are_refused(tmp_path, capsys):
    status, err = cli(capsys, "simulate", *SMALL, "--workers", "2", "--scheduler", "tcp://127.0.0.1:9",
                      "--out", str(tmp_path / "o"))
    assert status == 1 and "give one of them" in one_line(err)
    assert not list(tmp_path.iterdir())


def test_a_missing_optional_package_is_one_line_naming_its_extra():
    from stochshape.errors import StochShapeError
    from stochshape.resources import optional_package

    with pytest.raises(StochShapeError, match=r"the figures need\(s\) the package no_such_pkg: pip install "
                       r"'stochshape\[plots\]' \(or pip install no_such_pkg\)"):
        optional_package("no_such_pkg.sub", "plots", "the figures")
    assert optional_package("json", "plots", "the figures").dumps([]) == "[]"


def test_without_matplotlib_the_commands_that_draw_are_refused_before_any_work(tmp_path):
    """matplotlib is the plots extra: fit, compare and reconstruct say so in one line, and leave nothing."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from stochshape.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    for argv in (["fit", str(tmp_path / "no-run"), "--out", str(tmp_path / "fit")],
                 ["compare", "--out", str(tmp_path / "cmp")]):
        done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == 1
        assert "pip install 'stochshape[plots]'" in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # a reconstruction draws with matplotlib; with --no-render it needs none
    import trimesh

    from stochshape.shapes import ellipsoid

    leaves = tmp_path / "leaves"
    leaves.mkdir()
    v, f = ellipsoid(subdivisions=2)
    for i, name in enumerate("ABCD"):
        trimesh.Trimesh(v * (1 + 0.02 * i), f, process=False).export(leaves / f"{name}.obj")
    (tmp_path / "t.nwk").write_text("((A:0.3,B:0.5):0.2,(C:0.4,D:0.4):0.3);\n")
    (tmp_path / "c.toml").write_text("[basis]\nmax_degree = 2\n")
    argv = ["reconstruct", str(leaves), "--tree", str(tmp_path / "t.nwk"), "--config", str(tmp_path / "c.toml"),
            "--quiet", "--out"]
    done = subprocess.run([sys.executable, "-c", code, *argv, str(tmp_path / "drawn")], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1 and "--no-render draws none" in done.stderr and not (tmp_path / "drawn").exists()
    done = subprocess.run([sys.executable, "-c", code, *argv, str(tmp_path / "rec"), "--no-render"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "rec" / "reconstruction.npz").is_file() and not list((tmp_path / "rec").glob("*.png"))
