"""Mesh sequences: one mesh file per frame of a run, for ParaView, Blender or MeshLab.

:func:`export_run` writes frame ``i`` of a run (of one path) as ``frame_0000.EXT``, ...,
with the frame's time in the file (a PLY ``comment time ...`` header line, an OBJ
``# time ...`` line, or the ``timestep`` of a ParaView ``.pvd`` collection for VTK) and a
``frames.csv`` index (``frame,time,file``). Vertex positions are written as doubles (PLY,
VTK) or with 17 significant digits (OBJ), so they read back exactly.

Formats: ``ply`` (binary little endian), ``obj``, and ``vtk`` (``.vtu`` files and a
``series.pvd`` time series, through the optional package meshio:
``pip install 'stochshape[export]'``).

A run along a tree (``stochshape simulate --tree``) has nodes, not frames:
:func:`export_nodes` (which :func:`export_run` hands such a run to) writes each node's
shape as ``NAME.EXT``, named as the node, with a ``nodes.csv`` index
(``node,parent,depth,leaf,file``) and the node's name and depth in the file (PLY
``comment node ...`` and ``comment depth ...`` lines, OBJ ``#`` lines); for VTK a
``nodes.pvd`` collection holds every node as one named block, so that ParaView opens the
whole tree at once. It writes no ``frames.csv`` and no ``series.pvd``: the nodes are not a
time series (two leaves may have one depth), so ``stochshape fit`` does not read them as one.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from .atomic import atomic_path
from .errors import InputError, StochShapeError
from .resources import optional_package

__all__ = [
    "FORMATS", "NODES_COLLECTION", "NODES_INDEX", "export_run", "export_nodes", "node_file_names", "write_ply",
    "write_obj",
]

#: The formats :func:`export_run` writes.
FORMATS: tuple[str, ...] = ("ply", "obj", "vtk")
#: The index of an export of a tree run: ``node,parent,depth,leaf,file`` lines.
NODES_INDEX = "nodes.csv"
#: The ParaView collection of a VTK export of a tree run: every node one named block, with no time.
NODES_COLLECTION = "nodes.pvd"


def write_ply(
    path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, time: float | None = None,
    comments: Sequence[str] = (),
) -> None:
    """A binary little-endian PLY file of a triangle mesh, with double vertex coordinates.

    ``time`` and each of ``comments`` (one line each) become ``comment`` lines of the header.
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    header = ["ply", "format binary_little_endian 1.0", "comment written by stochshape"]
    if time is not None:
        header.append(f"comment time {time!r}")
    header += [f"comment {_one_line(c)}" for c in comments]
    header += [
        f"element vertex {len(v)}", "property double x", "property double y", "property double z",
        f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header",
    ]
    rows = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rows["n"] = 3
    rows["i"] = faces
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(v.tobytes())
            fh.write(rows.tobytes())


def write_obj(
    path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, time: float | None = None,
    comments: Sequence[str] = (),
) -> None:
    """A Wavefront OBJ file of a triangle mesh, coordinates with 17 significant digits (exact).

    ``time`` and each of ``comments`` (one line each) become ``#`` lines at the top.
    """
    lines = ["# written by stochshape"] + ([f"# time {time!r}"] if time is not None else [])
    lines += [f"# {_one_line(c)}" for c in comments]
    body = "\n".join(f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(vertices, dtype=np.float64).tolist())
    tris = "\n".join(f"f {a} {b} {c}" for a, b, c in (np.asarray(faces) + 1).tolist())
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + body + "\n" + tris + "\n")


def _one_line(text: str) -> str:
    """A comment's text on one line (line breaks would end a header line early)."""
    return " ".join(str(text).split())


def _write_vtu(path: Path, vertices: np.ndarray, faces: np.ndarray, time: float) -> None:
    meshio = optional_package("meshio", "export", "writing VTK")
    with atomic_path(path) as tmp:
        meshio.write(tmp, meshio.Mesh(np.asarray(vertices, dtype=np.float64), [("triangle", np.asarray(faces))]),
                     file_format="vtu")


