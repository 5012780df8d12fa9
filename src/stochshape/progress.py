"""One status line on standard error for the steps of a command that have no progress bar.

A command that may wait more than a second in one step (loading and mapping a mesh,
fitting a model) names the step with :func:`stage` inside :func:`reporting`; the line is
replaced by the next stage (or by a progress bar) and cleared at the end. Nothing is
written unless reporting is on, which the command line turns on only on a terminal and
without ``--quiet``, so pipes, logs and tests see no status lines. A plugin may call
:func:`stage` too, to name the stage of a long computation.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator

__all__ = ["reporting", "stage", "enabled", "wanted", "bar"]

_state = {"on": False, "shown": False}


def enabled() -> bool:
    """Whether status lines are written now."""
    return _state["on"]


def stage(text: str) -> None:
    """Show ``text`` (followed by an ellipsis) as the current step, replacing the previous one.

    Parameters
    ----------
    text : str
        What is being done, e.g. ``"mapping 2930 vertices to the sphere (radial)"``.
    """
    if _state["on"]:
        print(f"\r{text}...\x1b[K", end="", file=sys.stderr, flush=True)
        _state["shown"] = True


def _clear() -> None:
    if _state["shown"]:
        print("\r\x1b[K", end="", file=sys.stderr, flush=True)
        _state["shown"] = False


@contextlib.contextmanager
def reporting(on: bool) -> Iterator[None]:
    """Within the context, :func:`stage` writes its line if ``on``; the line is cleared on leaving.

    Parameters
    ----------
    on : bool
        Whether to write status lines (the command line: on a terminal, without ``--quiet``).
    """
    before = _state["on"]
    _state["on"] = bool(on)
    try:
        yield
    finally:
        _clear()
        _state["on"] = before


def wanted(args: argparse.Namespace) -> bool:
    """Whether a command shows progress: on a terminal, without ``--quiet``."""
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def bar(total: int, what: str, show: bool):
    """A tqdm progress bar on standard error, or a stand-in that shows nothing."""
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit="step", leave=False, disable=not show)
