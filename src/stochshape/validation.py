"""Argument checks shared by the core and by plugins.

Each function returns the argument converted to a float64 (or int64) numpy array and
raises :class:`~stochshape.errors.InputError` or
:class:`~stochshape.errors.InvalidParameterError` with a message naming the argument,
what was expected and what was given.
"""

from __future__ import annotations

import contextlib
import contextvars
import importlib
import math
from collections.abc import Callable, Iterable, Iterator
from numbers import Integral, Real
from typing import Any

import numpy as np

from .errors import InputError, InvalidParameterError
from .geometry import row_norms

__all__ = [
    "as_array",
    "as_points",
    "as_unit_points",
    "as_coefficients",
    "as_times",
    "as_eigenvalues",
    "as_faces",
    "as_vertices",
    "real_parameter",
    "int_parameter",
    "choice_parameter",
    "bool_parameter",
    "function_parameter",
    "allow_code",
    "code_allowed",
    "TRUSTED_MODULES",
]

#: Modules whose functions a config may name without being allowed to run code: the
#: built-in plugins' fields (``stochshape_plugins.ito:ou_drift``, ``stochshape_plugins.regions:northern_cap``).
TRUSTED_MODULES: tuple[str, ...] = ("stochshape_plugins",)

#: What a ``"module:function"`` reference may import now: ``True`` (anything), or the
#: modules trusted besides :data:`TRUSTED_MODULES` (a module and its submodules).
_ALLOWED: contextvars.ContextVar[bool | tuple[str, ...]] = contextvars.ContextVar("stochshape_allow_code", default=())


@contextlib.contextmanager
def allow_code(allowed: bool | str | Iterable[str] = True) -> Iterator[None]:
    """Let the ``"module:function"`` references of configs run code, within the ``with`` block.

    A config that names a Python callable runs that code when the component is built:
    allow it only for configs (and received run folders) whose origin you trust.

    Parameters
    ----------
    allowed : ``True`` to import any module a reference names; ``False`` for none
        but :data:`TRUSTED_MODULES`; or module names (``"mypackage.fields"``) whose
        functions, and their submodules', are trusted besides those.
    """
    if isinstance(allowed, bool):
        value: bool | tuple[str, ...] = allowed or ()
    else:
        names = (allowed,) if isinstance(allowed, str) else tuple(allowed)
        for name in names:
            if not isinstance(name, str) or not all(part.isidentifier() for part in name.split(".")):
                raise InvalidParameterError(f"a trusted module must be a dotted Python name, got {name!r}")
        value = names
    token = _ALLOWED.set(value)
    try:
        yield
    finally:
        _ALLOWED.reset(token)


def code_allowed(module_name: str) -> bool:
    """Whether a ``"module:function"`` reference to ``module_name`` may be imported now (see :func:`allow_code`)."""
    allowed = _ALLOWED.get()
    if allowed is True:
        return True
    return any(module_name == m or module_name.startswith(m + ".") for m in (*TRUSTED_MODULES, *allowed))


