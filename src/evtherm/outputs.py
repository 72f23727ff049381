"""The one output protocol of every command: claim, stage, publish; no lost or half results.

A command that writes results goes through three steps:

1. **claim** (:func:`claim`, before any computing): an exclusive lock on the target, a file
   ``.NAME.evtherm-lock`` beside it held with ``flock``. A second run on the same target is
   refused at once ("another evtherm run (pid N) is writing ..."); the kernel releases the lock
   when its holder dies, even by SIGKILL, so a lock file left by a dead run is simply taken
   over (no process-id guessing). Leftovers of a dead run on that target (staging folders, a
   replacement half done) are cleaned up, or rolled back, right after the lock is taken.
2. **stage**: every file is written into a hidden folder ``.NAME.evtherm-stage-PID-XXXX``
   beside the target, on the same file system.
3. **publish** (:meth:`Claim.publish`): a target that does not exist yet is created by renaming
   the staging folder onto it, one atomic step. Into an existing folder (``--force``, or new
   names in a folder that holds other files) the files it replaces are first renamed aside into
   ``.NAME.evtherm-old-PID``, the new ones renamed in, and only then is the old copy given up
   (renamed to ``...-trash-PID``, the commit point, then deleted). A failure or a signal before
   the commit puts the old files back; a SIGKILL before it is rolled back by the next run.

Files and folders get the modes ``open()`` would give them (0644 and 0755 under umask 022),
not the private 0600/0700 of temporary files.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from .errors import EvthermError, InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Windows
    fcntl = None

LOCK_TAG = ".evtherm-lock"
STAGE_TAG = ".evtherm-stage-"
OLD_TAG = ".evtherm-old-"
TRASH_TAG = ".evtherm-trash-"
DEFAULT_OUT = "evtherm-results"
#: Numbered default folders tried before giving up (evtherm-results, -2, ..., -N).
MAX_NUMBERED = 10_000


class OutputError(EvthermError):
    """An output that cannot be written: the target is taken, a path is not a folder, the disk
    is full. The message names the path."""


def umask() -> int:
    """The process umask (read without changing it where /proc allows)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:  # pragma: no cover
        pass
    mask = os.umask(0o022)  # pragma: no cover
    os.umask(mask)  # pragma: no cover
    return mask  # pragma: no cover


def public_mode(path: Path) -> None:
    """Give ``path`` the mode a plain ``open()``/``mkdir()`` would (0644 / 0755 at umask 022)."""
    base = 0o777 if path.is_dir() else 0o666
    os.chmod(path, base & ~umask())


def os_error(exc: OSError, path: Path | str, doing: str) -> OutputError:
    """An OSError as a one-line OutputError naming the path."""
    reason = {
        errno.ENOSPC: "no space left on the device",
        errno.EDQUOT: "disk quota exceeded",
        errno.EACCES: "permission denied",
        errno.EROFS: "read-only file system",
        errno.ENAMETOOLONG: "file name too long",
    }.get(exc.errno, exc.strerror or str(exc))
    return OutputError(f"{path}: {doing}: {reason}")


