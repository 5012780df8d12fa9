"""Runs on disk: one run per folder, streaming equal to the in-memory run, load, export, records, clusters."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
import warnings

import numpy as np
import pytest

from stochshape import RecordWarning, Simulator, load, run_config
from stochshape.cli import main
from stochshape.config import load_config
from stochshape.ensemble import run_paths
from stochshape.shapes import blob
from stochshape.store import ARRAYS

SMALL = ["--set", "basis.max_degree=6", "--no-render"]


def simulate(*args: str) -> int:
    return main(["simulate", *args])


def test_a_run_into_a_folder_that_holds_one_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate("--steps", "2", *SMALL, "--out", str(out)) == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert simulate("--steps", "2", *SMALL, "--out", str(out)) == 1
    assert "already holds files; choose another --out, or pass --overwrite" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_overwrite_leaves_nothing_of_the_old_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate("--steps", "2", "--set", "basis.max_degree=6", "--out", str(out)) == 0
    assert (out / "trajectory.gif").exists()
    (out / "notes.txt").write_text("the user's own file")
    assert simulate("--steps", "3", *SMALL, "--overwrite", "--out", str(out)) == 1  # not the run's own file
    assert "holds files stochshape simulate did not write (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "the user's own file" and (out / "trajectory.gif").exists()
    (out / "notes.txt").unlink()
    assert simulate("--steps", "3", *SMALL, "--overwrite", "--out", str(out)) == 0
    assert sorted(p.name for p in out.iterdir()) == [".stochshape.json", "config.toml", "quality.json",
                                                     "trajectory.zarr"]
    assert load(out).vertices.shape[0] == 4
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.") and p.name != ".run.lock"]


def test_a_bad_out_is_found_before_simulating(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert simulate("--steps", "2", *SMALL, "--out", str(target)) == 1
    assert "is a file, not a folder" in capsys.readouterr().err
    capsys.readouterr()
    assert simulate("--steps", "2", *SMALL, "--out", "/proc/stochshape-run") == 1  # not writable, even by root
    err = capsys.readouterr().err
    assert "cannot write into '/proc'" in err and ".tmp" not in err and "lock" not in err


def test_a_failed_run_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate("--set", "covariance.alpha=-1", "--covariance", "power-law", "--out", str(out)) == 1
    assert "covariance 'power-law': alpha must lie in" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock"]


def _background_run(out, *extra):
    """A run that takes minutes (many paths, summaries only, so little memory and no disk)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    args = [sys.executable, "-m", "stochshape.cli", "simulate", "--steps", "10", "--n-paths", "1000000",
            "--summary-only", *SMALL]
    return subprocess.Popen([*args, *extra, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def _wait_for_work(tmp_path, name="run", timeout=60.0):
    """Until the run has made its temporary folder (so it is simulating)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if any(p.name.startswith(f".{name}.tmp-") for p in tmp_path.iterdir()):
            return
        time.sleep(0.05)
    raise AssertionError("the run did not start")


@pytest.mark.slow
def test_two_concurrent_runs_into_one_folder_cannot_interleave(tmp_path):
    out = tmp_path / "run"
    first = _background_run(out)
    try:
        _wait_for_work(tmp_path)
        second = subprocess.run(
            [sys.executable, "-m", "stochshape.cli", "simulate", "--steps", "2", *SMALL, "--out", str(out)],
            capture_output=True, text=True,
        )
        assert second.returncode == 1
        assert "another stochshape run is writing to --out" in second.stderr
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)


def test_sigint_ends_with_one_line_and_status_130_leaving_nothing(tmp_path):
    out = tmp_path / "run"
    proc = _background_run(out)
    _wait_for_work(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["stochshape: interrupted"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock"]


class _Stop(BaseException):
    """A stand-in for the command line's stop, asked for by a signal."""


def test_a_stop_that_an_extension_swallowed_while_a_plugin_loaded_still_stops(monkeypatch):
    from stochshape import interrupts, registry

    class Swallower:  # a plugin whose compiled module turns the stop raised in it into an ImportError
        name, value, dist = "swallower", "swallower:plugin", None

        def load(self):
            interrupts.request(_Stop())
            raise ImportError("std::bad_cast")

    monkeypatch.setattr(registry.importlib.metadata, "entry_points", lambda group: [Swallower()])
    registry._installed.cache_clear()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # not reported as a broken plugin: the stop is raised
            with pytest.raises(_Stop):
                registry._installed(("a path",))
    finally:
        interrupts.clear()
        registry._installed.cache_clear()


def test_a_stop_asked_for_is_raised_by_the_next_batch_of_work():
    from stochshape import interrupts

    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 2}})
    traj = sim.run(*blob(2), steps=2)
    expected = traj.frames(0, 3)
    interrupts.request(_Stop())
    try:
        with pytest.raises(_Stop):
            traj.frames(0, 3)
        with pytest.raises(_Stop):
            run_paths(sim.prepare(*blob(2), steps=2, n_paths=4), n_paths=4, summary_only=True, memory=2**28,
                      progress=False)
    finally:
        interrupts.clear()
    np.testing.assert_array_equal(traj.frames(0, 3), expected)


