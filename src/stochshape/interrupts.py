"""A stop that a signal asked for, kept until the command ends.

The command line turns SIGINT and SIGTERM into an exception raised wherever Python code
runs at that moment. Compiled extensions may catch and convert it: libigl's bindings, for
one, turn an exception raised while their module loads into ``ImportError:
std::bad_cast``, which the plugin loader would report as a broken plugin and go on. So the
stop is also recorded here, and the places that loop or load (the plugin loader, every
batch of synthesis products, every block of paths) call :func:`check`, which raises it
again. A run interrupted at any moment therefore stops within one block of work.
"""

from __future__ import annotations

__all__ = ["request", "check", "clear"]

_pending: BaseException | None = None


def request(stop: BaseException) -> BaseException:
    """Record ``stop`` (an exception instance) as asked for; returns it, to be raised."""
    global _pending
    _pending = stop
    return stop


def check() -> None:
    """Raise the stop asked for, if there is one."""
    if _pending is not None:
        raise _pending


def clear() -> None:
    """Forget the stop (the command that was asked to stop has ended)."""
    global _pending
    _pending = None