def _write_pvd(path: Path, entries: Sequence[tuple[Any, str]], *, parts: bool = False) -> None:
    """A ParaView collection of ``(time, file)`` entries, a time series; with ``parts``, of
    ``(name, file)`` entries, the named blocks of one dataset without time."""
    if parts:
        items = "\n".join(f'    <DataSet part="{i}" name={quoteattr(str(name))} file={quoteattr(file)}/>'
                          for i, (name, file) in enumerate(entries))
    else:
        items = "\n".join(f'    <DataSet timestep="{t!r}" part="0" file={quoteattr(file)}/>' for t, file in entries)
    text = (
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
        f"  <Collection>\n{items}\n  </Collection>\n</VTKFile>\n"
    )
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise InputError(f"export format must be one of {', '.join(FORMATS)}; got {fmt!r}")


def _new_folder(out: Path, names: Sequence[str]) -> None:
    """Make ``out``, refusing in one line if any of the export's files ``names`` is there already."""
    there = [name for name in names if os.path.lexists(out / name)]
    if there:
        raise InputError(
            f"{str(out)!r} already holds {', '.join(there[:3])}{' ...' if len(there) > 3 else ''}, which the export "
            "would replace; export into a new folder (stochshape export --out replaces only an earlier export)"
        )
    out.mkdir(parents=True, exist_ok=True)


def _write_mesh(fmt: str, path: Path, vertices: np.ndarray, faces: np.ndarray, vtk_time: float, *,
                time: float | None = None, comments: Sequence[str] = ()) -> None:
    """One mesh file of an export: PLY or OBJ (with ``time`` and ``comments``), or VTU (at ``vtk_time``)."""
    if fmt == "ply":
        write_ply(path, vertices, faces, time=time, comments=comments)
    elif fmt == "obj":
        write_obj(path, vertices, faces, time=time, comments=comments)
    else:
        _write_vtu(path, vertices, faces, vtk_time)


def export_run(
    run,
    folder: str | os.PathLike,
    fmt: str = "ply",
    *,
    path: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Path]:
    """Write every frame of a run as a mesh file into ``folder``.

    Parameters
    ----------
    run : a :class:`stochshape.store.Run` (``stochshape.load(DIR)``).
    folder : where the files go (created); none of the files it writes may be there already.
    fmt : ``"ply"``, ``"obj"`` or ``"vtk"``.
    path : which path of an ensemble (required when the run has several).
    progress : called with 1 after each frame is written.

    Returns
    -------
    The files written, frames first (then ``frames.csv``, and ``series.pvd`` for VTK); for a
    run along a tree, those of :func:`export_nodes`.
    """
    if tree_nodes(run) is not None:
        return export_nodes(run, folder, fmt, path=path, progress=progress)
    _check_format(fmt)
    out = Path(folder)
    ext = "vtu" if fmt == "vtk" else fmt
    names = [f"frame_{i:04d}.{ext}" for i in range(len(run.times))] + ["frames.csv"] + (["series.pvd"] * (fmt == "vtk"))
    _new_folder(out, names)
    faces = run.faces
    written, rows = [], ["frame,time,file"]
    for i, t in enumerate(run.times.tolist()):
        name = f"frame_{i:04d}.{ext}"
        _write_mesh(fmt, out / name, run.frame(i, path), faces, t, time=t)
        written.append(out / name)
        rows.append(f"{i},{t!r},{name}")
        if progress is not None:
            progress(1)
    with atomic_path(out / "frames.csv") as tmp:
        tmp.write_text("\n".join(rows) + "\n")
    written.append(out / "frames.csv")
    if fmt == "vtk":
        _write_pvd(out / "series.pvd", [(t, p.name) for t, p in zip(run.times.tolist(), written)])
        written.append(out / "series.pvd")
    return written


def tree_nodes(run: Any) -> list[str] | None:
    """The node names of a run along a tree, in preorder, or ``None`` for a run in time."""
    try:
        attrs = run._group.attrs
    except (AttributeError, StochShapeError):  # a summary-only run has no arrays, and no nodes
        return None
    return list(attrs["nodes"]) if "nodes" in attrs else None


#: The characters a node's file name keeps; any other becomes ``_``.
_SAFE = re.compile(r"[^A-Za-z0-9._+-]")


