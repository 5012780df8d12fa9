"""The command line of conditioned runs and of shapes on trees: one short run of each command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from stochshape import load
from stochshape.cli import main

pytestmark = pytest.mark.slow  # whole simulate, fit and reconstruct commands on trees: about 5 s of CPU

SMALL = ["--set", "basis.max_degree=3", "--quiet"]


@pytest.fixture()
def tree_file(tmp_path):
    path = tmp_path / "t.nwk"
    path.write_text("((A:0.3,B:0.5):0.2,(C:0.4,D:0.4):0.3);\n")
    return path


def test_simulate_fit_reconstruct_on_a_tree(tmp_path, tree_file, capsys):
    run = tmp_path / "run"
    assert main(["simulate", "builtin:blob", *SMALL, "--tree", str(tree_file), "--seed", "2", "--out", str(run),
                 "--no-render", "--export", "ply"]) == 0
    assert sorted(p.name for p in (run / "meshes-ply").iterdir())[:2] == ["A.ply", "B.ply"]
    r = load(run)
    assert r.nodes == ["root", "n1", "A", "B", "n4", "C", "D"]
    leaves = tmp_path / "leaves"
    leaves.mkdir()
    for name in "ABCD":
        trimesh.Trimesh(r.node(name), r.faces, process=False).export(leaves / f"{name}.obj")
    fit = tmp_path / "fit"
    assert main(["fit", str(run), "--tree", str(tree_file), "--process", "brownian", "--compare", "--out",
                 str(fit), "--quiet"]) == 0
    report = json.loads((fit / "fit.json").read_text())
    assert report["root"] == "law" and {r["process"] for r in report["comparison"]["table"]} == {"brownian", "ou"}
    rec = tmp_path / "rec"
    config = tmp_path / "c.toml"
    config.write_text("[basis]\nmax_degree = 3\n")
    assert main(["reconstruct", str(leaves), "--tree", str(tree_file), "--config", str(config), "--out", str(rec),
                 "--quiet"]) == 0
    with np.load(rec / "reconstruction.npz") as data:
        assert list(data["names"]) == ["root", "n1", "n4"]
        assert data["mean_vertices"].shape == (3, len(r.faces) // 2 + 2, 3)
        assert np.all(data["sd"] > 0)
    assert (rec / "nodes" / "root.ply").is_file() and (rec / "tree.png").is_file()
    # a leaf without a mesh is refused in one line
    (leaves / "D.obj").rename(leaves / "Z.obj")
    assert main(["reconstruct", str(leaves), "--tree", str(tree_file), "--out", str(tmp_path / "x"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "leaves without a shape: D; shapes without a leaf: Z" in err


def test_simulate_conditioned(tmp_path, capsys):
    from stochshape import Simulator
    from stochshape.shapes import builtin

    v, f = builtin("blob")
    later = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 3}}).run(v, f, steps=4)
    obs = tmp_path / "obs.obj"
    trimesh.Trimesh(later.vertices[2], f, process=False).export(obs)
    out = tmp_path / "c"
    assert main(["simulate", "builtin:blob", *SMALL, "--steps", "4", "--n-paths", "2", "--condition",
                 f"{obs}@0.5", "--condition", f"{obs}@1~0.01", "--out", str(out), "--no-render"]) == 0
    c = load(out).conditioned
    assert np.all(c["sd_vertices"][2] == 0) and np.all(c["sd_vertices"][4] > 0)
    paths = load(out).paths[...]
    np.testing.assert_array_equal(paths[0, 2], paths[1, 2])
    assert main(["simulate", "builtin:blob", *SMALL, "--steps", "4", "--condition", f"{obs}@2", "--out",
                 str(tmp_path / "d")]) == 1
    assert "outside the run's times" in capsys.readouterr().err


def test_conditions_and_tree_from_a_config(tmp_path):
    from stochshape import Simulator
    from stochshape.shapes import builtin

    v, f = builtin("blob")
    later = Simulator.from_config({"basis": {"name": "spherical-harmonics", "max_degree": 3}}).run(v, f, steps=4)
    trimesh.Trimesh(later.vertices[4], f, process=False).export(tmp_path / "end.obj")
    config = tmp_path / "run.toml"
    config.write_text('[run]\nshape = "builtin:blob"\nsteps = 4\n[basis]\nmax_degree = 3\n'
                      '[[condition]]\nshape = "end.obj"\ntime = 1.0\nnoise = 0.05\n')
    out = tmp_path / "c"
    assert main(["simulate", "--config", str(config), "--out", str(out), "--quiet", "--frames", "3"]) == 0
    run = load(out)
    assert run.config["condition"] == [{"shape": str(tmp_path / "end.obj"), "time": 1.0, "noise": 0.05}]
    assert (out / "conditioned.png").is_file()
    tree = tmp_path / "tree.toml"
    tree.write_text('[run]\nshape = "builtin:blob"\n[basis]\nmax_degree = 3\n[tree]\nnewick = "(A:0.5,B:0.5);"\n')
    assert main(["simulate", "--config", str(tree), "--out", str(tmp_path / "t"), "--quiet", "--no-render"]) == 0
    assert load(tmp_path / "t").nodes == ["root", "A", "B"]
