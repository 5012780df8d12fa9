"""What the tree commands write: per-node export, the tree drawn with its shapes, the report of a tree fit.

Each command is run through :func:`stochshape.cli.main` on a four-leaf tree and the blob
at degree 3 (a second or so each); the fitted moments of the report are checked against the
dense Gaussian law of the tree to 1e-10 relative.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from stochshape import load
from stochshape.cli import main
from stochshape.export import NODES_INDEX, export_run, node_file_names
from stochshape.meshio import load_mesh
from stochshape.trees import read_tree, tree_law

NEWICK = "((A:0.3,B:0.5):0.2,(C:0.4,D:0.4):0.3);"
NODES = ["root", "n1", "A", "B", "n4", "C", "D"]
SMALL = ["--set", "basis.max_degree=3", "--quiet"]


@pytest.fixture()
def tree_file(tmp_path):
    path = tmp_path / "t.nwk"
    path.write_text(NEWICK + "\n")
    return path


def _simulate(tmp_path, tree_file, name="run", *extra):
    out = tmp_path / name
    assert main(["simulate", "builtin:blob", *SMALL, "--tree", str(tree_file), "--seed", "3", "--out", str(out),
                 *extra]) == 0
    return out


# -- export ----------------------------------------------------------------------------------------------


def test_export_of_a_tree_run_writes_one_mesh_per_node(tmp_path, tree_file, capsys):
    run = _simulate(tmp_path, tree_file, "run", "--n-paths", "2", "--no-render")
    out = tmp_path / "meshes"
    assert main(["export", str(run), "--format", "obj", "--path", "1", "--out", str(out), "--quiet"]) == 0
    assert "the 7 nodes of the tree" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(
        [f"{n}.obj" for n in NODES] + [NODES_INDEX])
    assert not (out / "frames.csv").exists()  # the nodes are not a time series
    r = load(run)
    for name in NODES:  # path 1, exactly (17 significant digits)
        np.testing.assert_array_equal(load_mesh(out / f"{name}.obj").vertices, r.node(name)[1])
        assert f"# node {name}" in (out / f"{name}.obj").read_text().splitlines()[:4]
    rows = (out / NODES_INDEX).read_text().splitlines()
    assert rows[0] == "node,parent,depth,leaf,file"
    assert rows[1] == "root,,0.0,0,root.obj" and rows[3] == "A,n1,0.5,1,A.obj"
    # an ensemble needs --path; an export is not replaced without --overwrite, and then only an export
    assert main(["export", str(run), "--out", str(tmp_path / "x"), "--quiet"]) == 1
    assert "--path" in capsys.readouterr().err
    assert main(["export", str(run), "--format", "obj", "--path", "0", "--out", str(out), "--quiet"]) == 1
    assert "--overwrite" in capsys.readouterr().err
    assert main(["export", str(run), "--format", "obj", "--path", "0", "--out", str(out), "--overwrite",
                 "--quiet"]) == 0
    np.testing.assert_array_equal(load_mesh(out / "D.obj").vertices, r.node("D")[0])
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    assert main(["export", str(run), "--path", "0", "--out", str(mine), "--overwrite", "--quiet"]) == 1
    assert (mine / "notes.txt").read_text() == "mine" and not (mine / "A.ply").exists()
    # the Python function hands a tree run to the per-node export too
    files = export_run(r, tmp_path / "api", "ply", path=0)
    assert [f.name for f in files] == [f"{n}.ply" for n in NODES] + [NODES_INDEX]
    np.testing.assert_array_equal(load_mesh(files[2]).vertices, r.node("A")[0])


def test_a_vtk_export_of_a_tree_run_has_a_collection_of_named_nodes(tmp_path, tree_file, capsys):
    """nodes.pvd names every node's .vtu once, as a block without time; the meshes read back exactly."""
    import xml.etree.ElementTree as ET

    meshio = pytest.importorskip("meshio")
    run = _simulate(tmp_path, tree_file, "run", "--no-render")
    out = tmp_path / "vtk"
    assert main(["export", str(run), "--format", "vtk", "--out", str(out), "--quiet"]) == 0
    assert f"wrote 7 files (the 7 nodes of the tree, vtk) and {NODES_INDEX} and nodes.pvd" in capsys.readouterr().out
    sets = ET.parse(out / "nodes.pvd").getroot().findall("./Collection/DataSet")
    assert [(d.get("name"), d.get("file"), d.get("part")) for d in sets] == [
        (n, f"{n}.vtu", str(i)) for i, n in enumerate(NODES)]
    assert all(d.get("timestep") is None for d in sets)  # not a time series
    r = load(run)
    for d in sets:
        np.testing.assert_array_equal(meshio.read(out / d.get("file")).points, r.node(d.get("name")))


