"""Atomic, versioned files: the one writer every save in the package goes through.

A save never leaves a half-written file where a reader could find it: the data
go to a temporary file in the destination folder, are flushed to disk, and then
replace the destination in one ``os.replace`` (atomic on POSIX and Windows). On
any exception, ``KeyboardInterrupt`` included, the temporary file is removed
and the destination is left as it was. A written file gets the permissions of
a file the user creates with ``open`` (``0o666`` less the process umask), not the
``0o600`` of a temporary file, so a lab group can read it on a shared file system.
A process killed outright (SIGKILL, power loss) can leave a ``.<name>.*.tmp``
file beside the destination, never a partial destination.

Model files are NumPy ``.npz`` archives holding a JSON ``header`` member (with
``format`` and ``version``) beside plain arrays, read with
``allow_pickle=False`` so that a file can never execute code.
"""
from __future__ import annotations

import json
import logging
import os
import socket
import tempfile
import threading
import time
import zipfile
from pathlib import Path
from typing import BinaryIO, Callable, Mapping

import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "write_npz", "read_npz",
           "check_format", "FolderLock", "FolderLocked", "LOCK_NAME"]

log = logging.getLogger("ilqg_ld.io")

#: File name of a :class:`FolderLock` inside the locked folder.
LOCK_NAME = ".ilqg-ld.lock"

#: the locks this process holds: real path of the lock file -> [pid, thread id, depth]
#: (the pid tells a forked child that the entries are its parent's, not its own)
_HELD: dict[str, list] = {}
_HELD_GUARD = threading.Lock()


def atomic_write(path, write: Callable[[BinaryIO], object]) -> Path:
    """Create or replace ``path`` atomically with what ``write(fh)`` writes.

    Parameters
    ----------
    path : str or path-like
        Destination file; its folder must exist.
    write : callable
        ``write(fh)`` writes the content to the binary file object ``fh``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        if os.name == "posix":  # mkstemp creates 0o600; give the mode open() would
            os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    """The process umask, read by setting it and setting it back (for that instant a
    concurrent thread creates files with the stricter mask 0o077, never a looser one)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or path-like
        Destination file; its folder must exist.
    data : bytes
        The whole content.

    Returns
    -------
    Path
    """
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` as UTF-8 to ``path`` atomically (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or path-like
        Destination file; its folder must exist.
    text : str
        The whole content.

    Returns
    -------
    Path
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_npz(path, header: Mapping, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write a model file atomically: ``header`` as JSON member ``header``, plus ``arrays``.

    Parameters
    ----------
    path : str or path-like
        Destination file; its folder must exist.
    header : mapping
        JSON-able description with at least ``format`` and ``version``; non-finite
        floats are refused (ValueError) before anything is written.
    arrays : mapping of str to ndarray
        The other members, by name (not ``"header"``).

    Returns
    -------
    Path
    """
    text = json.dumps(dict(header), allow_nan=False)
    return atomic_write(path, lambda fh: np.savez(fh, header=np.array(text), **arrays))


