"""A run on disk: the arrays of a run folder, and :func:`load` to open one.

``stochshape simulate`` writes each run into a folder (see :mod:`stochshape.runfolder`)::

    RUN/config.toml          the full configuration and the run record
    RUN/quality.json         the map's quality report
    RUN/trajectory.zarr/     the arrays (below), in Zarr format
    RUN/summary.npz          per-frame summaries, for ensembles run with --summary-only
    RUN/trajectory.png, .gif rendered pictures

The Zarr group ``trajectory.zarr`` holds

======================  ===========================  ==========================================
array                   shape                        what
======================  ===========================  ==========================================
``vertices``            ``(T+1, V, 3)``              vertex positions (``(P, T+1, V, 3)`` for
                                                     ``P`` paths); absent with ``--summary-only``
``paths``               ``(T+1, K, 3)`` or with P    the process' coefficient paths from ``origin``
``coefficients``        as ``paths``                 the shape's coefficients, when the run encoded
                                                     its start shape (a process that depends on
                                                     its state)
``origin``              ``(K, 3)``                   where the process started
``times``               ``(T+1,)``                   the time grid
``faces``               ``(F, 3)``                   the triangles
``start``, ``points``   ``(V, 3)``                   the start vertices and their map to the sphere
======================  ===========================  ==========================================

Chunks follow the synthesis blocks (:class:`~stochshape.synthesis.BlockLayout`): one path,
one block of frames, one block of vertices, so every chunk is written once, by one
writer, and a frame of a path is read without reading the others. Zarr is used because it
stores chunked, compressed arrays that many processes can write at once (a chunk is a
file), that numpy-style indexing reads piece by piece, and that Dask reads directly
(``dask.array.from_zarr``).
"""

from __future__ import annotations

import json
import os
import tomllib
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["ARRAYS", "CONFIG", "QUALITY", "SUMMARY", "Run", "create_store", "write_description", "load"]

ARRAYS = "trajectory.zarr"
CONFIG = "config.toml"
QUALITY = "quality.json"
SUMMARY = "summary.npz"
#: What :func:`load` reads of a run folder, and so checks against its marker (not the pictures).
READ = (f"{ARRAYS}/", CONFIG, QUALITY, SUMMARY)


def _codec():
    import zarr

    return zarr.codecs.BloscCodec(cname="lz4", clevel=1, shuffle="shuffle")


def create_store(
    folder: str | os.PathLike,
    *,
    n_paths: int | None,
    times: np.ndarray,
    faces: np.ndarray,
    start: np.ndarray,
    points: np.ndarray,
    origin: np.ndarray,
    frame_block: int,
    vertex_block: int,
    dtype: str = "float64",
    vertices: bool = True,
    coefficients: bool = True,
    attributes: dict[str, Any] | None = None,
):
    """Create the Zarr group of a run in ``folder`` and return it (the path arrays still empty).

    ``n_paths`` is ``None`` for a single path (arrays without the path axis).
    """
    import zarr

    group = zarr.open_group(Path(folder) / ARRAYS, mode="w")
    lead = () if n_paths is None else (n_paths,)
    one = () if n_paths is None else (1,)
    T1, V, K = len(times), len(start), len(origin)
    if vertices:
        group.create_array(
            "vertices", shape=(*lead, T1, V, 3), chunks=(*one, frame_block, vertex_block, 3), dtype=dtype,
            compressors=_codec(),
        )
    group.create_array("paths", shape=(*lead, T1, K, 3), chunks=(*one, T1, K, 3), dtype="float64", compressors=_codec())
    if coefficients:
        group.create_array(
            "coefficients", shape=(*lead, T1, K, 3), chunks=(*one, T1, K, 3), dtype="float64", compressors=_codec()
        )
    for name, value in (("origin", origin), ("times", times), ("faces", faces), ("start", start), ("points", points)):
        group.create_array(name, data=np.ascontiguousarray(value), compressors=_codec())
    group.attrs.update({"single": n_paths is None, **(attributes or {})})
    return group


def write_description(folder: str | os.PathLike, config: dict[str, Any], quality: dict[str, Any]) -> list[str]:
    """Write a run's ``config.toml`` (with its record) and ``quality.json`` into ``folder``; return their names."""
    from .atomic import atomic_path
    from .config import write_config

    write_config(Path(folder) / CONFIG, config)
    with atomic_path(Path(folder) / QUALITY) as tmp:
        tmp.write_text(json.dumps(quality, indent=2) + "\n")
    return [CONFIG, QUALITY]


