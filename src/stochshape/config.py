"""Simulation configs: plain mappings or TOML files with one table per component.

A config has the tables ``[basis]``, ``[parameterisation]``, ``[covariance]`` and
``[process]``, each with the component's ``name`` and its parameters, and ``[run]`` with
the shape (``"builtin:NAME"`` or a mesh file) and the run's settings (:data:`RUN_KEYS`)::

    [basis]
    name = "spherical-harmonics"
    max_degree = 15

    [covariance]
    name = "bessel"
    s = 2.0
    scale = 0.01

    [run]
    shape = "builtin:blob"
    steps = 100

Missing tables and keys take the values of :data:`DEFAULT_CONFIG`; a table that names a
different component than the default keeps none of the default's parameters.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from collections.abc import Mapping
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import tomli_w

from .atomic import atomic_path
from .component import KINDS
from .errors import ConfigError
from .meshio import BUILTIN_PREFIX

__all__ = [
    "DEFAULT_CONFIG", "RUN_KEYS", "load_config", "merge_config", "write_config", "shape_record", "component_files",
    "parse_value",
]

#: The documented default: a Q-Wiener process with a Bessel-potential covariance on the
#: built-in blob, projected radially, in spherical harmonics up to degree 15.
DEFAULT_CONFIG: dict[str, dict[str, Any]] = {
    "basis": {"name": "spherical-harmonics", "max_degree": 15},
    "parameterisation": {"name": "auto"},
    "covariance": {"name": "bessel", "s": 2.0, "scale": 0.05},
    "process": {"name": "brownian"},
    "run": {"shape": "builtin:blob", "steps": 100, "t_end": 1.0, "seed": 0},
}

#: Keys the ``[run]`` table accepts, with what they mean:
#:
#: * ``shape``: ``"builtin:NAME"`` or a mesh file path (relative to the config file);
#: * ``steps`` and ``t_end``: the even time grid; or ``times``: an explicit increasing
#:   grid (a table holds one or the other; a later override of one removes the other);
#: * ``seed``, ``n_paths``, ``first_path``: the randomness and the paths
#:   (:mod:`stochshape.random`);
#: * ``scale``: the unit of length, ``"rms-radius"`` or a length (:mod:`stochshape.simulator`);
#: * ``repair``: repair the mesh file's defects on loading (:func:`stochshape.meshio.load_mesh`);
#: * ``allow_folds``: accept a map that folds where the run inverts it;
#: * ``precision``: ``"float64"`` or ``"float32"`` synthesis, and ``synthesis``: ``"auto"``,
#:   ``"matrix"`` or ``"transform"`` (:mod:`stochshape.synthesis`).
RUN_KEYS: tuple[str, ...] = (
    "shape", "steps", "t_end", "times", "seed", "n_paths", "first_path", "scale", "repair", "allow_folds",
    "precision", "synthesis",
)

#: Keys of ``[run]`` that set the time grid, and which of them replace which.
GRID_KEYS: dict[str, tuple[str, ...]] = {"times": ("steps", "t_end"), "steps": ("times",), "t_end": ("times",)}

#: The tables of a config: one per kind of component, ``[run]``, and ``[record]`` (what
#: produced a run, written with it: :mod:`stochshape.record`; it does not change a run).
SECTIONS: tuple[str, ...] = (*KINDS, "run", "condition", "tree", "record")
#: Tables given as arrays (``[[condition]]``: shapes observed at times, :mod:`stochshape.conditioning`).
ARRAY_SECTIONS: tuple[str, ...] = ("condition",)


def load_config(source: str | os.PathLike | Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Read a config from a TOML file or a mapping and fill it with the defaults.

    A relative mesh path in a file's ``[run] shape``, and a component parameter naming a
    file that exists relative to the file's folder, are relative to that folder.

    Raises :class:`~stochshape.errors.ConfigError` for unreadable TOML, unknown tables or
    unknown ``[run]`` keys.
    """
    if isinstance(source, Mapping):
        raw = copy.deepcopy(dict(source))
    elif isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            with open(path, "rb") as fh:
                raw = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"config file {str(path)!r} does not exist") from None
        except IsADirectoryError:
            raise ConfigError(f"config path {str(path)!r} is a folder; give a TOML file") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"config file {str(path)!r} is not UTF-8 text (byte {exc.start}); save it as UTF-8 TOML"
            ) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
        except OSError as exc:
            raise ConfigError(f"cannot read config file {str(path)!r}: {exc.strerror or exc}") from None
        _relative_to(raw, path.parent)
    else:
        raise ConfigError(
            f"a config must be a mapping of tables ({{'basis': {{...}}, ...}}) or the path of a TOML file, "
            f"got {type(source).__name__}"
        )
    return merge_config(DEFAULT_CONFIG, raw)


