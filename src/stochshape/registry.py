"""The :class:`Registry`: which components are installed, by kind and name."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import pluggy

from . import hookspecs
from .basis import Basis
from .component import KINDS, Component
from .covariance import Covariance
from .errors import (
    DuplicateComponentError,
    InvalidParameterError,
    PluginError,
    UnknownComponentError,
)
from .parameterisation import Parameterisation
from .process import Process

__all__ = ["Registry", "BLOCK_ENV", "INTERFACES"]

#: Environment variable holding comma-separated plugin (entry point) names not to load.
BLOCK_ENV = "STOCHSHAPE_BLOCK_PLUGINS"

#: The interface each kind of component implements.
INTERFACES: dict[str, type[Component]] = {
    "basis": Basis,
    "parameterisation": Parameterisation,
    "covariance": Covariance,
    "process": Process,
}


class Registry:
    """The components provided by the installed plugins.

    Parameters
    ----------
    plugins : extra plugin objects (modules with hook implementations) to register, for
        example a module of your own that is not installed as a package.
    entry_points : load the plugins installed under the entry-point group ``"stochshape"``
        (the built-ins are among them).
    blocked : plugin names not to load; by default the comma-separated names in the
        environment variable ``STOCHSHAPE_BLOCK_PLUGINS``.

    Raises
    ------
    DuplicateComponentError
        If two plugins register the same kind and name (the message names both).
    PluginError
        If a plugin returns something that is not a component class of the right kind.
    """

    def __init__(
        self,
        plugins: Iterable[object] = (),
        *,
        entry_points: bool = True,
        blocked: Iterable[str] | None = None,
    ) -> None:
        self._pm = pluggy.PluginManager(hookspecs.PROJECT)
        self._pm.add_hookspecs(hookspecs)
        if blocked is None:
            blocked = [s.strip() for s in os.environ.get(BLOCK_ENV, "").split(",") if s.strip()]
        self.blocked: tuple[str, ...] = tuple(blocked)
        for name in self.blocked:
            self._pm.set_blocked(name)
        if entry_points:
            try:
                self._pm.load_setuptools_entrypoints(hookspecs.PROJECT)
            except Exception as exc:  # a broken third-party plugin
                raise PluginError(f"could not load a stochshape plugin: {type(exc).__name__}: {exc}") from exc
        for plugin in plugins:
            name = getattr(plugin, "__name__", None) or repr(plugin)
            if not self._pm.is_blocked(name) and not self._pm.is_registered(plugin):  # installed ones load once
                self._pm.register(plugin, name=name)
        self._classes: dict[str, dict[str, type[Component]]] = {k: {} for k in KINDS}
        self._providers: dict[tuple[str, str], str] = {}
        for kind in KINDS:
            self._collect(kind)

    # -- building -------------------------------------------------------------------------

    def _provider_name(self, plugin_name: str) -> str:
        for plugin, dist in self._pm.list_plugin_distinfo():
            if self._pm.get_name(plugin) == plugin_name:
                return f"{plugin_name!r} (package {dist.project_name} {dist.version})"
        return repr(plugin_name)

    def _collect(self, kind: str) -> None:
        caller = getattr(self._pm.hook, hookspecs.HOOKS[kind])
        interface = INTERFACES[kind]
        for impl in caller.get_hookimpls():
            provider = self._provider_name(impl.plugin_name)
            classes = impl.function() or []
            for cls in classes:
                if not (isinstance(cls, type) and issubclass(cls, interface)):
                    raise PluginError(
                        f"plugin {provider} returned {cls!r} from {hookspecs.HOOKS[kind]}; "
                        f"it must return {interface.__name__} subclasses"
                    )
                name = getattr(cls, "name", "")
                if not name or not isinstance(name, str):
                    raise PluginError(f"{cls.__qualname__} from plugin {provider} has no string 'name' attribute")
                if name in self._classes[kind]:
                    other = self._providers[(kind, name)]
                    raise DuplicateComponentError(
                        f"two plugins register a {kind} named {name!r}: {other} and {provider}; "
                        f"uninstall one, or block one with {BLOCK_ENV}=<plugin name>"
                    )
                self._classes[kind][name] = cls
                self._providers[(kind, name)] = provider

    # -- queries --------------------------------------------------------------------------

    def names(self, kind: str) -> list[str]:
        """Sorted names of the registered components of ``kind``."""
        return sorted(self._classes[self._kind(kind)])

    def get(self, kind: str, name: str) -> type[Component]:
        """The class registered as ``name`` for ``kind``; raises :class:`UnknownComponentError`."""
        classes = self._classes[self._kind(kind)]
        if name not in classes:
            available = ", ".join(sorted(classes)) or "none"
            raise UnknownComponentError(f"no {kind} named {name!r} is registered; available: {available}")
        return classes[name]

    def provider(self, kind: str, name: str) -> str:
        """The plugin (and package) that registered ``name``."""
        self.get(kind, name)
        return self._providers[(kind, name)]

    def create(self, kind: str, name: str, **params: Any) -> Component:
        """An instance of the component ``name`` of ``kind`` built with ``params``.

        Raises :class:`~stochshape.errors.InvalidParameterError` naming the accepted
        parameters when one is unknown.
        """
        cls = self.get(kind, name)
        accepted = cls.parameter_names()
        unknown = sorted(set(params) - set(accepted))
        if unknown:
            raise InvalidParameterError(
                f"{kind} {name!r} has no parameter {', '.join(map(repr, unknown))}; "
                f"its parameters are: {', '.join(accepted) or 'none'}"
            )
        required = [p for p in cls.required_parameters() if p not in params]
        if required:
            raise InvalidParameterError(
                f"{kind} {name!r} needs the parameter(s) {', '.join(map(repr, required))}: give them in the "
                f"[{kind}] table of the config, or on the command line as --set {kind}.{required[0]}=VALUE"
            )
        return cls(**params)

    def from_config(self, kind: str, section: Mapping[str, Any]) -> Component:
        """Build a component from a config section ``{"name": ..., **params}``."""
        if not isinstance(section, Mapping) or "name" not in section:
            raise InvalidParameterError(
                f"the [{kind}] section needs a 'name' (one of: {', '.join(self.names(kind))}), got {section!r}"
            )
        params = {k: v for k, v in section.items() if k != "name"}
        return self.create(kind, section["name"], **params)

    def as_dict(self) -> dict[str, list[str]]:
        """``{kind: [names]}`` for every kind."""
        return {kind: self.names(kind) for kind in KINDS}

    def classes(self, kind: str | None = None) -> list[type[Component]]:
        """Registered classes of ``kind`` (or of every kind), sorted by kind then name."""
        kinds = KINDS if kind is None else (self._kind(kind),)
        return [self._classes[k][n] for k in kinds for n in sorted(self._classes[k])]

    @staticmethod
    def _kind(kind: str) -> str:
        if kind not in KINDS:
            raise UnknownComponentError(f"unknown component kind {kind!r}; kinds are: {', '.join(KINDS)}")
        return kind

    def __repr__(self) -> str:
        counts = ", ".join(f"{k}: {len(v)}" for k, v in self._classes.items())
        return f"Registry({counts})"

