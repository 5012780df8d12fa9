"""The plugin SDK: everything a stochshape plugin may import, in one module.

A plugin (a :class:`Basis`, :class:`Parameterisation`, :class:`Covariance` or
:class:`Process` registered through an entry point) imports from here and from nowhere
else in stochshape::

    from stochshape.plugin import Basis, InputError, hookimpl, real_parameter

The names below are stable: each is documented in the API reference under the module that
defines it, and a name leaves this module only after a release that warns of it. Modules
of stochshape that are not listed here (the simulator's internals, the store, the command
line) may change without notice.

What it holds:

* the four interfaces and their value types: :class:`Basis`, :class:`Parameterisation`
  and :class:`SphericalMap`, :class:`Covariance`, :class:`Process` with
  :class:`Reference`, and the Gaussian law a process declares (:class:`GaussianLaw`,
  :class:`Transition` and :func:`transitions_from_law`, the transitions along a tree's
  branches, :class:`Estimable`, :class:`PathStatistics`, :func:`gaussian_statistics`,
  :func:`increment_moments`, the Toeplitz solver of stationary increments);
* :data:`hookimpl`, the marker of the ``register_*`` hooks, and :func:`active_registry`
  for a component that builds another from a config table;
* every error and warning of :mod:`stochshape.errors`;
* the validation helpers of :mod:`stochshape.validation` (arrays, points, meshes and
  constructor parameters, each raising the error the contract kit expects);
* the geometry helpers of :mod:`stochshape.geometry`, the :class:`Mesh` value, the mesh
  checks (:func:`check_mesh`, :class:`MeshReport`), mesh loading and the built-in shapes;
* :class:`SPDFactor`, a sparse symmetric positive definite factorisation that a matrix
  of the same pattern refactors in place (for operators of a moving shape), with
  :func:`factor_side_by_side` for independent ones at once and :func:`side_by_side` for
  any independent tasks on the machine's CPUs;
* the contract kit's entry points (:func:`check_component`,
  :func:`parametrize_with_checks`, :class:`CheckReport`, :class:`CheckSkipped`).

The mesh checks and the contract kit load scipy, so they are imported on first use: a
plugin module that imports this one at load time keeps ``stochshape plugins`` light
(``from stochshape.plugin import *`` imports them too, being in ``__all__``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import errors as _errors
from .basis import Basis
from .component import KINDS, Component
from .covariance import Covariance
from .errors import *  # noqa: F403 (the whole hierarchy: errors.__all__)
from .geometry import (
    area_centroid,
    bounds,
    corner_angles,
    count_folded,
    face_areas,
    face_normals,
    from_angles,
    gauss_legendre_grid,
    is_closed,
    local_frames,
    normalised_copy,
    row_norms,
    signed_volume,
    solid_angles,
    spread_to_vertices,
    to_angles,
    triple_products,
    unit_scale,
    vertex_areas,
)
from .hookspecs import hookimpl
from .law import (
    TRANSFORMS,
    Estimable,
    GaussianLaw,
    PathStatistics,
    Transition,
    gaussian_statistics,
    increment_moments,
    transitions_from_law,
)
from .mesh import Mesh
from .meshio import BUILTIN_PREFIX, load_mesh, load_shape, read_mesh
from .parameterisation import UPDATE_RULES, Parameterisation, SphericalMap
from .process import Process, Reference
from .progress import stage
from .quality import MapQuality, map_quality
from .registry import active_registry
from .shapes import BUILTIN_SHAPES, blob, builtin, ellipsoid, sphere, torus
from .speed import SPDFactor, factor_side_by_side, side_by_side
from .toeplitz import ToeplitzFactor, durbin_levinson, toeplitz_logdet, toeplitz_solve
from .validation import (
    as_array,
    as_coefficients,
    as_eigenvalues,
    as_faces,
    as_points,
    as_times,
    as_unit_points,
    as_vertices,
    bool_parameter,
    choice_parameter,
    function_parameter,
    int_parameter,
    real_parameter,
)

if TYPE_CHECKING:  # what type checkers see of the names imported on first access
    from .meshcheck import GenusError, MeshReport, OpenMeshError, check_mesh
    from .testing import CheckReport, CheckSkipped, check_component, parametrize_with_checks

#: Names imported on first access, with the module that holds each (both load scipy).
_LAZY: dict[str, str] = {
    "check_mesh": "meshcheck",
    "MeshReport": "meshcheck",
    "GenusError": "meshcheck",
    "OpenMeshError": "meshcheck",
    "check_component": "testing",
    "parametrize_with_checks": "testing",
    "CheckReport": "testing",
    "CheckSkipped": "testing",
}


def __getattr__(name: str) -> Any:
    home = _LAZY.get(name)
    if home == "meshcheck":
        from . import meshcheck

        return getattr(meshcheck, name)
    if home == "testing":
        from . import testing

        return getattr(testing, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    # the interfaces and their values
    "Basis",
    "Component",
    "Covariance",
    "KINDS",
    "MapQuality",
    "Mesh",
    "Parameterisation",
    "Process",
    "Reference",
    "SphericalMap",
    "UPDATE_RULES",
    "map_quality",
    # the law of a process
    "Estimable",
    "GaussianLaw",
    "Transition",
    "transitions_from_law",
    "PathStatistics",
    "TRANSFORMS",
    "gaussian_statistics",
    "increment_moments",
    "ToeplitzFactor",
    "durbin_levinson",
    "toeplitz_logdet",
    "toeplitz_solve",
    "SPDFactor",
    "factor_side_by_side",
    "side_by_side",
    # registration
    "active_registry",
    "hookimpl",
    "stage",
    # errors and warnings
    *_errors.__all__,
    # validation
    "as_array",
    "as_coefficients",
    "as_eigenvalues",
    "as_faces",
    "as_points",
    "as_times",
    "as_unit_points",
    "as_vertices",
    "bool_parameter",
    "choice_parameter",
    "function_parameter",
    "int_parameter",
    "real_parameter",
    # geometry
    "area_centroid",
    "bounds",
    "corner_angles",
    "count_folded",
    "face_areas",
    "face_normals",
    "from_angles",
    "gauss_legendre_grid",
    "is_closed",
    "local_frames",
    "normalised_copy",
    "row_norms",
    "signed_volume",
    "solid_angles",
    "spread_to_vertices",
    "to_angles",
    "triple_products",
    "unit_scale",
    "vertex_areas",
    # meshes and shapes
    "BUILTIN_PREFIX",
    "BUILTIN_SHAPES",
    "MeshReport",
    "blob",
    "builtin",
    "check_mesh",
    "GenusError",
    "OpenMeshError",
    "ellipsoid",
    "load_mesh",
    "load_shape",
    "read_mesh",
    "sphere",
    "torus",
    # the contract kit
    "CheckReport",
    "CheckSkipped",
    "check_component",
    "parametrize_with_checks",
]
