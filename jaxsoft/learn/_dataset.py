"""The dataset file format, a validating loader and an append-friendly writer.

Format (one ``.npz`` file, written by :func:`save_dataset` or :class:`DatasetWriter`, read by
:func:`load_dataset`):

=============  ==================  ==========================================================
array          shape, dtype        meaning
=============  ==================  ==========================================================
``actions``    ``(T, act)`` f64    ``actions[t]`` held during period ``t``, each in ``[-1, 1]``
``positions``  ``(T + 1, obs)`` f64 ``positions[0]`` measured before any action,
                                   ``positions[t + 1]`` at the end of period ``t`` (mm)
``metadata``   ``()`` str          JSON object, below
=============  ==================  ==========================================================

Metadata (JSON) keys: ``format`` (``"jaxsoft-dataset"``), ``format_version`` (1), ``robot`` (name, e.g.
``"alpha0"``), ``seed`` (int or null for the rig), ``period_s`` (control period, s), ``units``
(``{"positions": "mm", "actions": "1"}``), ``package_version`` (jaxsoft's version), ``n_samples`` (``T``),
``source`` (``"simulation"`` or ``"rig"``), ``obs_dim``, ``act_dim``, and any extra keys the writer was
given (e.g. ``max_delta``, ``complete``).

The rig's data collection mode writes the same format through :class:`DatasetWriter`, which rewrites
the file atomically (temporary file + rename) every ``flush_every`` samples, so a run that is cut off
leaves the last flushed prefix as a valid file (``metadata["complete"]`` is false until ``close``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import DatasetError
from .._io import atomic_write, read_npz

__all__ = ["Dataset", "DatasetWriter", "save_dataset", "load_dataset", "package_version", "workspace_of", "FORMAT"]

FORMAT = "jaxsoft-dataset"
FORMAT_VERSION = 1
_REQUIRED_META = ("format", "format_version", "robot", "period_s", "units", "package_version", "n_samples")


def package_version() -> str:
    """jaxsoft's installed version (``"unknown"`` when run from a checkout that is not installed)."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("jaxsoft")
    except (ImportError, PackageNotFoundError):  # pragma: no cover - depends on the installation
        return "unknown"


def workspace_of(positions: Any) -> dict:
    """The working space a set of positions spans: per axis ``min``, ``max``, ``span`` and ``centre`` (the
    positions' units, mm for the four-chamber robot), and ``side``, the largest span (the scale of the
    percentage tracking error for a plant whose working space comes from its data)."""
    p = np.asarray(positions, np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    return {"min": lo.tolist(), "max": hi.tolist(), "span": (hi - lo).tolist(), "centre": ((hi + lo) / 2).tolist(),
            "side": float(np.max(hi - lo))}


@dataclasses.dataclass(frozen=True)
class Dataset:
    """A loaded dataset: ``actions (T, act)``, ``positions (T + 1, obs)`` (mm) and the metadata dict.

    Attributes:
        actions: ``(T, act)`` float64, ``actions[t]`` held during period ``t``, each in ``[-1, 1]``.
        positions: ``(T + 1, obs)`` float64 (mm): ``positions[0]`` measured before any action,
            ``positions[t + 1]`` at the end of period ``t``.
        metadata: the JSON metadata (``robot``, ``period_s`` in s, ``seed``, ``source``, ``n_samples``,
            ``workspace``, ...; see the module docstring).
    """

    actions: np.ndarray
    positions: np.ndarray
    metadata: dict

    @property
    def n_samples(self) -> int:
        return int(self.actions.shape[0])

    @property
    def robot(self) -> str:
        return str(self.metadata["robot"])

    @property
    def period_s(self) -> float:
        return float(self.metadata["period_s"])

    @property
    def complete(self) -> bool:
        """False for a file a writer left unfinished (an interrupted collection)."""
        return bool(self.metadata.get("complete", True))

    @property
    def workspace(self) -> dict:
        """The measured working space (:func:`workspace_of`), as recorded at writing time."""
        return self.metadata.get("workspace") or workspace_of(self.positions)

    def workspace_record(self, n_points: int = 1000) -> dict:
        """:attr:`workspace` with ``points``: up to ``n_points`` positions evenly spaced in time (mm), to
        draw the working space as dots (kept in checkpoints by ``jaxsoft train``)."""
        n = self.positions.shape[0]
        idx = np.linspace(0, n - 1, min(int(n_points), n)).astype(int)
        return dict(self.workspace, points=np.round(self.positions[idx], 3).tolist())


def _metadata(robot, seed, period_s, n_samples, obs_dim, act_dim, source, extra) -> dict:
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "robot": str(robot),
        "seed": None if seed is None else int(seed),
        "period_s": float(period_s),
        "units": {"positions": "mm", "actions": "1"},
        "package_version": package_version(),
        "n_samples": int(n_samples),
        "source": source,
        "obs_dim": int(obs_dim),
        "act_dim": int(act_dim),
    }
    for key, value in (extra or {}).items():
        if key in meta:
            raise ValueError(f"extra metadata key {key!r} would overwrite a standard key")
        meta[key] = value
    return meta


