"""The plugin hooks of stochshape.

A plugin is a module (or any object) with functions marked ``@stochshape.hookimpl`` and
named as below, each returning a list of component classes. A package exposes it through
an entry point of group ``"stochshape"``::

    [project.entry-points.stochshape]
    my_plugin = "my_package.plugin"

Every hook is optional: a plugin implements the ones for the kinds it provides. The
:class:`~stochshape.registry.Registry` calls each hook once, when it is built, and
collects the classes of every plugin into one table per kind; no hook is called again,
so a hook must not depend on run-time state. The order in which plugins are called does
not matter: a name registered twice is an error either way.
"""

from __future__ import annotations

import pluggy

__all__ = ["hookspec", "hookimpl", "PROJECT", "HOOKS"]

PROJECT = "stochshape"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_bases() -> list[type]:
    """Return the :class:`~stochshape.basis.Basis` subclasses this plugin provides.

    Returns
    -------
    list of classes (not instances), possibly empty. Each has a class attribute ``name``,
    a non-empty string unique among bases (``"spherical-harmonics"``, ``"wavelet"``): the
    name used in configs and on the command line.

    Contract
    --------
    Results of all plugins are concatenated. A returned object that is not a ``Basis``
    subclass, or has no string ``name``, stops the registry with a
    :class:`~stochshape.errors.PluginError` naming the plugin; a name that another plugin
    also registers stops it with a :class:`~stochshape.errors.DuplicateComponentError`
    naming both (blocking one with ``STOCHSHAPE_BLOCK_PLUGINS`` resolves it). The classes
    must pass the contract kit, :func:`stochshape.testing.check_component`.
    """


@hookspec
def register_parameterisations() -> list[type]:
    """Return the :class:`~stochshape.parameterisation.Parameterisation` subclasses this plugin provides.

    Returns
    -------
    list of classes, possibly empty, each with a ``name`` unique among parameterisations
    (``"radial"``, ``"conformal"``).

    Contract
    --------
    As for :func:`register_bases`: results are concatenated; a wrong class is a
    :class:`~stochshape.errors.PluginError`, a repeated name a
    :class:`~stochshape.errors.DuplicateComponentError` naming both plugins.
    """


@hookspec
def register_covariances() -> list[type]:
    """Return the :class:`~stochshape.covariance.Covariance` subclasses this plugin provides.

    Returns
    -------
    list of classes, possibly empty, each with a ``name`` unique among covariances
    (``"bessel"``, ``"localised"``).

    Contract
    --------
    As for :func:`register_bases`. A covariance that builds another covariance by name
    (from a config table) resolves it with :func:`stochshape.registry.active_registry`,
    so that the registry creating it is used.
    """


@hookspec
def register_processes() -> list[type]:
    """Return the :class:`~stochshape.process.Process` subclasses this plugin provides.

    Returns
    -------
    list of classes, possibly empty, each with a ``name`` unique among processes
    (``"brownian"``, ``"ou"``).

    Contract
    --------
    As for :func:`register_bases`.
    """


#: The hook that registers each kind of component.
HOOKS: dict[str, str] = {
    "basis": "register_bases",
    "parameterisation": "register_parameterisations",
    "covariance": "register_covariances",
    "process": "register_processes",
}