def _relative_to(raw: dict[str, Any], folder: Path) -> None:
    """Make the relative file paths of a config file relative to its folder.

    ``[run] shape`` always; in the component tables, a string value that names an
    existing file relative to ``folder`` (a bridge's ``target``, an OU ``mean``), so that
    ``stochshape simulate --config DIR/run.toml`` runs from any folder.
    """
    run = raw.get("run")
    if isinstance(run, Mapping):
        shape = run.get("shape")
        if isinstance(shape, str) and shape and not shape.startswith(BUILTIN_PREFIX) and not Path(shape).is_absolute():
            run["shape"] = str(folder / shape)
    for table in raw.get("condition", []) if isinstance(raw.get("condition"), list) else []:
        shape = table.get("shape") if isinstance(table, Mapping) else None
        if isinstance(shape, str) and shape and not shape.startswith(BUILTIN_PREFIX) and not Path(shape).is_absolute():
            table["shape"] = str(folder / shape)
    for kind in KINDS:
        table = raw.get(kind)
        if not isinstance(table, Mapping):
            continue
        for key, value in table.items():
            if key == "name" or not isinstance(value, str) or not value or Path(value).is_absolute():
                continue
            if value.startswith(BUILTIN_PREFIX) or ":" in value:  # built-ins and "module:function" references
                continue
            if (folder / value).is_file():
                table[key] = str(folder / value)


