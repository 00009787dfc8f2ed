"""Which alignment of positions to actions a recording's own response supports.

A rig logs a row ``(p_i, a_i)`` either after applying ``a_i`` (``"after"``: ``p_i`` was measured with
``a_i`` already in force) or before (``"before"``: ``a_i`` is applied once ``p_i`` is measured). Only one
direction can be told from the data: a position that responds to its own row's command rules out
``"before"``. A position that does not respond to it fits ``"before"``, and fits ``"after"`` as well when the
robot answers a row or more late (a dead time). Two checks, one per kind of recording:

* :func:`alignment_check`, rows that are control periods: the position is regressed (as in the FIR of
  :mod:`._fingerprint`) on the actions of the two next rows, of its own row and of the older rows. How much
  each block of coefficients lowers the residual sum of squares is compared: the two next rows' actions
  cannot cause the position either way, so the larger of their two reductions is the noise floor (with
  smooth actions and a drifting robot it is not zero). ``"after"`` when the own row's action reduces the
  residual ``factor`` times more than the floor; ``"before"`` when only the previous row's does.
* :func:`response_onset`, a high-rate recording with held commands: the marker's velocity at each row
  around a change of the command, regressed across the changes on the command's step. Before the change
  the gain is noise; the onset is the first row at which it stands ``factor`` times above that floor.
  ``"after"`` when the row of the change itself already moves, else ``"before"`` (the onset then measures
  the dead time).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._errors import DatasetError
from ._fingerprint import DEFAULT_LAGS, lag_rows, tail_bins

__all__ = ["alignment_check", "response_onset"]


def alignment_check(rows: Sequence[tuple[np.ndarray, np.ndarray]], lags: int = DEFAULT_LAGS,
                    horizon: int | None = None, factor: float = 3.0) -> dict:
    """The alignment check on rows that are control periods (module docstring).

    Args:
        rows: one ``(positions (n, d), actions (n, m))`` pair of consecutive rows per valid stretch, a row's
            position beside its own row's command, as logged.
        lags: the regression's lags fitted one by one (the FIR's default).
        horizon: the regression's tail horizon in periods (the FIR's default: ``8 lags``).
        factor: how far above the floor a reduction must stand.

    Returns:
        ``verdict`` (``"after"``, ``"before"`` or ``"inconclusive"``), ``method``, the relative reductions
        ``drss_lead2``, ``drss_lead1``, ``drss_lag0``, ``drss_lag1`` (of the residual sum of squares when the
        block is left out, over the full model's), ``floor`` and ``factor``.
    """
    K = int(lags)
    H = 8 * K if horizon is None else int(horizon)
    segs = [(np.asarray(a, np.float64)[1:], np.asarray(p, np.float64)) for p, a in rows]  # own row = lag 0
    allp = np.concatenate([p for _, p in segs])
    centre = (allp.min(axis=0) + allp.max(axis=0)) / 2
    side = float(np.max(allp.max(axis=0) - allp.min(axis=0)))
    if side <= 0:
        raise DatasetError("alignment check: the positions do not move")
    X, Y = lag_rows(segs, [-2, -1, *range(K)], tail_bins(K, H), centre, side)
    m = segs[0][0].shape[1]

    def rss(keep):
        coef, *_ = np.linalg.lstsq(X[:, keep], Y, rcond=None)
        return float(np.sum((Y - X[:, keep] @ coef) ** 2))

    everything = np.arange(X.shape[1])
    full = max(rss(everything), 1e-300)
    drss = [(rss(everything[(everything < b * m) | (everything >= (b + 1) * m)]) - full) / full for b in range(4)]
    floor = max(drss[0], drss[1], 1e-12)
    if drss[2] >= factor * floor:
        verdict = "after"
    elif drss[3] >= factor * max(floor, drss[2]):
        verdict = "before"
    else:
        verdict = "inconclusive"
    return {"verdict": verdict, "method": "regression on the rows (residual reduction per block of lags)",
            "drss_lead2": drss[0], "drss_lead1": drss[1], "drss_lag0": drss[2], "drss_lag1": drss[3],
            "floor": floor, "factor": float(factor), "n_rows": int(X.shape[0])}


def response_onset(time_s: np.ndarray, positions: np.ndarray, actions: np.ndarray, bad: np.ndarray, *,
                   before_rows: int = 10, after_rows: int = 50, prior_steps: int = 3,
                   factor: float = 3.0) -> dict:
    """The response onset around the command's changes in a high-rate recording (module docstring).

    Across the changes ``c`` of the command, the marker's velocity ``p[c+k] - p[c+k-1]`` at each offset ``k``
    is regressed on the step ``a[c] - a[c-1]``, on the steps of the ``prior_steps`` changes before it (which the
    robot may still be answering) and a constant; before the change (``k < 0``) the step's gain is then the
    noise floor, and the onset is the first ``k >= 0`` whose gain (Frobenius norm)
    stands ``factor`` times above the largest one before.

    Args:
        time_s: ``(n,)`` row times (s).
        positions: ``(n, d)`` positions (mm; NaN where missing).
        actions: ``(n, m)`` commands as logged.
        bad: ``(n,)`` dropout rows (:func:`._dropouts.find_dropouts`); changes near one are left out.
        before_rows, after_rows: the window around each change (rows); only changes with no other change
            in the window before them are used.
        prior_steps: the earlier changes' steps in the regression.
        factor: how far above the floor the gain must rise.
    Returns:
        ``verdict``, ``method``, ``onset_rows`` (None if the gain never rises in the window), ``onset_s``
        (rows times the median row interval), ``n_changes`` used, ``floor`` and ``gains`` (mm per row per
        unit of command, at offsets ``0 .. after_rows - 1``).
    """
    n = positions.shape[0]
    changes = np.flatnonzero(np.any(actions[1:] != actions[:-1], axis=1)) + 1
    prev = np.concatenate([[-(10 ** 9)], changes[:-1]])
    keep = (changes - before_rows - 1 >= 0) & (changes + after_rows <= n) & (changes - prev > before_rows + 1)
    vel = np.full(positions.shape, np.nan)
    vel[1:] = np.diff(positions, axis=0)
    vel[bad] = np.nan
    vel[1:][bad[:-1]] = np.nan
    offsets = np.arange(-before_rows, after_rows)
    cs = changes[keep]
    windows = vel[cs[:, None] + offsets[None, :]]  # (events, offsets, d)
    clean = np.all(np.isfinite(windows), axis=(1, 2))
    cs, windows = cs[clean], windows[clean]
    dt = float(np.median(np.diff(time_s)))
    out = {"method": "marker velocity against the command's step, regressed across the command's changes",
           "n_changes": int(cs.size), "factor": float(factor)}
    m = actions.shape[1]
    if cs.size < 4 * ((prior_steps + 1) * m + 1):
        return dict(out, verdict="inconclusive", onset_rows=None, onset_s=None,
                    reason=f"{cs.size} clean changes of the command (at least "
                           f"{4 * ((prior_steps + 1) * m + 1)} needed)")
    # the step at the change, the steps of the previous changes (the robot still answers them, and a
    # command drawn afresh makes a step correlate with the one before), a constant
    idx = np.searchsorted(changes, cs)
    steps = [actions[changes[np.maximum(idx - i, 0)]] - actions[changes[np.maximum(idx - i, 0)] - 1]
             for i in range(prior_steps + 1)]
    ok = idx - prior_steps >= 0
    cs, windows, steps = cs[ok], windows[ok], [st[ok] for st in steps]
    X = np.concatenate([*steps, np.ones((cs.size, 1))], axis=1)
    gains = []
    for k in range(offsets.size):
        coef, *_ = np.linalg.lstsq(X, windows[:, k], rcond=None)
        gains.append(float(np.linalg.norm(coef[:m])))
    gains = np.array(gains)
    floor = float(max(gains[:before_rows].max(), 1e-12))
    above = np.flatnonzero(gains[before_rows:] > factor * floor)
    onset = int(above[0]) if above.size else None
    verdict = "inconclusive" if onset is None else ("after" if onset == 0 else "before")
    return dict(out, verdict=verdict, onset_rows=onset, onset_s=None if onset is None else onset * dt,
                floor=floor, gains=gains[before_rows:].tolist())
