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
import os
import tempfile
import zipfile
from pathlib import Path
from typing import BinaryIO, Callable, Mapping

import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "write_npz", "read_npz",
           "check_format"]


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
        with os.fdopen(fd, "wb") as fh:
            if os.name == "posix":  # mkstemp creates 0o600; give the mode open() would
                os.fchmod(fh.fileno(), 0o666 & ~_umask())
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
