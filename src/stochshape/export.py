"""Mesh sequences: one mesh file per frame of a run, for ParaView, Blender or MeshLab.

:func:`export_run` writes frame ``i`` of a run (of one path) as ``frame_0000.EXT``, ...,
with the frame's time in the file (a PLY ``comment time ...`` header line, an OBJ
``# time ...`` line, or the ``timestep`` of a ParaView ``.pvd`` collection for VTK) and a
``frames.csv`` index (``frame,time,file``). Vertex positions are written as doubles (PLY,
VTK) or with 17 significant digits (OBJ), so they read back exactly.

Formats: ``ply`` (binary little endian), ``obj``, and ``vtk`` (``.vtu`` files and a
``series.pvd`` time series, through the optional package meshio:
``pip install 'stochshape[export]'``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .errors import InputError
from .resources import optional_package

__all__ = ["FORMATS", "export_run", "write_ply", "write_obj"]

#: The formats :func:`export_run` writes.
FORMATS: tuple[str, ...] = ("ply", "obj", "vtk")


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, time: float | None = None) -> None:
    """A binary little-endian PLY file of a triangle mesh, with double vertex coordinates."""
    v = np.ascontiguousarray(vertices, dtype="<f8")
    header = ["ply", "format binary_little_endian 1.0", "comment written by stochshape"]
    if time is not None:
        header.append(f"comment time {time!r}")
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


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *, time: float | None = None) -> None:
    """A Wavefront OBJ file of a triangle mesh, coordinates with 17 significant digits (exact)."""
    lines = ["# written by stochshape"] + ([f"# time {time!r}"] if time is not None else [])
    body = "\n".join(f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(vertices, dtype=np.float64).tolist())
    tris = "\n".join(f"f {a} {b} {c}" for a, b, c in (np.asarray(faces) + 1).tolist())
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + body + "\n" + tris + "\n")


def _write_vtu(path: Path, vertices: np.ndarray, faces: np.ndarray, time: float) -> None:
    meshio = optional_package("meshio", "export", "writing VTK")
    with atomic_path(path) as tmp:
        meshio.write(tmp, meshio.Mesh(np.asarray(vertices, dtype=np.float64), [("triangle", np.asarray(faces))]),
                     file_format="vtu")


def _write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    items = "\n".join(f'    <DataSet timestep="{t!r}" part="0" file="{name}"/>' for t, name in entries)
    text = (
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
        f"  <Collection>\n{items}\n  </Collection>\n</VTKFile>\n"
    )
    with atomic_path(path) as tmp:
        tmp.write_text(text)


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
    The files written, frames first (then ``frames.csv``, and ``series.pvd`` for VTK).
    """
    if fmt not in FORMATS:
        raise InputError(f"export format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    out = Path(folder)
    ext = "vtu" if fmt == "vtk" else fmt
    names = [f"frame_{i:04d}.{ext}" for i in range(len(run.times))] + ["frames.csv"] + (["series.pvd"] * (fmt == "vtk"))
    there = [name for name in names if os.path.lexists(out / name)]
    if there:
        raise InputError(
            f"{str(out)!r} already holds {', '.join(there[:3])}{' ...' if len(there) > 3 else ''}, which the export "
            "would replace; export into a new folder (stochshape export --out replaces only an earlier export)"
        )
    out.mkdir(parents=True, exist_ok=True)
    faces = run.faces
    written, rows = [], ["frame,time,file"]
    for i, t in enumerate(run.times.tolist()):
        name = f"frame_{i:04d}.{ext}"
        vertices = run.frame(i, path)
        if fmt == "ply":
            write_ply(out / name, vertices, faces, time=t)
        elif fmt == "obj":
            write_obj(out / name, vertices, faces, time=t)
        else:
            _write_vtu(out / name, vertices, faces, t)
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
