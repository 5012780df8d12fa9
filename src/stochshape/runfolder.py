"""One output folder per command: written beside its target and moved into place whole.

:class:`RunFolder` is the context in which a command (``simulate``, ``export``, ``fit``,
``compare``, :meth:`Trajectory.save <stochshape.simulator.Trajectory.save>`) writes its
files. Before any work it checks the target (``--out``), refusing in one line:

- an empty name, a symbolic link, a file, the current folder or a folder holding it;
- a target that holds an input of the command (which replacing it would delete);
- a target that holds files, unless ``overwrite``; and with ``overwrite``, a target that
  is not the output of the same command, as its marker (:data:`MARKER`) says, or that
  holds anything that command did not write there (every file it finds is named);
- a target another command is writing to (an exclusive lock on an empty file kept beside
  it, ``.NAME.lock``, which the system releases when a process dies), or whose parent
  cannot be written to.

The command then writes into a hidden temporary folder beside the target
(``.NAME.tmp-PID-XXXX``) and, when it succeeds, moves it into place with one rename: the
target holds either nothing, the old output, or the whole new one. The marker, a JSON file
that only stochshape writes, is put into the temporary folder first; on committing it is
rewritten with the list of every file the folder holds, its size and its SHA-256
checksum, so that :func:`stochshape.load` can refuse a run whose files are missing or
damaged and ``--overwrite`` can tell what is its own. With ``overwrite`` the old output is
moved aside (``.NAME.old-PID-XXXX``) and then exactly the files its marker lists are
removed; anything else found there is left, with a warning naming it. If the command fails
or is interrupted, the temporary folder is removed; if the process is killed, the next
command into the same target removes what it left: the hidden folders beside the target
whose marker says they are its unfinished or replaced outputs, never a folder by its name
alone.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from .atomic import atomic_path, fsync_folder
from .errors import InputError, RunFolderError, StochShapeWarning

__all__ = ["RunFolder", "MARKER", "read_marker", "verify_folder", "adding_files", "COMMANDS"]

#: The marker file that only stochshape writes, in every folder a command writes.
MARKER = ".stochshape.json"
#: The value of the marker's ``"stochshape"`` key, which identifies it.
MAGIC = "output folder"
#: The commands whose outputs a marker can name.
COMMANDS: tuple[str, ...] = ("simulate", "export", "fit", "compare", "reconstruct", "render")
#: How many names a refusal lists before it says how many more there are.
SHOWN = 5


def _names(items: list[str]) -> str:
    shown = ", ".join(items[:SHOWN])
    return shown + (f" and {len(items) - SHOWN} more" if len(items) > SHOWN else "")


def _sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def read_marker(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The marker of a folder that stochshape wrote, or ``None`` when it has none.

    Only a regular file (not a link) named :data:`MARKER` holding a JSON object whose
    ``"stochshape"`` key is :data:`MAGIC` is a marker; anything else is not.
    """
    path = Path(folder) / MARKER
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("stochshape") != MAGIC or data.get("command") not in COMMANDS:
        return None
    if data.get("state") == "complete" and not isinstance(data.get("files"), dict):
        return None
    return data


def _manifest(folder: Path) -> dict[str, list]:
    """``{relative path: [size, sha256]}`` of every file under ``folder`` but its marker."""
    files = {}
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder).as_posix()
        if rel == MARKER or path.is_dir():
            continue
        files[rel] = [path.stat().st_size, _sha256(path)]
    return files


def _foreign(folder: Path, marker: dict[str, Any]) -> list[str]:
    """What ``folder`` holds that its marker does not list (a nested folder with its own marker counts as listed)."""
    listed = set(marker.get("files", {}))
    parents = {p for name in listed for p in Path(name).parents if str(p) != "."}
    found: list[str] = []

    def walk(here: Path) -> None:
        for entry in sorted(here.iterdir()):
            rel = entry.relative_to(folder).as_posix()
            if rel == MARKER:
                continue
            if entry.is_symlink() or not (entry.is_dir() or entry.is_file()):
                found.append(rel)
            elif entry.is_dir():
                if Path(rel) in parents:
                    walk(entry)
                else:
                    inner = read_marker(entry)
                    if inner is None or inner.get("state") != "complete":
                        found.append(rel + "/")
                    else:
                        found.extend(f"{rel}/{name}" for name in _foreign(entry, inner))
            elif rel not in listed and not _is_lock(entry):
                found.append(rel)

    walk(folder)
    return found