def _write_atomic(path: Path, actions: np.ndarray, positions: np.ndarray, meta: dict) -> None:
    atomic_write(path, lambda f: np.savez(f, actions=actions, positions=positions,
                                          metadata=np.array(json.dumps(meta))))


def save_dataset(
    path: str | os.PathLike,
    actions: Any,
    positions: Any,
    *,
    robot: str,
    period_s: float,
    seed: int | None = None,
    source: str = "simulation",
    extra: dict | None = None,
) -> dict:
    """Write a dataset file (atomically).

    Args:
        path: output ``.npz`` path (parent folders are created).
        actions: ``(T, act)`` in ``[-1, 1]``.
        positions: ``(T + 1, obs)`` mm.
        robot: the robot's name (e.g. ``"alpha0"``), recorded as ``metadata["robot"]``.
        period_s: the control period the data were taken at (s).
        seed: the seed of the collection, or ``None`` (the rig).
        source: where the data come from (``"simulation"``, ``"rig"``, ``"plant"``).
        extra: further metadata keys (e.g. ``{"max_delta": 0.1}``); none may overwrite a standard key.

    Returns:
        The metadata dict written (the standard keys, ``extra``, ``complete`` and ``workspace``).

    Raises:
        DatasetError: the arrays do not follow the convention (checked as the loader checks them).
    """
    actions = np.asarray(actions, np.float64)
    positions = np.asarray(positions, np.float64)
    _check_arrays(actions, positions, str(path))
    meta = _metadata(robot, seed, period_s, actions.shape[0], positions.shape[1], actions.shape[1], source, extra)
    meta.setdefault("complete", True)
    meta["workspace"] = workspace_of(positions)
    _write_atomic(Path(path), actions, positions, meta)
    return meta


def _check_arrays(actions: np.ndarray, positions: np.ndarray, where: str) -> None:
    if actions.ndim != 2:
        raise DatasetError(f"{where}: 'actions' must have shape (T, act), got {actions.shape}")
    if positions.ndim != 2:
        raise DatasetError(f"{where}: 'positions' must have shape (T + 1, obs), got {positions.shape}")
    if positions.shape[0] != actions.shape[0] + 1:
        raise DatasetError(
            f"{where}: 'positions' must have one row more than 'actions' (T + 1 = {actions.shape[0] + 1}), "
            f"got {positions.shape[0]} rows"
        )
    for name, arr in (("actions", actions), ("positions", positions)):
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise DatasetError(f"{where}: '{name}' has {int(bad.sum())} non-finite values (first in row {row})")
    if actions.size and np.max(np.abs(actions)) > 1.0 + 1e-9:
        raise DatasetError(f"{where}: 'actions' must lie in [-1, 1], max |a| = {np.max(np.abs(actions)):.4g}")


def load_dataset(
    path: str | os.PathLike,
    *,
    expected_robot: str | None = None,
    expected_period_s: float | None = None,
    expected_dims: tuple[int, int] | None = None,
    min_samples: int = 1,
) -> Dataset:
    """Load and validate a dataset file.

    Args:
        path: a file written by :func:`save_dataset` or :class:`DatasetWriter`.
        expected_robot: if given, the metadata's ``robot`` must equal it.
        expected_period_s: if given, the metadata's ``period_s`` must match it (to 1e-6 s).
        expected_dims: if given, ``(obs_dim, act_dim)`` the arrays must have.
        min_samples: the least number of samples ``T`` accepted.

    Returns:
        A :class:`Dataset`: ``actions (T, act)``, ``positions (T + 1, obs)`` (float64; mm for the
        four-chamber robot) and the metadata dict.

    Raises:
        DatasetError: the file is missing or not a dataset, an array is missing or has the wrong shape
            or non-finite values, the metadata is missing keys, disagrees with the arrays, or names
            another robot / period than expected. The message names what is wrong.

    Examples:
        >>> import jaxsoft
        >>> data = jaxsoft.load_dataset("data/alpha0.npz", expected_period_s=0.3)   # jaxsoft collect's file
        >>> data.actions.shape[0] + 1 == data.positions.shape[0]
        True
        >>> data.robot, data.period_s
        ('alpha0', 0.3)
    """
    where = str(path)
    contents = read_npz(path, "dataset")
    missing = [name for name in ("actions", "positions", "metadata") if name not in contents]
    if missing:
        raise DatasetError(f"{where}: missing arrays {missing}; a dataset has 'actions', 'positions', 'metadata'")
    try:
        meta = json.loads(str(contents["metadata"]))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{where}: 'metadata' is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise DatasetError(f"{where}: 'metadata' must be a JSON object")
    missing_meta = [key for key in _REQUIRED_META if key not in meta]
    if missing_meta:
        raise DatasetError(f"{where}: metadata is missing keys {missing_meta}")
    if meta["format"] != FORMAT:
        raise DatasetError(f"{where}: metadata 'format' is {meta['format']!r}, expected {FORMAT!r}")
    if meta["format_version"] != FORMAT_VERSION:
        raise DatasetError(f"{where}: unsupported format_version {meta['format_version']!r} (supported: 1)")
    try:
        actions = np.asarray(contents["actions"], np.float64)
        positions = np.asarray(contents["positions"], np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where}: 'actions'/'positions' must be numeric arrays ({exc})") from exc
    _check_arrays(actions, positions, where)
    if int(meta["n_samples"]) != actions.shape[0]:
        raise DatasetError(
            f"{where}: metadata n_samples = {meta['n_samples']} but 'actions' has {actions.shape[0]} rows"
        )
    for key, axis_arr in (("obs_dim", positions), ("act_dim", actions)):
        if key in meta and int(meta[key]) != axis_arr.shape[1]:
            raise DatasetError(f"{where}: metadata {key} = {meta[key]} but the array has {axis_arr.shape[1]} columns")
    if actions.shape[0] < min_samples:
        raise DatasetError(f"{where}: {actions.shape[0]} samples, at least {min_samples} needed")
    if expected_robot is not None and meta["robot"] != expected_robot:
        raise DatasetError(f"{where}: dataset is from robot {meta['robot']!r}, expected {expected_robot!r}")
    if expected_period_s is not None and abs(float(meta["period_s"]) - float(expected_period_s)) > 1e-6:
        raise DatasetError(
            f"{where}: dataset period_s = {meta['period_s']}, expected {expected_period_s}"
        )
    if expected_dims is not None and (positions.shape[1], actions.shape[1]) != tuple(expected_dims):
        raise DatasetError(
            f"{where}: (obs_dim, act_dim) = {(positions.shape[1], actions.shape[1])}, expected {tuple(expected_dims)}"
        )
    return Dataset(actions=actions, positions=positions, metadata=meta)


