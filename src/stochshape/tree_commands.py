"""The commands of conditioned runs and of shapes on trees, once :mod:`stochshape.cli` has read their options.

* ``stochshape simulate --condition MESH@TIME[~NOISE]`` (or ``[[condition]]`` tables):
  :func:`simulate_conditioned_command`;
* ``stochshape simulate --tree TREE.nwk``: :func:`simulate_tree_command`;
* ``stochshape fit LEAVES --tree TREE.nwk``: :func:`fit_tree_command`;
* ``stochshape reconstruct LEAVES --tree TREE.nwk``: :func:`reconstruct_command`.

``LEAVES`` is a folder of meshes of one connectivity named as the tree's leaves
(``A.obj`` for leaf ``A``; any mesh format), or the folder of a tree run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import progress as status
from .errors import InputError, StochShapeError
from .meshio import load_shape
from .process import Process, Reference
from .registry import Registry
from .runfolder import RunFolder
from .simulator import Simulator, run_arguments

__all__ = ["simulate_conditioned_command", "simulate_tree_command", "fit_tree_command", "reconstruct_command"]

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".vtk")


def _mesh(run: dict[str, Any]):
    mesh = load_shape(run["shape"], repair=run.get("repair", False))
    for change in mesh.repairs:
        print(f"repaired {mesh.source}: {change}", file=sys.stderr)
    return mesh


def simulate_conditioned_command(config: dict[str, Any], args: argparse.Namespace) -> int:
    """``stochshape simulate`` with conditions: the run, ``conditioned.npz`` and the pictures, in one run folder."""
    from .commands import _inputs, _render
    from .conditioning import Condition, run_conditioned, write_conditioned
    from .config import shape_record
    from .store import load

    started = time.perf_counter()
    conds = [Condition.from_config(t) for t in config.get("condition", [])]
    conds += [Condition.parse(text) for text in getattr(args, "condition", None) or []]
    observed = [Path(c.shape) for c in conds if isinstance(c.shape, (str, Path)) and Path(c.shape).is_file()]
    with RunFolder(args.out, overwrite=args.overwrite, command="simulate",
                   inputs=_inputs(config, args) + observed) as folder:
        sim = Simulator.from_config(config, Registry())
        run = config["run"]
        mesh = _mesh(run)
        options = run_arguments(run)
        traj = run_conditioned(sim, mesh, conditions=conds, **options)
        traj.config["run"] = {"shape": shape_record(run["shape"]), **traj.config["run"]}
        write_conditioned(traj, folder.path)
        written = ["trajectory.zarr", "conditioned.npz"]
        if not args.no_render:
            written += _render(load(folder.path), folder.path, args, options.get("n_paths"))
            render_conditioned(load(folder.path).conditioned, mesh.faces, folder.path / "conditioned.png",
                               n=args.frames, size=args.size, up=args.up)
            written.append("conditioned.png")
    print(
        f"simulated {run['shape']} conditioned on {len(conds)} observed shape(s): {sim.basis.size} coefficients, "
        f"{sim.process.name}, {len(traj.times) - 1} steps, in {time.perf_counter() - started:.2f} s"
    )
    print(f"wrote {', '.join(written)} to {args.out}")
    return 0


def simulate_tree_command(config: dict[str, Any], args: argparse.Namespace) -> int:
    """``stochshape simulate --tree``: the shape at every node, and a picture of the nodes, in one run folder."""
    from .commands import _inputs
    from .config import shape_record
    from .trees import read_tree, run_tree

    started = time.perf_counter()
    source = args.tree if getattr(args, "tree", None) else config["tree"]["newick"]
    tree = read_tree(source)
    newick = [Path(source)] if isinstance(source, (str, Path)) and Path(source).is_file() else []
    with RunFolder(args.out, overwrite=args.overwrite, command="simulate",
                   inputs=_inputs(config, args) + newick) as folder:
        sim = Simulator.from_config(config, Registry())
        run = config["run"]
        mesh = _mesh(run)
        options = {k: v for k, v in run_arguments(run).items() if k in ("seed", "n_paths", "scale", "allow_folds",
                                                                       "precision", "synthesis")}
        result = run_tree(sim, mesh, tree=tree, **options)
        result.config["run"] = {"shape": shape_record(run["shape"]), **result.config["run"]}
        result.write(folder.path)
        written = ["trajectory.zarr"]
        if not args.no_render:
            written += _render_nodes(folder.path, args)
        if getattr(args, "export", None):
            written.append(_export_nodes(folder.path, args.export, result.n_paths))
    print(
        f"simulated {run['shape']} along a tree of {len(tree.leaves)} leaves ({len(tree.names)} nodes): "
        f"{sim.basis.size} coefficients, {sim.process.name}, in {time.perf_counter() - started:.2f} s"
    )
    print(f"wrote {', '.join(written)} to {args.out}")
    return 0


def _export_nodes(folder: Path, fmt: str, n_paths: int | None) -> str:
    """One mesh file per node (path 0), named as the node, in ``meshes-FMT/``, and ``nodes.csv`` (``nodes.pvd``)."""
    from .export import export_nodes
    from .store import load

    export_nodes(load(folder), folder / f"meshes-{fmt}", fmt, path=None if n_paths is None else 0)
    return f"meshes-{fmt}/"


def _render_nodes(folder: Path, args: argparse.Namespace) -> list[str]:
    """The pictures of a tree run, of path 0 (:func:`stochshape.render.redraw.render_tree_run`)."""
    from .render.redraw import PictureOptions, render_tree_run

    return render_tree_run(folder, folder, PictureOptions.from_args(args))


def _plot_tree(tree, path: Path, values: dict[str, str] | None = None) -> None:
    """A figure of the tree: depth across, leaves down, every node named (and annotated with ``values``)."""
    from .render import plot_tree

    plot_tree(tree, path, values)


# -- leaves ---------------------------------------------------------------------------------------------


class _Leaves:
    """The leaf data a tree fit needs: coefficients, eigenvalues, a bound process, the root."""

    def __init__(self, coefficients, eigenvalues, simulator, reference, root_x0, prepared=None, run=None,
                 vertices=None):
        self.vertices = vertices  # (L, V, 3) the leaves' shapes, in the tree's leaf order
        self.coefficients = coefficients
        self.eigenvalues = eigenvalues
        self.simulator = simulator
        self.reference = reference
        self.root_x0 = root_x0
        self.prepared = prepared
        self.run = run


def _process(args: argparse.Namespace, base: dict[str, Any], registry: Registry) -> Process:
    from .config import parse_value

    table = dict(base) if base.get("name") == args.process else {"name": args.process}
    for item in getattr(args, "settings", None) or []:
        key, sep, value = item.partition("=")
        kind, dot, param = key.strip().partition(".")
        if not sep or kind != "process" or not param:
            raise StochShapeError(f"--set expects process.KEY=VALUE here (e.g. process.theta=2), got {item!r}")
        table[param] = parse_value(value.strip())
    return registry.from_config("process", table)


def _leaves(args: argparse.Namespace, tree, registry: Registry) -> _Leaves:
    from .config import DEFAULT_CONFIG, load_config
    from .store import CONFIG, load

    folder = Path(args.run)
    if (folder / CONFIG).is_file():
        run = load(folder)
        if "nodes" not in run._group.attrs:
            raise InputError(
                f"{str(folder)!r} is a run but not along a tree; give a tree run or a folder of leaf meshes"
            )
        config = {k: v for k, v in run.config.items() if k in ("basis", "parameterisation", "covariance")}
        sim = Simulator.from_config(load_config(config), registry)
        nodes = run.nodes
        missing = [n for n in tree.leaf_names if n not in nodes]
        if missing:
            raise InputError(f"leaves without a shape: {', '.join(missing)}; the run's nodes are {', '.join(nodes)}")
        paths = np.asarray(run.paths[...])
        path = int(getattr(args, "path", None) or 0)
        if paths.ndim == 4:
            if not 0 <= path < len(paths):
                raise InputError(
                    f"--path {path} does not exist: the run {str(folder)!r} has paths 0 to {len(paths) - 1}"
                )
            paths = paths[path]
        every = np.asarray(run.vertices[...])
        every = every if every.ndim == 3 else every[path]
        coef = np.stack([paths[nodes.index(n)] for n in tree.leaf_names])
        root = paths[nodes.index(tree.names[0])] if tree.names[0] in nodes else None
        start = root if root is not None else coef.mean(axis=0)
        reference = Reference(start=start, sphere=sim.sphere_coefficients, encode=_no_encode)
        leaf_vertices = np.stack([every[nodes.index(n)] for n in tree.leaf_names])
        return _Leaves(coef, sim.eigenvalues, sim, reference, root, run=run, vertices=leaf_vertices)
    if not folder.is_dir():
        raise InputError(f"{str(folder)!r} is not a folder; give a folder of leaf meshes or a tree run")
    files = _leaf_files(folder)
    missing = [n for n in tree.leaf_names if n not in files]
    extra = sorted(set(files) - set(tree.leaf_names))
    if missing or extra:
        parts = ([f"leaves without a shape: {', '.join(missing)}"] if missing else []) + (
            [f"shapes without a leaf: {', '.join(extra)}"] if extra else [])
        raise InputError("; ".join(parts) + f" (in {str(folder)!r}); give one mesh per leaf, named as the leaf")
    config = load_config(args.config) if getattr(args, "config", None) else load_config(DEFAULT_CONFIG)
    sim = Simulator.from_config(config, registry)
    meshes = [load_shape(str(files[n])) for n in tree.leaf_names]
    first = meshes[0]
    for name, m in zip(tree.leaf_names, meshes):
        if m.n_vertices != first.n_vertices or not np.array_equal(m.faces, first.faces):
            raise InputError(
                f"the mesh of leaf {name!r} has another connectivity than leaf {tree.leaf_names[0]!r}'s; the leaves "
                "are encoded through one map and must share their faces"
            )
    from .conditioning import _encode_many

    prepared = sim.prepare(first, times=np.array([0.0, 1.0]), allow_folds=bool(getattr(args, "allow_folds", False)))
    sim.check_map(prepared.map, inverted=True, allow_folds=bool(getattr(args, "allow_folds", False)))
    coef = np.stack(_encode_many(prepared, [m.vertices for m in meshes]))
    reference = Reference(start=coef.mean(axis=0), sphere=sim.sphere_coefficients, encode=_no_encode)
    return _Leaves(coef, sim.eigenvalues, sim, reference, None, prepared=prepared,
                   vertices=np.stack([m.vertices for m in meshes]))


def _leaf_files(folder: Path) -> dict[str, Path]:
    """``{name: mesh file}`` of a folder of leaf meshes, or of the leaves of a tree run's export.

    An export (``stochshape export`` of a tree run) lists its nodes in ``nodes.csv``: its
    leaves are taken by node name, and its internal nodes left out.
    """
    import csv

    from .export import NODES_INDEX

    index = folder / NODES_INDEX
    if not index.is_file():
        return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in MESH_SUFFIXES}
    try:
        with open(index, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        return {row["node"]: folder / row["file"] for row in rows if row["leaf"] == "1"}
    except (OSError, UnicodeDecodeError, KeyError, csv.Error) as exc:
        raise InputError(
            f"cannot read {str(index)!r} ({type(exc).__name__}); it must be the lines node,parent,depth,leaf,file "
            "that stochshape export writes (or remove it to read the folder's meshes by file name)"
        ) from None


def _no_encode(vertices, faces):
    raise InputError("a tree fit cannot encode a mesh named by a process parameter; give coefficients or 'sphere'")


def _fit_one(tree, data: _Leaves, process: Process):
    from .trees import fit_tree

    bound = process.bind(data.reference)
    x0 = data.root_x0 if data.root_x0 is not None else data.reference.start
    root = "law" if data.root_x0 is not None else "flat"
    return fit_tree(tree, data.coefficients, bound, data.eigenvalues, x0=x0, root=root), bound, x0, root


def _read(args: argparse.Namespace) -> list[Path]:
    """What ``fit --tree`` and ``reconstruct`` read: the leaves, the tree and the config (never replaced by --out)."""
    return [Path(p) for p in (args.run, args.tree, getattr(args, "config", None)) if p is not None]


def fit_tree_command(args: argparse.Namespace) -> int:
    """``stochshape fit LEAVES --tree TREE.nwk``: ``fit.json``, ``fit.md`` and ``fit_tree.png``.

    The report is that of ``stochshape fit`` (:func:`stochshape.inference.report_tree.write_tree_report`):
    estimates, standard errors, 95 % intervals, loglik, AIC, BIC, with ``--compare`` the
    ranking of brownian and ou by AIC and BIC, and the plot of the leaves against each model.
    """
    from .inference.report_tree import TREE_FILES, write_tree_report
    from .trees import read_tree

    tree = read_tree(args.tree)
    registry = Registry()
    with status.reporting(status.wanted(args)):
        status.stage(f"reading the {len(tree.leaves)} leaves' shapes from {args.run}")
        data = _leaves(args, tree, registry)
        fits, diagnostics, left_out = _fit_models(args, tree, data, registry)
    result = fits[args.process]
    with RunFolder(args.out, overwrite=args.overwrite, command="fit", inputs=_read(args)) as folder:
        extra = {"tree": tree.to_newick(), "leaves": str(args.run), "n_leaves": len(tree.leaves)}
        write_tree_report(fits, args.process, folder.path, diagnostics=diagnostics, compare=bool(args.compare),
                          title=f"Fit of {args.process} to {args.run} on {args.tree}", extra=extra,
                          left_out=left_out)
    params = ", ".join(f"{k} = {v:.4g} +/- {result.standard_errors[k]:.2g}" for k, v in result.estimates.items())
    print(f"fitted {args.process} on the tree: {params}; loglik {result.loglik:.2f}, AIC {result.aic:.2f}, "
          f"BIC {result.bic:.2f} (root: {result.root})")
    if args.compare:
        print(_ranking(fits))
    print(f"wrote {', '.join(TREE_FILES.values())} to {args.out}")
    return 0


def _fit_models(args: argparse.Namespace, tree, data: _Leaves, registry: Registry):
    """``(fits, diagnostics, left out)`` of ``args.process`` and, with ``--compare``, of the others on the tree."""
    from .inference.report_tree import tree_diagnostics
    from .trees import tree_law

    base = data.run.config.get("process", {}) if data.run is not None else {}
    names = [args.process] + ([n for n in ("brownian", "ou") if n != args.process] if args.compare else [])
    fits, diagnostics = {}, {}
    levels, frequencies = _levels(data)
    left_out: dict[str, str] = {}
    for name in names:
        status.stage(f"fitting {name} on the tree of {len(tree.leaves)} leaves by maximum likelihood")
        ns = argparse.Namespace(**{**vars(args), "process": name})
        try:
            fitted, _, x0, root = _fit_one(tree, data, _process(ns, base, registry))
        except InputError as exc:  # a model of the comparison these leaves cannot take: said, not fatal
            if name == args.process:
                raise
            left_out[name] = str(exc)
            print(f"stochshape: {name} is left out of the comparison: {exc}", file=sys.stderr)
            continue
        fits[name] = fitted
        law = tree_law(fitted.process, tree, x0, fitted.rate * data.eigenvalues, check=False)
        diagnostics[name] = tree_diagnostics(law, data.coefficients, data.eigenvalues, root=root,
                                             levels=levels, frequencies=frequencies)
    return fits, diagnostics, left_out


def _levels(data: _Leaves) -> tuple[np.ndarray, np.ndarray]:
    """The basis level and frequency of each coefficient (one level for a basis that cannot say, unbound)."""
    K = len(data.eigenvalues)
    try:
        levels = np.asarray(data.simulator.basis.levels)
        frequencies = np.asarray(data.simulator.basis.frequencies, dtype=np.float64)
    except StochShapeError:  # a basis on the mesh itself, not bound to one here
        levels, frequencies = np.zeros(K, dtype=np.int64), np.ones(K)
    if levels.shape != (K,) or frequencies.shape != (K,):
        levels, frequencies = np.zeros(K, dtype=np.int64), np.ones(K)
    return levels, frequencies


def _ranking(fits: Mapping[str, Any]) -> str:
    """The models ranked by AIC, one line each, as ``stochshape fit --compare`` prints them."""
    from .commands import ranking
    from .inference.report_tree import tree_comparison

    comparison = tree_comparison(fits)
    return ranking(comparison["table"], comparison["best_bic"])


def reconstruct_command(args: argparse.Namespace) -> int:
    """``stochshape reconstruct LEAVES --tree TREE.nwk``: posterior mean shapes and sds at the internal nodes."""
    from .trees import read_tree, reconstruct, tree_law

    tree = read_tree(args.tree)
    registry = Registry()
    with status.reporting(status.wanted(args)):
        status.stage(f"reading the {len(tree.leaves)} leaves' shapes from {args.run}")
        data = _leaves(args, tree, registry)
        base = data.run.config.get("process", {}) if data.run is not None else {}
        process = _process(args, base, registry)
        given = any(s.startswith("process.") for s in getattr(args, "settings", None) or [])
        if given:
            bound = process.bind(data.reference)
            x0 = data.root_x0 if data.root_x0 is not None else data.reference.start
            root, rate, fitted = ("law" if data.root_x0 is not None else "flat"), 1.0, None
        else:
            status.stage(f"fitting {process.name} on the tree of {len(tree.leaves)} leaves by maximum likelihood")
            fitted, _, x0, root = _fit_one(tree, data, process)
            bound, rate = fitted.process, fitted.rate
        status.stage(f"the posterior of the {len(tree.internal)} internal nodes")
        law = tree_law(bound, tree, x0, rate * data.eigenvalues)
        rec = reconstruct(law, data.coefficients, root=root)
    internal = [int(i) for i in tree.internal]
    names = [tree.names[i] for i in internal]
    arrays: dict[str, Any] = {"names": np.array(names), "mean": rec.mean[internal], "sd": rec.sd[internal]}
    with RunFolder(args.out, overwrite=args.overwrite, command="reconstruct", inputs=_read(args)) as folder:
        written = ["reconstruction.npz"]
        if data.prepared is not None or data.run is not None:
            verts, sd_v, faces = _node_meshes(data, rec.mean[internal], rec.sd[internal])
            arrays["mean_vertices"], arrays["sd_vertices"] = verts, sd_v
            from .export import node_file_names, write_ply

            (folder.path / "nodes").mkdir()
            for name, file, v in zip(names, node_file_names(names, "ply"), verts):  # names made safe as files
                write_ply(folder.path / "nodes" / file, v, faces, comments=[f"node {name}", "posterior mean"])
            written.append("nodes/")
        from .atomic import save_npz

        save_npz(folder.path / "reconstruction.npz", **arrays)
        summary = {name: f"sd {float(np.sqrt(np.mean(rec.sd[i] ** 2))):.3g}" for name, i in zip(names, internal)}
        if not args.no_render:
            _plot_tree(tree, folder.path / "tree.png", summary)
            written.append("tree.png")
        if "mean_vertices" in arrays and not args.no_render:
            _render_reconstruction(tree, data, arrays["mean_vertices"], arrays["sd_vertices"], faces,
                                   folder.path / "tree_shapes.png", args, summary)
            written.append("tree_shapes.png")
        info = {"tree": tree.to_newick(), "root": root, "loglik": rec.loglik, "nodes": names,
                "process": bound.to_config(), "rate": rate}
        if fitted is not None:
            info["fit"] = fitted.as_dict()
        (folder.path / "reconstruction.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
        written.append("reconstruction.json")
    print(f"reconstructed {len(names)} internal node(s) of a tree of {len(tree.leaves)} leaves with {bound.name}"
          + ("" if fitted is None else " (fitted)") + f"; loglik {rec.loglik:.2f}")
    print(f"wrote {', '.join(written)} to {args.out}")
    return 0


def _render_reconstruction(tree: Any, data: _Leaves, mean: np.ndarray, sd: np.ndarray, faces: np.ndarray, path: Path,
                           args: argparse.Namespace, notes: dict[str, str]) -> None:
    """``tree_shapes.png``: the leaves' shapes and the internal nodes' posterior means, coloured by the vertices' sd."""
    from .render import TREE_SHAPE_SIZE, render_tree_shapes

    verts = np.empty((len(tree.names), *mean.shape[1:]))
    values = np.zeros(verts.shape[:2])
    verts[tree.leaves] = data.vertices
    verts[tree.internal], values[tree.internal] = mean, sd
    options: dict[str, Any] = {"up": args.up}
    if args.view is not None:
        options["view"] = args.view
    render_tree_shapes(tree, verts, faces, path, values=values, value_label="posterior sd of each vertex", notes=notes,
                       size=min(args.size, TREE_SHAPE_SIZE),
                       title="the leaves' shapes and the posterior mean shape at each internal node", **options)