def read_npz(path, what: str) -> tuple[dict, dict]:
    """The parsed JSON ``header`` and the other members of a file written by :func:`write_npz`.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str
        Name of the expected kind of file, used in error messages ("... is not an
        <what> file").

    Returns
    -------
    header : dict
    arrays : dict of str to ndarray

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If the file is not an npz archive with a JSON-object header, or cannot be read.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"no {what} file at {path!r}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path!r} is not an {what} file (not an npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            if "header" not in data.files:
                raise ValueError(f"{path!r} is not an {what} file (no header)")
            header = json.loads(str(data["header"][()]))
            arrays = {k: data[k] for k in data.files if k != "header"}
    except ValueError as exc:
        if what in str(exc):
            raise
        raise ValueError(f"{path!r} is not a readable {what} file: {exc}") from None
    except (OSError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise ValueError(f"{path!r} is not a readable {what} file: {exc}") from None
    if not isinstance(header, dict):
        raise ValueError(f"{path!r} is not an {what} file (header is not a JSON object)")
    return header, arrays


def check_format(path, header: Mapping, fmt: str, version, what: str, kind: str) -> None:
    """Refuse a header that does not name format ``fmt`` at a version this code reads.

    Parameters
    ----------
    path : str or path-like
        The file (for messages).
    header : mapping
        Its parsed header.
    fmt : str
        Expected ``header["format"]``.
    version : int or tuple of int
        The version, or the versions, this code reads.
    what : str
        Names the file in the foreign-file message ("is not an <what> file").
    kind : str
        Names the format in the version message ("has <kind> file version ...").

    Raises
    ------
    ValueError
        On another format or an unsupported version.
    """
    if header.get("format") != fmt:
        raise ValueError(f"{path!r} is not an {what} file (format {header.get('format')!r})")
    versions = version if isinstance(version, tuple) else (version,)
    if header.get("version") not in versions or isinstance(header.get("version"), bool):
        reads = " or ".join(str(v) for v in versions)
        raise ValueError(f"{path!r} has {kind} file version {header.get('version')!r}; this "
                         f"ilqg_ld reads version {reads}")


class FolderLocked(RuntimeError):
    """The folder is locked by another live process (:class:`FolderLock`)."""


class FolderLock:
    """Exclusive lock of an output folder while one process writes it.

    :meth:`acquire` creates ``folder/.ilqg-ld.lock`` (:data:`LOCK_NAME`) with
    ``O_CREAT | O_EXCL`` (atomic: of two processes, one wins) holding the owner's
    pid, host and start time as JSON; :meth:`release` removes it. Use it as a
    context manager or call the two methods (release in a ``finally``).

    Stale locks: a lock whose owner ran on this host and no longer exists (the run
    was killed) is removed with a warning and taken over; so is a lock file that
    cannot be parsed and is older than ``stale_after_s``. A lock of another host
    cannot be checked: the :class:`FolderLocked` message names the file to delete
    once that run is known to be gone.

    Re-entrant per thread: while a thread holds the lock of a folder, acquiring it
    again in the same thread (through another ``FolderLock`` object, e.g. a save
    that locks its folder, called inside a command that already holds that folder's
    lock) succeeds without touching the file, and the file is removed when the
    outermost holder releases it. Another thread of the same process is refused like
    another process.

    Parameters
    ----------
    folder : str or path-like
        The folder (created if needed).
    stale_after_s : float, default=30.0
        Age [s] beyond which an unreadable lock file counts as stale.
    """

    def __init__(self, folder, *, stale_after_s: float = 30.0):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.stale_after_s = float(stale_after_s)
        self._held = False
        self._depth = 0  # acquires of this object not yet released
        self._key: str | None = None

    def _holder(self) -> dict | None:
        try:
            info = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return info if isinstance(info, dict) else None

    def _is_stale(self, holder: dict | None) -> bool:
        if holder is None:
            try:
                return time.time() - self.path.stat().st_mtime > self.stale_after_s
            except FileNotFoundError:
                return True
        pid = holder.get("pid")
        if holder.get("host") != socket.gethostname() or not isinstance(pid, int):
            return False
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:  # alive, another user's
            return False
        return False

    def acquire(self) -> "FolderLock":
        """Take the lock.

        Returns
        -------
        FolderLock
            ``self``.

        Raises
        ------
        FolderLocked
            If another live process, or another thread of this one, holds it (the
            message names the folder, the holder's pid and host, since when, and the
            lock file).
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        key = os.path.realpath(self.path)
        me = (os.getpid(), threading.get_ident())
        with _HELD_GUARD:
            entry = _HELD.get(key)
            if entry is not None and entry[0] != me[0]:
                del _HELD[key]  # inherited through fork: the parent's lock, not ours
                entry = None
            if entry is not None:
                if entry[1] != me[1]:
                    raise FolderLocked(
                        f"{os.fspath(self.folder)!r} is being written by another thread of "
                        f"this process (pid {me[0]}); wait for it or choose another folder")
                entry[2] += 1  # re-entered by the holding thread
                self._key, self._depth, self._held = key, self._depth + 1, True
                return self
            self._take()
            _HELD[key] = [me[0], me[1], 1]
            self._key, self._depth, self._held = key, self._depth + 1, True
        return self

    def _take(self) -> None:
        """Create the lock file (or take over a stale one); FolderLocked if held."""
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        for attempt in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                holder = self._holder()
                if attempt == 0 and self._is_stale(holder):
                    log.warning("removing the stale lock %s (%s)", self.path,
                                "unreadable" if holder is None else
                                f"pid {holder.get('pid')} is gone")
                    try:
                        os.unlink(self.path)
                    except FileNotFoundError:
                        pass
                    continue
                who = ("another process" if holder is None else
                       f"pid {holder.get('pid')} on {holder.get('host')} since "
                       + time.strftime("%Y-%m-%d %H:%M:%S",
                                       time.localtime(float(holder.get("started", 0)))))
                raise FolderLocked(
                    f"{os.fspath(self.folder)!r} is being written by another ilqg-ld run "
                    f"({who}); wait for it, choose another folder, or, if that run is gone, "
                    f"delete {os.fspath(self.path)!r}") from None
            try:  # a lock file without its holder would block the folder until it is stale
                try:
                    os.write(fd, json.dumps(info).encode("utf-8"))
                finally:
                    os.close(fd)
            except BaseException:
                try:
                    os.unlink(self.path)
                except OSError:
                    pass
                raise
            return
        raise FolderLocked(f"could not take the lock {os.fspath(self.path)!r}")  # raced twice

    def release(self) -> None:
        """Release one :meth:`acquire` of this object (a no-op if it holds none); the
        lock file is removed when the outermost holder of the folder releases it."""
        if self._depth == 0:
            return
        self._depth -= 1
        self._held = self._depth > 0
        with _HELD_GUARD:
            entry = _HELD.get(self._key)
            if entry is None or entry[0] != os.getpid():
                return
            entry[2] -= 1
            if entry[2] > 0:
                return
            del _HELD[self._key]
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
