"""Host-side work (plants outside JAX, e.g. PyElastica rods) spread over worker processes.

Each task is a picklable ``(function, kwargs)`` whose function lives at module level. Workers are started
with the ``spawn`` method (JAX and numba are not fork-safe), each imports what its task needs, and results
come back in task order. ``workers=1`` runs the tasks in this process (no pool), for tests and debugging.
A task that raises stops the whole map with that task's error, naming the task.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

__all__ = ["default_workers", "parallel_map"]


def default_workers() -> int:
    """Worker processes by default: the CPU cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="task", dynamic_ncols=True)


def parallel_map(
    fn: Callable[..., Any],
    tasks: Sequence[dict],
    *,
    workers: int | None = None,
    desc: str = "tasks",
    progress: bool = False,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(**task) for task in tasks]``, over ``workers`` processes.

    Args:
        fn: a module-level function (picklable).
        tasks: keyword arguments of each call (picklable).
        workers: processes (default :func:`default_workers`, never more than the tasks); 1 runs in-process.
        desc: progress-bar label.
        progress: show a progress bar (tqdm) of finished tasks.
        on_result: called in this process as ``on_result(index, result)`` when each task finishes (in
            completion order), e.g. to write results as they come.
    Returns:
        the results, in task order.
    Raises:
        RuntimeError: a task failed; the message names its index and keyword arguments' keys, the
            original exception is chained.
    """
    n = len(tasks)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    workers = min(workers, max(n, 1))
    bar = _progress(n, desc, progress)
    results: list[Any] = [None] * n

    def done(i: int, value: Any) -> None:
        results[i] = value
        if on_result is not None:
            on_result(i, value)
        if bar is not None:
            bar.update(1)

    try:
        if workers == 1:
            for i, task in enumerate(tasks):
                try:
                    value = fn(**task)
                except Exception as exc:
                    raise RuntimeError(f"{desc}: task {i} ({', '.join(task)}) failed: {exc}") from exc
                done(i, value)
            return results
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = {pool.submit(fn, **task): i for i, task in enumerate(tasks)}
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    value = fut.result()
                except Exception as exc:
                    for other in futures:
                        other.cancel()
                    raise RuntimeError(f"{desc}: task {i} ({', '.join(tasks[i])}) failed: {exc}") from exc
                done(i, value)
        return results
    finally:
        if bar is not None:
            bar.close()
