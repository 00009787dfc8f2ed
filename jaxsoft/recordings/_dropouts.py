"""Tracker dropouts in a recording: missing marker samples and frozen ones. Both are reported and cut out
(never interpolated); what is left is cut into valid segments by the resampling.

* **missing**: a row whose position has a NaN (an empty cell): the tracker gave no value.
* **frozen**: the very same position (every coordinate bit for bit) repeated for at least ``frozen_s``
  and then left by a jump of more than ``frozen_jump_mm`` in one sample: the tracker kept its last value
  while the robot moved. A marker at rest repeats its reading as well (its noise is below the tracker's
  resolution), but it leaves the repeat by about one resolution step, so such runs are kept. A repeat
  that runs to the end of the recording, or into missing samples, cannot be checked by its exit and is
  treated as frozen once it lasts ``frozen_s``. The first row of a repeat is a real measurement; the
  repeats after it are the dropout.
"""

from __future__ import annotations

import numpy as np

from ._read import RawRecording

__all__ = ["find_dropouts"]


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True in a 1-D bool array (``stop`` exclusive)."""
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def find_dropouts(
    rec: RawRecording,
    positions_mm: np.ndarray,
    time_s: np.ndarray,
    *,
    frozen_s: float,
    frozen_jump_mm: float,
) -> tuple[np.ndarray, list[dict]]:
    """Find the missing and frozen marker samples.

    Args:
        rec: the recording (for the row names in the report).
        positions_mm: ``(n, d)`` positions in mm (NaN where missing).
        time_s: ``(n,)`` the time of each row (s; row times of a recording without a time column).
        frozen_s, frozen_jump_mm: the thresholds of a frozen marker (module docstring).
    Returns:
        ``(bad, events)``: ``bad (n,)`` True for each row that is a dropout; ``events``, one dict per
        dropout with ``kind`` (``"missing"``/``"frozen"``), ``rows`` (first and last bad row, 0-based),
        ``n_rows``, ``t_s`` (start and end, s from the first row), ``where`` (the file, row and line or
        index, and column), and for a frozen one ``duration_s`` and ``jump_mm`` (None when unchecked).
    """
    n = positions_mm.shape[0]
    bad = np.zeros(n, bool)
    events: list[dict] = []
    t_rel = time_s - time_s[0]
    missing = ~np.all(np.isfinite(positions_mm), axis=1)
    for a, b in _runs(missing):
        cols = [rec.position_names[j] for j in np.flatnonzero(np.isnan(positions_mm[a:b]).any(axis=0))]
        bad[a:b] = True
        events.append({
            "kind": "missing", "rows": [a, b - 1], "n_rows": b - a, "t_s": [float(t_rel[a]), float(t_rel[b - 1])],
            "columns": cols,
            "where": rec.where_rows(a, b - 1) + f", columns {cols}",
        })
    same = np.all(positions_mm[1:] == positions_mm[:-1], axis=1)  # NaN compares unequal
    for a, b in _runs(same):
        first, last = a, b  # rows first..last hold one value; first is a real sample
        duration = float(time_s[last] - time_s[first])
        if duration < frozen_s:
            continue
        exit_row = last + 1
        if exit_row < n and not missing[exit_row]:
            jump = float(np.linalg.norm(positions_mm[exit_row] - positions_mm[last]))
            if jump <= frozen_jump_mm:
                continue
        else:
            jump = None
        bad[first + 1:last + 1] = True
        events.append({
            "kind": "frozen", "rows": [first + 1, last], "n_rows": last - first,
            "t_s": [float(t_rel[first + 1]), float(t_rel[last])], "duration_s": duration,
            "jump_mm": jump, "columns": list(rec.position_names),
            "where": rec.where_rows(first + 1, last),
        })
    events.sort(key=lambda e: e["rows"][0])
    return bad, events
