"""The command line: plugins, simulate with defaults, configs and options, one-line errors."""

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from stochshape import load
from stochshape.cli import main
from stochshape.testing.data import holed_sphere
from stochshape_plugins.covariances import POWER_LAW_SCALE


def write_obj(path, vertices, faces):
    """An OBJ file of a mesh."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def test_plugins_json(capsys):
    assert main(["plugins", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert set(listing) == {"basis", "parameterisation", "covariance", "process"}
    assert "spherical-harmonics" in listing["basis"]


def test_plugins_text(capsys):
    assert main(["plugins"]) == 0
    assert "radial" in capsys.readouterr().out


@pytest.mark.slow
def test_simulate_defaults_writes_everything(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--steps", "12", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "builtin:blob" in printed and "flipped" in printed
    run = load(out)
    assert run.vertices.shape == (13, 2562, 3) and run.n_paths is None
    assert run.faces.shape == (5120, 3) and run.times.shape == (13,)
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["run"] == {
        "shape": "builtin:blob", "steps": 12, "t_end": 1.0, "seed": 0, "scale": "rms-radius", "precision": "float64",
        "synthesis": "matrix",
    }
    assert config["basis"] == {"name": "spherical-harmonics", "max_degree": 15}
    assert json.loads((out / "quality.json").read_text())["n_flipped"] == 0
    for name in ("trajectory.png", "trajectory.gif"):
        assert (out / name).stat().st_size > 1000
    assert not list(out.glob("*.tmp")) and [p.name for p in out.glob(".*")] == [".stochshape.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock", "run"]  # the empty lock file stays beside


def test_simulate_with_config_file_and_options(tmp_path):
    conf = tmp_path / "run.toml"
    conf.write_text('[covariance]\nname = "power-law"\nalpha = 5.0\n[run]\nshape = "builtin:sphere"\nsteps = 3\n')
    out = tmp_path / "out"
    args = ["simulate", "--config", str(conf), "--set", "basis.max_degree=4", "--seed", "7", "--no-render"]
    assert main([*args, "--out", str(out)]) == 0
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["covariance"] == {"name": "power-law", "alpha": 5.0, "scale": POWER_LAW_SCALE}  # the default
    assert config["basis"]["max_degree"] == 4 and config["run"]["seed"] == 7
    assert config["run"]["shape"] == "builtin:sphere"
    # the written config reproduces the run bit for bit
    again = tmp_path / "again"
    assert main(["simulate", "--config", str(out / "config.toml"), "--no-render", "--out", str(again)]) == 0
    np.testing.assert_array_equal(load(out).vertices[...], load(again).vertices[...])


def test_simulate_mesh_file(tmp_path, mesh_file):
    out = tmp_path / "cow"
    assert main(["simulate", str(mesh_file("spot.obj")), "--steps", "2", "--no-render", "--out", str(out)]) == 0
    assert load(out).vertices.shape == (3, 2930, 3)


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["--basis", "fourier"], "no basis named 'fourier'"),
        (["--set", "covariance.alpha=2"], "has no parameter 'alpha'"),
        (["--set", "basis.max_degree=-3"], "max_degree must lie in"),
        (["--set", "nonsense"], "TABLE.KEY=VALUE"),
        (["missing.obj"], "does not exist"),
        (["builtin:cube"], "no built-in shape named 'cube'"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path, args, message):
    proc = subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "simulate", *args, "--no-render", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_debug_shows_the_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "stochshape.cli", "--debug", "simulate", "--basis", "fourier", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0 and "Traceback" in proc.stderr


#: The closed genus-0 test meshes whose thin parts crowd the conformal map beyond double precision.
CONFORMAL_REFUSES = ("human_man.obj", "scorpion.obj")


def test_simulate_conformal_on_each_closed_mesh(tmp_path, mesh_file, closed_mesh_name, capsys):
    out = tmp_path / "run"
    args = ["simulate", str(mesh_file(closed_mesh_name)), "--parameterisation", "conformal", "--steps", "2"]
    status = main([*args, "--no-render", "--out", str(out)])
    captured = capsys.readouterr()
    if closed_mesh_name in CONFORMAL_REFUSES:
        assert status == 1 and "'area-preserving' parameterisation" in captured.err and not out.exists()
        return
    assert status == 0
    faces = len(load(out).faces)
    assert f"map (conformal): 0/{faces} flipped triangles, bijective" in captured.out
    quality = json.loads((out / "quality.json").read_text())
    assert quality["n_flipped"] == 0 and quality["bijective"]


@pytest.mark.slow
def test_simulate_rejects_meshes_the_map_cannot_handle(tmp_path, mesh_file):
    holed = tmp_path / "holed.obj"
    write_obj(holed, *holed_sphere(holes=5))
    for path, message in [(mesh_file("bob.obj"), "genus 1"), (holed, "5 boundary loop")]:
        proc = subprocess.run(
            [sys.executable, "-m", "stochshape.cli", "simulate", str(path), "--parameterisation",
             "conformal", "--no-render", "--out", str(tmp_path / "x")],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 1 and message in proc.stderr and "Traceback" not in proc.stderr


def expected_rms_displacement(sim, mesh) -> float:
    """Root-mean-square over the vertices of the exact standard deviation of |v_i(1) - v_i| (Brownian motion)."""
    smap, rows = sim.map(mesh)
    gain2 = mesh.rms_radius**2 if smap.update == "additive" else np.linalg.norm(mesh.vertices - smap.centre, axis=1) ** 2
    return float(np.sqrt((3 * gain2 * (rows**2 * sim.eigenvalues[:, None]).sum(axis=0)).mean()))


def test_the_default_run_moves_every_mesh_visibly(mesh, closed_mesh_name):
    """With no options, the RMS displacement at t = 1 is 1-10 % of the bounding-box diagonal, whatever the units."""
    from stochshape import Simulator

    sims = {
        closed_mesh_name: Simulator.from_config({}),
        # genus 1: no map to the sphere is bijective, so the default refuses Bob; radial maps it with folds
        "bob.obj": Simulator.from_config({"parameterisation": {"name": "radial"}}),
    }
    for name, sim in sims.items():
        m = mesh(name)
        rms = expected_rms_displacement(sim, m)
        assert 0.01 < rms / m.diagonal < 0.10, (name, rms / m.diagonal)


def test_the_default_command_moves_a_mesh_in_any_units(mesh, tmp_path, capsys):
    m = mesh("spot.obj")
    big = tmp_path / "big.obj"
    write_obj(big, 658.0 * m.vertices, m.faces)
    assert main(["simulate", str(big), "--no-render", "--out", str(tmp_path / "run")]) == 0
    assert "fold" not in capsys.readouterr().err  # the default map, auto, takes the conformal map of Spot
    moved = load(tmp_path / "run").vertices[...]
    rms = np.sqrt(((moved[-1] - moved[0]) ** 2).sum(axis=1).mean())
    assert 0.005 < rms / (658.0 * m.diagonal) < 0.2


def test_a_run_that_inverts_a_folded_map_is_refused_unless_allowed(mesh_file, tmp_path, capsys):
    args = ["simulate", str(mesh_file("spot.obj")), "--parameterisation", "radial", "--process", "ou", "--steps", "2",
            "--no-render"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    assert one_line_error(err) == (
        "stochshape: error: the 'radial' map folds 678 of 5856 triangles, so it is not a bijection of the mesh onto "
        "the sphere, and this run encodes the mesh's shape through it; map the mesh with --parameterisation auto "
        "(the first bijective map of radial, conformal and area-preserving; area-preserving is bijective on every "
        "closed genus-0 mesh), or accept the folds with --allow-folds (allow_folds=True)"
    )
    assert not (tmp_path / "a").exists()
    assert main([*args, "--allow-folds", "--out", str(tmp_path / "b")]) == 0
    assert "stochshape: warning: the 'radial' map folds 678 of 5856 triangles" in capsys.readouterr().err


def one_line_error(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]