def test_node_file_names_are_safe_and_distinct():
    names = ["A", "a", "x/y", "..", ".hidden", "b c", "nodes", "A"]
    files = node_file_names(names, "ply")
    # 'a' is A's file where case does not count, and a~2 then takes A~2's
    assert files == ["A.ply", "a~2.ply", "x_y.ply", "_..ply", "_hidden.ply", "b_c.ply", "nodes.ply", "A~3.ply"]
    assert node_file_names(["nodes"], "csv") == ["nodes~2.csv"]  # never the index itself
    assert all("/" not in f for f in files)


@pytest.mark.slow
def test_an_export_feeds_a_reconstruction(tmp_path, tree_file):
    """The leaves of an export (nodes.csv) are read by name, the internal nodes left out."""
    run = _simulate(tmp_path, tree_file, "run", "--no-render")
    assert main(["export", str(run), "--out", str(tmp_path / "ex"), "--quiet"]) == 0
    config = tmp_path / "c.toml"
    config.write_text("[basis]\nmax_degree = 3\n")
    rec = tmp_path / "rec"
    assert main(["reconstruct", str(tmp_path / "ex"), "--tree", str(tree_file), "--config", str(config), "--out",
                 str(rec), "--quiet"]) == 0
    with np.load(rec / "reconstruction.npz") as data:
        assert list(data["names"]) == ["root", "n1", "n4"]
    assert (rec / "tree_shapes.png").is_file()
    # leaves without their root: a model that needs the root is left out of the comparison, and said so
    fit = tmp_path / "fit"
    assert main(["fit", str(tmp_path / "ex"), "--tree", str(tree_file), "--config", str(config), "--process",
                 "brownian", "--compare", "--out", str(fit), "--quiet"]) == 0
    report = json.loads((fit / "fit.json").read_text())
    assert report["root"] == "flat" and list(report["comparison"]["left_out"]) == ["ou"]
    assert "Left out: `ou`" in (fit / "fit.md").read_text() and (fit / "fit_tree.png").is_file()


@pytest.mark.slow
def test_reconstruct_takes_the_picture_options(tmp_path, tree_file, monkeypatch, capsys):
    """--no-render draws nothing; --view and --up reach every shape; a bad view is refused before any work."""
    import stochshape.render as render

    run = _simulate(tmp_path, tree_file, "run", "--no-render")
    assert main(["export", str(run), "--out", str(tmp_path / "ex"), "--quiet"]) == 0
    config = tmp_path / "c.toml"
    config.write_text("[basis]\nmax_degree = 3\n")
    args = ["reconstruct", str(tmp_path / "ex"), "--tree", str(tree_file), "--config", str(config), "--quiet"]
    bare = tmp_path / "bare"
    assert main([*args, "--out", str(bare), "--no-render"]) == 0
    assert "tree.png" not in capsys.readouterr().out
    assert (bare / "reconstruction.npz").is_file() and not list(bare.glob("*.png"))
    cameras, sizes = [], []
    real = render.render_mesh

    def recording(vertices, faces, **kw):
        cameras.append((tuple(np.asarray(kw["up"], dtype=float)), tuple(kw["view"])))
        sizes.append(max(kw["size"]))
        return real(vertices, faces, **kw)

    monkeypatch.setattr(render, "render_mesh", recording)
    assert main([*args, "--out", str(tmp_path / "seen"), "--view", "10,40", "--up=-y", "--size", "40"]) == 0
    assert len(cameras) == 7 and set(cameras) == {((0.0, -1.0, 0.0), (10.0, 40.0))} and max(sizes) == 40
    # refused in one line, before the leaves are read or anything is fitted
    monkeypatch.setattr("stochshape.tree_commands._leaves", lambda *a: pytest.fail("read the leaves"))
    assert main([*args, "--out", str(tmp_path / "bad"), "--view", "100,0"]) == 1
    assert "--view elevation must lie in [-90, 90]" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "bad"), "--up", "w"]) == 1
    assert "--up must be one of" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


# -- the tree with its shapes ----------------------------------------------------------------------------


def _ink(path, box=None) -> float:
    """The share of pixels that are not white (in ``box``: left, top, right, bottom as fractions)."""
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    if box is not None:
        h, w = image.shape[:2]
        image = image[int(box[1] * h):int(box[3] * h), int(box[0] * w):int(box[2] * w)]
    return float(np.mean(np.any(image < 235, axis=-1)))


