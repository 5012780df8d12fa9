"""Reading meshes exactly as their files hold them.

A mesh file comes in as written: no vertex is merged, dropped or renumbered, and no face
is removed. What is wrong with it is an error naming the problem, where it is and the
fix (:class:`~stochshape.errors.MeshError` subclasses from :mod:`stochshape.meshcheck`);
repairs happen only when asked for (:func:`load_mesh` with ``repair=True``, the command
line's ``--repair``), and each one says what it changed.

Formats: Wavefront OBJ is read by this module (``v`` and ``f`` lines; polygons are split
into triangle fans around their first corner; other elements are ignored), so that its
1-based and negative indices are checked rather than guessed; PLY, STL, OFF, GLB and the
other formats trimesh reads go through trimesh with its processing off, then through the
same checks.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from .errors import InputError, MeshError
from .mesh import Mesh
from .validation import check_magnitude

__all__ = ["BUILTIN_PREFIX", "read_mesh", "load_mesh", "load_shape"]

BUILTIN_PREFIX = "builtin:"

#: File extensions read through trimesh (besides ``.obj``, read here).
TRIMESH_FORMATS: tuple[str, ...] = (".ply", ".stl", ".off", ".glb", ".gltf", ".3mf", ".dae")

#: How each format's first bytes look, to tell a mislabelled file from a broken one.
_SIGNATURES: tuple[tuple[bytes, str], ...] = (
    (b"ply", "PLY"),
    (b"solid", "ASCII STL"),
    (b"OFF", "OFF"),
    (b"glTF", "binary glTF (.glb)"),
    (b"PK", "a zip archive"),
)


def read_mesh(path: str | os.PathLike, *, zero_based: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and faces a mesh file holds, unchecked beyond its syntax.

    Parameters
    ----------
    path : a mesh file.
    zero_based : read an OBJ file's face indices as 0-based (a common export bug);
        otherwise an index 0 is an error.

    Returns
    -------
    ``(vertices (V, 3) float64, faces (F, 3) int64)``, exactly as written (polygons split
    into triangle fans).

    Raises
    ------
    InputError
        If the path is missing, a folder, not a regular file, or empty.
    MeshError
        If the file cannot be parsed, holds no triangle, or (OBJ) indexes vertices that do
        not exist; the message names the line.
    """
    return _read(Path(path), zero_based)[:2]


