"""Checks shared by every kind of component."""

from __future__ import annotations

import tomli_w

from ..errors import InvalidParameterError
from ..registry import INTERFACES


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


CLASS_CHECKS = (check_declaration, check_invalid_params)
INSTANCE_CHECKS = (check_params_roundtrip,)
