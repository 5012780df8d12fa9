"""The plugin hooks of stochshape.

A plugin is a module (or any object) with functions marked ``@stochshape.hookimpl`` and
named as below, each returning a list of component classes. A package exposes it through
an entry point of group ``"stochshape"``::

    [project.entry-points.stochshape]
    my_plugin = "my_package.plugin"

Every hook is optional: a plugin implements the ones for the kinds it provides.
"""

from __future__ import annotations

import pluggy

__all__ = ["hookspec", "hookimpl", "PROJECT", "HOOKS"]

PROJECT = "stochshape"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_bases() -> list[type]:
    """Return :class:`~stochshape.basis.Basis` subclasses to register.

    Each class has a ``name`` unique among bases. Called once when a
    :class:`~stochshape.registry.Registry` is built.
    """


@hookspec
def register_parameterisations() -> list[type]:
    """Return :class:`~stochshape.parameterisation.Parameterisation` subclasses to register."""


@hookspec
def register_covariances() -> list[type]:
    """Return :class:`~stochshape.covariance.Covariance` subclasses to register."""


@hookspec
def register_processes() -> list[type]:
    """Return :class:`~stochshape.process.Process` subclasses to register."""


#: The hook that registers each kind of component.
HOOKS: dict[str, str] = {
    "basis": "register_bases",
    "parameterisation": "register_parameterisations",
    "covariance": "register_covariances",
    "process": "register_processes",
}
