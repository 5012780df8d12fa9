"""stochshape: stochastic evolutions of 3-D shapes in function space.

A shape is a map ``S^2 -> R^3`` expanded in an orthonormal basis of ``L^2(S^2)``; a
stochastic process runs on its coefficients with a trace-class covariance. The four
interchangeable parts (:class:`Basis`, :class:`Parameterisation`, :class:`Covariance`,
:class:`Process`) are plugins found by a :class:`Registry` and composed by a
:class:`Simulator`.
"""

from ._version import __version__
from .basis import Basis
from .component import KINDS, Component
from .covariance import Covariance
from .errors import (
    ConfigError,
    DistortionWarning,
    DuplicateComponentError,
    FoldedMapError,
    FoldWarning,
    IncompatibleComponentsError,
    InputError,
    InvalidParameterError,
    MeshError,
    NumericalError,
    PluginError,
    RecordWarning,
    ResourceError,
    StochShapeError,
    StochShapeWarning,
    TruncationWarning,
    UnknownComponentError,
)
from .hookspecs import hookimpl
from .mesh import Mesh
from .parameterisation import Parameterisation, SphericalMap
from .process import Estimable, GaussianLaw, PathStatistics, Process, Transition
from .quality import MapQuality
from .registry import Registry
from .simulator import PreparedRun, Simulator, Trajectory, run_config
from .store import Run, load
from .validation import allow_code


def __getattr__(name: str):
    # The fitting subpackage loads on first use (``stochshape.inference``), so that
    # ``import stochshape`` does not import scipy.optimize or matplotlib.
    if name == "inference":
        import importlib

        return importlib.import_module(".inference", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "__version__",
    "allow_code",
    "Basis",
    "Component",
    "ConfigError",
    "Covariance",
    "DistortionWarning",
    "DuplicateComponentError",
    "Estimable",
    "FoldedMapError",
    "FoldWarning",
    "GaussianLaw",
    "Transition",
    "IncompatibleComponentsError",
    "InputError",
    "InvalidParameterError",
    "KINDS",
    "MapQuality",
    "Mesh",
    "MeshError",
    "NumericalError",
    "Parameterisation",
    "PathStatistics",
    "PluginError",
    "RecordWarning",
    "ResourceError",
    "PreparedRun",
    "Process",
    "Registry",
    "Simulator",
    "SphericalMap",
    "StochShapeError",
    "StochShapeWarning",
    "Trajectory",
    "TruncationWarning",
    "UnknownComponentError",
    "hookimpl",
    "run_config",
    "load",
    "Run",
]
