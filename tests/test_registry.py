"""The registry: entry points, duplicates, unknown names, blocking, bad plugins."""

import types

import pytest

from stochshape import (
    Covariance,
    DuplicateComponentError,
    InvalidParameterError,
    PluginError,
    Registry,
    UnknownComponentError,
    hookimpl,
)
from stochshape.registry import BLOCK_ENV

BUILTINS = {
    "basis": {"spherical-harmonics"},
    "parameterisation": {"radial"},
    "covariance": {"identity", "power-law", "bessel", "sobolev"},
    "process": {"brownian"},
}


def plugin_module(name: str, *classes, hook: str = "register_covariances") -> types.ModuleType:
    mod = types.ModuleType(name)
    setattr(mod, hook, hookimpl(lambda: list(classes)))
    # pluggy finds hook implementations by attribute name
    getattr(mod, hook).__name__ = hook
    return mod


class Flat(Covariance):
    name = "flat"

    def eigenvalues(self, basis):
        import numpy as np

        return np.ones(basis.size)


class FakeBessel(Flat):
    name = "bessel"


def test_builtins_are_registered(registry):
    for kind, names in BUILTINS.items():
        assert names <= set(registry.names(kind)), kind
    assert "package stochshape" in registry.provider("basis", "spherical-harmonics")


def test_create_and_unknown_parameter(registry):
    b = registry.create("basis", "spherical-harmonics", max_degree=3)
    assert b.size == 16
    with pytest.raises(InvalidParameterError, match="max_degree"):
        registry.create("basis", "spherical-harmonics", degree=3)


def test_unknown_name_lists_the_available_ones(registry):
    with pytest.raises(UnknownComponentError, match="available: .*spherical-harmonics"):
        registry.get("basis", "fourier")
    with pytest.raises(UnknownComponentError, match="kinds are"):
        registry.names("bases")


def test_extra_plugin_object_is_registered():
    reg = Registry([plugin_module("my_plugin", Flat)])
    assert "flat" in reg.names("covariance")
    assert reg.provider("covariance", "flat") == "'my_plugin'"


def test_duplicate_name_names_both_providers():
    with pytest.raises(DuplicateComponentError) as info:
        Registry([plugin_module("shadowing_plugin", FakeBessel)])
    msg = str(info.value)
    assert "'bessel'" in msg and "shadowing_plugin" in msg and "covariances" in msg


def test_blocked_by_environment_variable(monkeypatch):
    monkeypatch.setenv(BLOCK_ENV, "covariances, radial")
    reg = Registry()
    assert not {"bessel", "identity", "power-law", "sobolev"} & set(reg.names("covariance"))
    assert "radial" not in reg.names("parameterisation")
    assert "spherical-harmonics" in reg.names("basis")
    # a blocked built-in leaves room for another plugin of the same name
    assert "bessel" in Registry([plugin_module("mine", FakeBessel)]).names("covariance")


def test_plugin_returning_a_wrong_class_is_an_error():
    with pytest.raises(PluginError, match="Covariance subclasses"):
        Registry([plugin_module("bad", int)], entry_points=False)
    with pytest.raises(PluginError, match="Process subclasses"):
        Registry([plugin_module("bad2", Flat, hook="register_processes")], entry_points=False)


def test_as_dict_and_classes(registry):
    d = registry.as_dict()
    assert list(d) == ["basis", "parameterisation", "covariance", "process"]
    assert len(registry.classes()) == sum(len(v) for v in d.values())
