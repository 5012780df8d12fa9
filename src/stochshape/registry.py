"""The :class:`Registry`: which components are installed, by kind and name.

Plugins are the objects (modules) named by the entry points of group ``"stochshape"``
(the built-ins among them) and any objects passed to :class:`Registry` directly. The
entry points are read once per process (and again only when ``sys.path`` changes) and
loaded one by one: a plugin that fails to import is named, with its entry point and
distribution, in a :class:`~stochshape.errors.PluginWarning`, and the others keep working.

A component that builds other components by name (such as ``localised``, whose ``base``
is a covariance config table) calls :func:`active_registry` in its constructor: while a
registry creates a component, that registry is the active one, so plugins passed only
in-process are found too.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import importlib.metadata
import os
import sys
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal, overload

import pluggy

from . import hookspecs, interrupts
from .basis import Basis
from .component import KINDS, Component
from .covariance import Covariance
from .errors import (
    DuplicateComponentError,
    InvalidParameterError,
    PluginError,
    PluginWarning,
    UnknownComponentError,
)
from .parameterisation import Parameterisation
from .process import Process

__all__ = ["Registry", "Kind", "BLOCK_ENV", "INTERFACES", "PluginRecord", "active_registry", "default_registry"]

#: Environment variable holding comma-separated plugin (entry point) names not to load.
BLOCK_ENV = "STOCHSHAPE_BLOCK_PLUGINS"

#: The kinds of component, as a type.
Kind = Literal["basis", "parameterisation", "covariance", "process"]

#: The interface each kind of component implements.
INTERFACES: dict[str, type[Component]] = {
    "basis": Basis,
    "parameterisation": Parameterisation,
    "covariance": Covariance,
    "process": Process,
}

_ACTIVE: contextvars.ContextVar[Registry | None] = contextvars.ContextVar("stochshape_active_registry", default=None)


@dataclass(frozen=True)
class PluginRecord:
    """One installed plugin: its entry point, its distribution, and what loading it gave.

    Attributes
    ----------
    name : the entry point's name (what :data:`BLOCK_ENV` blocks).
    target : the entry point's value, ``"package.module"``.
    distribution : ``"name version"`` of the distribution that declares it (``"?"`` if unknown).
    plugin : the loaded object, or ``None`` if loading failed.
    error : why loading failed (``"ModuleNotFoundError: No module named 'x'"``), else ``""``.
    """

    name: str
    target: str
    distribution: str
    plugin: object | None
    error: str = ""

    def describe(self) -> str:
        """``'name' (entry point 'name = target' of distribution)``."""
        return f"{self.name!r} (entry point '{self.name} = {self.target}' of distribution {self.distribution})"


@functools.cache
def _installed(path: tuple[str, ...]) -> tuple[PluginRecord, ...]:
    """The entry points of group ``"stochshape"`` on ``path`` (``sys.path``), each loaded once."""
    records = []
    seen = set()
    for ep in importlib.metadata.entry_points(group=hookspecs.PROJECT):
        if ep.name in seen:  # the same distribution found twice on the path
            continue
        seen.add(ep.name)
        dist = f"{ep.dist.name} {ep.dist.version}" if ep.dist is not None else "?"
        try:
            records.append(PluginRecord(ep.name, ep.value, dist, ep.load()))
        except Exception as exc:  # noqa: BLE001 - a broken third-party plugin must not stop the others
            records.append(PluginRecord(ep.name, ep.value, dist, None, f"{type(exc).__name__}: {exc}"))
        interrupts.check()  # a stop that an extension module swallowed, or turned into a failure above
    return tuple(records)


def installed_plugins() -> tuple[PluginRecord, ...]:
    """The installed plugins (entry points of group ``"stochshape"``), loaded once per ``sys.path``."""
    return _installed(tuple(sys.path))


def active_registry() -> Registry:
    """The registry creating a component right now, or a registry of the installed plugins.

    For components that build other components from config tables in their constructor.
    """
    active = _ACTIVE.get()
    return active if active is not None else default_registry()


def default_registry() -> Registry:
    """The registry of the installed plugins, built once per ``sys.path`` and ``STOCHSHAPE_BLOCK_PLUGINS``."""
    return _default_registry(tuple(sys.path), os.environ.get(BLOCK_ENV, ""))


@functools.cache
def _default_registry(path: tuple[str, ...], blocked: str) -> Registry:
    return Registry()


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

    Attributes
    ----------
    broken : the installed plugins that failed to load (:class:`PluginRecord`), each also
        reported by a :class:`~stochshape.errors.PluginWarning`.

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
        self.broken: tuple[PluginRecord, ...] = ()
        self._plugin_provider: dict[str, str] = {}
        records = installed_plugins() if entry_points else ()
        broken = []
        for record in records:
            if record.name in self.blocked:
                continue
            if record.plugin is None:
                broken.append(record)
                warnings.warn(
                    f"could not load the stochshape plugin {record.describe()}: {record.error}; its components are "
                    f"missing. Fix or uninstall that distribution, or block the plugin with {BLOCK_ENV}={record.name}",
                    PluginWarning,
                    stacklevel=2,
                )
                continue
            if not self._pm.is_registered(record.plugin):
                self._pm.register(record.plugin, name=record.name)
                self._plugin_provider[record.name] = f"{record.name!r} (package {record.distribution})"
        self.broken = tuple(broken)
        for plugin in plugins:
            name = getattr(plugin, "__name__", None) or repr(plugin)
            if name not in self.blocked and not self._pm.is_registered(plugin):  # installed ones load once
                self._pm.register(plugin, name=name)
        self._classes: dict[str, dict[str, type[Component]]] = {k: {} for k in KINDS}
        self._providers: dict[tuple[str, str], str] = {}
        for kind in KINDS:
            self._collect(kind)

    # -- building -------------------------------------------------------------------------

    def _collect(self, kind: str) -> None:
        caller = getattr(self._pm.hook, hookspecs.HOOKS[kind])
        interface = INTERFACES[kind]
        for impl in caller.get_hookimpls():
            provider = self._plugin_provider.get(impl.plugin_name, repr(impl.plugin_name))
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

    def names(self, kind: Kind) -> list[str]:
        """Sorted names of the registered components of ``kind``."""
        return sorted(self._classes[self._kind(kind)])

    @overload
    def get(self, kind: Literal["basis"], name: str) -> type[Basis]: ...
    @overload
    def get(self, kind: Literal["parameterisation"], name: str) -> type[Parameterisation]: ...
    @overload
    def get(self, kind: Literal["covariance"], name: str) -> type[Covariance]: ...
    @overload
    def get(self, kind: Literal["process"], name: str) -> type[Process]: ...

    def get(self, kind: Kind, name: str) -> type[Component]:
        """The class registered as ``name`` for ``kind``; raises :class:`UnknownComponentError`."""
        classes = self._classes[self._kind(kind)]
        if not isinstance(name, str):
            raise InvalidParameterError(
                f"the {kind} name must be a string, one of: {', '.join(sorted(classes)) or 'none'}; got {name!r}"
            )
        if name not in classes:
            available = ", ".join(sorted(classes)) or "none"
            raise UnknownComponentError(f"no {kind} named {name!r} is registered; available: {available}")
        return classes[name]

    def provider(self, kind: Kind, name: str) -> str:
        """The plugin (and package) that registered ``name``."""
        self.get(kind, name)
        return self._providers[(kind, name)]

    @overload
    def create(self, kind: Literal["basis"], name: str, **params: Any) -> Basis: ...
    @overload
    def create(self, kind: Literal["parameterisation"], name: str, **params: Any) -> Parameterisation: ...
    @overload
    def create(self, kind: Literal["covariance"], name: str, **params: Any) -> Covariance: ...
    @overload
    def create(self, kind: Literal["process"], name: str, **params: Any) -> Process: ...

    def create(self, kind: Kind, name: str, **params: Any) -> Component:
        """An instance of the component ``name`` of ``kind`` built with ``params``.

        Raises :class:`~stochshape.errors.InvalidParameterError` naming the component and
        its accepted parameters when one is unknown, missing or invalid. While the
        component is built, this registry is the :func:`active_registry`.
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
        with self.activated():
            try:
                return cls(**params)
            except InvalidParameterError as exc:
                if str(exc).startswith(f"{kind} {name!r}"):
                    raise
                raise InvalidParameterError(f"{kind} {name!r}: {exc}") from None

    @contextlib.contextmanager
    def activated(self) -> Iterator[Registry]:
        """A context in which this registry is the :func:`active_registry`."""
        token = _ACTIVE.set(self)
        try:
            yield self
        finally:
            _ACTIVE.reset(token)

    def from_config(self, kind: Kind, section: Mapping[str, Any]) -> Component:
        """Build a component from a config section ``{"name": ..., **params}``."""
        if not isinstance(section, Mapping) or "name" not in section:
            raise InvalidParameterError(
                f"the [{kind}] section needs a 'name' (one of: {', '.join(self.names(kind))}), got {section!r}"
            )
        params = {k: v for k, v in section.items() if k != "name"}
        return self.create(kind, section["name"], **params)

    def as_dict(self) -> dict[str, list[str]]:
        """``{kind: [names]}`` for every kind."""
        return {kind: self.names(kind) for kind in KINDS}  # type: ignore[arg-type]

    def classes(self, kind: Kind | None = None) -> list[type[Component]]:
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