@contextlib.contextmanager
def adding_files(folder: str | os.PathLike, names: Iterable[str]) -> Iterator[Path]:
    """Write files into a finished output folder and list them in its marker.

    A command that adds to an earlier output (``stochshape render`` redrawing a run's
    pictures in place) writes inside this context. On entering, every name that already
    exists must be one the marker lists, so a file the user put there is never replaced;
    on leaving without an error, the marker lists the files written, with their sizes and
    checksums, so that ``--overwrite`` and the checks of :func:`verify_folder` know them.

    Raises
    ------
    RunFolderError
        If the folder has no complete marker, or holds one of ``names`` that stochshape did
        not write.
    """
    path = Path(folder)
    marker = read_marker(path)
    if marker is None or marker.get("state") != "complete":
        raise RunFolderError(
            f"{str(path)!r} has no complete stochshape marker, so its files cannot be told from yours; "
            "write the pictures elsewhere with --out"
        )
    names = list(names)
    foreign = [n for n in names if os.path.lexists(path / n) and n not in marker["files"]]
    if foreign:
        raise RunFolderError(
            f"{str(path)!r} holds {_names(foreign)}, which stochshape did not write; move them out first, "
            "or write the pictures elsewhere with --out"
        )
    yield path
    files = dict(marker["files"])
    for n in names:
        if (path / n).is_file():
            files[n] = [(path / n).stat().st_size, _sha256(path / n)]
    with atomic_path(path / MARKER) as tmp:
        tmp.write_text(json.dumps({**marker, "files": files}, indent=1) + "\n", encoding="utf-8")


def _is_lock(path: Path) -> bool:
    """An empty ``.NAME.lock`` file: the lock of an output written inside this one (it holds nothing to lose)."""
    name = path.name
    return name.startswith(".") and name.endswith(".lock") and path.is_file() and path.stat().st_size == 0


def verify_folder(
    folder: str | os.PathLike,
    *,
    checksums: bool = False,
    what: str = "run",
    only: tuple[str, ...] | None = None,
) -> None:
    """Check that a folder holds every file its marker lists, whole.

    Parameters
    ----------
    folder : a folder a stochshape command wrote.
    checksums : also compare every file's SHA-256 checksum (reads every file), not only its size.
    what : what the folder holds, for the messages.
    only : check only the files whose relative paths start with one of these (``None``: all),
        so that a picture the user deleted does not make the arrays unreadable.

    Raises
    ------
    InputError
        A listed file is missing, has another size or (with ``checksums``) another
        checksum. A folder without a marker (written before stochshape kept one)
        is not checked.
    """
    root = Path(folder)
    marker = read_marker(root)
    if marker is None or marker.get("state") != "complete":
        return
    files = {name: entry for name, entry in marker["files"].items() if only is None or name.startswith(only)}
    missing = [name for name in files if not (root / name).is_file()]
    fix = "it cannot be read back as written: copy it again whole, or rerun it (its config.toml reruns it)"
    if missing:
        raise InputError(
            f"the {what} in {str(root)!r} is incomplete: {_names(missing)} {'is' if len(missing) == 1 else 'are'} "
            f"missing ({len(missing)} of the "
            f"{len(files)} files it was written with); {fix}"
        )
    for name, (size, digest) in files.items():
        actual = (root / name).stat().st_size
        if actual != size:
            raise InputError(
                f"the {what} in {str(root)!r} is damaged: {name} holds {actual} bytes, not the {size} it was "
                f"written with; {fix}"
            )
        if checksums and _sha256(root / name) != digest:
            raise InputError(
                f"the {what} in {str(root)!r} is damaged: {name} does not have the checksum it was written with; {fix}"
            )