def test_the_leftovers_of_a_killed_run_are_removed_by_the_next(tmp_path):
    out = tmp_path / "run"
    proc = _background_run(out)
    _wait_for_work(tmp_path)
    proc.kill()
    proc.communicate(timeout=60)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".run.tmp-")]  # what SIGKILL leaves
    assert simulate("--steps", "2", *SMALL, "--out", str(out)) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock", "run"]


def test_the_record_holds_versions_plugins_and_the_mesh_checksum(tmp_path, mesh_file, capsys):
    import stochshape
    from stochshape.meshio import load_mesh

    mesh = tmp_path / "cow.obj"
    mesh.write_bytes(mesh_file("spot.obj").read_bytes())
    out = tmp_path / "run"
    assert simulate(str(mesh), "--steps", "2", *SMALL, "--out", str(out)) == 0
    record = tomllib.loads((out / "config.toml").read_text())["record"]
    assert record["stochshape"] == stochshape.__version__
    assert record["mesh_sha256"] == load_mesh(mesh).sha256 and record["mesh"] == str(mesh)
    assert record["plugins"]["basis.spherical-harmonics"] == f"'harmonics' (package stochshape {stochshape.__version__})"
    with open(mesh, "a") as fh:
        fh.write("# changed\n")
    with pytest.warns(RecordWarning, match=r"the mesh file .*cow.obj changed since the run was recorded"):
        run_config(load_config(out / "config.toml"))


def test_version_flag():
    out = subprocess.run([sys.executable, "-m", "stochshape.cli", "--version"], capture_output=True, text=True)
    import stochshape

    assert out.returncode == 0 and out.stdout.strip() == f"stochshape {stochshape.__version__}"


# -- streaming -------------------------------------------------------------------------------------

OU = {
    "basis": {"name": "spherical-harmonics", "max_degree": 6},
    "process": {"name": "ou", "theta": 2.0, "mean": "sphere"},
    "run": {"shape": "builtin:blob", "steps": 40, "seed": 3, "n_paths": 5},
}


def test_a_streamed_run_equals_the_in_memory_run_bit_for_bit(tmp_path):
    from stochshape.config import write_config

    write_config(tmp_path / "ou.toml", OU)
    for memory in ("64M", "2G"):  # different blocks of paths, the same bits
        assert simulate("--config", str(tmp_path / "ou.toml"), "--no-render", "--memory", memory,
                        "--out", str(tmp_path / memory)) == 0
    memory_run = run_config(OU)
    for memory in ("64M", "2G"):
        run = load(tmp_path / memory)
        assert np.array_equal(run.vertices[...], memory_run.vertices)
        assert np.array_equal(run.coefficients[...], memory_run.coefficients)
        assert np.array_equal(run.paths[2], memory_run.paths[2])


def test_simulate_and_trajectory_save_write_one_layout_and_one_record(tmp_path):
    """The command line and the Python API store a run through one path: the same arrays, attributes and record."""
    import zarr

    from stochshape.config import write_config

    write_config(tmp_path / "ou.toml", OU)
    assert simulate("--config", str(tmp_path / "ou.toml"), "--no-render", "--out", str(tmp_path / "cli")) == 0
    run_config(OU).save(tmp_path / "api")
    cli, api = (zarr.open_group(tmp_path / name / ARRAYS, mode="r") for name in ("cli", "api"))
    assert sorted(cli.array_keys()) == sorted(api.array_keys())
    for name in cli.array_keys():
        assert cli[name].chunks == api[name].chunks and np.array_equal(cli[name][...], api[name][...]), name
    assert dict(cli.attrs) == dict(api.attrs)
    records = [tomllib.loads((tmp_path / name / "config.toml").read_text()) for name in ("cli", "api")]
    for r in records:
        r["record"].pop("created")
    assert records[0] == records[1]


