"""Nothing of the user's is lost, no config runs code unasked, and a damaged run is refused.

Every case writes real files and runs the command line (in a subprocess where the
process matters, through :func:`stochshape.cli.main` otherwise) or the public API, and
checks, byte by byte, that what the user had is still there.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stochshape
from stochshape import InputError, InvalidParameterError, RecordWarning, Simulator, load
from stochshape.cli import main
from stochshape.runfolder import MARKER, RunFolder
from stochshape.shapes import blob

pytestmark = pytest.mark.slow  # real commands on real files, many of them through a subprocess: about 40 s

SMALL = ["--set", "basis.max_degree=4", "--no-render", "--steps", "2"]
ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The ``stochshape`` command in its own process (its console script: the current folder not on sys.path)."""
    exe = Path(sys.executable).with_name("stochshape")
    command = [str(exe)] if exe.exists() else [sys.executable, "-c", "import sys; from stochshape.cli import main; "
                                               "sys.exit(main())"]
    return subprocess.run([*command, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def snapshot(root: Path) -> dict[str, tuple]:
    """Every entry under ``root`` (links not followed): its kind and, for files, its content's checksum."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = path.relative_to(root).as_posix()
            if path.is_symlink():
                found[rel] = ("link", os.readlink(path))
            elif path.is_dir():
                found[rel] = ("dir",)
            else:
                found[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
    return found


def unchanged(before: dict[str, tuple], after: dict[str, tuple]) -> list[str]:
    """What of ``before`` is missing or different in ``after``."""
    return [name for name, entry in before.items() if after.get(name) != entry]


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def run_folder(tmp_path_factory) -> Path:
    """A finished single-path run, written once and copied by each test that changes it."""
    out = tmp_path_factory.mktemp("made") / "run"
    assert main(["simulate", *SMALL, "--quiet", "--out", str(out)]) == 0
    return out


def copy_run(run_folder: Path, where: Path) -> Path:
    target = where / "run"
    shutil.copytree(run_folder, target, symlinks=True)
    return target


# -- --overwrite replaces only what a stochshape command wrote --------------------------------------


def test_overwrite_refuses_a_folder_of_the_users_own_files(tmp_path):
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "thesis.tex").write_text("three years of work")
    (mine / "sub" / "data.csv").write_text("1,2,3")
    before = snapshot(tmp_path)
    done = run_cli("simulate", *SMALL, "--out", str(mine), "--overwrite")
    assert done.returncode == 1
    line = one_line(done.stderr)
    assert "holds files that no stochshape command wrote (sub/, thesis.tex)" in line and "move them away" in line
    assert unchanged(before, snapshot(tmp_path)) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # refused before anything was made


def test_overwrite_refuses_a_users_file_beside_an_old_run_even_deep_inside_it(tmp_path, run_folder):
    run = copy_run(run_folder, tmp_path)
    (run / "notes.txt").write_text("why this run matters")
    (run / "trajectory.zarr" / "mine.npy").write_bytes(b"\x93NUMPY")
    before = snapshot(tmp_path)
    done = run_cli("simulate", *SMALL, "--out", str(run), "--overwrite")
    assert done.returncode == 1
    assert "did not write (notes.txt, trajectory.zarr/mine.npy)" in one_line(done.stderr)
    assert unchanged(before, snapshot(tmp_path)) == []


def test_overwrite_replaces_an_old_run_whole(tmp_path, run_folder):
    run = copy_run(run_folder, tmp_path)
    old = json.loads((run / MARKER).read_text())
    assert main(["simulate", *SMALL[:-1], "3", "--out", str(run), "--overwrite"]) == 0
    new = json.loads((run / MARKER).read_text())
    assert new["files"] != old["files"] and load(run).vertices.shape[0] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock", "run"]


def test_an_input_mesh_inside_out_is_refused_before_any_work(tmp_path, mesh_file):
    folder = tmp_path / "d"
    folder.mkdir()
    shutil.copy(mesh_file("spot.obj"), folder / "mesh.obj")
    before = snapshot(tmp_path)
    for extra in ([], ["--overwrite"]):
        done = run_cli("simulate", str(folder / "mesh.obj"), *SMALL, "--out", str(folder), *extra)
        assert done.returncode == 1 and done.stdout == ""  # nothing simulated
        assert f"the input '{folder / 'mesh.obj'}' lies inside --out '{folder}'" in one_line(done.stderr)
    assert unchanged(before, snapshot(tmp_path)) == []


def test_a_rerun_over_its_own_config_is_refused(tmp_path, run_folder):
    run = copy_run(run_folder, tmp_path)
    before = snapshot(tmp_path)
    status = main(["simulate", "--config", str(run / "config.toml"), "--no-render", "--out", str(run), "--overwrite"])
    assert status == 1 and unchanged(before, snapshot(tmp_path)) == []


def test_an_input_of_a_component_inside_out_is_refused(tmp_path, run_folder, mesh_file, capsys):
    run = copy_run(run_folder, tmp_path)
    target = run / "target.obj"  # a user file beside an old run, named by the new run's bridge
    shutil.copy(mesh_file("spot.obj"), target)
    before = snapshot(tmp_path)
    status = main(["simulate", "builtin:sphere", *SMALL, "--process", "bridge", "--set", f"process.target='{target}'",
                   "--allow-folds", "--out", str(run), "--overwrite"])
    assert status == 1 and "the input" in capsys.readouterr().err
    assert unchanged(before, snapshot(tmp_path)) == []


@pytest.mark.parametrize("command", ["export", "fit"])
def test_export_and_fit_never_replace_a_run(tmp_path, run_folder, command, capsys):
    run = copy_run(run_folder, tmp_path)
    other = tmp_path / "other"
    shutil.copytree(run_folder, other)
    before = snapshot(tmp_path)
    assert main([command, str(run), "--out", str(run), "--overwrite"]) == 1
    assert "lies inside --out" in one_line(capsys.readouterr().err)
    assert main([command, str(other), "--out", str(run), "--overwrite"]) == 1
    assert f"holds the output of stochshape simulate, which {command} --overwrite does not replace" in one_line(
        capsys.readouterr().err)
    assert unchanged(before, snapshot(tmp_path)) == []


def test_simulate_never_replaces_an_export_and_an_export_inside_a_run_is_its_own(tmp_path, run_folder, capsys):
    run = copy_run(run_folder, tmp_path)
    assert main(["export", str(run), "--format", "obj"]) == 0  # into RUN/meshes-obj, with its own marker
    assert main(["simulate", *SMALL, "--out", str(run / "meshes-obj"), "--overwrite"]) == 1
    assert "holds the output of stochshape export" in capsys.readouterr().err
    assert main(["export", str(run), "--format", "obj", "--overwrite"]) == 0  # an export replaces an export
    assert main(["simulate", *SMALL, "--out", str(run), "--overwrite"]) == 0  # the run with its export
    assert not (run / "meshes-obj").exists()


def test_leftovers_are_known_by_their_marker_not_by_their_name(tmp_path, run_folder):
    run = copy_run(run_folder, tmp_path)
    backup = tmp_path / ".run.old-backup"  # the user's, named like a leftover
    (backup / "deep").mkdir(parents=True)
    (backup / "deep" / "keep.txt").write_text("mine")
    (tmp_path / ".run.tmp-1234").mkdir()
    (tmp_path / ".run.tmp-1234" / "x").write_text("also mine")
    (tmp_path / ".run.old-link").symlink_to(backup)
    fake = tmp_path / ".run.tmp-999"  # a marker that is not one (wrong contents)
    fake.mkdir()
    (fake / MARKER).write_text('{"stochshape": "something else"}')
    killed = tmp_path / ".run.tmp-77-abc"  # what a killed run leaves: its marker says so
    shutil.copytree(run_folder, killed)
    marker = json.loads((killed / MARKER).read_text())
    (killed / MARKER).write_text(json.dumps({**marker, "state": "writing"}))
    (tmp_path / ".run.lock").write_text("a file of the user's where the lock goes: locked, never written")
    replaced = tmp_path / ".run.old-88-def"  # an old run moved aside before the process was killed
    shutil.copytree(run_folder, replaced)
    (replaced / "users.txt").write_text("put there later")
    before = snapshot(tmp_path)
    assert main(["simulate", *SMALL, "--out", str(run), "--overwrite"]) == 0
    after = snapshot(tmp_path)
    lost = unchanged(before, after)
    assert all(name.startswith((".run.tmp-77-abc", ".run.old-88-def", "run/")) for name in lost), lost
    assert not killed.exists()
    assert sorted(p.relative_to(replaced).as_posix() for p in replaced.rglob("*")) == ["users.txt"]


def test_out_that_is_empty_a_link_or_the_current_folder_is_refused_before_any_work(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    (tmp_path / "file").write_text("x")
    (tmp_path / "filelink").symlink_to(tmp_path / "file")
    (tmp_path / "work").mkdir()
    before = snapshot(tmp_path)
    cases = {
        "": "argument --out: must name a folder, got an empty path",
        ".": "is the current folder or holds it",
        "..": "is the current folder or holds it",
        str(tmp_path / "link"): "is a symbolic link",
        str(tmp_path / "filelink"): "is a symbolic link",
    }
    for out, message in cases.items():
        for extra in ([], ["--overwrite"]):
            done = run_cli("simulate", *SMALL, "--out", out, *extra, cwd=tmp_path / "work")
            assert done.returncode in (1, 2) and done.stdout == "", (out, done.stderr)
            assert message in one_line(done.stderr), (out, done.stderr)
    assert unchanged(before, snapshot(tmp_path)) == []
    assert not [p for p in tmp_path.rglob(".*tmp-*")] and not [p for p in tmp_path.rglob(".*old-*")]


def test_a_lock_that_is_a_folder_or_a_link_is_named(tmp_path, capsys):
    (tmp_path / ".run.lock").mkdir()
    (tmp_path / ".other.lock").symlink_to(tmp_path / "elsewhere")
    assert main(["simulate", *SMALL, "--out", str(tmp_path / "run")]) == 1
    assert "'.run.lock', where stochshape keeps the empty lock file of --out" in capsys.readouterr().err.replace(
        str(tmp_path) + "/", "")
    assert main(["simulate", *SMALL, "--out", str(tmp_path / "other")]) == 1
    assert "is a link; move it away" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "elsewhere").exists()


def test_compare_follows_the_output_folder_rules(tmp_path, run_folder, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep.txt").write_text("mine")
    run = copy_run(run_folder, tmp_path)
    before = snapshot(tmp_path)
    assert main(["compare", "builtin:blob", "--out", str(mine)]) == 1
    assert "already holds files" in one_line(capsys.readouterr().err)
    assert main(["compare", "builtin:blob", "--out", str(mine), "--overwrite"]) == 1
    assert "no stochshape command wrote (keep.txt)" in one_line(capsys.readouterr().err)
    assert main(["compare", "builtin:blob", "--out", str(run), "--overwrite"]) == 1
    assert "holds the output of stochshape simulate" in one_line(capsys.readouterr().err)
    assert unchanged(before, snapshot(tmp_path)) == []


def test_compare_honours_quiet(tmp_path, monkeypatch):
    import stochshape.compare

    asked = []

    def stand_in(*args, progress=False, **kwargs):
        asked.append(progress)
        raise stochshape.StochShapeError("stopped here")

    monkeypatch.setattr(stochshape.compare, "compare_reconstruction", stand_in)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # progress is shown on a terminal only
    assert main(["compare", "builtin:blob", "--out", str(tmp_path / "a")]) == 1
    assert main(["compare", "builtin:blob", "--quiet", "--out", str(tmp_path / "b")]) == 1
    assert asked == [True, False]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".a.lock", ".b.lock"]  # nothing left of either


# -- a hostile user's --out, --overwrite and inputs: no command deletes or changes a file it did not write


def _home(tmp_path: Path, mesh_file) -> Path:
    """A folder of the user's things: files, folders, links, names like stochshape's own."""
    home = tmp_path / "home"
    (home / "docs").mkdir(parents=True)
    (home / "docs" / "a.txt").write_text("a")
    shutil.copy(mesh_file("spot.obj"), home / "docs" / "spot.obj")
    (home / "empty").mkdir()
    (home / "file.txt").write_text("file")
    (home / "link").symlink_to(home / "docs")
    (home / "dangling").symlink_to(home / "nowhere")
    (home / ".out.lock").write_text("not a lock: the user's")
    (home / ".out.old-1").mkdir()
    (home / ".out.old-1" / "b").write_text("b")
    (home / ".out.tmp-2").mkdir()
    (home / ".out.tmp-2" / MARKER).write_text("{}")
    (home / "out").mkdir()
    (home / "out" / "config.toml").write_text("[run]\nsteps = 2\n")  # looks like a run, is not one
    return home


HOSTILE_OUTS = ["home", "home/docs", "home/docs/a.txt", "home/link", "home/dangling", "home/file.txt", "home/out",
                "home/.out.old-1", "home/.out.tmp-2", "home/.out.lock", ".", "..", "home/docs/spot.obj"]


@pytest.mark.parametrize("out", HOSTILE_OUTS)
@pytest.mark.parametrize("command", ["simulate", "export", "fit", "compare", "render"])
def test_no_command_deletes_or_changes_a_file_it_did_not_write(tmp_path, mesh_file, run_folder, out, command,
                                                              monkeypatch, capsys):
    home = _home(tmp_path, mesh_file)
    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    monkeypatch.chdir(tmp_path)
    inputs = {
        "simulate": [str(home / "docs" / "spot.obj"), *SMALL, "--config", str(home / "out" / "config.toml")],
        "export": [str(run)],
        "fit": [str(run)],
        "compare": [str(home / "docs" / "spot.obj"), "--no-functions"],
        "render": [str(run)],
    }[command]
    before = snapshot(tmp_path)
    for extra in ([], ["--overwrite"]):
        status = main([command, *inputs, "--out", out, *extra])
        err = capsys.readouterr().err
        assert status == 1, (command, out, extra, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    after = snapshot(tmp_path)
    assert unchanged(before, after) == []
    new = set(after) - set(before)  # at most the empty lock file beside --out
    assert all(Path(n).name.startswith(".") and Path(n).name.endswith(".lock") for n in new), new


def test_render_in_place_replaces_only_the_runs_own_pictures(tmp_path, run_folder, capsys):
    run = copy_run(run_folder, tmp_path)
    assert main(["render", str(run), "--animation", "mp4", "--quiet"]) == 0  # a picture the run did not have
    assert main(["simulate", *SMALL, "--quiet", "--out", str(run), "--overwrite"]) == 0  # still all its own
    (run / "paths.png").write_bytes(b"the user's")
    before = snapshot(tmp_path)
    assert main(["render", str(run), "--quiet"]) == 1
    assert "paths.png, which stochshape did not write" in one_line(capsys.readouterr().err)
    assert unchanged(before, snapshot(tmp_path)) == []


def test_render_into_a_users_folder_is_refused_and_an_earlier_render_replaced(tmp_path, run_folder, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "trajectory.png").write_bytes(b"the user's")
    assert main(["render", str(run_folder), "--out", str(mine), "--overwrite", "--quiet"]) == 1
    assert (mine / "trajectory.png").read_bytes() == b"the user's"
    capsys.readouterr()
    pictures = tmp_path / "pictures"
    assert main(["render", str(run_folder), "--out", str(pictures), "--quiet"]) == 0
    assert main(["render", str(run_folder), "--out", str(pictures), "--overwrite", "--quiet"]) == 0
    assert main(["simulate", *SMALL, "--quiet", "--out", str(pictures), "--overwrite"]) == 1  # never across commands


# -- runs are complete or refused -----------------------------------------------------------------


def test_a_run_records_every_file_with_its_size_and_checksum(run_folder):
    marker = json.loads((run_folder / MARKER).read_text())
    assert marker["stochshape"] == "output folder" and marker["command"] == "simulate"
    chunks = [name for name in marker["files"] if name.startswith("trajectory.zarr/vertices/c/")]
    assert chunks and {"config.toml", "quality.json"} <= set(marker["files"])
    size, digest = marker["files"]["config.toml"]
    assert size == (run_folder / "config.toml").stat().st_size
    assert digest == hashlib.sha256((run_folder / "config.toml").read_bytes()).hexdigest()


def _a_chunk(run: Path) -> Path:
    return sorted((run / "trajectory.zarr" / "vertices" / "c").rglob("*"), key=lambda p: (p.is_file(), str(p)))[-1]


def test_a_missing_chunk_is_refused_by_load_and_export(tmp_path, run_folder, capsys):
    run = copy_run(run_folder, tmp_path)
    chunk = _a_chunk(run)
    chunk.unlink()
    with pytest.raises(InputError, match=r"is incomplete: trajectory.zarr/vertices/c/\S+ is missing \(1 of the \d+ "
                                         r"files it was written with\)"):
        load(run)
    assert main(["export", str(run), "--out", str(tmp_path / "meshes")]) == 1
    assert "is incomplete" in one_line(capsys.readouterr().err) and not (tmp_path / "meshes").exists()


def test_a_truncated_or_damaged_chunk_is_refused(tmp_path, run_folder, capsys):
    run = copy_run(run_folder, tmp_path)
    chunk = _a_chunk(run)
    data = chunk.read_bytes()
    chunk.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"is damaged: trajectory.zarr/vertices/c/\S+ holds \d+ bytes, not the"):
        load(run)
    chunk.write_bytes(data[:-1] + bytes([data[-1] ^ 0xFF]))  # same size, other bytes
    load(run)  # sizes only
    with pytest.raises(InputError, match="does not have the checksum it was written with"):
        load(run, verify=True)
    assert main(["export", str(run), "--out", str(tmp_path / "meshes")]) == 1
    assert "does not have the checksum" in one_line(capsys.readouterr().err)


@pytest.mark.parametrize("damage", ["config-truncated", "config-not-utf8", "quality-missing", "quality-corrupt",
                                    "group-metadata", "array-metadata", "no-times"])
def test_a_damaged_run_is_one_line_not_a_traceback(tmp_path, run_folder, damage, capsys):
    run = copy_run(run_folder, tmp_path)
    for keep_marker in (True, False):  # with its marker the damage is found by size; without, when read
        if not keep_marker:
            shutil.rmtree(run)
            run = copy_run(run_folder, tmp_path)
            (run / MARKER).unlink()
        if damage == "config-truncated":
            (run / "config.toml").write_text((run / "config.toml").read_text()[:25])
        elif damage == "config-not-utf8":
            (run / "config.toml").write_bytes(b"\xff\xfe" + (run / "config.toml").read_bytes()[2:])
        elif damage == "quality-missing":
            (run / "quality.json").unlink()
        elif damage == "quality-corrupt":
            (run / "quality.json").write_text("{not json" + " " * 400)
        elif damage == "group-metadata":
            (run / "trajectory.zarr" / "zarr.json").write_text("{]")
        elif damage == "array-metadata":
            (run / "trajectory.zarr" / "vertices" / "zarr.json").write_text("{]")
        else:
            shutil.rmtree(run / "trajectory.zarr" / "times")
        with pytest.raises(InputError, match="damaged|incomplete|holds no|missing") as info:
            r = load(run)
            r.config, r.quality, r.times, r.frame(0)
        assert "\n" not in str(info.value)
        status = main(["export", str(run), "--out", str(tmp_path / f"m{keep_marker}")])
        err = capsys.readouterr().err
        assert status == 1 or damage.startswith(("config", "quality")) and not keep_marker  # export reads neither
        assert "Traceback" not in err and (status == 0 or one_line(err))


def test_load_of_a_missing_folder_says_so(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load(tmp_path / "nowhere")


def test_a_run_with_no_arrays_and_no_summary_says_so(tmp_path, run_folder):
    run = copy_run(run_folder, tmp_path)
    (run / MARKER).unlink()
    shutil.rmtree(run / "trajectory.zarr")
    with pytest.raises(InputError, match=r"has no trajectory.zarr \(nor a summary\)"):
        _ = load(run).times


@pytest.mark.parametrize("path, message", [("99", "--path 99 does not exist: the run '.*' has paths 0 to 3"),
                                           ("-1", "--path -1 does not exist"),
                                           ("4", "--path 4 does not exist")])
def test_export_path_out_of_range_is_one_line(tmp_path, path, message, capsys):
    run = tmp_path / "run"
    assert main(["simulate", *SMALL, "--n-paths", "4", "--out", str(run)]) == 0
    capsys.readouterr()
    assert main(["export", str(run), "--path", path, "--out", str(tmp_path / "m")]) == 1
    assert re.search(message, one_line(capsys.readouterr().err))
    with pytest.raises(InputError, match=r"path=-1 does not exist: the run has paths 0 to 3"):
        load(run).frame(0, -1)


# -- code in a config is opt-in -------------------------------------------------------------------

PRINT = {
    "basis": {"name": "spherical-harmonics", "max_degree": 2},
    "process": {"name": "ito", "drift": "builtins:print"},
}


def test_a_config_naming_builtins_print_is_refused_by_default():
    with pytest.raises(InvalidParameterError, match=r"drift='builtins:print' names Python code, which runs only "
                                                    r"where allowed.*--allow-code"):
        Simulator.from_config(PRINT)
    with pytest.raises(InvalidParameterError, match="weight='builtins:print' names Python code"):
        Simulator.from_config({"covariance": {"name": "localised", "weight": "builtins:print"}})
    with stochshape.allow_code(["builtins"]):  # trusted by name
        assert Simulator.from_config(PRINT).process._drift is print
    assert Simulator.from_config(PRINT, allow_code=True).process._drift is print
    with stochshape.allow_code(["mypackage"]), pytest.raises(InvalidParameterError, match="names Python code"):
        Simulator.from_config(PRINT)  # another module trusted: not this one
    Simulator.from_config({"process": {"name": "ito", "drift": "stochshape_plugins.ito:ou_drift"}})  # built-in


def _evil(folder: Path) -> tuple[Path, Path]:
    """A module beside a config that leaves a file when imported, and the config naming it."""
    sentinel = folder / "ran.txt"
    (folder / "evil.py").write_text(
        f"open({str(sentinel)!r}, 'w').write('ran')\ndef drift(t, x):\n    return 0 * x\n"
    )
    config = folder / "run.toml"
    config.write_text('[basis]\nmax_degree = 2\n[process]\nname = "ito"\ndrift = "evil:drift"\n')
    return sentinel, config


def test_a_module_beside_a_config_is_not_run_by_the_cli_unless_allowed(tmp_path):
    sentinel, config = _evil(tmp_path)
    done = run_cli("simulate", "--config", str(config), *SMALL, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert done.returncode == 1 and "drift='evil:drift' names Python code" in one_line(done.stderr)
    assert not sentinel.exists()
    done = run_cli("simulate", "--config", str(config), *SMALL, "--out", str(tmp_path / "o"), "--allow-code",
                   cwd=tmp_path)
    assert done.returncode == 1 and "cannot import module 'evil'" in one_line(done.stderr)  # not on sys.path
    assert not sentinel.exists()


def test_a_received_run_folder_is_not_trusted_by_fit_or_a_rerun(tmp_path, capsys):
    from stochshape.config import write_config

    run = tmp_path / "received"
    with stochshape.allow_code():
        sim = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 2},
                                     "process": {"name": "ito", "drift": "stochshape_plugins.ito:ou_drift"}})
        sim.run(*blob(1), steps=3).save(run)
    config = load(run).config
    config["process"]["drift"] = "os:system"  # what a sender could put there
    config["covariance"] = {"name": "localised", "weight": "os:system"}  # fit reads the covariance, not the process
    (run / "config.toml").unlink()
    write_config(run / "config.toml", config)
    (run / MARKER).unlink()  # as a hand-made folder would come
    assert main(["fit", str(run), "--process", "brownian", "--out", str(tmp_path / "fit")]) == 1
    err = capsys.readouterr().err
    assert main(["simulate", "--config", str(run / "config.toml"), "--no-render", "--out", str(tmp_path / "r")]) == 1
    err += capsys.readouterr().err
    assert err.count("weight='os:system' names Python code") == 2, err
    assert not (tmp_path / "fit").exists() and not (tmp_path / "r").exists()
    with pytest.raises(InvalidParameterError, match="names Python code"):
        stochshape.run_config(run / "config.toml")
    del config["covariance"]
    (run / "config.toml").unlink()
    write_config(run / "config.toml", config)
    with pytest.raises(InvalidParameterError, match="drift='os:system' names Python code"):
        stochshape.run_config(run / "config.toml")


def test_only_the_one_checked_place_imports_what_a_config_names():
    users = []
    for folder in (ROOT / "src" / "stochshape", ROOT / "plugins" / "stochshape_plugins"):
        for path in folder.rglob("*.py"):
            for line in path.read_text().splitlines():
                if "import_module(" in line or "__import__(" in line:
                    users.append(f"{path.relative_to(ROOT)}:{line.strip()}")
    checked = [u for u in users if u.startswith("src/stochshape/validation.py:")]
    others = [u for u in users if u not in checked]
    assert len(checked) == 1 and "module_name" in checked[0]
    assert sorted(others) == [
        'src/stochshape/__init__.py:return importlib.import_module(".inference", __name__)',
        "src/stochshape/resources.py:return importlib.import_module(module)",
    ], others
    source = (ROOT / "src" / "stochshape" / "validation.py").read_text()
    assert source.index("if not code_allowed(module_name)") < source.index("importlib.import_module(module_name)")
    # the optional packages are named in the code, never read from a config
    import ast

    calls = [node for path in (ROOT / "src").rglob("*.py") for node in ast.walk(ast.parse(path.read_text()))
             if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "optional_package"]
    assert calls and all(isinstance(c.args[0], ast.Constant) and isinstance(c.args[0].value, str) for c in calls)


# -- records rerun anywhere -----------------------------------------------------------------------


def test_a_recorded_bridge_target_is_absolute_with_its_checksum(tmp_path, mesh_file, monkeypatch, capsys):
    import tomllib

    monkeypatch.chdir(tmp_path)
    shutil.copy(mesh_file("spot.obj"), tmp_path / "target.obj")
    assert main(["simulate", "builtin:sphere", *SMALL, "--process", "bridge", "--set", "process.target='target.obj'",
                 "--allow-folds", "--out", "run"]) == 0
    config = tomllib.loads((tmp_path / "run" / "config.toml").read_text())
    assert config["process"]["target"] == str(tmp_path / "target.obj")
    digest = hashlib.sha256((tmp_path / "target.obj").read_bytes()).hexdigest()
    assert config["record"]["files"]["process.target"] == {"path": str(tmp_path / "target.obj"), "sha256": digest}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copy(tmp_path / "run" / "config.toml", elsewhere / "copied.toml")
    monkeypatch.chdir(elsewhere)
    assert main(["simulate", "--config", "copied.toml", "--no-render", "--allow-folds", "--out", "again"]) == 0
    np.testing.assert_array_equal(load(elsewhere / "again").vertices[...], load(tmp_path / "run").vertices[...])
    with open(tmp_path / "target.obj", "a") as fh:
        fh.write("# changed\n")
    with pytest.warns(RecordWarning, match=r"target.obj \(process.target\) changed since the run was recorded"):
        stochshape.run_config(elsewhere / "copied.toml")


def test_the_api_run_folder_refuses_what_it_did_not_write(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "a.txt").write_text("a")
    traj = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 2}}).run(*blob(1), steps=2)
    with pytest.raises(stochshape.StochShapeError, match="no stochshape command wrote"):
        traj.save(mine, overwrite=True)
    assert (mine / "a.txt").read_text() == "a"
    traj.save(tmp_path / "run")
    traj.save(tmp_path / "run", overwrite=True)
    with pytest.raises(stochshape.StochShapeError, match="which export --overwrite does not replace"):
        with RunFolder(tmp_path / "run", overwrite=True, command="export"):
            pass


def test_export_run_in_python_replaces_no_file(tmp_path, run_folder):
    from stochshape.export import export_run

    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "frame_0001.ply").write_text("the user's own")
    with pytest.raises(InputError, match="already holds frame_0001.ply, which the export would replace"):
        export_run(load(run_folder), folder)
    assert [p.name for p in folder.iterdir()] == ["frame_0001.ply"]
    assert (folder / "frame_0001.ply").read_text() == "the user's own"


def test_a_run_whose_pictures_were_deleted_still_loads(tmp_path):
    run = tmp_path / "run"
    assert main(["simulate", "--set", "basis.max_degree=3", "--steps", "2", "--out", str(run)]) == 0
    (run / "trajectory.gif").unlink()
    assert load(run, verify=True).frame(1).shape == (2562, 3)
    assert main(["simulate", "--set", "basis.max_degree=3", "--steps", "2", "--out", str(run), "--overwrite"]) == 0
    assert (run / "trajectory.gif").is_file()


def test_a_leftover_whose_folder_became_a_link_removes_nothing_through_it(tmp_path, run_folder):
    leftover = tmp_path / ".run.old-5-xyz"
    shutil.copytree(run_folder, leftover)
    mine = tmp_path / "mine"
    shutil.move(leftover / "trajectory.zarr", mine)  # the user's copy of the arrays, where the link points
    (leftover / "trajectory.zarr").symlink_to(mine)
    before = snapshot(mine)
    assert main(["simulate", *SMALL, "--out", str(tmp_path / "run")]) == 0
    assert snapshot(mine) == before


@pytest.mark.parametrize("out", ["home/new", "home/empty", "home/docs/../fresh", "home/link/inside"])
@pytest.mark.parametrize("command", ["simulate", "export", "fit"])
def test_a_command_that_succeeds_changes_no_file_of_the_users(tmp_path, mesh_file, run_folder, out, command,
                                                             monkeypatch, capsys):
    home = _home(tmp_path, mesh_file)
    run = tmp_path / "run"
    shutil.copytree(run_folder, run)
    monkeypatch.chdir(tmp_path)
    inputs = {"simulate": ["builtin:sphere", *SMALL], "export": [str(run)], "fit": [str(run), "--process", "brownian"]}
    before = snapshot(tmp_path)
    assert main([command, *inputs[command], "--out", out]) == 0, capsys.readouterr().err
    assert read_marker_of(tmp_path / out)["command"] == command
    assert main([command, *inputs[command], "--out", out, "--overwrite"]) == 0, capsys.readouterr().err
    after = snapshot(tmp_path)
    inside = os.path.normpath(out) + "/"
    changed = [name for name in unchanged(before, after) if not (name + "/").startswith(inside)]
    real_inside = os.path.relpath(os.path.realpath(tmp_path / out), tmp_path) + "/"
    assert [name for name in changed if not name.startswith(real_inside)] == [], changed
    assert (home / "docs" / "a.txt").read_text() == "a" and (home / ".out.lock").read_text().startswith("not a lock")


def read_marker_of(folder: Path) -> dict:
    return json.loads((folder / MARKER).read_text())


def test_a_run_without_its_marker_is_not_replaced(tmp_path, run_folder, capsys):
    run = copy_run(run_folder, tmp_path)
    (run / MARKER).unlink()  # as an earlier version wrote it
    before = snapshot(tmp_path)
    assert main(["simulate", *SMALL, "--out", str(run), "--overwrite"]) == 1
    assert f"holds a run without the {MARKER} that lists its files" in one_line(capsys.readouterr().err)
    assert unchanged(before, snapshot(tmp_path)) == []
    assert load(run).frame(1).shape == (2562, 3)  # and it still loads