class DatasetWriter:
    """Append samples one control tick at a time; the file on disk is always a valid dataset.

    Usage (the rig's data collection mode)::

        with DatasetWriter(path, robot="alpha0", period_s=0.3, first_position=p0) as w:
            for a in actions:
                p = apply_and_measure(a)
                w.append(a, p)          # the action held during the period, the position at its end

    The file is rewritten atomically every ``flush_every`` samples and on ``close``; metadata
    ``complete`` is true only after ``close`` without an exception.

    Args:
        path: output ``.npz`` path (parent folders are created on the first flush).
        robot: the robot's name, recorded as ``metadata["robot"]``.
        period_s: the control period (s).
        first_position: ``(obs,)`` position measured before the first action (mm); it fixes ``obs``.
        seed: the seed of the collection, or ``None`` (the rig).
        source: where the data come from (``"plant"`` by default, ``"rig"``, ``"simulation"``).
        flush_every: samples between two rewrites of the file.
        extra: further metadata keys (e.g. ``{"max_delta": 0.1}``).

    Raises:
        DatasetError: ``first_position`` is not finite; later, from :meth:`append`, a sample of the wrong
            shape or not finite.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        robot: str,
        period_s: float,
        first_position: Any,
        seed: int | None = None,
        source: str = "plant",
        flush_every: int = 100,
        extra: dict | None = None,
    ):
        self.path = Path(path)
        self.robot, self.period_s, self.seed, self.source = robot, period_s, seed, source
        self.flush_every = int(flush_every)
        self.extra = dict(extra or {})
        p0 = np.asarray(first_position, np.float64).reshape(-1)
        if not np.all(np.isfinite(p0)):
            raise DatasetError(f"{self.path}: first_position must be finite, got {p0}")
        self._positions = [p0]
        self._actions: list[np.ndarray] = []
        self._since_flush = 0

    def __len__(self) -> int:
        return len(self._actions)

    def append(self, action: Any, position: Any) -> None:
        """Add one sample: ``action`` (act,) held during the period, ``position`` (obs,) at its end."""
        a = np.asarray(action, np.float64).reshape(-1)
        p = np.asarray(position, np.float64).reshape(-1)
        if p.shape != self._positions[0].shape:
            raise DatasetError(f"{self.path}: position shape {p.shape}, expected {self._positions[0].shape}")
        if self._actions and a.shape != self._actions[0].shape:
            raise DatasetError(f"{self.path}: action shape {a.shape}, expected {self._actions[0].shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(p))):
            raise DatasetError(f"{self.path}: non-finite sample (action {a}, position {p}); not recorded")
        self._actions.append(a)
        self._positions.append(p)
        self._since_flush += 1
        if self._since_flush >= self.flush_every:
            self.flush()

    def flush(self, complete: bool = False) -> None:
        """Rewrite the file with everything appended so far."""
        if not self._actions:
            return
        extra = dict(self.extra, complete=bool(complete))
        save_dataset(
            self.path,
            np.stack(self._actions),
            np.stack(self._positions),
            robot=self.robot,
            period_s=self.period_s,
            seed=self.seed,
            source=self.source,
            extra=extra,
        )
        self._since_flush = 0

    def close(self) -> None:
        self.flush(complete=True)

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.flush(complete=exc_type is None)
