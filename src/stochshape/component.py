"""The base class shared by the four kinds of component.

A component is a small, configurable object: a basis, a parameterisation, a covariance
or a process. Its contract:

* a class attribute ``name``, unique within its kind (the name used in configs and on
  the command line), and ``kind``, one of :data:`KINDS`;
* keyword-only constructor parameters, each stored unchanged on an attribute of the same
  name, so that ``type(c)(**c.get_params())`` rebuilds it and :meth:`Component.to_config`
  writes it to a config; the constructor checks them (raising
  :class:`~stochshape.errors.InvalidParameterError`) but does no heavy work;
* ``check_params``: parameter sets, small and fast, on which the contract kit
  (:mod:`stochshape.testing`) runs its checks, and ``invalid_params``: parameter sets
  that the constructor must reject; ``xfail_checks``: checks it is known to fail, each
  with its reason.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

__all__ = ["Component", "KINDS"]

#: The four kinds of component, in the order a simulator composes them.
KINDS: tuple[str, ...] = ("basis", "parameterisation", "covariance", "process")


@functools.cache
def _keyword_only(init: Any) -> tuple[inspect.Parameter, ...]:
    """The keyword-only parameters of a constructor (read once: components are built often)."""
    return tuple(p for p in inspect.signature(init).parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY)


class Component:
    """Base class of bases, parameterisations, covariances and processes."""

    kind: ClassVar[str] = ""
    name: ClassVar[str] = ""
    check_params: ClassVar[tuple[Mapping[str, Any], ...]] = ({},)
    invalid_params: ClassVar[tuple[Mapping[str, Any], ...]] = ()
    #: Contract checks this component is known to fail, ``{check name: reason}``
    #: (scikit-learn's ``_xfail_checks``): the kit runs them and reports a failure as expected.
    xfail_checks: ClassVar[Mapping[str, str]] = {}

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the keyword-only constructor parameters, in declaration order."""
        return tuple(p.name for p in _keyword_only(cls.__init__))

    @classmethod
    def required_parameters(cls) -> tuple[str, ...]:
        """Names of the keyword-only constructor parameters without a default."""
        return tuple(p.name for p in _keyword_only(cls.__init__) if p.default is inspect.Parameter.empty)

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters of this component, as given."""
        return {p: getattr(self, p) for p in self.parameter_names()}

    def to_config(self) -> dict[str, Any]:
        """A plain mapping ``{"name": ..., **params}`` that a registry rebuilds this from.

        numpy arrays and scalars become lists and Python numbers, so the mapping can be
        written as TOML or JSON.
        """
        return {"name": self.name, **{k: _plain(v) for k, v in self.get_params().items()}}

    def describe(self) -> str:
        """One line naming the component and its parameters, for messages."""
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{self.kind} {self.name!r}" + (f" ({params})" if params else "")

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return value
