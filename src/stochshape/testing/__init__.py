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
:class:`~stochshape.errors.InvalidParameterError`. A class declares the checks it is
known to fail in ``xfail_checks = {"check_name": "reason"}`` (scikit-learn's
``_xfail_checks``): they still run, and a failure is reported as expected. ``parametrize_with_checks`` leaves out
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
    "expected_failure",
    "parametrize_with_checks",
    "registered_classes",
]

#: The checks run for each of a class's ``check_params``, by kind.
CHECKS: dict[str, tuple[Callable, ...]] = {
    "basis": common_checks.INSTANCE_CHECKS + basis_checks.CHECKS,
    "parameterisation": common_checks.INSTANCE_CHECKS + parameterisation_checks.CHECKS,
    "covariance": common_checks.INSTANCE_CHECKS + covariance_checks.CHECKS,
    "process": common_checks.INSTANCE_CHECKS + process_checks.CHECKS,
}


def check_expected_failures(cls) -> None:
    """``xfail_checks`` names checks of the class's kind, each with a reason."""
    known = {c.__name__ for c in (*common_checks.CLASS_CHECKS, check_expected_failures, *CHECKS[cls.kind])}
    for name, reason in dict(cls.xfail_checks).items():
        assert name in known, (
            f"{cls.__qualname__}.xfail_checks names {name!r}, which is no check of a {cls.kind}; "
            f"the checks are: {', '.join(sorted(known))}"
        )
        assert isinstance(reason, str) and reason.strip(), f"{cls.__qualname__}.xfail_checks[{name!r}] needs a reason"


#: Checks run once per class.
CLASS_CHECKS: tuple[Callable, ...] = common_checks.CLASS_CHECKS + (check_expected_failures,)


def expected_failure(cls: type[Component], check: Callable) -> str | None:
    """Why ``cls`` is expected to fail ``check`` (its ``xfail_checks`` entry), or ``None``."""
    name = getattr(check, "func", check).__name__
    return dict(cls.xfail_checks).get(name)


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
    """What :func:`check_component` ran.

    Attributes
    ----------
    passed : ids of the checks passed.
    skipped : ``{id: why it does not apply}``.
    xfailed : ``{id: reason}`` of the checks that failed as the class's ``xfail_checks`` expects.
    xpassed : ``{id: reason}`` of the checks expected to fail that passed (also in ``passed``):
        the entry in ``xfail_checks`` can go.
    """

    passed: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    xfailed: dict[str, str] = field(default_factory=dict)
    xpassed: dict[str, str] = field(default_factory=dict)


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
            expected = expected_failure(cls, check)
            try:
                check()
            except CheckSkipped as skip:
                report.skipped[ident] = str(skip)
            except Exception as exc:  # noqa: BLE001 - every failure is reported
                if expected is not None:
                    report.xfailed[ident] = expected
                else:
                    failures.append(f"{ident}: {type(exc).__name__}: {exc}")
            else:
                report.passed.append(ident)
                if expected is not None:
                    report.xpassed[ident] = expected
    if failures:
        raise AssertionError(f"{len(failures)} contract check(s) failed:\n" + "\n".join(failures))
    return report


def parametrize_with_checks(classes: Iterable[type[Component]]):
    """A ``pytest.mark.parametrize`` over every applicable check of every class, with readable ids.

    The decorated test takes one argument, ``check``, and calls it. Checks that do not
    apply to a class are left out (:func:`check_component` reports them); those named in
    its ``xfail_checks`` are marked ``xfail`` with their reason (not strict: a pass shows
    as ``XPASS``).
    """
    import pytest

    params = []
    for cls in classes:
        for ident, check, reason in iter_checks(cls):
            if reason is not None:
                continue
            expected = expected_failure(cls, check)
            marks = () if expected is None else (pytest.mark.xfail(reason=expected, strict=False),)
            params.append(pytest.param(check, id=ident, marks=marks))
    return pytest.mark.parametrize("check", params)


def registered_classes(registry: Registry | None = None) -> list[type[Component]]:
    """Every component class of a registry (the installed plugins by default)."""
    return (registry if registry is not None else Registry()).classes()
