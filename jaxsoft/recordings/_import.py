"""``jaxsoft import``: a rig's recording in its own layout -> jaxsoft datasets, every choice in the metadata.

Steps (each recorded under the metadata key ``recording``):

1. read the CSV or ``.npz`` file (:mod:`._read`), the columns named by the :class:`ImportSpec`;
2. check time: finite (a missing value is an error) and never going backwards (an error naming the row);
3. positions to mm; tracker dropouts (missing, frozen) found and reported (:mod:`._dropouts`);
4. 3D positions projected onto their best-fit plane of motion (:mod:`._plane`), in mm about its centroid;
5. actions mapped linearly from a stated range, or each actuator's own range in the data, onto
   ``[-1, 1]`` (a value outside a stated range is an error naming its row and column);
6. to control periods (:mod:`._resample`): resampled from a high-rate recording, or rows that already are
   periods; cut into valid segments, with the cuts and their causes reported;
7. the alignment check (:mod:`._alignment`): which alignment the data's own response supports, against
   the declared one.

A recording with one valid segment gives one dataset file; with several, one file per segment,
``STEM.segNN.npz`` beside the requested path (each a dataset the loader and ``jaxsoft train`` take as it
stands; ``metadata["recording"]["segment"]`` says which part of the recording it is).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from pathlib import Path

import numpy as np

from .._errors import DatasetError
from ..learn._dataset import save_dataset
from ._alignment import alignment_check, response_onset
from ._dropouts import find_dropouts
from ._plane import fit_plane
from ._read import RawRecording, read_csv, read_npz
from ._resample import Segment, command_hold_s, per_row, resample, rows_are_periods
from ._spec import AUTO_TIME, POSITION_UNITS, TIME_UNITS, ImportSpec

__all__ = ["ImportResult", "import_recording", "read_recording", "segment_paths", "write_import"]


@dataclasses.dataclass(frozen=True)
class ImportResult:
    """An imported recording: its valid ``segments`` and the ``report`` (JSON-ready: the spec, what was
    read, the dropouts, the cuts, the plane, the action ranges, the resampling and the alignment check)."""

    segments: list[Segment]
    report: dict
    robot: str
    period_s: float

    @property
    def n_samples(self) -> int:
        return sum(s.n_samples for s in self.segments)


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_recording(path: str | os.PathLike, spec: ImportSpec) -> RawRecording:
    """The rows of ``path`` (``.csv`` or ``.npz``, by suffix), the columns ``spec`` names."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".npz", ".txt", ".tsv"):
        raise DatasetError(f"{p}: unknown recording type {p.suffix!r}; give a .csv (with a header) or a .npz file")
    time = spec.time
    if suffix == ".npz":
        if time == AUTO_TIME:
            with np.load(p, allow_pickle=False) as npz:
                time = "time" if "time" in npz.files else None
        return read_npz(p, positions=spec.positions, actions=spec.actions, time=time)
    if time == AUTO_TIME:
        if not p.is_file():
            raise DatasetError(f"{p}: no such recording file")
        with open(p, encoding="utf-8-sig") as f:
            header = [c.strip() for c in f.readline().split(spec.delimiter)]
        time = "time" if "time" in header else None
    delimiter = "\t" if suffix == ".tsv" and spec.delimiter == "," else spec.delimiter
    return read_csv(p, positions=spec.positions, actions=spec.actions, time=time, delimiter=delimiter)


def _check_time(rec: RawRecording, spec: ImportSpec) -> np.ndarray:
    t = rec.time * TIME_UNITS[spec.time_unit]
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        raise DatasetError(f"{rec.where(i, rec.time_name)}: time goes backwards ({rec.time[i]:.9g} after "
                           f"{rec.time[i - 1]:.9g}; {back.size} such rows)")
    if t.size < 2 or t[-1] <= t[0]:
        raise DatasetError(f"{rec.path}: the time column {rec.time_name!r} does not advance")
    return t


