"""One run's log folder: ``ticks.jsonl`` (one JSON record per tick) and ``metadata.json``; and reading it back."""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np

from ._errors import LogDirectoryError

__all__ = ["RunLog", "check_log_dir", "check_log_writable", "new_log_dir", "read_log"]


def check_log_dir(directory: str | os.PathLike) -> None:
    """Refuse a log folder that already holds anything (another run's log would be mixed with this one),
    or one that cannot be created or written (:func:`check_log_writable`).

    Raises:
        LogDirectoryError: the folder exists and is not empty, the path is a file, or it cannot be written.
    """
    path = os.fspath(directory)
    if os.path.isfile(path):
        raise LogDirectoryError(f"log folder {path} is a file; give a new or empty folder")
    if os.path.isdir(path) and os.listdir(path):
        entries = sorted(os.listdir(path))
        raise LogDirectoryError(f"log folder {path} is not empty ({', '.join(entries[:3])}"
                                f"{', ...' if len(entries) > 3 else ''}): give a new or empty folder, "
                                f"one per run")
    check_log_writable(path)


def check_log_writable(directory: str | os.PathLike, what: str = "log folder") -> None:
    """Check, before any work, that the folder ``directory`` exists and is writable or can be created under
    its nearest existing ancestor: a temporary file is made and removed there, so read-only and pseudo file
    systems (``/proc``) are caught too; nothing is left behind.

    Raises:
        LogDirectoryError: one line naming ``what`` and the path, what is wrong with it and what to give.
    """
    path = os.fspath(directory)
    if os.path.exists(path) and not os.path.isdir(path):
        raise LogDirectoryError(f"{what} {path} is a file; give a new or empty folder")
    probe = path if os.path.isdir(path) else os.path.dirname(os.path.abspath(path))
    while not os.path.exists(probe) and os.path.dirname(probe) != probe:
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise LogDirectoryError(f"{what} {path}: {probe} is a file, not a folder; give a path in a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".hw_bridge-write-check.", dir=probe)
    except OSError as exc:
        raise LogDirectoryError(f"{what} {path}: cannot write in {probe} ({exc.strerror or exc}); give a path "
                                f"in a writable folder") from None
    os.close(fd)
    os.unlink(tmp)


def new_log_dir(root: str | os.PathLike, stamp: str) -> str:
    """Create and return a new folder ``root/stamp`` (``root/stamp-2``, ``-3``, ... if taken): one per run,
    even for runs started within the same second or at the same time in two processes."""
    os.makedirs(root, exist_ok=True)
    for n in range(1, 10_000):
        path = os.path.join(os.fspath(root), stamp if n == 1 else f"{stamp}-{n}")
        try:
            os.mkdir(path)
        except FileExistsError:
            continue
        return path
    raise LogDirectoryError(f"no free log folder name for {stamp} under {root}")


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else repr(v)
    if isinstance(value, (np.integer,)):
        return int(value)
    return value


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    from importlib import metadata

    for dist in ("jaxsoft", "jax", "jaxlib", "numpy", "pyserial"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


class RunLog:
    """One run's log directory: ``ticks.jsonl`` (one record per tick) and ``metadata.json``.

    Each record is written and flushed to the operating system before the next tick, so a crash of
    the process loses at most the tick in flight. Durability against a power cut depends on ``fsync``:

    * ``"async"`` (default): a background thread fsyncs right after each record, so the control tick
      never waits for the disk (an fsync takes milliseconds, with tails of tens of ms); a power cut
      loses at most the records written since the last completed fsync (normally the tick in flight);
    * ``"sync"`` (or True): fsync inside the tick, before the next one;
    * ``"none"`` (or False): flush only.

    ``metadata.json`` is replaced atomically (temporary file, fsync, rename).

    The folder must be new or empty (:class:`LogDirectoryError` otherwise): one folder, one run.
    """

    def __init__(self, directory: str | os.PathLike, metadata: dict, *, fsync: bool | str = "async"):
        modes = {True: "sync", False: "none", "sync": "sync", "async": "async", "none": "none"}
        if fsync not in modes:
            raise ValueError(f"fsync must be 'async', 'sync' or 'none', got {fsync!r}")
        self.fsync = modes[fsync]
        self.directory = os.fspath(directory)
        check_log_dir(self.directory)
        os.makedirs(self.directory, exist_ok=True)
        self.ticks_path = os.path.join(self.directory, "ticks.jsonl")
        self.metadata_path = os.path.join(self.directory, "metadata.json")
        self.records = 0
        self.synced_records = 0
        self.metadata = dict(metadata)
        self.metadata.setdefault("versions", _versions())
        self.metadata.setdefault("started_unix_s", time.time())
        self.metadata["status"] = "running"
        self.metadata["log_fsync"] = self.fsync
        self.write_metadata()
        # "x": never append to another run's records, even if one appeared since the check
        self._fh = open(self.ticks_path, "x", encoding="utf-8")  # noqa: SIM115 - open for the run; close()
        self._wake = threading.Event()
        self._stop = False
        self._syncer = None
        if self.fsync == "async":
            self._syncer = threading.Thread(target=self._sync_loop, name="hw_bridge-log-fsync", daemon=True)
            self._syncer.start()

    def _sync_loop(self) -> None:
        fd = self._fh.fileno()
        while True:
            self._wake.wait()
            self._wake.clear()
            written = self.records
            try:
                os.fsync(fd)
            except OSError:  # the file was closed under us at shutdown; close() syncs itself
                return
            self.synced_records = written
            if self._stop:
                return

    def write_metadata(self) -> None:
        tmp = self.metadata_path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(self.metadata), fh, indent=2, allow_nan=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.metadata_path)

    def append(self, record: dict) -> None:
        self._fh.write(json.dumps(_jsonable(record), allow_nan=False) + "\n")
        self._fh.flush()
        self.records += 1
        if self.fsync == "sync":
            os.fsync(self._fh.fileno())
            self.synced_records = self.records
        elif self.fsync == "async":
            self._wake.set()

    def close(self, summary: dict) -> None:
        if self._syncer is not None:
            self._stop = True
            self._wake.set()
            self._syncer.join(timeout=5.0)
        if not self._fh.closed:
            self._fh.flush()
            if self.fsync != "none":
                os.fsync(self._fh.fileno())
                self.synced_records = self.records
            self._fh.close()
        self.metadata.update(summary)
        self.metadata["finished_unix_s"] = time.time()
        self.write_metadata()


def read_log(directory: str | os.PathLike) -> tuple[dict, list[dict]]:
    """Read a run's metadata and tick records; a torn last line (power cut mid-write) is skipped."""
    directory = os.fspath(directory)
    with open(os.path.join(directory, "metadata.json"), encoding="utf-8") as fh:
        metadata = json.load(fh)
    records = []
    with open(os.path.join(directory, "ticks.jsonl"), encoding="utf-8") as fh:
        for line in fh:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return metadata, records
