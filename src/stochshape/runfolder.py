"""One run per folder: written beside its target and moved into place whole.

:class:`RunFolder` is the context in which a run writes its files. Before any work it
checks the target (``--out``): refused with one line if it exists and is not empty,
unless ``overwrite``; refused if another run is writing to it (an exclusive lock on an
empty file kept beside it, ``.NAME.lock``, which the system releases when a process dies); refused
if its parent folder cannot be written to. The run then writes into a hidden temporary
folder beside the target (``.NAME.tmp-PID``) and, when it succeeds, moves it into place
with one rename: the target holds either nothing, the old run, or the whole new run.
With ``overwrite`` the old run is moved aside first and removed after, so nothing of it
remains. If the run fails or is interrupted, the temporary folder is removed; if the
process is killed, the next run into the same target removes what it left.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path

from .atomic import fsync_folder
from .errors import RunFolderError

__all__ = ["RunFolder"]


class RunFolder:
    """The context of one run writing into ``target``.

    Parameters
    ----------
    target : the folder the run ends up in.
    overwrite : replace an existing, non-empty target (nothing of the old run is kept).

    Attributes
    ----------
    path : the temporary folder to write into (inside the context).

    Raises
    ------
    RunFolderError
        On entering: the target holds a run (without ``overwrite``), is a file, is being
        written by another run, or its parent cannot be written to.
    """

    def __init__(self, target: str | os.PathLike, *, overwrite: bool = False) -> None:
        self.target = Path(target)
        self.overwrite = overwrite
        self.path: Path | None = None
        self._lock: int | None = None

    @property
    def _parent(self) -> Path:
        return self.target.absolute().parent

    def __enter__(self) -> RunFolder:
        t = self.target
        if t.exists() and not t.is_dir():
            raise RunFolderError(f"--out {str(t)!r} is a file, not a folder; choose a folder for the run")
        if t.is_dir() and any(t.iterdir()) and not self.overwrite:
            raise RunFolderError(
                f"--out {str(t)!r} already holds files; choose another --out, or pass --overwrite to replace them"
            )
        try:
            self._parent.mkdir(parents=True, exist_ok=True)
            self._lock = os.open(self._parent / f".{t.name}.lock", os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise RunFolderError(
                f"cannot write into {str(self._parent)!r}: {exc.strerror or exc}; choose another --out"
            ) from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock)
            self._lock = None
            raise RunFolderError(
                f"another stochshape run is writing to --out {str(t)!r}; wait for it to finish, or choose another --out"
            ) from None
        for leftover in [*self._parent.glob(f".{t.name}.tmp-*"), *self._parent.glob(f".{t.name}.old-*")]:
            shutil.rmtree(leftover, ignore_errors=True)  # of a killed run: the lock says none is alive
        self.path = self._parent / f".{t.name}.tmp-{os.getpid()}"
        try:
            self.path.mkdir()
        except OSError as exc:
            self._release()
            raise RunFolderError(
                f"cannot write into {str(self._parent)!r}: {exc.strerror or exc}; choose another --out"
            ) from None
        return self

    def __exit__(self, kind, value, traceback) -> None:
        try:
            if kind is None:
                self._commit()
            else:
                shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self._release()

    def _commit(self) -> None:
        old = None
        if self.target.exists():
            if any(self.target.iterdir()):
                old = self._parent / f".{self.target.name}.old-{os.getpid()}"
                os.rename(self.target, old)
            else:
                self.target.rmdir()
        os.rename(self.path, self.target)
        fsync_folder(self._parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _release(self) -> None:
        if self._lock is not None:  # the empty lock file stays: removing it could let two runs lock two files
            os.close(self._lock)
            self._lock = None