def test_load_reads_frames_without_the_rest(tmp_path):
    out = tmp_path / "run"
    assert simulate("--steps", "30", "--n-paths", "3", *SMALL, "--out", str(out)) == 0
    run = load(out)
    assert run.n_paths == 3 and run.vertices.shape == (3, 31, 2562, 3)
    whole = run.vertices[...]
    np.testing.assert_array_equal(run.frame(7, path=2), whole[2, 7])
    mesh = run.mesh(30, path=1)
    np.testing.assert_array_equal(mesh.vertices, whole[1, 30])
    np.testing.assert_array_equal(mesh.faces, run.faces)
    assert run.config["run"]["n_paths"] == 3 and run.times[-1] == 1.0
    with pytest.raises(Exception, match="say which with path="):
        run.frame(0)


def test_first_path_continues_an_ensemble(tmp_path):
    common = ["--steps", "5", *SMALL]
    assert simulate(*common, "--n-paths", "6", "--out", str(tmp_path / "all")) == 0
    assert simulate(*common, "--n-paths", "2", "--first-path", "4", "--out", str(tmp_path / "tail")) == 0
    np.testing.assert_array_equal(load(tmp_path / "tail").vertices[...], load(tmp_path / "all").vertices[4:])


def test_a_run_too_large_for_the_budget_or_the_disk_is_refused_up_front(tmp_path, capsys):
    out = tmp_path / "run"
    assert simulate("--set", "basis.max_degree=40", "--memory", "1M", "--out", str(out)) == 1
    err = capsys.readouterr().err
    assert "needs" in err and "more than the budget of 1.0 MiB; raise --memory" in err and not out.exists()
    assert simulate("--steps", "100000000", "--out", str(out)) == 1
    assert "take fewer" in capsys.readouterr().err and not out.exists()


def test_float32_synthesis_is_within_its_documented_error():
    sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 15}})
    v, f = blob()
    exact = sim.run(v, f, steps=20, seed=1).vertices
    fast = sim.run(v, f, steps=20, seed=1, precision="float32").vertices
    assert fast.dtype == np.float32
    err = np.abs(fast - exact).max() / np.linalg.norm(np.ptp(v, axis=0))
    assert 0 < err < 1e-6, err  # single precision: about 1e-7 of the shape's size


def test_summaries_are_the_mean_and_variance_of_the_paths(tmp_path):
    out = tmp_path / "sum"
    assert simulate("--steps", "4", "--n-paths", "40", *SMALL, "--summary-only", "--out", str(out)) == 0
    assert not (out / "trajectory.zarr").exists()
    summary = load(out).summary
    paths = run_config({**load_config({}), "basis": {"name": "spherical-harmonics", "max_degree": 6},
                        "run": {"steps": 4, "n_paths": 40, "seed": 0}})
    v = paths.vertices
    np.testing.assert_allclose(summary["mean"], v.mean(axis=0), rtol=0, atol=1e-13)
    np.testing.assert_allclose(summary["variance"], v.var(axis=0, ddof=1), rtol=1e-10, atol=1e-18)
    levels = np.asarray(paths.basis_rows.shape[0] and Simulator.from_config(paths.config).basis.levels)
    energy = np.zeros((5, 7))
    np.add.at(energy.T, levels, (paths.increments**2).sum(axis=(0, 3)).T)
    np.testing.assert_allclose(summary["level_energy"], energy / 40, rtol=1e-12)
    assert int(summary["n_paths"]) == 40


# -- mesh sequences ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["ply", "obj", "vtk"])
def test_export_writes_one_mesh_per_frame_with_its_time(tmp_path, fmt):
    import trimesh

    out = tmp_path / "run"
    assert simulate("--steps", "3", *SMALL, "--out", str(out)) == 0
    assert main(["export", str(out), "--format", fmt]) == 0
    run = load(out)
    folder = out / f"meshes-{fmt}"
    rows = (folder / "frames.csv").read_text().splitlines()
    assert rows[0] == "frame,time,file" and len(rows) == 5
    for i, row in enumerate(rows[1:]):
        _, t, name = row.split(",")
        assert float(t) == run.times[i]
        if fmt == "vtk":
            import meshio

            mesh = meshio.read(folder / name)
            vertices, faces = mesh.points, mesh.cells_dict["triangle"]
        else:
            mesh = trimesh.load(folder / name, process=False)
            vertices, faces = mesh.vertices, mesh.faces
        np.testing.assert_array_equal(vertices, run.frame(i))
        np.testing.assert_array_equal(faces, run.faces)
    if fmt == "vtk":
        assert (folder / "series.pvd").read_text().count("<DataSet timestep=") == 4
    else:
        assert f"time {float(run.times[2])!r}" in (folder / rows[3].split(",")[2]).read_bytes()[:300].decode("latin-1")