def test_simulate_and_render_draw_the_tree_with_its_shapes(tmp_path, tree_file, capsys):
    run = _simulate(tmp_path, tree_file, "run", "--size", "48")
    said = capsys.readouterr().out
    assert "tree_shapes.png" in said and "trajectory.png" not in said
    assert not (run / "trajectory.png").exists()
    shapes = run / "tree_shapes.png"
    assert _ink(shapes, (0.85, 0.1, 1.0, 0.9)) > 0.1  # the leaves' column holds shapes
    # stochshape render redraws a tree run's pictures, in place (listed in the marker) or elsewhere
    before = shapes.read_bytes()
    assert main(["render", str(run), "--color-by", "displacement", "--size", "48", "--quiet"]) == 0
    assert "tree_shapes.png" in capsys.readouterr().out
    assert shapes.read_bytes() != before and not (run / "trajectory.png").exists()
    marker = json.loads((run / ".stochshape.json").read_text())
    assert {"tree.png", "nodes.png", "tree_shapes.png"} <= set(marker["files"])
    out = tmp_path / "pictures"
    assert main(["render", str(run), "--out", str(out), "--size", "48", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "nodes.png", "tree.png", "tree_shapes.png"]


def test_the_tree_figure_draws_every_node_then_the_leaves_only():
    from stochshape.render import render_tree_shapes

    v = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])

    def comb(n):  # a caterpillar of n leaves: 2n - 1 nodes
        text = "L0:1"
        for i in range(1, n):
            text = f"({text},L{i}:1):0.5"
        return read_tree(text.rsplit(":", 1)[0] + ";")

    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        for n, shown in ((4, "every node"), (15, "every node"), (16, "the leaves"), (81, "no shape")):
            tree = comb(n)
            verts = np.stack([v * (1 + 0.01 * i) for i in range(len(tree.names))])
            path = Path(tmp) / f"{n}.png"
            assert render_tree_shapes(tree, verts, f, path, size=24) == shown
            height = Image.open(path).size[1]
            assert height < 40 * n + 200  # one row per leaf
        with pytest.raises(Exception, match="vertices"):
            render_tree_shapes(comb(4), verts[:3], f, Path(tmp) / "bad.png")


def test_the_tree_plot_of_a_large_tree_stays_readable_in_size(tmp_path):
    """A tree of 1 000 leaves is drawn at most TREE_PLOT_INCHES tall, unnamed; a small one is named."""
    pytest.importorskip("matplotlib")
    from stochshape.render import TREE_PLOT_INCHES, plot_tree, render_tree_shapes

    rng = np.random.default_rng(3)
    parts = [f"L{i}:{rng.uniform(0.1, 1):.3f}" for i in range(1000)]
    while len(parts) > 1:
        i, j = sorted(rng.choice(len(parts), 2, replace=False))
        b, a = parts.pop(j), parts.pop(i)
        parts.append(f"({a},{b}):0.5")
    tree = read_tree(parts[0] + ";")
    big = plot_tree(tree, tmp_path / "big.png")
    assert Image.open(big).size[1] <= TREE_PLOT_INCHES * 120
    v = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [-1, -1, -1]])
    f = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]])
    verts = np.broadcast_to(v, (len(tree.names), 4, 3))
    assert render_tree_shapes(tree, verts, f, tmp_path / "shapes.png") == "no shape"
    assert Image.open(tmp_path / "shapes.png").size[1] <= TREE_PLOT_INCHES * 100 + 200
    small = plot_tree(read_tree("((A:1,B:1):0.5,C:1);"), tmp_path / "small.png", {"A": "sd 0.1"})
    assert 0 < _ink(small) and Image.open(small).size[1] < Image.open(big).size[1]


def test_every_shape_of_the_tree_figure_is_seen_by_one_camera(tmp_path, monkeypatch):
    """Shapes that the upright rule alone would turn differently are drawn with the root's up and view."""
    import stochshape.render as render

    v = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    tree = read_tree("((A:1,B:1):0.5,C:1);")
    stretch = [np.diag(d) for d in ([1, 1, 3], [3, 1, 1], [1, 3, 1])]  # tall, long, deep
    verts = np.stack([v @ stretch[i % 3] for i in range(len(tree.names))])
    assert len({tuple(render.upright(x)) for x in verts}) > 1  # the shapes' own up directions differ
    cameras = []
    real = render.render_mesh

    def recording(vertices, faces, **kw):
        cameras.append((tuple(np.asarray(kw["up"], dtype=float)), tuple(kw["view"])))
        return real(vertices, faces, **kw)

    monkeypatch.setattr(render, "render_mesh", recording)
    render.render_tree_shapes(tree, verts, f, tmp_path / "tree.png", size=24)
    assert len(cameras) == len(tree.names) and len(set(cameras)) == 1
    assert cameras[0][0] == tuple(render.upright(verts[0]))