def _remove_written(folder: Path) -> list[str]:
    """Remove exactly the files ``folder``'s marker lists (and its nested outputs), then the folders they leave empty.

    Returns what was left because stochshape did not write it (the folder stays then,
    without its marker, so that nothing later takes it for a leftover).
    """
    marker = read_marker(folder)
    if marker is None:
        return [p.relative_to(folder).as_posix() for p in folder.iterdir()]
    left: list[str] = []
    for entry in sorted(folder.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and read_marker(entry) is not None and \
                entry.name not in {Path(n).parts[0] for n in marker.get("files", {})}:
            left += [f"{entry.name}/{name}" for name in _remove_written(entry)]
    real = Path(os.path.realpath(folder))
    for name in marker.get("files", {}):
        path = folder / name
        # never through a link: a listed file whose folder became a link to elsewhere stays
        if path.is_file() and not path.is_symlink() and Path(os.path.realpath(path)) == real / name:
            path.unlink()
    for path in folder.iterdir():
        if not path.is_symlink() and _is_lock(path):
            path.unlink()
    made = {folder / p for name in marker.get("files", {}) for p in Path(name).parents if str(p) != "."}
    for path in sorted(made, key=lambda p: len(p.parts), reverse=True):  # the folders its files were in, if empty
        try:
            if not path.is_symlink():
                path.rmdir()
        except OSError:
            pass
    (folder / MARKER).unlink(missing_ok=True)
    left += [p.relative_to(folder).as_posix() for p in sorted(folder.rglob("*")) if not p.is_dir() or p.is_symlink()]
    try:
        folder.rmdir()
    except OSError:
        pass
    return left


def _within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


class RunFolder:
    """The context of one command writing its output folder ``target``.

    Parameters
    ----------
    target : the folder the output ends up in.
    overwrite : replace an earlier output of the same command there (what it wrote, nothing else).
    command : the command writing, one of :data:`COMMANDS`; ``overwrite`` replaces only its outputs.
    inputs : the files and folders the command reads; refused when they lie inside ``target``.

    Attributes
    ----------
    path : the temporary folder to write into (inside the context).

    Raises
    ------
    RunFolderError
        On entering: the target is empty, a link, a file, the current folder, holds an
        input, holds files (without ``overwrite``), holds what ``overwrite`` may not
        replace, is being written by another command, or its parent cannot be written to.
    """

    def __init__(
        self,
        target: str | os.PathLike,
        *,
        overwrite: bool = False,
        command: str = "simulate",
        inputs: Iterable[str | os.PathLike] = (),
    ) -> None:
        if command not in COMMANDS:
            raise ValueError(f"command must be one of {', '.join(COMMANDS)}, got {command!r}")
        if not isinstance(target, (str, os.PathLike)) or not os.fspath(target):
            raise RunFolderError("--out is empty; give the folder to write into, e.g. --out results/run1")
        self.shown = os.fspath(target)
        self.target = Path(os.path.abspath(target))
        self.overwrite = overwrite
        self.command = command
        self.inputs = [Path(p) for p in inputs]
        self.path: Path | None = None
        self._lock: int | None = None

    @property
    def _parent(self) -> Path:
        return self.target.parent

    def _check_target(self) -> None:
        t, shown = self.target, repr(self.shown)
        if t.is_symlink():
            raise RunFolderError(
                f"--out {shown} is a symbolic link (to {os.readlink(t)!r}); give the folder itself as --out, "
                "or another --out"
            )
        if t.exists() and not t.is_dir():
            raise RunFolderError(f"--out {shown} is a file, not a folder; choose a folder for the output")
        if _within(Path(os.path.realpath(os.getcwd())), Path(os.path.realpath(t))):
            raise RunFolderError(
                f"--out {shown} is the current folder or holds it; choose a folder inside it, e.g. --out ./run"
            )
        real = Path(os.path.realpath(t))
        for item in self.inputs:
            if _within(Path(os.path.realpath(item)), real):
                raise RunFolderError(
                    f"the input {str(item)!r} lies inside --out {shown}, which the output would replace; "
                    "choose another --out, or move the input out of it"
                )
        if t.is_dir() and any(t.iterdir()):
            if not self.overwrite:
                raise RunFolderError(
                    f"--out {shown} already holds files; choose another --out, or pass --overwrite to replace "
                    f"an earlier output of stochshape {self.command} there"
                )
            self._check_replaceable()

    def _check_replaceable(self) -> None:
        t, shown = self.target, repr(self.shown)
        marker = read_marker(t)
        if marker is None or marker.get("state") != "complete":
            found = sorted(p.name + ("/" if p.is_dir() else "") for p in t.iterdir())
            if (t / "config.toml").is_file() and "[record]" in (t / "config.toml").read_text(errors="replace"):
                raise RunFolderError(
                    f"--out {shown} holds a run without the {MARKER} that lists its files (written by an earlier "
                    "stochshape, or copied without it), so --overwrite cannot tell what is its own; remove it "
                    "yourself, or choose another --out"
                )
            raise RunFolderError(
                f"--out {shown} holds files that no stochshape command wrote ({_names(found)}); --overwrite "
                "replaces only an earlier output of the same command: move them away, or choose another --out"
            )
        if marker["command"] != self.command:
            raise RunFolderError(
                f"--out {shown} holds the output of stochshape {marker['command']}, which {self.command} "
                "--overwrite does not replace; choose another --out"
            )
        foreign = _foreign(t, marker)
        if foreign:
            raise RunFolderError(
                f"--out {shown} holds files stochshape {self.command} did not write ({_names(foreign)}); "
                "--overwrite would delete them: move them out first, or choose another --out"
            )

    def __enter__(self) -> RunFolder:
        self._check_target()
        t = self.target
        try:
            self._parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(
                f"cannot write into {str(self._parent)!r}: {exc.strerror or exc}; choose another --out"
            ) from None
        lock = self._parent / f".{t.name}.lock"
        try:
            self._lock = os.open(lock, os.O_CREAT | os.O_RDWR | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            if lock.is_symlink() or lock.is_dir():
                raise RunFolderError(
                    f"{str(lock)!r}, where stochshape keeps the empty lock file of --out {self.shown!r}, is a "
                    f"{'link' if lock.is_symlink() else 'folder'}; move it away, or choose another --out"
                ) from None
            raise RunFolderError(
                f"cannot write into {str(self._parent)!r}: {exc.strerror or exc}; choose another --out"
            ) from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._release()
            raise RunFolderError(
                f"another stochshape run is writing to --out {self.shown!r}; wait for it to finish, or "
                "choose another --out"
            ) from None
        made = None
        try:
            self._remove_leftovers()
            path = self._parent / f".{t.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
            path.mkdir()
            made = self.path = path
            self._write_marker({"state": "writing"})
        except BaseException as exc:  # a stop asked for by a signal included: nothing is left
            if made is not None:
                shutil.rmtree(made, ignore_errors=True)
            self.path = None
            self._release()
            if isinstance(exc, OSError):
                raise RunFolderError(
                    f"cannot write into {str(self._parent)!r}: {exc.strerror or exc}; choose another --out"
                ) from None
            raise
        return self

    def _write_marker(self, fields: dict[str, Any]) -> None:
        marker = {"stochshape": MAGIC, "command": self.command, "target": self.target.name, **fields}
        with atomic_path(self.path / MARKER) as tmp:
            tmp.write_text(json.dumps(marker, indent=1) + "\n", encoding="utf-8")

    def _remove_leftovers(self) -> None:
        """The hidden folders a killed command into this target left, known by their markers
        (the lock says none is alive)."""
        name = self.target.name
        for leftover in [*self._parent.glob(f".{name}.tmp-*"), *self._parent.glob(f".{name}.old-*")]:
            if leftover.is_symlink() or not leftover.is_dir():
                continue
            marker = read_marker(leftover)
            if marker is None or marker.get("target") != name:
                continue
            if marker.get("state") == "writing":
                shutil.rmtree(leftover, ignore_errors=True)
            else:
                _remove_written(leftover)

    def __exit__(self, kind, value, traceback) -> None:
        try:
            if kind is None:
                self._commit()
            else:
                shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self._release()

    def _commit(self) -> None:
        try:
            self._write_marker({
                "state": "complete",
                "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "files": _manifest(self.path),
            })
            old = None
            if self.target.is_dir() and not self.target.is_symlink() and any(self.target.iterdir()):
                self._check_replaceable_now()
                old = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.old-{os.getpid()}-", dir=self._parent))
                os.rename(self.target, old)  # onto the empty folder just made: a rename, never a merge
            elif self.target.is_dir() and not self.target.is_symlink():
                self.target.rmdir()
            elif os.path.lexists(self.target):
                raise RunFolderError(
                    f"--out {self.shown!r} was replaced by a file or link during the run; choose another --out"
                )
            os.rename(self.path, self.target)
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise
        fsync_folder(self._parent)
        if old is not None:
            left = _remove_written(old)
            if left:
                warnings.warn(
                    f"the earlier output in --out {self.shown!r} held {_names(left)}, which stochshape did not write; "
                    f"kept in {str(old)!r}",
                    StochShapeWarning,
                    stacklevel=3,
                )

    def _check_replaceable_now(self) -> None:
        """The check on entering, again before replacing: the target may have changed during the run."""
        if not self.overwrite:
            raise RunFolderError(
                f"--out {self.shown!r} was filled by something else during the run; choose another --out"
            )
        self._check_replaceable()

    def _release(self) -> None:
        if self._lock is not None:  # the empty lock file stays: removing it could let two runs lock two files
            os.close(self._lock)
            self._lock = None
