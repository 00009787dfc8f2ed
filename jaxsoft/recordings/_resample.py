"""From a recording's rows to control periods, cut into valid segments.

Two cases:

* **rows are periods** (a recording without time, or one whose commands change at every row and whose
  rows come at the period): each row is one period. With ``alignment="after"`` a row's position was
  measured at the end of the period its command was held, so a stretch of rows ``i0..i1`` gives
  ``positions = p[i0..i1]`` and ``actions = a[i0+1..i1]``; with ``"before"`` the position was measured
  before its command was applied, so ``actions = a[i0..i1-1]``.
* **resampled** (a high-rate recording with held commands): period boundaries ``b_k = t0 + k P`` with ``t0``
  placed so that a boundary falls on the first command change (then a period that is a multiple of the
  commands' own hold holds one command each). The position at a boundary is the last sample at or before
  it; the action of period ``k`` is the time-weighted mean of the command over ``[b_k, b_k+1)`` (the held
  command when it does not change within the period; or, with ``action_rule="start"``, the command in
  force at the period's start). A command is in force from its row on
  (``"before"``) or from the previous row on (``"after"``: it was already applied when its row's position
  was measured).

A period is kept only if the samples at both its boundaries are valid (no dropout) and fresh (the next
sample comes within half a period: a longer step in time is a gap). Dropouts strictly inside a kept period
do not touch the dataset (only boundary samples become positions) and cut nothing; they are still reported.
Runs of kept periods shorter than ``min_periods`` are dropped and reported. Nothing is interpolated.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._errors import DatasetError
from ._read import RawRecording

__all__ = ["Segment", "command_hold_s", "per_row", "resample", "rows_are_periods"]


@dataclasses.dataclass(frozen=True)
class Segment:
    """One valid stretch: ``actions (T, m)`` in ``[-1, 1]``, ``positions (T + 1, d)`` mm, the periods
    ``[first_period, first_period + T)`` of the recording it covers, its time span (s from the first row)
    and the first and last row of the recording it uses."""

    actions: np.ndarray
    positions: np.ndarray
    first_period: int
    t_s: tuple[float, float]
    rows: tuple[int, int]

    @property
    def n_samples(self) -> int:
        return int(self.actions.shape[0])

    def record(self) -> dict:
        return {"first_period": self.first_period, "n_samples": self.n_samples, "t_s": list(self.t_s),
                "rows": list(self.rows)}


def _changes(actions: np.ndarray) -> np.ndarray:
    """Rows whose command differs from the previous row's."""
    return np.flatnonzero(np.any(actions[1:] != actions[:-1], axis=1)) + 1


def command_hold_s(time_s: np.ndarray, actions: np.ndarray) -> float | None:
    """The median time a command is held (s) between changes, None with fewer than two changes."""
    c = _changes(actions)
    if c.size < 2:
        return None
    return float(np.median(np.diff(time_s[c])))


def rows_are_periods(time_s: np.ndarray, actions: np.ndarray, period_s: float) -> bool:
    """Whether each row is already one control period: the commands change at (nearly) every row and the
    rows come at ``period_s`` (within 10 %)."""
    dt = float(np.median(np.diff(time_s)))
    c = _changes(actions)
    return c.size >= 0.5 * (actions.shape[0] - 1) and abs(dt - period_s) <= 0.1 * period_s


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _cut_record(k0: int, k1: int, t0: float, P: float, causes: list[str], why: str) -> dict:
    return {"periods": [k0, k1 - 1], "n_periods": k1 - k0, "t_s": [t0 + k0 * P, t0 + k1 * P], "why": why,
            "causes": causes}