# --------------------------------------------------------------------------------------------
# The lock
# --------------------------------------------------------------------------------------------
def _lock(path: Path) -> int | None:
    """Take the lock file ``path``: its descriptor, or None when a live process holds it."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        if fcntl is None:  # pragma: no cover - Windows: the file's existence is the lock
            os.close(fd)
            try:
                fd = os.open(path.with_suffix(".x"), os.O_RDWR | os.O_CREAT | os.O_EXCL)
            except FileExistsError:
                return None
            return fd
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        # the holder before us may have unlinked the file after we opened it: retry on the
        # file that is there now
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)


def _holder(path: Path) -> str:
    try:
        pid = path.read_text().strip()
    except OSError:
        return ""
    return f" (pid {pid})" if pid.isdigit() else ""


def _hidden(parent: Path, key: str, tag: str) -> list[Path]:
    prefix = f".{key}{tag}"
    # names first (os.listdir), paths only for the matches: a parent folder of thousands of
    # entries (a shared /tmp) cost the command line tens of milliseconds through Path.iterdir
    try:
        names = os.listdir(parent)
    except OSError:
        return []
    return sorted(parent / name for name in names if name.startswith(prefix))


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def _restore(backup: Path, folder: Path) -> None:
    """Put every entry of ``backup`` back into ``folder`` (replacing what is there)."""
    for old in sorted(backup.iterdir()):
        dest = folder / old.name
        if dest.exists() or dest.is_symlink():
            _remove(dest)
        os.replace(old, dest)
    shutil.rmtree(backup, ignore_errors=True)


def _recover(parent: Path, key: str, folder: Path) -> None:
    """Leftovers of dead runs on ``key`` (we hold its lock): roll back a replacement that
    did not reach its commit point, delete staging folders and committed old copies."""
    for backup in _hidden(parent, key, OLD_TAG):
        if backup.is_dir():
            folder.mkdir(parents=True, exist_ok=True)
            _restore(backup, folder)
        else:
            _remove(backup)
    for leftover in _hidden(parent, key, STAGE_TAG) + _hidden(parent, key, TRASH_TAG):
        _remove(leftover)


def clean_stale(parent: Path) -> None:
    """Clean the leftovers of every dead run in ``parent`` (any target): each lock file that
    no live process holds, with its staging folders and half-done replacements."""
    try:
        names = os.listdir(parent)
    except OSError:
        return
    keys = set()
    for name in names:
        if not name.startswith("."):
            continue
        for tag in (LOCK_TAG, STAGE_TAG, OLD_TAG, TRASH_TAG):
            if tag in name:
                keys.add(name[1 : name.index(tag)])
    for key in sorted(keys):
        lock_path = parent / f".{key}{LOCK_TAG}"
        fd = _lock(lock_path)
        if fd is None:
            continue  # a live run
        try:
            _recover(parent, key, parent / key)
        finally:
            _unlock(lock_path, fd)


def _unlock(lock_path: Path, fd: int) -> None:
    try:
        lock_path.unlink()
    except FileNotFoundError:
        pass
    os.close(fd)


# --------------------------------------------------------------------------------------------
# Claim, stage, publish
# --------------------------------------------------------------------------------------------
@dataclass
class Claim:
    """An exclusive claim on an output target (see the module docstring).

    ``folder`` is where the files go; ``key`` names the lock and the hidden folders, which live
    in ``lock_dir`` (the folder's parent for a folder target; the folder itself for files put
    into a shared folder, such as ``fit --out params.toml``).
    """

    folder: Path
    names: list[str]
    force: bool
    key: str
    lock_dir: Path
    lock_path: Path
    fd: int | None
    staging: Path | None = None
    published: bool = False
    created: list[Path] = field(default_factory=list)  # parent folders made for the lock

    def stage(self) -> Path:
        """The staging folder (created on first use)."""
        if self.staging is None:
            try:
                self.lock_dir.mkdir(parents=True, exist_ok=True)
                # the folder and its record together: an interrupt between the two would
                # leave a staging folder that release() does not know of
                with signals_blocked():
                    self.staging = Path(
                        tempfile.mkdtemp(prefix=f".{self.key}{STAGE_TAG}{os.getpid()}-",
                                         dir=self.lock_dir)
                    )  # fmt: skip
            except OSError as exc:
                raise os_error(exc, self.lock_dir, "cannot create a staging folder") from None
        return self.staging

    def write(self, writers: dict[str, Callable[[Path], None]]) -> None:
        """Write every file into the staging folder and publish them together."""
        staging = self.stage()
        for name, writer in writers.items():
            path = staging / name
            try:
                writer(path)
                if path.exists():
                    public_mode(path)
            except OSError as exc:
                raise os_error(exc, self.folder / name, "cannot write") from None
        self.publish(list(writers))

    def publish(self, names: Iterable[str]) -> None:
        """Move the staged ``names`` into the target (see the module docstring)."""
        staging = self.stage()
        names = list(names)
        with signals_blocked():
            for check in BEFORE_COMMIT:
                check()  # a stop request whose exception was lost stops the run here
            self._publish(staging, names)
            self.published = True

    def _publish(self, staging: Path, names: list[str]) -> None:
        try:
            if not self.folder.exists() and self.lock_dir == self.folder.parent:
                public_mode(staging)
                os.rename(staging, self.folder)  # the commit point of a new target
                self.staging = None
            else:
                self._replace(staging, names)
        except FileExistsError:
            raise OutputError(f"{self.folder}: created by another program meanwhile") from None
        except OSError as exc:
            if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                raise OutputError(f"{self.folder}: created by another program meanwhile") from None
            raise os_error(exc, self.folder, "cannot publish the results") from None

    def _replace(self, staging: Path, names: list[str]) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        backup = self.lock_dir / f".{self.key}{OLD_TAG}{os.getpid()}"
        backup.mkdir()
        moved_in: list[str] = []
        try:
            for name in names:
                dest = self.folder / name
                if dest.exists() or dest.is_symlink():
                    os.rename(dest, backup / name)
            for name in names:
                os.rename(staging / name, self.folder / name)
                moved_in.append(name)
        except BaseException:
            for name in moved_in:
                _remove(self.folder / name)
            _restore(backup, self.folder)
            raise
        trash = self.lock_dir / f".{self.key}{TRASH_TAG}{os.getpid()}"
        os.rename(backup, trash)  # the commit point of a replacement
        shutil.rmtree(trash, ignore_errors=True)

    def release(self) -> None:
        """Remove the staging folder and give up the lock (idempotent)."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        if self.fd is not None:
            _unlock(self.lock_path, self.fd)
            self.fd = None
        if not self.published:
            _remove_empty(self.created)
        self.created = []


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders (deepest first) that are still empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            pass


