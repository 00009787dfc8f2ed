"""The sweep on disk: tidy chunks written atomically, the manifest, resuming, :func:`run_sweep`."""

from __future__ import annotations

import csv
import errno
import io
import json
import os
from pathlib import Path

import numpy as np

from ..._errors import ConfigError
from ..._io import atomic_write
from ...plants._registry import Population
from ._config import MANIFEST_FORMAT, STATS, SweepConfig, SweepDiskError, SweepError, _MANIFEST_VERSION, config_differences


# --- the table on disk --------------------------------------------------------------------------------


def param_columns(params) -> list[tuple[str, str, int | None]]:
    """``(column, field, component)`` for every parameter leaf (vectors get ``_0``, ``_1``, ...)."""
    cols = []
    for field in params._fields:
        leaf = np.asarray(getattr(params, field))
        if leaf.ndim == 1:
            cols.append((field, field, None))
        else:
            for i in range(int(np.prod(leaf.shape[1:]))):
                cols.append((f"{field}_{i}", field, i))
    return cols


def table_columns(population: Population) -> list[str]:
    return (["variant", "name", "population"] + [c for c, _, _ in param_columns(population.params)]
            + ["controller", "period_s", "n_targets", "w", "trajectory", "trial"] + list(STATS))


def chunk_rows_csv(config: SweepConfig, population: Population, start: int, errors: np.ndarray) -> str:
    """The tidy CSV text (header included) of a chunk starting at variant ``start``."""
    cols = param_columns(population.params)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(table_columns(population))
    for i in range(errors.shape[0]):
        v = start + i
        pvals = []
        for _, field, comp in cols:
            leaf = np.asarray(getattr(population.params, field))[v]
            pvals.append(f"{float(leaf if comp is None else leaf.reshape(-1)[comp]):.7g}")
        head = [v, population.names[v], population.groups[v]] + pvals
        for wi, w in enumerate(config.weights):
            for ti, traj in enumerate(config.trajectories):
                for r in range(config.trials):
                    e = errors[i, wi, ti, r]
                    writer.writerow(head + [config.controller, repr(float(config.period_s)), config.n_targets,
                                            repr(float(w)), traj, r] + [f"{float(x):.6g}" for x in e])
    return buf.getvalue()


def _disk_error(exc: OSError, what: str, out_dir: Path, n_done: int) -> SweepDiskError:
    reason = {errno.ENOSPC: "no space left on device", errno.EDQUOT: "disk quota exceeded",
              errno.EACCES: "permission denied", errno.EROFS: "read-only file system"}.get(
        exc.errno, exc.strerror or str(exc))
    return SweepDiskError(
        exc.errno or 0,
        f"{reason} while writing {what} in {out_dir}; the {n_done} finished chunk(s) are intact: "
        f"free space and run the same command again to resume",
    )


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def chunk_paths(out_dir: Path, index: int) -> tuple[Path, Path]:
    d = Path(out_dir) / "chunks"
    return d / f"chunk_{index:05d}.csv", d / f"chunk_{index:05d}.npz"


def _manifest(config: SweepConfig, population: Population, n_chunks: int) -> dict:
    from ...learn._dataset import package_version

    return {
        "format": MANIFEST_FORMAT,
        "format_version": _MANIFEST_VERSION,
        "package_version": package_version(),
        "config": config.to_dict(),
        "config_hash": config.config_hash,
        "n_variants": len(population),
        "n_chunks": n_chunks,
        "columns": table_columns(population),
        "stats": list(STATS),
        "error_definition": "per control step, |measured position - target| / working space, in %; "
                            "mean, std and max over the steps of one run",
    }


def read_manifest(out_dir: str | os.PathLike) -> dict:
    """The manifest of a results folder. Raises :class:`SweepError` if missing or corrupt."""
    path = Path(out_dir) / "manifest.json"
    try:
        m = json.loads(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"{out_dir}: no manifest.json; not a sweep results folder") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SweepError(f"{path}: corrupt sweep manifest ({exc})") from None
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT:
        raise SweepError(f"{path}: not a jaxsoft sweep manifest (format field missing or wrong)")
    return m


def _check_resume(out_dir: Path, config: SweepConfig) -> None:
    m = read_manifest(out_dir)
    if m.get("config_hash") == config.config_hash:
        return
    try:
        on_disk = SweepConfig.from_dict(m["config"]).hashed_dict()
    except (KeyError, ConfigError, TypeError):
        on_disk = m.get("config", {})
    diffs = config_differences(on_disk, config.hashed_dict())
    raise SweepError(
        f"{out_dir} holds a sweep with another configuration (hash {m.get('config_hash')} vs "
        f"{config.config_hash}); refusing to resume: " + "; ".join(diffs or ["(fields equal, hash differs)"])
        + ". Use another --out folder."
    )


def chunk_done(out_dir: Path, index: int, config_hash: str) -> bool:
    """True if chunk ``index`` was finished by the sweep with ``config_hash`` (its .npz is complete)."""
    csv_path, npz_path = chunk_paths(out_dir, index)
    if not (csv_path.exists() and npz_path.exists()):
        return False
    try:
        with np.load(npz_path) as z:
            h = str(z["config_hash"])
    except Exception as exc:  # noqa: BLE001 - any unreadable chunk is recomputed
        raise SweepError(f"{npz_path}: unreadable chunk ({type(exc).__name__}); delete it to recompute it") from None
    if h != config_hash:
        raise SweepError(f"{npz_path}: chunk from another sweep configuration (hash {h} vs {config_hash})")
    return True


def _write_combined(out_dir: Path, n_chunks: int) -> None:
    """``results.csv``: every chunk's rows under one header, streamed (memory does not grow with the sweep)."""

    def write(out) -> None:
        for i in range(n_chunks):
            with open(chunk_paths(out_dir, i)[0], "rb") as f:
                header = f.readline()
                if i == 0:
                    out.write(header)
                while block := f.read(1 << 20):
                    out.write(block)

    atomic_write(out_dir / "results.csv", write)