def _segments_from_valid(valid: np.ndarray, min_periods: int, make, cut_causes) -> tuple[list, list]:
    """Runs of valid periods -> segments (``make(k0, k1)``); invalid runs and short runs -> cut records
    (``cut_causes(k0, k1, why)``)."""
    segments, cuts = [], []
    for k0, k1 in _runs(~valid):
        cuts.append(cut_causes(k0, k1, "dropout or gap"))
    for k0, k1 in _runs(valid):
        if k1 - k0 < min_periods:
            cuts.append(cut_causes(k0, k1, f"valid stretch of {k1 - k0} periods, shorter than the minimum "
                                           f"segment of {min_periods}"))
        else:
            segments.append(make(k0, k1))
    cuts.sort(key=lambda c: c["periods"][0])
    return segments, cuts


def _causes(events: list[dict], row_lo: int, row_hi: int, gaps: list[str]) -> list[str]:
    out = []
    for e in events:
        if e["rows"][1] >= row_lo and e["rows"][0] <= row_hi:
            text = f"{e['kind']} marker samples at {e['where']}"
            if e["kind"] == "frozen":
                jump = "not checked" if e["jump_mm"] is None else f"then a {e['jump_mm']:.2f} mm jump"
                text += f" ({e['duration_s']:.2f} s, {jump})"
            out.append(text)
    return out + gaps


def per_row(rec: RawRecording, time_s: np.ndarray, positions: np.ndarray, actions: np.ndarray,
            bad: np.ndarray, events: list[dict], *, period_s: float, alignment: str,
            min_periods: int) -> tuple[list[Segment], list[dict], dict]:
    """Rows are periods (module docstring). Period ``k`` runs from row ``k`` to row ``k + 1``; a time step
    over 1.5 periods between two rows is a gap."""
    t_rel = time_s - time_s[0]
    gap = np.diff(time_s) > 1.5 * period_s  # (n - 1,) between row k and k + 1
    valid = ~bad[:-1] & ~bad[1:] & ~gap

    def make(k0, k1):  # periods k0..k1-1: rows k0..k1
        pos = positions[k0:k1 + 1]
        act = actions[k0 + 1:k1 + 1] if alignment == "after" else actions[k0:k1]
        return Segment(actions=act, positions=pos, first_period=k0, t_s=(float(t_rel[k0]), float(t_rel[k1])),
                       rows=(k0, k1))

    def cut(k0, k1, why):
        gaps = [f"gap of {time_s[k + 1] - time_s[k]:.3f} s after {rec.where(k)}" for k in range(k0, k1) if gap[k]]
        c = _cut_record(k0, k1, 0.0, period_s, _causes(events, k0, k1, gaps), why)
        c["t_s"] = [float(t_rel[k0]), float(t_rel[k1])]
        return c

    segments, cuts = _segments_from_valid(valid, min_periods, make, cut)
    record = {"mode": "rows are periods", "period_s": float(period_s), "alignment": alignment,
              "rule": ("each row is one period; a stretch of rows i0..i1 gives positions p[i0..i1] and actions "
                       "a[i0+1..i1] ('after') or a[i0..i1-1] ('before')")}
    return segments, cuts, record


