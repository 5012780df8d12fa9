"""Process parameters that name a shape: a mean to relax to, a target to bridge to.

A process sees coefficients, never meshes, so a parameter such as ``mean="sphere"`` or
``target="builtin:ellipsoid"`` becomes coefficients only when the simulator hands the
process a :class:`~stochshape.process.Reference` (:meth:`~stochshape.Process.bind`).
A shape parameter is one of

* ``"start"``: the start shape of the path (``x0``), known without binding;
* ``"sphere"``: the unit sphere, ``Reference.sphere``;
* ``"builtin:NAME"`` or a mesh file path: that mesh, mapped by the run's
  parameterisation and encoded like the start shape, ``Reference.encode(vertices, faces)``;
* coefficients: a ``(K, 3)`` array or nested list, used as given.

The three steps are :func:`check_shape` (in ``__init__``: type and form only, no file
access), :func:`bind_shape` (in ``bind``: named shapes become coefficients) and
:func:`shape_coefficients` (at run time: ``"start"`` becomes ``x0`` and the size is
checked against ``K``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stochshape.errors import InputError, InvalidParameterError
from stochshape.meshio import BUILTIN_PREFIX, load_shape
from stochshape.process import Reference
from stochshape.shapes import BUILTIN_SHAPES

__all__ = ["check_shape", "bind_shape", "shape_coefficients"]


def check_shape(value: Any, name: str) -> None:
    """Check the form of a shape parameter; raise :class:`InvalidParameterError` if wrong.

    Strings are accepted as keywords, built-in names (checked) or file paths (read only
    on :func:`bind_shape`); anything else must convert to a finite ``(n, 3)`` array.
    """
    if isinstance(value, str):
        if value.startswith(BUILTIN_PREFIX):
            shape = value[len(BUILTIN_PREFIX) :]
            if shape not in BUILTIN_SHAPES:
                raise InvalidParameterError(
                    f"{name}={value!r} names no built-in shape; available: "
                    + ", ".join(f"'builtin:{s}'" for s in sorted(BUILTIN_SHAPES))
                )
        elif not value:
            raise InvalidParameterError(
                f"{name} must be 'start', 'sphere', 'builtin:NAME', a mesh file path or (K, 3) coefficients; got ''"
            )
        return
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"{name} must be 'start', 'sphere', 'builtin:NAME', a mesh file path or (K, 3) coefficients; "
            f"got {type(value).__name__}"
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise InvalidParameterError(f"{name} coefficients must have shape (K, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"{name} coefficients hold NaN or infinite values")


def bind_shape(value: Any, name: str, reference: Reference) -> np.ndarray | str:
    """Resolve a shape parameter with the run's shapes.

    Returns ``"start"`` unchanged (it is the path's own ``x0``), or ``(K, 3)``
    coefficients. A mesh that cannot be read or encoded raises the loader's or the
    parameterisation's error with the parameter's name added.
    """
    if isinstance(value, str):
        if value == "start":
            return value
        if value == "sphere":
            return np.array(reference.sphere, dtype=np.float64)
        try:
            vertices, faces = load_shape(value)
            return np.asarray(reference.encode(vertices, faces), dtype=np.float64)
        except (InputError, InvalidParameterError) as exc:
            raise type(exc)(f"{name}={value!r}: {exc}") from None
    return np.asarray(value, dtype=np.float64)


def shape_coefficients(resolved: Any, name: str, x0: np.ndarray) -> np.ndarray:
    """Coefficients ``(K, 3)`` of a resolved shape parameter for a path starting at ``x0 (K, 3)``.

    Raises :class:`InputError` if the parameter still names a shape (the process was not
    bound) or its coefficients do not have the shape of ``x0``.
    """
    if isinstance(resolved, str):
        if resolved == "start":
            return x0
        raise InputError(
            f"{name}={resolved!r} names a shape that becomes coefficients only in a run: call "
            "process.bind(reference) first (Simulator.run does), or give (K, 3) coefficients"
        )
    arr = np.asarray(resolved, dtype=np.float64)
    if arr.shape != x0.shape:
        raise InputError(
            f"{name} has coefficients of shape {arr.shape} but the path has {x0.shape}: give one row per "
            "basis element of the run"
        )
    return arr