def _node_meshes(data: _Leaves, mean: np.ndarray, sd: np.ndarray):
    """Vertices ``(n, V, 3)`` of posterior mean shapes and vertex sds ``(n, V)``."""
    if data.prepared is not None:
        p = data.prepared
        rows, faces, frame, base = p.basis_rows, p.mesh.faces, p.frame, p.mesh.vertices
        start = p.start_coefficients()
    else:
        run = data.run
        from .synthesis import BasisRows

        rows = BasisRows(data.simulator.basis, run.points)(0, len(run.points))
        faces, base = run.faces, run.start
        from .simulator import ShapeFrame

        frame = ShapeFrame(np.asarray(run._group.attrs["frame_centre"]), float(run._group.attrs["frame_scale"]))
        start = run.origin
    rows = rows if isinstance(rows, np.ndarray) else rows(0, len(base))
    verts = base[None] + frame.scale * np.einsum("kv,nkc->nvc", rows, mean - start)
    sd_v = frame.scale * np.sqrt(np.einsum("kv,nk->nv", rows * rows, sd * sd))
    return verts, sd_v, faces


def render_conditioned(
    summary: Mapping[str, np.ndarray], faces: Any, path: Any, *, n: int = 6, size: int = 240, up: Any = None
) -> Any:
    """A PNG strip of the conditioned mean shape at ``n`` times, coloured by the vertices' sd.

    The colour map runs from 0 to the largest sd of the run (the same in every panel); an
    exactly observed frame shows the map's low end everywhere.

    Parameters
    ----------
    summary : mapping
        :func:`conditioned_summary` (or ``stochshape.load(DIR).conditioned``).
    faces : (F, 3) the run's triangles.
    path : the PNG to write.
    n, size, up : panels, panel size in pixels, the up axis (:func:`stochshape.render.render_mesh`).
    """
    from PIL import Image

    from .atomic import atomic_path
    from .render import _caption, _label, frame_bounds, frame_indices, render_mesh

    mean, sd, times = summary["mean_vertices"], summary["sd_vertices"], summary["times"]
    picks = frame_indices(len(times), min(n, len(times)))
    bounds = frame_bounds(mean[picks])
    high = float(sd.max()) if float(sd.max()) > 0 else 1.0
    panels = []
    for i in picks:
        image = render_mesh(mean[i], faces, size=(size, size), up=up, bounds=bounds, values=sd[i],
                            value_range=(0.0, high))
        _label(image, f"t = {float(times[i]):.2f}")
        panels.append(image)
    strip = Image.new("RGB", (size * len(panels), size), (255, 255, 255))
    for j, image in enumerate(panels):
        strip.paste(image, (j * size, 0))
    _caption(strip, f"conditioned mean, coloured by the sd of each vertex: 0 (dark) to {high:.3g} (light), mesh units")
    with atomic_path(path) as tmp:
        strip.save(tmp, format="PNG")
    return path