def parse_value(text: str) -> Any:
    """A command-line value read as TOML (``20``, ``1e-3``, ``true``, ``[1, 2]``), else the string itself."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def merge_config(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """``base`` updated table by table with ``override``.

    A component table in ``override`` whose ``name`` differs from ``base``'s replaces it
    whole; otherwise keys are updated one by one. In ``[run]``, a time grid replaces the
    other kind (``times`` removes ``steps`` and ``t_end``, and either of those removes
    ``times``).
    """
    if not isinstance(override, Mapping):
        raise ConfigError(f"a config must be a mapping of tables, got {type(override).__name__}")
    unknown = sorted(set(override) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"unknown config table(s) {', '.join(map(repr, unknown))}; tables are: {', '.join(SECTIONS)}"
        )
    out = {k: (list(v) if k in ARRAY_SECTIONS else dict(v)) for k, v in copy.deepcopy(dict(base)).items()}
    for section, table in override.items():
        if section in ARRAY_SECTIONS:
            if not isinstance(table, list) or not all(isinstance(t, Mapping) for t in table):
                raise ConfigError(f"[[{section}]] must be an array of tables, got {table!r}")
            out[section] = [dict(t) for t in table]
            continue
        if not isinstance(table, Mapping):
            raise ConfigError(f"config table [{section}] must be a table of keys, got {table!r}")
        table = dict(table)
        current = out.get(section, {})
        if section == "run":
            both = [k for k in GRID_KEYS["times"] if k in table]
            if "times" in table and both:
                raise ConfigError(
                    f"[run] holds both times and {both[0]}; give an explicit times grid or steps and t_end"
                )
            replaced = {k for key in table for k in GRID_KEYS.get(key, ())}
            current = {k: v for k, v in current.items() if k not in replaced}
        if section != "run" and "name" in table and table["name"] != current.get("name"):
            out[section] = table
        else:
            out[section] = {**current, **table}
    bad = sorted(set(out.get("run", {})) - set(RUN_KEYS))
    if bad:
        raise ConfigError(f"unknown key(s) {', '.join(map(repr, bad))} in [run]; keys are: {', '.join(RUN_KEYS)}")
    _check_run(out.get("run", {}))
    return out


def _check_run(run: Mapping[str, Any]) -> None:
    """The types and ranges of ``[run]``'s values, checked when a config is read (before any work)."""

    def integer(key: str, low: int, example: str) -> None:
        value = run[key]
        if isinstance(value, bool) or not isinstance(value, Integral) or value < low:
            what = "a positive integer" if low == 1 else "a non-negative integer"
            raise ConfigError(f"[run] {key} must be {what}, got {value!r}; e.g. {key} = {example}")

    def number(key: str) -> None:
        value = run[key]
        if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"[run] {key} must be a positive finite number, got {value!r}; e.g. {key} = 1.0")

    for key, low, example in (("steps", 1, "100"), ("n_paths", 1, "10"), ("seed", 0, "0"), ("first_path", 0, "0")):
        if key in run:
            integer(key, low, example)
    if "t_end" in run:
        number("t_end")
    if "scale" in run and not isinstance(run["scale"], str):
        number("scale")
    for key in ("repair", "allow_folds"):
        if key in run and not isinstance(run[key], bool):
            raise ConfigError(f"[run] {key} must be true or false, got {run[key]!r}")
    for key in ("precision", "synthesis"):  # the shape is checked, with its own message, where it is loaded
        if key in run and (not isinstance(run[key], str) or not run[key]):
            raise ConfigError(f"[run] {key} must be a non-empty string, got {run[key]!r}")
    if "times" in run:
        times = run["times"]
        if not isinstance(times, (list, tuple)) or not all(
            isinstance(t, Real) and not isinstance(t, bool) and math.isfinite(t) for t in times
        ):
            raise ConfigError(
                f"[run] times must be a list of finite numbers, e.g. times = [0.0, 0.5, 1.0]; got {times!r}"
            )


def write_config(path: str | os.PathLike, config: Mapping[str, Any]) -> None:
    """Write a config as TOML, atomically (tables in the order of :data:`SECTIONS`)."""
    ordered = {k: ([dict(t) for t in config[k]] if k in ARRAY_SECTIONS else dict(config[k]))
               for k in SECTIONS if k in config}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            tomli_w.dump(ordered, fh)


def shape_record(spec: str) -> str:
    """The ``[run] shape`` a written config holds: built-ins as given, files as absolute paths (rerun from anywhere)."""
    return spec if spec.startswith(BUILTIN_PREFIX) else str(Path(spec).resolve())


def component_files(config: Mapping[str, Any]) -> dict[str, Path]:
    """The files a config's component tables name (a bridge's ``target``, an OU ``mean``), by ``"kind.key"``.

    A string parameter is a file when it names one that exists (relative to the current
    folder, as a loaded config's already are); built-ins and ``"module:function"``
    references are not files.
    """
    found = {}
    for kind in KINDS:
        table = config.get(kind)
        if not isinstance(table, Mapping):
            continue
        for key, value in table.items():
            if key == "name" or not isinstance(value, str) or not value or value.startswith(BUILTIN_PREFIX):
                continue
            if Path(value).is_file():
                found[f"{kind}.{key}"] = Path(value).resolve()
    return found


def record_paths(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` with every file it names as an absolute path, so that a copied config reruns from anywhere."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in config.items()}
    for where, path in component_files(config).items():
        kind, key = where.split(".", 1)
        out[kind][key] = str(path)
    if isinstance(out.get("run"), dict) and isinstance(out["run"].get("shape"), str):
        out["run"]["shape"] = shape_record(out["run"]["shape"])
    return out