class Run:
    """A finished run, opened from its folder without reading its arrays.

    Attributes are read on first access. :attr:`vertices` (and :attr:`paths`,
    :attr:`coefficients`) are Zarr arrays: index them like numpy arrays
    (``run.vertices[10]`` is frame 10, ``run.vertices[3, -1]`` the last frame of path 3)
    to read only those chunks; ``run.vertices[...]`` reads everything.
    """

    def __init__(self, folder: str | os.PathLike) -> None:
        from .runfolder import read_marker, verify_folder

        self.folder = Path(folder)
        if not self.folder.exists():
            raise InputError(f"the run folder {str(self.folder)!r} does not exist; give the --out folder of a "
                             "finished stochshape simulate")
        if not (self.folder / CONFIG).is_file():
            raise InputError(
                f"{str(self.folder)!r} is not a stochshape run folder (no {CONFIG}); give the --out folder of "
                "a finished stochshape simulate"
            )
        marker = read_marker(self.folder)
        if marker is not None and marker.get("command") != "simulate":
            raise InputError(
                f"{str(self.folder)!r} holds the output of stochshape {marker['command']}, not a run; give the "
                "--out folder of a finished stochshape simulate"
            )
        verify_folder(self.folder, only=READ)  # every file it was written with, at its size: a missing chunk is refused
        self._has_arrays = (self.folder / ARRAYS).is_dir()

    def verify(self) -> Run:
        """Check every file of the run against the checksum it was written with (reads them all); return the run.

        Raises :class:`~stochshape.errors.InputError` naming a file that is missing or
        damaged. :func:`load` checks only that each file is there at its size.
        """
        from .runfolder import verify_folder

        verify_folder(self.folder, checksums=True, only=READ)
        return self

    def _damaged(self, what: str, exc: BaseException) -> InputError:
        return InputError(
            f"the run in {str(self.folder)!r} is damaged: its {what} cannot be read ({type(exc).__name__}: {exc}); "
            "copy it again whole, or rerun it"
        )

    @cached_property
    def _group(self):
        import zarr

        if not self._has_arrays:
            held = "it holds summaries only" if (self.folder / SUMMARY).is_file() else "nor a summary"
            raise InputError(f"the run in {str(self.folder)!r} has no {ARRAYS} ({held})")
        try:
            group = zarr.open_group(self.folder / ARRAYS, mode="r")
            group.attrs.asdict()
        except Exception as exc:  # zarr raises many kinds on damaged metadata
            raise self._damaged(f"{ARRAYS} metadata", exc) from None
        return group

    def _array(self, name: str, what: str):
        try:
            present = name in self._group
            array = self._group[name] if present else None
        except InputError:
            raise
        except Exception as exc:
            raise self._damaged(f"array {name!r}", exc) from None
        if not present:
            raise InputError(f"the run in {str(self.folder)!r} holds no {what}")
        return array

    def _read(self, name: str) -> np.ndarray:
        array = self._array(name, name)
        try:
            return array[...]
        except Exception as exc:
            raise self._damaged(f"array {name!r}", exc) from None

    @cached_property
    def config(self) -> dict[str, Any]:
        """The run's configuration (with its ``[record]``), as a dict."""
        try:
            with open(self.folder / CONFIG, "rb") as fh:
                return tomllib.load(fh)
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
            raise self._damaged(CONFIG, exc) from None

    @cached_property
    def quality(self) -> dict[str, Any]:
        """The map's quality report."""
        try:
            return json.loads((self.folder / QUALITY).read_text(encoding="utf-8"))
        except (ValueError, OSError) as exc:
            raise self._damaged(QUALITY, exc) from None

    @property
    def n_paths(self) -> int | None:
        """Number of paths, or ``None`` for a single-path run."""
        single = self._group.attrs.get("single")
        if not isinstance(single, bool):
            raise self._damaged(f"{ARRAYS} attributes", KeyError("single"))
        return None if single else int(self._array("paths", "paths").shape[0])

    @property
    def vertices(self):
        """``(T+1, V, 3)`` (or ``(P, T+1, V, 3)``) vertex positions, a Zarr array."""
        return self._array("vertices", "vertices (it was run with --summary-only)")

    @property
    def paths(self):
        """The process' coefficient paths from :attr:`origin`, a Zarr array."""
        return self._array("paths", "paths")

    @property
    def coefficients(self):
        """The shape's coefficient paths, a Zarr array.

        Present when the run encoded its start shape (a process that depends on its state);
        a state-independent process (Brownian, fractional Brownian motion) moves the mesh by
        its increments alone, and :attr:`paths` are those increments (from zero).
        """
        return self._array(
            "coefficients",
            "coefficients (its process moves the mesh by increments alone, so the start shape was not encoded; "
            "paths holds the increments)",
        )

    @cached_property
    def origin(self) -> np.ndarray:
        """(K, 3) where the process started."""
        return self._read("origin")

    @cached_property
    def times(self) -> np.ndarray:
        """(T+1,) the time grid."""
        return self._read("times")

    @cached_property
    def faces(self) -> np.ndarray:
        """(F, 3) the triangles."""
        return self._read("faces")

    @cached_property
    def start(self) -> np.ndarray:
        """(V, 3) the vertices at the start."""
        return self._read("start")

    @cached_property
    def points(self) -> np.ndarray:
        """(V, 3) the map of the vertices to the sphere."""
        return self._read("points")

    @cached_property
    def conditioned(self) -> dict[str, np.ndarray]:
        """The conditioned mean and pointwise spread of a conditioned run (:mod:`stochshape.conditioning`)."""
        path = self.folder / "conditioned.npz"
        if not path.is_file():
            raise InputError(f"the run in {str(self.folder)!r} has no conditioned.npz (it was not conditioned)")
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    @cached_property
    def summary(self) -> dict[str, np.ndarray]:
        """The ensemble summaries (``mean``, ``variance``, ...), for runs with ``--summary-only``."""
        path = self.folder / SUMMARY
        if not path.is_file():
            raise InputError(f"the run in {str(self.folder)!r} has no {SUMMARY} (it was not run with --summary-only)")
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    @property
    def nodes(self) -> list[str]:
        """The node names of a run along a tree (:mod:`stochshape.trees`), in preorder."""
        if "nodes" not in self._group.attrs:
            raise InputError(f"the run in {str(self.folder)!r} is not a run along a tree (stochshape simulate --tree)")
        return list(self._group.attrs["nodes"])

    def node(self, name: str) -> np.ndarray:
        """(V, 3) the vertices at the tree node ``name`` (``(P, V, 3)`` for an ensemble)."""
        nodes = self.nodes
        if name not in nodes:
            raise InputError(f"the tree has no node {name!r}; its nodes are {', '.join(nodes)}")
        i = nodes.index(name)
        return np.asarray(self.vertices[i] if self.n_paths is None else self.vertices[:, i])

    def frame(self, index: int, path: int | None = None) -> np.ndarray:
        """(V, 3) the vertices of one frame (of path ``path`` for an ensemble)."""
        n = self.n_paths
        if n is None:
            if path not in (None, 0):
                raise InputError(f"the run has a single path; path={path} does not exist")
            where: tuple = (index,)
        elif path is None:
            raise InputError(f"the run has {n} paths: say which with path=")
        elif isinstance(path, bool) or not isinstance(path, (int, np.integer)) or not 0 <= path < n:
            raise InputError(f"path={path!r} does not exist: the run has paths 0 to {n - 1}")
        else:
            where = (int(path), index)
        T1 = len(self.times)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not -T1 <= index < T1:
            raise InputError(f"frame {index!r} does not exist: the run has frames 0 to {T1 - 1}")
        try:
            return np.asarray(self.vertices[where])
        except Exception as exc:
            raise self._damaged("vertices", exc) from None

    def mesh(self, index: int, path: int | None = None):
        """Frame ``index`` (of path ``path``) as a ``trimesh.Trimesh``, its vertices in file order."""
        import trimesh

        return trimesh.Trimesh(self.frame(index, path), self.faces, process=False)

    def __repr__(self) -> str:
        return f"Run({str(self.folder)!r})"


def load(folder: str | os.PathLike, *, verify: bool = False) -> Run:
    """Open a finished run's folder (the ``--out`` of ``stochshape simulate``); see :class:`Run`.

    The folder must hold every file the run was written with, at its size (its marker lists
    them), so a missing or truncated chunk is refused in one line rather than read as
    zeros; ``verify=True`` also checks every file's checksum (:meth:`Run.verify`), which reads
    the whole run. Raises :class:`~stochshape.errors.InputError`.
    """
    run = Run(folder)
    return run.verify() if verify else run
