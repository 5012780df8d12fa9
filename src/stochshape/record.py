"""The run record: what produced a run, so that it can be rerun and checked.

A run's ``config.toml`` holds the full configuration (which reruns it bit for bit) and a
``[record]`` table: the package's version, Python's and numpy's, each component's plugin
with its distribution and version, the input mesh's path and SHA-256 checksum, the
repairs made on loading it, and when the run was made. On a rerun from that config,
:func:`check_record` warns (:class:`~stochshape.errors.RecordWarning`) when the mesh file
or the versions differ from the record.
"""

from __future__ import annotations

import datetime
import hashlib
import platform
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from .component import KINDS
from .config import component_files
from .errors import RecordWarning
from .mesh import Mesh
from .registry import Registry

__all__ = ["make_record", "check_record"]


def make_record(config: Mapping[str, Any], mesh: Mesh, registry: Registry | None = None) -> dict[str, Any]:
    """The ``[record]`` table of a run of ``config`` on ``mesh``."""
    from ._version import __version__

    reg = registry if registry is not None else Registry()
    plugins = {}
    for kind in KINDS:
        name = config[kind]["name"]
        plugins[f"{kind}.{name}"] = reg.provider(kind, name)
    record: dict[str, Any] = {
        "stochshape": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "plugins": plugins,
        "mesh": mesh.source or "",
    }
    if mesh.sha256:
        record["mesh_sha256"] = mesh.sha256
    if mesh.repairs:
        record["repairs"] = list(mesh.repairs)
    files = {where: {"path": str(path), "sha256": _sha256(path)} for where, path in component_files(config).items()}
    if files:
        record["files"] = files
    return record


def _sha256(path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def check_record(record: Mapping[str, Any], mesh: Mesh) -> None:
    """Warn when a rerun's mesh file or versions differ from a run's ``[record]``."""
    from ._version import __version__

    expected = record.get("mesh_sha256")
    if expected and mesh.sha256 and expected != mesh.sha256:
        warnings.warn(
            f"the mesh file {mesh.source} changed since the run was recorded (sha256 {mesh.sha256[:12]}... instead of "
            f"{expected[:12]}...), so this rerun will not reproduce it",
            RecordWarning,
            stacklevel=2,
        )
    files = record.get("files")
    for where, entry in (files.items() if isinstance(files, Mapping) else ()):
        if not isinstance(entry, Mapping) or not isinstance(entry.get("path"), str):
            continue
        try:
            digest = _sha256(entry["path"])
        except OSError:
            digest = None
        if digest != entry.get("sha256"):
            state = "is missing" if digest is None else "changed"
            warnings.warn(
                f"the file {entry['path']} ({where}) {state} since the run was recorded, so this rerun will not "
                "reproduce it",
                RecordWarning,
                stacklevel=2,
            )
    version = record.get("stochshape")
    if version and version != __version__:
        warnings.warn(
            f"the run was recorded with stochshape {version} and this is {__version__}; results may differ",
            RecordWarning,
            stacklevel=2,
        )