# -- the report of a fit on a tree -----------------------------------------------------------------------


def test_fit_on_a_tree_writes_the_report_of_fit(tmp_path, tree_file, capsys):
    run = _simulate(tmp_path, tree_file, "run", "--no-render")
    out = tmp_path / "fit"
    assert main(["fit", str(run), "--tree", str(tree_file), "--process", "ou", "--compare", "--out", str(out),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "ranking by AIC" in printed and "fit_tree.png" in printed
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["fit.json", "fit.md",
                                                                                   "fit_tree.png"]
    report = json.loads((out / "fit.json").read_text())
    assert report["process"] == "ou" and set(report["params"]) == {"theta", "sigma"}
    assert set(report["stderr"]) == {"theta", "sigma"} and report["root"] == "law"
    assert report["aic"] == pytest.approx(2 * 2 - 2 * report["loglik"])
    table = {row["model"]: row for row in report["comparison"]["table"]}
    assert set(table) == {"ou", "brownian"} and sum(r["aic_weight"] for r in table.values()) == pytest.approx(1)
    assert min(r["delta_aic"] for r in table.values()) == 0
    assert report["comparison"]["best_aic"] in table and report["comparison"]["best_bic"] in table
    d = report["diagnostics"]
    assert d["level"] == [0, 1, 2, 3] and d["count"] == [1, 3, 5, 7]
    assert len(d["pairs"]["shared"]) == 10  # the 4 leaves with themselves and each other
    text = (out / "fit.md").read_text()
    for part in ("| `theta` |", "standard error", "AIC", "## Model comparison", "Akaike weight", "(best AIC)",
                 "by level", "![the leaves against the fitted models](fit_tree.png)"):
        assert part in text
    with Image.open(out / "fit_tree.png") as image:
        assert image.format == "PNG" and image.size[0] > 500
    assert _ink(out / "fit_tree.png") > 0.02


K = 4
LAM = np.array([1.0, 0.6, 0.3, 0.1])


@pytest.mark.parametrize("root", ["law", "flat"])
@pytest.mark.parametrize("process", ["brownian", "ou"])
def test_the_report_moments_are_those_of_the_dense_law(registry, root, process):
    from stochshape.inference.report_tree import tree_diagnostics

    tree = read_tree("(((A:0.3,B:0.5):0.2,E:0.9):0.4,(C:0.4,D:0.7):0.3);")
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=(K, 3))
    proc = registry.create("process", "brownian") if process == "brownian" else registry.create(
        "process", "ou", theta=1.3, sigma=0.7, mean=np.ones((K, 3)))
    law = tree_law(proc, tree, x0, 2.0 * LAM)
    leaves = rng.normal(size=(len(tree.leaves), K, 3))
    d = tree_diagnostics(law, leaves, LAM, root=root, levels=np.arange(K))
    mean, cov = law.dense()
    idx = tree.leaves
    L = len(idx)
    S, mu = cov[:, idx][:, :, idx], mean[idx]  # (K, L, L), (L, K, 3)
    if root == "law":
        ref, C = x0[None], S
        r = leaves - x0[None]
    else:
        H = np.eye(L) - 1.0 / L
        ref, C = mu.mean(axis=0, keepdims=True), H @ S @ H
        r = leaves - leaves.mean(axis=0)
    m = mu - ref
    fitted = np.einsum("kii->k", C) / L + np.mean(m * m, axis=(0, 2))
    np.testing.assert_allclose(d["fitted"], fitted, rtol=1e-10)
    np.testing.assert_allclose(d["empirical"], np.mean(r * r, axis=(0, 2)), rtol=1e-12)
    pairs = [(i, j) for i in range(L) for j in range(i, L)]
    want = [(3 * C[:, i, j] + np.einsum("kc,kc->k", m[i], m[j])) @ (1 / LAM) / (3 * K) for i, j in pairs]
    np.testing.assert_allclose(d["pairs"]["fitted"], want, rtol=1e-10)
    shared = tree.shared_time()[np.ix_(idx, idx)]
    np.testing.assert_allclose(d["pairs"]["shared"], [shared[i, j] for i, j in pairs])
