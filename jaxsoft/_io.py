"""Atomic file writes: a file is either absent, the old version, or the whole new version.

Every writer of the project (datasets, checkpoints, stage caches, sweep chunks, figures, logs) goes through
:func:`atomic_write`: the data are written to a temporary file in the destination's folder, flushed to
disk and renamed over the destination (``os.replace`` is atomic within one file system). An interruption
(Ctrl-C, a killed job, a full disk) leaves no partial file and removes the temporary one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "check_writable", "json_default", "read_npz"]


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], None], *, fsync: bool = True) -> Path:
    """Write ``path`` atomically: ``write(f)`` fills a temporary binary file that then replaces ``path``.

    Args:
        path: destination file; its folder is created if missing.
        write: called with the open temporary file (binary mode).
        fsync: flush the data to disk before the rename (what survives a power cut, not only a crash).
    Returns:
        ``Path(path)``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda f: f.write(data), fsync=fsync)


def atomic_write_text(path: str | os.PathLike, text: str, *, fsync: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def check_writable(path: str | os.PathLike, what: str = "--out", *, folder: bool = False) -> Path:
    """Check, before any work, that the output ``path`` can be written: a file (default) or a folder
    (``folder=True``) that exists and is writable, or can be created under its nearest existing ancestor.
    Probes by creating and removing a temporary file there, so read-only file systems and pseudo file
    systems (``/proc``) are caught too; leaves nothing behind.

    Raises:
        OSError (``PermissionError``, ``NotADirectoryError``, ``IsADirectoryError``, ...) whose message
        names ``what`` and the path, in one line.
    """
    path = Path(path)
    if not folder and path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder; give a file name")
    if folder and path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{what} {path} is a file, not a folder; give a new or existing folder")
    probe_dir = path if folder and path.is_dir() else path.parent
    while not probe_dir.exists() and probe_dir.parent != probe_dir:
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise NotADirectoryError(f"{what} {path}: {probe_dir} is a file, not a folder; give a path in a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".jaxsoft-write-check.", dir=probe_dir)
    except OSError as exc:
        raise type(exc)(exc.errno, f"{what} {path}: cannot write in {probe_dir} ({exc.strerror}); give a path "
                                   f"in a writable folder") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def read_npz(path: str | os.PathLike, what: str = ".npz file") -> dict:
    """Every array of the ``.npz`` file ``path`` (no pickles), read at once. Raises
    :class:`jaxsoft.DatasetError` naming the file for a missing or unreadable one (``what`` names its kind
    in the message, e.g. ``"dataset"``)."""
    import zipfile

    import numpy as np

    from ._errors import DatasetError

    where = str(path)
    if not Path(path).is_file():
        raise DatasetError(f"{where}: no such {what} file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise DatasetError(f"{where}: not a readable .npz {what} ({exc})") from exc


def json_default(x):
    """``json.dumps(..., default=json_default)``: numpy scalars and arrays as plain numbers and lists; any
    other type raises ``TypeError`` naming it."""
    import numpy as np

    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
