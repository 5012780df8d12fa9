"""The contract kit: the checks every component of a kind must pass.

In the spirit of scikit-learn's ``parametrize_with_checks``: each check is a plain
function ``check(cls, params)`` that builds the component itself and raises
``AssertionError`` on failure. A plugin author runs all of them in one call::

    from stochshape.testing import check_component
    check_component(MyBasis)               # raises AssertionError listing failures

or, with pytest, one test per check with readable ids::

    from stochshape.testing import parametrize_with_checks

    @parametrize_with_checks([MyBasis, MyCovariance])
    def test_contract(check):
        check()

Each component class is checked with every parameter set in its ``check_params``, and
must reject every set in ``invalid_params`` with
:class:`~stochshape.errors.InvalidParameterError`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ..component import Component
from ..registry import Registry
from . import basis_checks, common_checks, covariance_checks, parameterisation_checks, process_checks

__all__ = ["CHECKS", "iter_checks", "check_component", "parametrize_with_checks", "registered_classes"]

#: Checks run once per class, then the checks run for each of its ``check_params``, by kind.
CLASS_CHECKS: tuple[Callable, ...] = common_checks.CLASS_CHECKS
CHECKS: dict[str, tuple[Callable, ...]] = {
    "basis": common_checks.INSTANCE_CHECKS + basis_checks.CHECKS,
    "parameterisation": common_checks.INSTANCE_CHECKS + parameterisation_checks.CHECKS,
    "covariance": common_checks.INSTANCE_CHECKS + covariance_checks.CHECKS,
    "process": common_checks.INSTANCE_CHECKS + process_checks.CHECKS,
}


def _params_id(params: dict[str, Any]) -> str:
    return ",".join(f"{k}={v!r}" for k, v in params.items()) or "defaults"


def iter_checks(cls: type[Component]) -> Iterator[tuple[str, Callable[[], None]]]:
    """``(test id, check)`` pairs for a component class; each check takes no argument."""
    if cls.kind not in CHECKS:
        raise TypeError(f"{cls!r} is not a component class (kind {cls.kind!r})")
    label = f"{cls.kind}:{cls.name}"
    for check in CLASS_CHECKS:
        yield f"{label}-{check.__name__}", functools.partial(check, cls)
    for params in cls.check_params:
        params = dict(params)
        for check in CHECKS[cls.kind]:
            yield f"{label}[{_params_id(params)}]-{check.__name__}", functools.partial(check, cls, params)


def check_component(cls: type[Component]) -> None:
    """Run every check on ``cls``; raise ``AssertionError`` listing each failure."""
    failures = []
    for ident, check in iter_checks(cls):
        try:
            check()
        except Exception as exc:  # noqa: BLE001 - every failure is reported
            failures.append(f"{ident}: {type(exc).__name__}: {exc}")
    if failures:
        raise AssertionError(f"{len(failures)} contract check(s) failed:\n" + "\n".join(failures))


def parametrize_with_checks(classes: Iterable[type[Component]]):
    """A ``pytest.mark.parametrize`` over every check of every class, with readable ids.

    The decorated test takes one argument, ``check``, and calls it.
    """
    import pytest

    pairs = [pair for cls in classes for pair in iter_checks(cls)]
    return pytest.mark.parametrize("check", [c for _, c in pairs], ids=[i for i, _ in pairs])


def registered_classes(registry: Registry | None = None) -> list[type[Component]]:
    """Every component class of a registry (the installed plugins by default)."""
    return (registry if registry is not None else Registry()).classes()
