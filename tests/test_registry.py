"""The registry: entry points, duplicates, unknown names, blocking, bad plugins."""

import os
import subprocess
import sys
import types
import typing
import warnings

import pytest

from stochshape import (
    Basis,
    Covariance,
    DuplicateComponentError,
    InvalidParameterError,
    Parameterisation,
    PluginError,
    Process,
    Registry,
    UnknownComponentError,
    hookimpl,
)
from stochshape.errors import PluginWarning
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

    def regularity(self, basis=None):
        return -1.0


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


def fake_distribution(folder, name: str, entry_points: dict[str, str]):
    """A distribution on ``folder`` that declares ``entry_points`` in the group ``stochshape``."""
    info = folder / f"{name}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[stochshape]\n{lines}")


def test_a_broken_plugin_is_named_and_the_others_keep_working(tmp_path, monkeypatch):
    fake_distribution(tmp_path, "broken-dist", {"broken": "no_such_module_xyz"})
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.warns(PluginWarning) as record:
        reg = Registry()
    message = str(record[0].message)
    assert "'broken' (entry point 'broken = no_such_module_xyz' of distribution broken-dist 1.0)" in message
    assert "ModuleNotFoundError: No module named 'no_such_module_xyz'" in message
    assert f"{BLOCK_ENV}=broken" in message
    assert [r.name for r in reg.broken] == ["broken"]
    assert "spherical-harmonics" in reg.names("basis") and "bessel" in reg.names("covariance")
    monkeypatch.setenv(BLOCK_ENV, "broken")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PluginWarning)
        assert Registry().broken == ()


@pytest.mark.slow
def test_the_cli_reports_a_broken_plugin_in_one_line(tmp_path):
    fake_distribution(tmp_path, "broken-dist", {"broken": "no_such_module_xyz"})
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "stochshape.cli", "plugins"], env=env, capture_output=True, text=True)
    assert proc.returncode == 0 and "spherical-harmonics" in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stochshape: warning: could not load the stochshape plugin 'broken'")


def test_entry_points_are_read_once_per_path():
    from stochshape.registry import installed_plugins

    assert installed_plugins() is installed_plugins()


def test_a_value_error_names_its_component(registry):
    message = r"^covariance 'power-law': alpha must lie in \[0.0, inf\], got -1$"
    with pytest.raises(InvalidParameterError, match=message):
        registry.create("covariance", "power-law", alpha=-1)
    with pytest.raises(InvalidParameterError, match=r"the basis name must be a string.*got \{'a': 1\}"):
        registry.from_config("basis", {"name": {"a": 1}})
    with pytest.raises(InvalidParameterError, match=r"the basis name must be a string.*got \['a'\]"):
        registry.from_config("basis", {"name": ["a"]})


def test_components_that_build_others_use_the_registry_that_creates_them():
    class Steep(Flat):
        name = "steep"

        def regularity(self, basis=None):
            return 1.0

    reg = Registry([plugin_module("in_process", Steep)])
    localised = reg.create("covariance", "localised", base={"name": "steep"})
    assert isinstance(localised.base_covariance, Steep)
    with pytest.raises(InvalidParameterError, match="no covariance named 'steep'"):
        Registry().create("covariance", "localised", base={"name": "steep"})


def test_the_api_is_typed_per_kind():
    overloads = typing.get_overloads(Registry.create)
    returned = {typing.get_type_hints(f)["return"] for f in overloads}
    assert returned == {Basis, Parameterisation, Covariance, Process}
    assert len(typing.get_overloads(Registry.get)) == 4