def _read(p: Path, zero_based: bool) -> tuple[np.ndarray, np.ndarray, bytes]:
    if not p.exists():
        raise InputError(f"mesh file {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"{str(p)!r} is a folder, not a mesh file; give the path of an .obj, .ply, .stl or .off file")
    if not p.is_file():
        raise InputError(f"{str(p)!r} is not a regular file (a device or pipe); give the path of a mesh file")
    data = p.read_bytes()
    if not data.strip():
        raise InputError(f"mesh file {str(p)!r} is empty")
    suffix = p.suffix.lower()
    if suffix == ".obj":
        return (*_read_obj(data, str(p), zero_based), data)
    if suffix in TRIMESH_FORMATS:
        return (*_read_with_trimesh(p, suffix), data)
    raise InputError(
        f"cannot tell the format of {str(p)!r} from its extension {suffix or '(none)'!r}; "
        f"mesh files must end in .obj, {', '.join(TRIMESH_FORMATS)}"
    )


def load_mesh(path: str | os.PathLike, *, repair: bool = False) -> Mesh:
    """Read a triangle mesh file and check it, or repair it when asked.

    The checks (:func:`stochshape.meshcheck.describe_defects`) refuse NaN or infinite
    coordinates, 0-based or out-of-range indices, degenerate and duplicate faces,
    unreferenced vertices and duplicate vertices (within ``1e-12`` of the bounding-box
    diagonal: tolerances are relative to the mesh's size). Whether the surface is closed,
    manifold or of genus 0 is left to the parameterisation that needs it.

    Parameters
    ----------
    path : a mesh file (see :func:`read_mesh` for the formats).
    repair : fix what the checks would refuse (:func:`stochshape.meshcheck.repair_mesh`:
        read 0-based OBJ indices as such, drop non-finite vertices with their faces, merge
        duplicate vertices, drop degenerate and duplicate faces, drop unreferenced
        vertices) and list each change in :attr:`~stochshape.mesh.Mesh.repairs`.

    Returns
    -------
    Mesh, with the file's path as ``source`` and its ``sha256``; it unpacks as
    ``vertices, faces``.

    Raises
    ------
    MeshError
        The subclass naming the first defect, where it is, and the fix (``--repair``).
    """
    from .meshcheck import FaceIndexError  # scipy, loaded when a file is

    p = Path(path)
    repairs: list[str] = []
    try:
        v, f, data = _read(p, zero_based=False)
    except FaceIndexError as exc:
        if not (repair and "0-based" in str(exc)):
            raise
        v, f, data = _read(p, zero_based=True)
        repairs.append("read the OBJ face indices as 0-based (the file uses index 0)")
    if np.all(np.isfinite(v)):  # NaN and infinities are named by the defect checks
        check_magnitude(v, f"the vertices of {str(p)!r}")
    # the Mesh refuses (or repairs) the defects, naming the file and --repair
    return Mesh(v, f, source=str(p), sha256=hashlib.sha256(data).hexdigest(), repairs=tuple(repairs), repair=repair)


def load_shape(spec: str, *, repair: bool = False) -> Mesh:
    """A mesh from ``"builtin:NAME"`` (:mod:`stochshape.shapes`) or a file path (:func:`load_mesh`)."""
    if not isinstance(spec, str) or not spec.strip():
        raise InputError(
            f"the shape must be 'builtin:NAME' or the path of a mesh file, got {spec!r}; "
            "e.g. builtin:blob or meshes/spot.obj"
        )
    if spec.startswith(BUILTIN_PREFIX):
        from .shapes import builtin

        v, f = builtin(spec[len(BUILTIN_PREFIX) :])
        return Mesh(v, f, source=spec)
    return load_mesh(spec, repair=repair)


# -- OBJ ----------------------------------------------------------------------------------------


def _read_obj(data: bytes, name: str, zero_based: bool) -> tuple[np.ndarray, np.ndarray]:
    head = data.lstrip()[:8]
    for signature, kind in _SIGNATURES:
        if head.startswith(signature):
            raise MeshError(
                f"{name!r} is named .obj but holds {kind} data; rename it with the extension of its format"
            )
    if b"\0" in data[:65536]:
        raise MeshError(f"{name!r} is named .obj but holds binary data; a Wavefront OBJ file is text")
    text = data.decode("utf-8", errors="replace")
    vertices: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    face_lines: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            if len(parts) < 4:
                raise MeshError(f"{name!r} line {number}: a vertex needs three coordinates, got {line.strip()!r}")
            try:
                vertices.append([float(x) for x in parts[1:4]])
            except ValueError:
                raise MeshError(
                    f"{name!r} line {number}: vertex coordinates are not numbers: {line.strip()!r}"
                ) from None
        elif key == "f":
            corners = [_obj_index(token, len(vertices), name, number, zero_based) for token in parts[1:]]
            if len(corners) < 3:
                raise MeshError(f"{name!r} line {number}: a face needs at least three corners, got {line.strip()!r}")
            for i in range(1, len(corners) - 1):  # a triangle fan around the first corner
                faces.append((corners[0], corners[i], corners[i + 1]))
                face_lines.append(number)
    if not faces:
        raise MeshError(f"{name!r} holds no faces ('f' lines); give a triangle mesh file")
    v = np.array(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.array(faces, dtype=np.int64)
    bad = np.flatnonzero((f < 0).any(axis=1) | (f >= len(v)).any(axis=1))
    if bad.size:
        from .meshcheck import FaceIndexError

        i = int(bad[0])
        raise FaceIndexError(
            f"{name!r} line {face_lines[i]}: face {i} indexes vertex {int(f[i].max()) + (0 if zero_based else 1)} "
            f"but the file defines {len(v)} vertices ({bad.size} face(s) out of range); fix the indices"
        )
    return v, f


def _obj_index(token: str, n_defined: int, name: str, line: int, zero_based: bool) -> int:
    """The 0-based vertex index of one face corner (``i``, ``i/t``, ``i/t/n`` or ``i//n``)."""
    text = token.split("/", 1)[0]
    try:
        i = int(text)
    except ValueError:
        raise MeshError(f"{name!r} line {line}: face corner {token!r} is not a vertex index") from None
    if i < 0:  # relative to the vertices defined so far
        return n_defined + i
    if i == 0 and not zero_based:
        from .meshcheck import FaceIndexError

        raise FaceIndexError(
            f"{name!r} line {line}: a face uses vertex index 0, but OBJ indices start at 1, so the file looks "
            "0-based; load it with --repair to read its indices as 0-based, or add 1 to every index"
        )
    return i if zero_based else i - 1


# -- other formats --------------------------------------------------------------------------------


def _read_with_trimesh(path: Path, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False, maintain_order=True)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise MeshError(
            f"could not read {str(path)!r} as {suffix[1:].upper()}: {type(exc).__name__}: {exc}; check that the file "
            "is complete and that its extension matches its format"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{str(path)!r} holds no triangles; give a triangle mesh file")
    return np.array(mesh.vertices, dtype=np.float64), np.array(mesh.faces, dtype=np.int64)
