"""Running a sweep: chunks of variants through the compiled engine, each written as it finishes (so an
interrupted sweep resumes where it stopped), then the combined table and the summary. Above both the
storage (:mod:`._store`) and the analysis (:mod:`._analysis`), so neither imports the other's internals."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..._io import atomic_write_bytes
from ._config import DEFAULT_RUNS_PER_CALL, SweepConfig
from ._engine import build_population, make_engine, sweep_errors, sweep_targets
from ._store import (
    _check_resume,
    _disk_error,
    _manifest,
    _npz_bytes,
    _write_combined,
    chunk_done,
    chunk_paths,
    chunk_rows_csv,
)

__all__ = ["SweepResult", "run_sweep"]


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` did: the folder, chunks computed now / found finished, timings."""

    out_dir: Path
    n_variants: int
    n_chunks: int
    computed: list[int]
    resumed: list[int]
    run_s: float
    summary: dict | None


def run_sweep(
    config: SweepConfig,
    out_dir: str | os.PathLike,
    *,
    batch_variants: int | None = None,
    runs_per_call: int = DEFAULT_RUNS_PER_CALL,
    devices=None,
    progress: bool = True,
    combined: bool = True,
    plot: bool = True,
    max_chunks: int | None = None,
    _write: Callable[[Path, bytes], None] = atomic_write_bytes,
) -> SweepResult:
    """Run (or resume) the sweep ``config`` into ``out_dir``; see the module docstring for the layout.

    (Slightly over 80 lines: the chunk loop and its disk-error handling read best in one place.)

    Args:
        config: the sweep (plant, controller, ``w`` values, population, trajectories, trials, LSTM source).
        out_dir: the sweep's folder: a new one, or one holding the same sweep to resume.
        batch_variants: variants per compiled call (memory knob; results do not depend on it); default
            ``runs_per_call`` runs' worth.
        runs_per_call: closed-loop runs per compiled call when ``batch_variants`` is not given.
        devices: devices of the variant mesh (default every device).
        progress: show a progress bar (one tick per chunk).
        combined: write ``results.csv`` with every row at the end.
        plot: write ``summary.png``.
        max_chunks: stop after computing this many chunks (for tests and for splitting a long sweep).
        _write: the file writer (``(path, bytes) -> None``); tests replace it to simulate a full disk.

    Returns:
        A ``SweepResult``: ``out_dir``, ``n_variants``, ``n_chunks``, the chunks ``computed`` now and those
        ``resumed`` (found finished), ``run_s`` (s) and ``summary`` (the finished sweep's summary dict,
        also written as ``summary.json``; ``None`` while chunks are missing or on a process that does not
        write).

    Raises:
        SweepError: ``out_dir`` holds another sweep (the differing fields are named), a corrupt chunk.
        SweepDiskError: a write failed (full disk); finished chunks are intact.

    Examples:
        >>> import jaxsoft
        >>> from jaxsoft.studies.sweep import file_sha256
        >>> ckpt = "runs/lstm/lstm.msgpack"                                      # jaxsoft train's
        >>> lstm = {"checkpoint": ckpt, "sha256": file_sha256(ckpt)}
        >>> config = jaxsoft.SweepConfig(weights=(0.0, 0.1, 0.5), variants=16, trials=1, n_targets=100,
        ...                              chunk_variants=8, lstm=lstm)
        >>> result = jaxsoft.run_sweep(config, "runs/sweep", progress=False)
        >>> result.n_chunks, result.computed
        (2, [0, 1])
        >>> jaxsoft.run_sweep(config, "runs/sweep", progress=False).resumed      # a second call resumes
        [0, 1]
    """
    from ...loop._sharding import is_writer
    from ._analysis import plot_summary, summarise_sweep  # the summary of a finished sweep

    out_dir = Path(out_dir)
    population = build_population(config)
    n = len(population)
    n_chunks = -(-n // config.chunk_variants)
    writer = is_writer()
    manifest_path = out_dir / "manifest.json"
    if manifest_path.exists():
        _check_resume(out_dir, config)
    done = [i for i in range(n_chunks) if chunk_done(out_dir, i, config.config_hash)]
    todo = [i for i in range(n_chunks) if i not in set(done)]
    if max_chunks is not None:
        todo = todo[: max(0, int(max_chunks))]
    # Everything that can be refused (targets, checkpoint, network) is built before the first byte is
    # written, so a rejected sweep leaves no manifest behind to block the corrected command.
    sweep_targets(config)
    engine = make_engine(config, batch_variants=batch_variants, devices=devices, runs_per_call=runs_per_call) \
        if todo else None
    if writer:
        try:
            (out_dir / "chunks").mkdir(parents=True, exist_ok=True)
            if not manifest_path.exists():
                _write(manifest_path, (json.dumps(_manifest(config, population, n_chunks), indent=2) + "\n").encode())
        except OSError as exc:
            raise _disk_error(exc, "manifest.json", out_dir, 0) from None
    computed: list[int] = []
    t0 = time.perf_counter()
    if todo:
        bar = _progress_bar(n_chunks, len(done), progress and writer)
        try:
            for index in todo:
                start = index * config.chunk_variants
                stop = min(start + config.chunk_variants, n)
                errors = sweep_errors(engine, population, start, stop)
                if writer:
                    csv_path, npz_path = chunk_paths(out_dir, index)
                    text = chunk_rows_csv(config, population, start, errors)
                    try:
                        _write(csv_path, text.encode())
                        _write(npz_path, _npz_bytes(errors=errors.astype(np.float32),
                                                    variant=np.arange(start, stop), config_hash=config.config_hash))
                    except OSError as exc:
                        raise _disk_error(exc, f"chunk {index}", out_dir, len(done) + len(computed)) from None
                computed.append(index)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(variants=stop, rows=stop * errors[0].size // 3)
        finally:
            if bar is not None:
                bar.close()
    run_s = time.perf_counter() - t0
    summary = None
    finished = len(done) + len(computed) == n_chunks
    if finished and writer:
        try:
            summary = summarise_sweep(out_dir)
            _write(out_dir / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
            if plot:
                plot_summary(out_dir, summary)
            if combined:
                _write_combined(out_dir, n_chunks)
        except OSError as exc:
            raise _disk_error(exc, "the summary", out_dir, n_chunks) from None
    return SweepResult(out_dir, n, n_chunks, computed, done, run_s, summary)


def _progress_bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, initial=initial, unit="chunk", desc="sweep", dynamic_ncols=True)
