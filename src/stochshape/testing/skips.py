"""Checks that do not apply to every component: how they say so.

A check that may not apply carries a predicate, attached with :func:`applies_when`, that
tells cheaply, without running the check, why it does not apply to a class and parameter
set (or ``None`` when it does). Called anyway, such a check raises :class:`CheckSkipped`,
which pytest reports as a skip (it derives from :class:`unittest.SkipTest`).
"""

from __future__ import annotations

import unittest
from collections.abc import Callable
from typing import Any

__all__ = ["CheckSkipped", "applies_when", "not_applicable"]


class CheckSkipped(unittest.SkipTest):
    """A contract check does not apply to the component it was given."""


def applies_when(reason: Callable[..., str | None]) -> Callable[[Callable], Callable]:
    """Attach ``reason(cls[, params]) -> str | None`` to a check: why it does not apply, or ``None``."""

    def attach(check: Callable) -> Callable:
        check.not_applicable = reason
        return check

    return attach


def not_applicable(check: Callable, *args: Any) -> str | None:
    """Why ``check`` does not apply to ``args`` (``cls`` or ``cls, params``), or ``None``."""
    reason = getattr(check, "not_applicable", None)
    return None if reason is None else reason(*args)
