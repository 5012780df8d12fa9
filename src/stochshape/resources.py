"""Up-front checks of the memory and disk a job needs, against what the machine has.

A job that cannot fit is refused before it allocates or simulates anything, with one
line saying how much it needs, how much there is, and what to change.
:func:`available_memory` reads the memory the process may still use (the smaller of the
system's available memory and the cgroup limit of a container); a job may use
:data:`MEMORY_FRACTION` of it.
"""

from __future__ import annotations

import importlib
import math
import os
import shutil
import time
from pathlib import Path
from types import ModuleType

from .errors import ResourceError, StochShapeError

__all__ = ["MEMORY_FRACTION", "available_memory", "format_bytes", "optional_package", "require_memory", "require_disk"]

#: The share of the available memory one job may plan to use.
MEMORY_FRACTION = 0.8


def format_bytes(n: float) -> str:
    """``n`` bytes for people: ``"3.2 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} EiB"  # pragma: no cover


def available_memory() -> int:
    """Bytes of memory this process may still allocate (system and container limits).

    Read from the system at most every :data:`READ_INTERVAL` seconds (a run asks often).
    """
    now = time.monotonic()
    if now - _LAST[0] > READ_INTERVAL:
        _LAST[:] = [now, _read_available_memory()]
    return _LAST[1]


#: How long a reading of the available memory is reused, in seconds.
READ_INTERVAL = 0.5
_LAST: list = [-math.inf, 0]


def _read_available_memory() -> int:
    limits = []
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
                    break
    except OSError:
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            used = _cgroup_usage(path)
            limits.append(max(0, int(text) - used))
        break
    if not limits:
        try:
            limits.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return 2**40  # unknown: do not refuse
    return min(limits)


def _cgroup_usage(limit_path: str) -> int:
    usage = "/sys/fs/cgroup/memory.current" if limit_path.endswith("memory.max") else (
        "/sys/fs/cgroup/memory/memory.usage_in_bytes"
    )
    try:
        return int(Path(usage).read_text().strip())
    except (OSError, ValueError):
        return 0


def require_memory(needed: float, what: str, fix: str) -> None:
    """Raise :class:`~stochshape.errors.ResourceError` if ``needed`` bytes exceed the share a job may use.

    ``what`` names the job (``"3 paths of 101 frames of 2562 vertices"``) and ``fix`` says
    what to change.
    """
    limit = MEMORY_FRACTION * available_memory()
    if needed > limit:
        raise ResourceError(
            f"{what} needs {format_bytes(needed)} of memory, more than the {format_bytes(limit)} this machine can "
            f"give it; {fix}"
        )


def require_disk(needed: float, folder: str | os.PathLike, what: str, fix: str) -> None:
    """Raise :class:`~stochshape.errors.ResourceError` if ``folder``'s file system has less room
    than ``needed`` bytes."""
    probe = Path(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if needed > free:
        raise ResourceError(
            f"{what} needs {format_bytes(needed)} of disk in {str(folder)!r}, which has {format_bytes(free)} free; "
            f"{fix}"
        )


def optional_package(module: str, extra: str, purpose: str) -> ModuleType:
    """Import a package of an optional extra, or refuse in one line naming the extra that installs it.

    Parameters
    ----------
    module : the package to import (``"matplotlib"``).
    extra : the extra of stochshape that installs it (``"plots"``: ``pip install 'stochshape[plots]'``).
    purpose : what needs it, for the message (``"the comparison's figures"``).

    Raises
    ------
    StochShapeError
        If the package is not installed.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        raise StochShapeError(
            f"{purpose} need(s) the package {top}: pip install 'stochshape[{extra}]' (or pip install {top})"
        ) from None
