"""Checks shared by every kind of component."""

from __future__ import annotations

import pickle
import sys

import numpy as np
import tomli_w

from ..errors import InvalidParameterError, StochShapeError
from ..registry import INTERFACES
from .data import random_unit_points
from .skips import CheckSkipped, applies_when


def check_declaration(cls) -> None:
    """The class has a name, implements the interface of its kind and declares check params."""
    assert isinstance(cls.name, str) and cls.name, f"{cls.__qualname__} needs a non-empty string 'name'"
    assert issubclass(cls, INTERFACES[cls.kind]), f"{cls.__qualname__} must subclass {INTERFACES[cls.kind].__name__}"
    assert cls.check_params, f"{cls.__qualname__}.check_params must hold at least one parameter set"
    names = set(cls.parameter_names())
    for params in (*cls.check_params, *cls.invalid_params):
        extra = set(params) - names
        assert not extra, f"{cls.__qualname__} has no parameter(s) {sorted(extra)} (declared in its check sets)"


def check_invalid_params(cls) -> None:
    """Each parameter set of ``invalid_params`` is rejected with InvalidParameterError."""
    for params in cls.invalid_params:
        try:
            cls(**params)
        except InvalidParameterError as exc:
            assert str(exc), f"{cls.name}({params}) raised InvalidParameterError without a message"
        else:
            raise AssertionError(f"{cls.name} accepted invalid parameters {params!r}")


def check_params_roundtrip(cls, params) -> None:
    """Parameters are stored as given and rebuild an equal component; the config is TOML."""
    comp = cls(**params)
    stored = comp.get_params()
    for key, value in params.items():
        assert stored[key] is value or stored[key] == value, (
            f"parameter {key!r} was stored as {stored[key]!r}, not as given ({value!r})"
        )
    again = cls(**stored)
    assert again.get_params().keys() == stored.keys()
    config = comp.to_config()
    assert config["name"] == cls.name
    tomli_w.dumps({cls.kind: config})  # raises if a value cannot be written to a config file


def _behaviour(comp) -> np.ndarray | None:
    """What a component computes on a small fixed input, to compare before and after pickling."""
    kind = comp.kind
    try:
        if kind == "basis":
            return np.asarray(comp.evaluate(random_unit_points(11)), dtype=np.float64)
        if kind == "process":
            x0 = np.random.default_rng(11).standard_normal((3, 3))
            times = np.linspace(0.0, 1.0, 6)
            return np.asarray(comp.simulate(x0, times, np.array([1.0, 0.3, 0.05]), 4), dtype=np.float64)
        if kind == "parameterisation":
            from ..shapes import sphere

            return np.asarray(comp.fit(*sphere(1)).points, dtype=np.float64)
    except (StochShapeError, NotImplementedError):
        return None
    return None  # a covariance computes only on a basis: its configuration is compared


def _not_importable(cls, params=None) -> str | None:
    obj = sys.modules.get(cls.__module__)
    for part in cls.__qualname__.split("."):
        obj = getattr(obj, part, None)
    if obj is not cls:
        return (
            f"{cls.__qualname__} is defined where pickle cannot find it by name (inside a function or in executed "
            "code); define it at the top level of a module to have its pickling checked"
        )
    return None


@applies_when(_not_importable)
def check_pickle_roundtrip(cls, params) -> None:
    """The component survives ``pickle`` after use (Dask ships components to its workers).

    The copy has the same class and configuration and computes the same values on a small
    fixed input (a basis its values at scattered points, a process a seeded path, a
    parameterisation the map of a small sphere); lazily built tables must pickle too.
    """
    reason = _not_importable(cls)
    if reason:
        raise CheckSkipped(reason)
    comp = cls(**params)
    before = _behaviour(comp)  # builds lazy state, which then travels with the pickle
    try:
        data = pickle.dumps(comp)
    except Exception as exc:  # noqa: BLE001 - any pickling error is the failure reported
        raise AssertionError(
            f"{comp.describe()} cannot be pickled ({type(exc).__name__}: {exc}); keep module-level callables, "
            "no lambdas, open files or locks on the instance, or define __getstate__"
        ) from None
    again = pickle.loads(data)
    assert type(again) is cls, f"unpickled a {type(again).__qualname__}, not a {cls.__qualname__}"
    assert tomli_w.dumps({cls.kind: again.to_config()}) == tomli_w.dumps({cls.kind: comp.to_config()}), (
        "the unpickled component has another configuration"
    )
    after = _behaviour(again)
    if before is not None:
        assert after is not None and np.array_equal(before, after), "the unpickled component computes other values"


CLASS_CHECKS = (check_declaration, check_invalid_params)
INSTANCE_CHECKS = (check_params_roundtrip, check_pickle_roundtrip)