def _scale_actions(rec: RawRecording, spec: ImportSpec) -> tuple[np.ndarray, dict]:
    a = rec.actions
    if spec.action_range is None:  # the commands of every row (a tracker dropout leaves them valid)
        lo, hi = a.min(axis=0), a.max(axis=0)
        for k, name in enumerate(rec.action_names):
            if hi[k] <= lo[k]:
                raise DatasetError(f"{rec.path}, column {name!r}: the action is constant ({lo[k]:g}); its range "
                                   "cannot come from the data -- give it with --action-range")
        source = "data"
    else:
        lo = np.array([r[0] for r in spec.action_range])
        hi = np.array([r[1] for r in spec.action_range])
        source = "stated"
        out = (a < lo) | (a > hi)
        if out.any():
            i, k = (int(v) for v in np.argwhere(out)[0])
            raise DatasetError(f"{rec.where(i, rec.action_names[k])}: action {a[i, k]:g} lies outside the stated "
                               f"range [{lo[k]:g}, {hi[k]:g}] ({int(out.any(axis=1).sum())} such rows)")
    scaled = np.clip(2.0 * (a - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    record = {"columns": list(rec.action_names), "range": [[float(x), float(y)] for x, y in zip(lo, hi)],
              "range_source": source, "rule": "a_scaled = 2 (a - low) / (high - low) - 1"}
    return scaled, record


def import_recording(path: str | os.PathLike, spec: ImportSpec) -> ImportResult:
    """Import one recording (module docstring).

    Args:
        path: a ``.csv`` file with a header, or an ``.npz`` file of named arrays.
        spec: the columns, units, range, period, alignment and thresholds.

    Returns:
        the :class:`ImportResult`; nothing is written (:func:`write_import` writes it).

    Raises:
        DatasetError: a missing column or array, a non-numeric cell, a missing time or action value, time
            going backwards, an action outside its stated range, a period the data cannot support, no
            valid segment -- each naming the file, and the row and column where there is one.
        ConfigError: a recording without time and without a period.
    """
    from .._errors import ConfigError

    rec = read_recording(path, spec)
    n = rec.n_rows
    robot = spec.robot or Path(path).stem
    if rec.time is not None:
        time_s = _check_time(rec, spec)
    else:
        if spec.period_s is None:
            raise ConfigError(f"{rec.path}: the recording has no time column; give the control period "
                              "(--period) that each row stands for")
        time_s = np.arange(n) * float(spec.period_s)
    pos_mm = rec.positions * POSITION_UNITS[spec.position_unit]
    bad, events = find_dropouts(rec, pos_mm, time_s, frozen_s=spec.frozen_s, frozen_jump_mm=spec.frozen_jump_mm)
    valid = ~bad
    if valid.sum() < 2:
        raise DatasetError(f"{rec.path}: {int(valid.sum())} valid position samples of {n}; nothing to import")
    plane = None
    d = pos_mm.shape[1]
    if d == 3:
        plane = fit_plane(pos_mm[valid], where=rec.path)
        positions = np.full((n, 2), np.nan)
        positions[valid] = plane.project(pos_mm[valid])
    elif d in (1, 2):
        positions = pos_mm
    else:
        raise DatasetError(f"{rec.path}: {d} position columns {list(rec.position_names)}; give 1, 2 or 3 "
                           "(3D positions are projected onto their plane of motion)")
    actions, action_record = _scale_actions(rec, spec)

    hold = command_hold_s(time_s, rec.actions) if rec.time is not None else None
    if spec.period_s is not None:
        period, period_source = float(spec.period_s), "stated"
    elif hold is not None:
        period, period_source = round(hold, 3), "the commands' own rate (median time between changes)"
        if period <= 0:
            raise ConfigError(f"{rec.path}: cannot tell the commands' rate; give --period")
    else:
        raise ConfigError(f"{rec.path}: the commands change fewer than twice; give the control period (--period)")
    mode_rows = rec.time is None or rows_are_periods(time_s, rec.actions, period)
    kwargs = {"period_s": period, "alignment": spec.alignment, "min_periods": int(spec.min_segment_periods)}
    if mode_rows:
        segments, cuts, resampling = per_row(rec, time_s, positions, actions, bad, events, **kwargs)
    else:
        segments, cuts, resampling = resample(rec, time_s, positions, actions, bad, events,
                                              action_rule=spec.action_rule, **kwargs)
    resampling["period_source"] = period_source
    resampling["command_hold_s"] = hold
    if not segments:
        raise DatasetError(f"{rec.path}: no valid segment of at least {spec.min_segment_periods} periods "
                           f"({len(cuts)} cuts: {cuts[0]['why'] if cuts else 'none'})")

    if mode_rows:  # the rows as they stand, whatever was declared
        rows = [(positions[s.rows[0]:s.rows[1] + 1], actions[s.rows[0]:s.rows[1] + 1]) for s in segments]
        try:
            check = alignment_check(rows)
        except DatasetError as exc:
            check = {"verdict": "inconclusive", "reason": str(exc)}
        check["agrees"] = check["verdict"] in ("inconclusive", spec.alignment)
    else:
        check = response_onset(time_s, positions, rec.actions, bad)
        check["agrees"] = not (spec.alignment == "before" and check["verdict"] == "after")
    check["declared"] = spec.alignment
    report = {
        "file": str(path),
        "sha256": _sha256(str(path)),
        "kind": rec.kind,
        "n_rows": n,
        "columns": {"time": rec.time_name, "positions": list(rec.position_names), "actions": list(rec.action_names)},
        "layout": rec.layout or None,
        "time_unit": spec.time_unit if rec.time is not None else None,
        "duration_s": float(time_s[-1] - time_s[0]),
        "position_unit": spec.position_unit,
        "plane": plane.record() if plane is not None else None,
        "actions": action_record,
        "dropouts": events,
        "resampling": resampling,
        "cuts": cuts,
        "segments": [s.record() for s in segments],
        "alignment": check,
        "spec": spec.record(),
    }
    return ImportResult(segments=segments, report=report, robot=robot, period_s=period)


def segment_paths(out: str | os.PathLike, n_segments: int) -> list[Path]:
    """Where :func:`write_import` writes: ``out`` for one segment, ``STEM.segNN.npz`` beside it for several."""
    out = Path(out)
    if n_segments == 1:
        return [out]
    stem = out.name.removesuffix(".npz")
    return [out.with_name(f"{stem}.seg{k:02d}.npz") for k in range(n_segments)]


def write_import(result: ImportResult, out: str | os.PathLike) -> list[Path]:
    """Write each segment as a dataset (``save_dataset``: atomic, loadable with ``load_dataset``). The
    metadata carries ``recording`` (the whole report, and ``segment``: its index, count and span) and
    ``source: "rig"``. Returns the paths written."""
    paths = segment_paths(out, len(result.segments))
    for k, (seg, path) in enumerate(zip(result.segments, paths)):
        rec = dict(result.report, segment=dict(seg.record(), index=k, of=len(result.segments),
                                               files=[p.name for p in paths]))
        save_dataset(path, seg.actions, seg.positions, robot=result.robot, period_s=result.period_s,
                     seed=None, source="rig", extra={"recording": rec})
    return paths