@contextlib.contextmanager
def signals_blocked():
    """SIGINT, SIGTERM and SIGHUP held back (in the main thread) while results are published:
    a signal then arrives after the commit point, when the results are complete."""
    blockable = threading.current_thread() is threading.main_thread() and hasattr(
        signal, "pthread_sigmask"
    )
    if not blockable:  # pragma: no cover
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", signal.SIGTERM)}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


#: Called in :meth:`Claim.publish` just before the commit point; one that raises stops the
#: publication (the command line's :func:`evtherm.cli.common.raise_if_requested`).
BEFORE_COMMIT: list[Callable[[], None]] = []

#: Claims held by this process, released by :func:`release_all` (the command line's finally).
_CLAIMS: list[Claim] = []


def release_all() -> None:
    while _CLAIMS:
        _CLAIMS.pop().release()


def any_published() -> bool:
    """True once a claim of this process has published its results (the point of no return)."""
    return any(c.published for c in _CLAIMS)


def _check_parents(path: Path, option: str) -> None:
    """Every existing ancestor of ``path`` must be a folder (names the one that is a file)."""
    for ancestor in [path, *path.parents]:
        if ancestor.exists() or ancestor.is_symlink():
            if not ancestor.is_dir():
                what = "the output" if ancestor == path else "a parent of the output"
                raise OutputError(
                    f"{option} {path}: {ancestor} is a file, not a folder ({what} must be one)"
                )
            return


def claim(
    out: str | None,
    force: bool,
    names: list[str],
    *,
    option: str = "--out",
    lock_name: str | None = None,
) -> Claim:
    """Claim an output target before running (see the module docstring).

    Parameters
    ----------
    out : str or None
        The folder; None for the default ``./evtherm-results`` (numbered ``-2``, ``-3``... when
        that one holds files, is not a folder, or is being written by another run).
    force : bool
        Replace files of these names in an existing folder (``--force``).
    names : list of str
        The names the command will write into the folder.
    option : str
        The option named in messages.
    lock_name : str, optional
        Files written into a shared folder (``fit --out dir/params.toml``): the lock and the
        hidden folders live inside the folder, named after this file.

    Raises
    ------
    InputError
        ``out`` is empty, or holds files of these names and ``force`` is not set.
    OutputError
        The target is a file or lies under one, or another run is writing it.
    """
    if out is None:
        return _claim_default(names)
    if not str(out).strip():
        raise InputError(f"{option} {out!r}: expected a folder name, got an empty one")
    path = Path(out)
    _check_parents(path, option)
    if lock_name is None or not path.is_dir():  # files into a new folder: claim the folder
        lock_dir, key = path.parent, path.name
        if key in ("", ".", ".."):
            lock_dir, key = path.resolve().parent, path.resolve().name
    else:
        lock_dir, key = path, lock_name
    clean_stale(lock_dir)
    result = _take(path, lock_dir, key, names, force, option)
    if isinstance(result, str):
        raise OutputError(result)
    return result


def _take(path: Path, lock_dir: Path, key: str, names, force: bool, option: str) -> Claim | str:
    """The claim, or the reason it cannot be had now (another live run holds it)."""
    created = [p for p in [lock_dir, *lock_dir.parents] if not p.exists()]
    try:
        lock_dir.mkdir(parents=True, exist_ok=True)
        lock_path = lock_dir / f".{key}{LOCK_TAG}"
        fd = _lock(lock_path)
    except OSError as exc:
        raise os_error(exc, lock_dir, "cannot create the output folder") from None
    if fd is None:
        _remove_empty(created)
        return f"{option} {path}: another evtherm run{_holder(lock_path)} is writing it now"
    c = Claim(path, list(names), force, key, lock_dir, lock_path, fd, created=created)
    try:
        _recover(lock_dir, key, path)
        if path.exists() and not force:
            clashes = [n for n in names if (path / n).exists() or (path / n).is_symlink()]
            if clashes:
                raise InputError(
                    f"{option} {path}: already holds {', '.join(clashes)}; pass --force to "
                    "overwrite or choose another folder"
                )
    except BaseException:
        c.release()
        raise
    _CLAIMS.append(c)
    return c


def _claim_default(names: list[str]) -> Claim:
    base = Path(DEFAULT_OUT)
    clean_stale(Path("."))
    for k in range(1, MAX_NUMBERED + 1):
        candidate = base if k == 1 else Path(f"{base}-{k}")
        if candidate.exists() or candidate.is_symlink():
            if not candidate.is_dir() or any(candidate.iterdir()):
                continue
        result = _take(candidate, candidate.parent, candidate.name, names, False, "--out")
        if isinstance(result, str):
            continue  # another run is writing it: the next number
        if candidate.exists() and any(candidate.iterdir()):  # published meanwhile
            result.release()
            _CLAIMS.remove(result)
            continue
        return result
    raise OutputError(f"{base}: {MAX_NUMBERED} numbered result folders exist; pass --out")
