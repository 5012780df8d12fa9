"""The contract kit: the checks every component of a kind must pass.

In the spirit of scikit-learn's ``parametrize_with_checks``: each check is a plain
function ``check(cls, params)`` that builds the component itself and raises
``AssertionError`` on failure, or :class:`CheckSkipped` when it does not apply to the
component (an exact-law check for a process that declares no law, a ``with_size`` check
for a basis family without one). A plugin author runs all of them in one call::

    from stochshape.testing import check_component
    report = check_component(MyBasis)      # raises AssertionError listing failures
    report.skipped                         # {check id: why it does not apply}

or, with pytest, one test per check with readable ids::

    from stochshape.testing import parametrize_with_checks

    @parametrize_with_checks([MyBasis, MyCovariance])
    def test_contract(check):
        check()

Each component class is checked with every parameter set in its ``check_params``, and
must reject every set in ``invalid_params`` with
:class:`~stochshape.errors.InvalidParameterError`. ``parametrize_with_checks`` leaves out
the checks that do not apply (each check that can be inapplicable says so cheaply, before
it runs); :func:`check_component` lists them in its report. Checks that need other
components (a covariance is checked against the bases it accepts) take them from the
registry given, else from the installed plugins.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from ..component import Component
from ..registry import Registry
from . import basis_checks, common_checks, covariance_checks, parameterisation_checks, process_checks
from .skips import CheckSkipped, not_applicable

__all__ = [
    "CHECKS",
    "CheckReport",
    "CheckSkipped",
    "iter_checks",
    "check_component",
    "parametrize_with_checks",
    "registered_classes",
]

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


def iter_checks(cls: type[Component]) -> Iterator[tuple[str, Callable[[], None], str | None]]:
    """``(test id, check, reason)`` for a component class; ``reason`` says why a check does not apply, else ``None``.

    Each check takes no argument.
    """
    if cls.kind not in CHECKS:
        raise TypeError(f"{cls!r} is not a component class (kind {cls.kind!r})")
    label = f"{cls.kind}:{cls.name}"
    for check in CLASS_CHECKS:
        yield f"{label}-{check.__name__}", functools.partial(check, cls), not_applicable(check, cls)
    for params in cls.check_params:
        params = dict(params)
        for check in CHECKS[cls.kind]:
            yield (
                f"{label}[{_params_id(params)}]-{check.__name__}",
                functools.partial(check, cls, params),
                not_applicable(check, cls, params),
            )


@dataclass
class CheckReport:
    """What :func:`check_component` ran: the ids of the checks passed, and those skipped with why."""

    passed: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)


def check_component(cls: type[Component], registry: Registry | None = None) -> CheckReport:
    """Run every check on ``cls``; raise ``AssertionError`` listing each failure.

    Parameters
    ----------
    cls : the component class.
    registry : where checks find other components (the bases a covariance is checked
        with); the installed plugins by default.

    Returns
    -------
    CheckReport of the checks passed and those that do not apply.
    """
    report = CheckReport()
    failures = []
    with (registry if registry is not None else Registry()).activated():
        for ident, check, reason in iter_checks(cls):
            if reason is not None:
                report.skipped[ident] = reason
                continue
            try:
                check()
            except CheckSkipped as skip:
                report.skipped[ident] = str(skip)
            except Exception as exc:  # noqa: BLE001 - every failure is reported
                failures.append(f"{ident}: {type(exc).__name__}: {exc}")
            else:
                report.passed.append(ident)
    if failures:
        raise AssertionError(f"{len(failures)} contract check(s) failed:\n" + "\n".join(failures))
    return report


def parametrize_with_checks(classes: Iterable[type[Component]]):
    """A ``pytest.mark.parametrize`` over every applicable check of every class, with readable ids.

    The decorated test takes one argument, ``check``, and calls it. Checks that do not
    apply to a class are left out (:func:`check_component` reports them).
    """
    import pytest

    pairs = [(ident, check) for cls in classes for ident, check, reason in iter_checks(cls) if reason is None]
    return pytest.mark.parametrize("check", [c for _, c in pairs], ids=[i for i, _ in pairs])


def registered_classes(registry: Registry | None = None) -> list[type[Component]]:
    """Every component class of a registry (the installed plugins by default)."""
    return (registry if registry is not None else Registry()).classes()