def resample(rec: RawRecording, time_s: np.ndarray, positions: np.ndarray, actions: np.ndarray,
             bad: np.ndarray, events: list[dict], *, period_s: float, alignment: str,
             min_periods: int, action_rule: str = "mean") -> tuple[list[Segment], list[dict], dict]:
    """Resample a high-rate recording to ``period_s`` (module docstring); ``action_rule="start"`` takes the
    command in force at each period's start instead of its time-weighted mean over the period.

    Raises:
        DatasetError: the period is shorter than twice the median sample interval (the data cannot
            support it), or the recording is shorter than one period.
    """
    n = positions.shape[0]
    t = time_s - time_s[0]
    dt = np.diff(t)
    dt_med = float(np.median(dt))
    P = float(period_s)
    if P < 2 * dt_med:
        i = int(np.argmin(np.abs(dt - dt_med)))
        raise DatasetError(f"{rec.where(i + 1, rec.time_name)}: the samples come every {dt_med:.4g} s (median); "
                           f"a period of {P:g} s needs at least two samples per period (>= {2 * dt_med:.4g} s) "
                           "-- the data cannot support it")
    # when each command is in force: from its row on ('before') or from the row before ('after')
    starts = t.copy() if alignment == "before" else np.concatenate([[t[0] - dt_med], t[:-1]])
    changes = _changes(actions)
    anchor = starts[changes[0]] if changes.size else 0.0
    anchor = max(anchor, 0.0)
    t0 = anchor - np.floor(anchor / P + 1e-9) * P
    n_b = int(np.floor((t[-1] - t0) / P + 1e-9)) + 1  # boundaries b_0..b_{n_b-1} within the recording
    if n_b < 2:
        raise DatasetError(f"{rec.path}: the recording lasts {t[-1]:.3g} s, less than one period of {P:g} s")
    b = t0 + P * np.arange(n_b)
    j = np.searchsorted(t, b + 1e-9, side="right") - 1  # last sample at or before each boundary
    fresh = np.ones(n_b, bool)
    nxt = np.minimum(j + 1, n - 1)
    fresh &= (t[nxt] - t[j] <= P / 2) | (j == n - 1)
    ok_b = fresh & ~bad[j]
    valid = ok_b[:-1] & ok_b[1:] & (j[1:] > j[:-1])
    # time-weighted mean command over each period
    seg_len = np.diff(np.concatenate([starts, [max(t[-1], starts[-1]) + P]]))
    cum = np.concatenate([np.zeros((1, actions.shape[1])), np.cumsum(actions * seg_len[:, None], axis=0)])

    def integral(x):
        i = np.clip(np.searchsorted(starts, x, side="right") - 1, 0, n - 1)
        return cum[i] + actions[i] * (x - starts[i])[:, None]

    if action_rule == "start":
        A = actions[np.clip(np.searchsorted(starts, b[:-1] + 1e-9, side="right") - 1, 0, n - 1)]
    else:
        F = integral(b)
        A = np.clip((F[1:] - F[:-1]) / P, -1.0, 1.0)  # a mean of values in [-1, 1]; guards the last ulp
    Pb = positions[j]
    # periods in which the command changes more than one sample interval away from both ends
    mixed = np.zeros(n_b - 1, bool)
    if changes.size:
        cs = starts[changes]
        k_of = np.floor((cs - t0) / P).astype(int)
        into = cs - (t0 + k_of * P)
        inside = (into > dt_med) & (into < P - dt_med) & (k_of >= 0) & (k_of < n_b - 1)
        mixed[k_of[inside]] = True

    def make(k0, k1):
        return Segment(actions=A[k0:k1], positions=Pb[k0:k1 + 1], first_period=k0,
                       t_s=(float(b[k0]), float(b[k1])), rows=(int(j[k0]), int(j[k1])))

    def cut(k0, k1, why):
        lo, hi = int(j[k0]), int(j[min(k1, n_b - 1)])
        gaps = []
        for k in range(k0, min(k1, n_b - 1) + 1):
            if not fresh[k]:
                gaps.append(f"gap of {t[nxt[k]] - t[j[k]]:.3f} s after {rec.where(int(j[k]))}")
        return _cut_record(k0, k1, t0, P, _causes(events, lo, hi, gaps), why)

    segments, cuts = _segments_from_valid(valid, min_periods, make, cut)
    record = {
        "mode": "resampled",
        "period_s": P,
        "alignment": alignment,
        "sample_interval_s": dt_med,
        "grid_t0_s": float(t0),
        "n_periods": int(n_b - 1),
        "periods_with_a_command_change": int(mixed.sum()),
        "periods_with_a_command_change_rule": "a change more than one sample interval from both ends",
        "action_rule": action_rule,
        "rule": ("position: the last sample at or before each period's end; action: "
                 + ("the command in force at the period's start" if action_rule == "start" else
                    "the time-weighted mean of the command over the period")
                 + "; a command in force from its row on ('before') or from "
                 "the previous row on ('after'); a period is kept when the samples at both ends are valid "
                 "and the next sample follows within half a period"),
    }
    return segments, cuts, record
