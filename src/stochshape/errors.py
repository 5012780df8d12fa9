"""The exception and warning hierarchy of stochshape.

Every error the framework raises on purpose derives from :class:`StochShapeError`, so a
caller can catch them all at once; each message names the problem and, where one exists,
the fix. Subclasses also derive from the matching built-in exception (``ValueError``,
``KeyError``, ...) so that generic code keeps working.
"""

from __future__ import annotations

__all__ = [
    "StochShapeError",
    "ConfigError",
    "InvalidParameterError",
    "PluginError",
    "UnknownComponentError",
    "DuplicateComponentError",
    "IncompatibleComponentsError",
    "InputError",
    "MeshError",
    "FoldedMapError",
    "NumericalError",
    "ResourceError",
    "RunFolderError",
    "StochShapeWarning",
    "FoldWarning",
    "TruncationWarning",
    "PluginWarning",
    "RecordWarning",
    "DistortionWarning",
]


class StochShapeError(Exception):
    """Base class of every error raised by stochshape."""


class ConfigError(StochShapeError, ValueError):
    """A configuration (mapping or TOML file) is malformed or incomplete."""


class InvalidParameterError(ConfigError):
    """A component was given a parameter outside its valid range, or an unknown one."""


class PluginError(StochShapeError):
    """A plugin could not be loaded or registered."""


class UnknownComponentError(PluginError, KeyError):
    """No registered component has the requested kind and name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class DuplicateComponentError(PluginError):
    """Two plugins register a component of the same kind under the same name."""


class IncompatibleComponentsError(StochShapeError, ValueError):
    """Two components of a simulator cannot work together."""


class InputError(StochShapeError, ValueError):
    """An array argument has the wrong shape or dtype, or holds NaN or infinite values."""


class MeshError(InputError):
    """A mesh cannot be handled (degenerate, non-manifold, open, wrong genus, ...)."""


class FoldedMapError(MeshError):
    """A map of a mesh to the sphere folds triangles (it is not a bijection) where one is needed.

    Raised by a parameterisation that cannot map a mesh bijectively, and by anything that
    inverts a map (encoding a mesh's shape) when the map it is given folds. The message
    gives the number of folded triangles and the parameterisation to use instead.
    """


class NumericalError(StochShapeError, ArithmeticError):
    """A numerical step failed (singular system, non-convergence, ...)."""


class ResourceError(StochShapeError, MemoryError):
    """A job needs more memory or disk than the machine has; raised before any work is done."""


class RunFolderError(StochShapeError):
    """A run's output folder cannot be used (it holds another run, is locked, or is not writable)."""


class StochShapeWarning(UserWarning):
    """Base class of the warnings stochshape gives; the command line prints each as one line."""


class FoldWarning(StochShapeWarning):
    """A map of a mesh to the sphere folds triangles, in a run that does not need to invert it."""


class TruncationWarning(StochShapeWarning):
    """A covariance is not trace class untruncated: the noise depends on where the basis stops."""


class PluginWarning(StochShapeWarning):
    """An installed plugin could not be loaded; the others still work."""


class RecordWarning(StochShapeWarning):
    """A rerun's mesh file or versions differ from those the run's record names."""


class DistortionWarning(StochShapeWarning):
    """A map of a mesh to the sphere ends more distorted than the tolerance it was asked for."""