def test_simulate_can_export_as_it_runs(tmp_path):
    out = tmp_path / "run"
    assert simulate("--steps", "2", *SMALL, "--export", "obj", "--out", str(out)) == 0
    assert len(list((out / "meshes-obj").glob("frame_*.obj"))) == 3


# -- clusters ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        client = distributed.Client(local)
    yield client
    client.close()
    local.close()


@pytest.mark.slow
def test_paths_on_a_cluster_equal_the_same_paths_in_process(tmp_path, cluster):
    config = {**OU, "parameterisation": {"name": "radial"}}
    sim = Simulator.from_config(config)
    prepared = sim.prepare(*blob(subdivisions=3), steps=12, seed=5, n_paths=6, hold_basis=False)
    from stochshape.store import ARRAYS, create_store

    stores = []
    for name, client in (("here", None), ("there", cluster)):
        create_store(tmp_path / name, n_paths=6, times=prepared.times, faces=prepared.mesh.faces,
                     start=prepared.mesh.vertices, points=prepared.map.points, origin=prepared.x0,
                     frame_block=prepared.layout.frame_block, vertex_block=prepared.layout.vertex_block)
        run_paths(prepared, n_paths=6, store=tmp_path / name / ARRAYS, client=client)
        import zarr

        stores.append(zarr.open_group(tmp_path / name / ARRAYS, mode="r"))
    np.testing.assert_array_equal(stores[0]["vertices"][...], stores[1]["vertices"][...])
    np.testing.assert_array_equal(stores[0]["coefficients"][...], stores[1]["coefficients"][...])
    here = run_paths(prepared, n_paths=6, summary_only=True)
    there = run_paths(prepared, n_paths=6, summary_only=True, client=cluster)
    for key, value in here.arrays(prepared.mesh.vertices).items():
        np.testing.assert_allclose(there.arrays(prepared.mesh.vertices)[key], value, rtol=1e-12, atol=0)


@pytest.mark.slow
def test_the_cli_starts_its_own_cluster(tmp_path):
    common = ["--steps", "4", "--n-paths", "4", *SMALL]
    assert simulate(*common, "--out", str(tmp_path / "here")) == 0
    assert simulate(*common, "--workers", "2", "--out", str(tmp_path / "there")) == 0
    np.testing.assert_array_equal(load(tmp_path / "here").vertices[...], load(tmp_path / "there").vertices[...])


# -- fitting a run ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_fit_a_run(tmp_path, capsys):
    import json

    out = tmp_path / "run"
    config = ["--process", "ou", "--set", "process.theta=2.0", "--set", "process.mean='start'", "--covariance",
              "power-law", "--set", "covariance.alpha=3.0", "--set", "covariance.scale=0.01"]
    assert simulate("--steps", "200", "--t-end", "4", "--n-paths", "2", "--set", "basis.max_degree=4",
                    "--no-render", *config, "--out", str(out)) == 0
    assert main(["fit", str(out), "--process", "ou", "--out", str(tmp_path / "fit")]) == 0
    result = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert set(result["params"]) == {"process.theta", "covariance.alpha", "covariance.scale"}
    for key, truth in {"process.theta": 2.0, "covariance.alpha": 3.0, "covariance.scale": 0.01}.items():
        assert abs(result["params"][key] - truth) < 5 * result["stderr"][key], (key, result["params"][key])
    assert {"loglik", "aic", "bic"} <= set(result)
    assert "fitted ou: process.theta = " in capsys.readouterr().out


@pytest.mark.slow
def test_fit_a_folder_of_meshes(tmp_path, capsys):
    import json

    from stochshape.config import write_config

    config = {
        "basis": {"name": "spherical-harmonics", "max_degree": 4},
        "covariance": {"name": "power-law", "alpha": 3.0, "scale": 0.01},
        "process": {"name": "brownian"},
    }
    write_config(tmp_path / "model.toml", config)
    out = tmp_path / "run"
    assert simulate("--config", str(tmp_path / "model.toml"), "--steps", "60", "--no-render", "--export", "obj",
                    "--out", str(out)) == 0
    assert main(["fit", str(out / "meshes-obj"), "--process", "brownian", "--config", str(tmp_path / "model.toml"),
                 "--out", str(tmp_path / "fit")]) == 0
    result = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert abs(result["params"]["covariance.alpha"] - 3.0) < 5 * result["stderr"]["covariance.alpha"]
    assert main(["fit", str(tmp_path), "--out", str(tmp_path / "no")]) == 1
    assert "is neither a run folder (config.toml) nor a folder of meshes listed in frames.csv" in capsys.readouterr().err