def as_array(value: Any, name: str, *, ndim: int | None = None, shape: tuple | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array of the given rank or shape.

    ``shape`` may hold ``None`` for a free axis. Raises :class:`InputError` when the
    value is not numeric, has the wrong shape, or holds NaN or infinite entries.
    """
    if np.iscomplexobj(value):
        raise InputError(
            f"{name} must hold real numbers, got a complex array; take .real if the imaginary part is zero"
        )
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array, got {type(value).__name__}: {exc}") from None
    if shape is not None:
        ndim = len(shape)
    if ndim is not None and arr.ndim != ndim:
        raise InputError(f"{name} must have {ndim} dimensions{_shape_text(shape)}, got shape {arr.shape}")
    if shape is not None:
        for axis, (want, got) in enumerate(zip(shape, arr.shape)):
            if want is not None and want != got:
                raise InputError(f"{name} must have shape {_shape_str(shape)}, got {arr.shape} (axis {axis})")
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InputError(f"{name} holds {bad} NaN or infinite value(s); remove or repair them first")
    return arr


def _shape_str(shape: tuple) -> str:
    return "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"


def _shape_text(shape: tuple | None) -> str:
    return f" {_shape_str(shape)}" if shape is not None else ""


def as_points(points: Any, name: str = "points") -> np.ndarray:
    """Return ``points`` as a finite ``(n, 3)`` array (no normalisation)."""
    return as_array(points, name, shape=(None, 3))


def as_unit_points(points: Any, name: str = "points", *, atol: float = 1e-8) -> np.ndarray:
    """Return ``points`` as ``(n, 3)`` unit vectors; raise if any is off the sphere by more than ``atol``."""
    pts = as_points(points, name)
    if pts.size:
        err = np.abs(row_norms(pts) - 1.0).max()
        if err > atol:
            raise InputError(
                f"{name} must be unit vectors (points of the sphere); the largest | |x| - 1 | is {err:.3g}. "
                "Normalise them with x / np.linalg.norm(x, axis=1, keepdims=True)"
            )
    return pts


def as_coefficients(value: Any, size: int, name: str = "coefficients") -> np.ndarray:
    """Return ``value`` as a finite ``(size, 3)`` coefficient array."""
    return as_array(value, name, shape=(size, 3))


def as_times(times: Any, name: str = "times") -> np.ndarray:
    """Return ``times`` as a finite, strictly increasing 1-d array of at least two entries."""
    t = as_array(times, name, ndim=1)
    if t.size < 2:
        raise InputError(f"{name} must hold at least two time points (start and end), got {t.size}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(
            f"{name} must be strictly increasing; {name}[{i + 1}] = {t[i + 1]!r} does not exceed "
            f"{name}[{i}] = {t[i]!r}"
        )
    return t


def as_eigenvalues(value: Any, size: int | None = None, name: str = "eigenvalues") -> np.ndarray:
    """Return ``value`` as a finite, non-negative 1-d array (of length ``size`` if given)."""
    lam = as_array(value, name, shape=(size,))
    if np.any(lam < 0):
        raise InputError(f"{name} must be non-negative; the smallest is {lam.min()!r}")
    return lam


#: The largest vertex coordinate a mesh may have: the cube of a larger one (a volume, a
#: triple product) can overflow a double.
MAX_COORDINATE = 1e100


def check_magnitude(vertices: np.ndarray, name: str = "vertices") -> None:
    """Refuse coordinates so large that the mesh's areas and volumes would overflow (:data:`MAX_COORDINATE`)."""
    v = np.asarray(vertices)
    if v.size:
        top = float(np.max(np.abs(v)))
        if top > MAX_COORDINATE:
            raise InputError(
                f"{name} reach {top:.3g} in size, so the mesh's areas and volumes overflow; scale the mesh down "
                f"(coordinates up to {MAX_COORDINATE:g} are handled)"
            )


def as_vertices(vertices: Any, name: str = "vertices") -> np.ndarray:
    """Return mesh vertices as a finite ``(V, 3)`` array with at least four rows, of at most :data:`MAX_COORDINATE`."""
    v = as_points(vertices, name)
    if v.shape[0] < 4:
        raise InputError(f"{name} must hold at least 4 vertices for a closed surface, got {v.shape[0]}")
    check_magnitude(v, name)
    return v


def as_faces(faces: Any, n_vertices: int, name: str = "faces") -> np.ndarray:
    """Return triangle indices as an ``(F, 3)`` int64 array with every index in ``[0, n_vertices)``."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise InputError(f"{name} must be a non-empty (F, 3) array of vertex indices, got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.issubdtype(f.dtype, np.floating) or not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise InputError(f"{name} must hold integer vertex indices, got dtype {f.dtype}")
    f = f.astype(np.int64, copy=False)
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= n_vertices:
        bad = int(np.count_nonzero((f < 0).any(axis=1) | (f >= n_vertices).any(axis=1)))
        raise InputError(
            f"{bad} of the {name} index vertices out of range: indices span [{lo}, {hi}] but there are "
            f"{n_vertices} vertices"
        )
    return f


def real_parameter(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Check that a scalar parameter is a finite real number in the given interval.

    Returns it as a float; raises :class:`InvalidParameterError` naming the interval.
    """
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise InvalidParameterError(f"{name} must be a finite real number, got {value!r}")
    x = float(value)
    too_low = low is not None and (x <= low if low_open else x < low)
    too_high = high is not None and (x >= high if high_open else x > high)
    if too_low or too_high:
        lb = "(" if low_open else "["
        rb = ")" if high_open else "]"
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        raise InvalidParameterError(f"{name} must lie in {lb}{lo}, {hi}{rb}, got {value!r}")
    return x


def int_parameter(value: Any, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """Check that a parameter is an integer in ``[low, high]``; return it as an int."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise InvalidParameterError(f"{name} must be an integer, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        lo = "-inf" if low is None else str(low)
        hi = "inf" if high is None else str(high)
        raise InvalidParameterError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
    return int(value)


def choice_parameter(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """Check that a parameter is one of ``choices``; return it."""
    if value not in choices:
        raise InvalidParameterError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def bool_parameter(value: Any, name: str) -> bool:
    """Check that a parameter is ``True`` or ``False`` (not a string or a number); return it."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def function_parameter(value: Any, name: str) -> Callable:
    """A callable given as itself or as a ``"module:function"`` reference (configs hold strings).

    The module is imported with :mod:`importlib`; the part after the colon may be dotted
    (``"package.module:Class.method"``). This is the one place where a config's
    reference becomes code: a module outside :data:`TRUSTED_MODULES` is imported only where
    :func:`allow_code` allows it (``--allow-code`` on the command line), and refused
    otherwise, naming the reference. Raises :class:`InvalidParameterError` saying what was
    refused or could not be found.
    """
    if callable(value):
        return value
    if not isinstance(value, str) or value.count(":") != 1:
        raise InvalidParameterError(
            f"{name} must be a callable or a 'module:function' reference to one, got {value!r}"
        )
    module_name, attr = value.split(":")
    if not all(part.isidentifier() for part in (*module_name.split("."), *attr.split("."))):
        raise InvalidParameterError(
            f"{name}={value!r} is not a 'module:function' reference (dotted Python names on both sides of the colon)"
        )
    if not code_allowed(module_name):
        raise InvalidParameterError(
            f"{name}={value!r} names Python code, which runs only where allowed: if you trust where the config "
            f"came from, pass --allow-code (or --trust-module {module_name}; in Python, allow_code=True)"
        )
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidParameterError(
            f"{name}={value!r}: cannot import module {module_name!r} ({exc}); check the name and that the "
            "module is installed or on sys.path"
        ) from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise InvalidParameterError(f"{name}={value!r}: module {module_name!r} has no attribute {attr!r}") from None
    if not callable(obj):
        raise InvalidParameterError(f"{name}={value!r} is not callable (it is a {type(obj).__name__})")
    return obj