def node_file_names(names: Sequence[str], ext: str) -> list[str]:
    """The file of each node: ``NAME.EXT``, the name made safe for every file system.

    A name keeps its letters, digits and ``._+-``; any other character (a path separator, a
    space, a quote) becomes ``_``, and a leading ``.`` (a hidden file, ``..``) a ``_`` too.
    Two names that would then give one file, or two that differ only in case (one file on
    macOS and Windows), get ``~2``, ``~3``, ... after the later ones, in node order.
    ``nodes.csv`` says which file holds which node.
    """
    out: list[str] = []
    taken: set[str] = set()
    for name in names:
        stem = _SAFE.sub("_", str(name)) or "_"
        if stem.startswith("."):
            stem = "_" + stem[1:]
        candidate, k = stem, 1
        while f"{candidate}.{ext}".lower() in taken or f"{candidate}.{ext}".lower() == NODES_INDEX:
            k += 1
            candidate = f"{stem}~{k}"
        taken.add(f"{candidate}.{ext}".lower())
        out.append(f"{candidate}.{ext}")
    return out


def _csv_field(text: str) -> str:
    """A CSV field, quoted when it holds a comma, a quote or a line break."""
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def export_nodes(
    run: Any,
    folder: str | os.PathLike,
    fmt: str = "ply",
    *,
    path: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Path]:
    """Write the shape at every node of a run along a tree as a mesh file into ``folder``.

    Parameters
    ----------
    run : a :class:`stochshape.store.Run` of ``stochshape simulate --tree`` (``stochshape.load(DIR)``).
    folder : where the files go (created); none of the files it writes may be there already.
    fmt : ``"ply"``, ``"obj"`` or ``"vtk"`` (``.vtu`` files).
    path : which path of an ensemble (required when the run has several).
    progress : called with 1 after each node is written.

    Returns
    -------
    The files written: one per node, in preorder (:func:`node_file_names`), then ``nodes.csv``
    (``node,parent,depth,leaf,file``; the root's parent is empty, ``leaf`` is 1 or 0), then
    for VTK ``nodes.pvd`` (:data:`NODES_COLLECTION`).

    Raises
    ------
    InputError
        For a run in time (use :func:`export_run`), a format not in :data:`FORMATS`, or
        files of the export already in ``folder``.
    """
    names = tree_nodes(run)
    if names is None:
        raise InputError(f"the run in {str(run.folder)!r} is not along a tree; export its frames with export_run")
    _check_format(fmt)
    from .trees import read_tree

    tree = read_tree(str(run._group.attrs["tree"]))
    if list(tree.names) != names:
        raise InputError(
            f"the tree stored with the run in {str(run.folder)!r} does not name its nodes; the run is damaged, "
            "simulate it again"
        )
    out = Path(folder)
    files = node_file_names(names, "vtu" if fmt == "vtk" else fmt)
    _new_folder(out, [*files, NODES_INDEX, *([NODES_COLLECTION] if fmt == "vtk" else [])])
    faces = run.faces
    depth = tree.depth
    leaf = {int(i) for i in tree.leaves}
    written, rows = [], ["node,parent,depth,leaf,file"]
    for i, (name, file) in enumerate(zip(names, files)):
        notes = [f"node {name}", f"depth {float(depth[i])!r}"]
        _write_mesh(fmt, out / file, run.frame(i, path), faces, float(depth[i]), comments=notes)
        written.append(out / file)
        parent = "" if tree.parent[i] < 0 else names[int(tree.parent[i])]
        rows.append(",".join([_csv_field(name), _csv_field(parent), repr(float(depth[i])), str(int(i in leaf)),
                              _csv_field(file)]))
        if progress is not None:
            progress(1)
    with atomic_path(out / NODES_INDEX) as tmp:
        tmp.write_text("\n".join(rows) + "\n", encoding="utf-8")
    written.append(out / NODES_INDEX)
    if fmt == "vtk":  # every node one named block: ParaView opens the whole tree at once
        _write_pvd(out / NODES_COLLECTION, list(zip(names, files)), parts=True)
        written.append(out / NODES_COLLECTION)
    return written
