"""Reading a rig's recording in its own layout: a CSV file with a header, or an ``.npz`` file of named arrays.

Both give a :class:`RawRecording`: the rows as the rig logged them (time, positions in the tracker's unit,
actions in device units), the names of the columns they came from and, for every row, how to name it in
an error message (``row 12 (line 13)`` for a CSV file, ``index 11`` for an ``.npz`` file). Nothing is
cleaned, scaled or resampled here. A missing position value (an empty cell, ``nan``) is kept as NaN: it is
a tracker dropout, which the import reports and cuts out; a missing time or action value is an error.
"""

from __future__ import annotations

import csv
import dataclasses
import os
from pathlib import Path

import numpy as np

from .._errors import DatasetError
from .._io import read_npz as _npz_arrays

__all__ = ["RawRecording", "parse_number", "read_csv", "read_npz"]

#: Cell texts read as a missing value (NaN).
MISSING = frozenset({"", "nan", "NaN", "NAN", "na", "NA", "null", "NULL", "None"})


@dataclasses.dataclass(frozen=True)
class RawRecording:
    """A recording as the rig logged it.

    Attributes:
        path: the file it was read from.
        kind: ``"csv"`` or ``"npz"``.
        time: ``(n,)`` times in the file's unit, or None when the recording has no time column.
        positions: ``(n, d)`` tracker positions in the file's unit; NaN where the tracker gave no value.
        actions: ``(n, m)`` commands in device units.
        time_name, position_names, action_names: the columns (CSV) or arrays (npz) they came from.
        lines: ``(n,)`` the CSV line of each row (the header is line 1); None for npz.
        layout: for npz, each array's layout as found (``"(T, d)"``, ``"(d, T)"`` or ``"(T,)"``).
    """

    path: str
    kind: str
    time: np.ndarray | None
    positions: np.ndarray
    actions: np.ndarray
    time_name: str | None
    position_names: tuple[str, ...]
    action_names: tuple[str, ...]
    lines: np.ndarray | None = None
    layout: dict = dataclasses.field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return int(self.actions.shape[0])

    def where(self, i: int, column: str | None = None) -> str:
        """How to name row ``i`` (0-based) and, if given, a column in a message: ``file.csv, row 5 (line 6),
        column 'x'`` or ``file.npz, index 4 of 'x'``."""
        if self.kind == "csv":
            line = int(self.lines[i]) if self.lines is not None else i + 2
            text = f"{self.path}, row {i + 1} (line {line})"
            return text + (f", column {column!r}" if column else "")
        text = f"{self.path}, index {i}"
        return text + (f" of {column!r}" if column else "")


    def where_rows(self, first: int, last: int) -> str:
        """How to name rows ``first..last`` (0-based, inclusive): ``file.csv, rows 5-9 (lines 6-10)`` or
        ``file.npz, indices 4-8``."""
        if first == last:
            return self.where(first)
        if self.kind == "csv":
            lo, hi = ((int(self.lines[i]) for i in (first, last)) if self.lines is not None
                      else (first + 2, last + 2))
            return f"{self.path}, rows {first + 1}-{last + 1} (lines {lo}-{hi})"
        return f"{self.path}, indices {first}-{last}"


def parse_number(text: str) -> float:
    """A cell's value: a float, NaN for a missing value (:data:`MISSING`). Raises ``ValueError`` otherwise."""
    text = text.strip()
    if text in MISSING:
        return float("nan")
    return float(text)


def _column_values(cells: list[str], name: str, path: str, lines: list[int], allow_missing: bool) -> np.ndarray:
    try:
        values = np.array([float(c) if c.strip() not in MISSING else np.nan for c in cells], np.float64)
    except ValueError:
        for i, c in enumerate(cells):
            try:
                parse_number(c)
            except ValueError:
                raise DatasetError(f"{path}, row {i + 1} (line {lines[i]}), column {name!r}: "
                                   f"{c.strip()!r} is not a number") from None
        raise  # pragma: no cover - the loop above finds the cell
    if not allow_missing:
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise DatasetError(f"{path}, row {i + 1} (line {lines[i]}), column {name!r}: "
                               f"value {cells[i].strip()!r} is missing or not finite "
                               f"({int(bad.sum())} such rows in this column)")
    else:
        inf = np.isinf(values)
        if inf.any():
            i = int(np.argmax(inf))
            raise DatasetError(f"{path}, row {i + 1} (line {lines[i]}), column {name!r}: value is infinite")
    return values


def read_csv(
    path: str | os.PathLike,
    *,
    positions: tuple[str, ...],
    actions: tuple[str, ...],
    time: str | None,
    delimiter: str = ",",
) -> RawRecording:
    """Read a CSV recording with a header line.

    Args:
        path: the file.
        positions: the position columns (tracker frame, any number; 3 for a 3D tracker).
        actions: the action columns (one per actuator).
        time: the time column, or None for a recording without one (one row per control period).
        delimiter: the field separator.
    Returns:
        the :class:`RawRecording`; position cells that are empty or ``nan`` are NaN.
    Raises:
        DatasetError: the file is missing or empty, a named column is absent (the message lists the
            header), a row has too few fields, a cell is not a number, a time or action value is missing.
    """
    where = str(path)
    if not Path(path).is_file():
        raise DatasetError(f"{where}: no such recording file")
    wanted = ([time] if time else []) + list(positions) + list(actions)
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f, delimiter=delimiter)
        header = None
        for row in reader:
            if row and any(c.strip() for c in row):
                header = [c.strip() for c in row]
                break
        if header is None:
            raise DatasetError(f"{where}: the file is empty (a header line naming the columns is needed)")
        missing = [name for name in wanted if name not in header]
        if missing:
            raise DatasetError(f"{where}, line {reader.line_num} (header): no column {missing[0]!r}"
                               + (f" (nor {missing[1:]})" if len(missing) > 1 else "")
                               + f"; the header has {header}")
        dupes = sorted({name for name in wanted if header.count(name) > 1})
        if dupes:
            raise DatasetError(f"{where}, line {reader.line_num} (header): column {dupes[0]!r} appears more than once")
        index = [header.index(name) for name in wanted]
        need = max(index) + 1
        cells: list[list[str]] = [[] for _ in wanted]
        lines: list[int] = []
        for row in reader:
            if not row or not any(c.strip() for c in row):
                continue
            if len(row) < need:
                raise DatasetError(f"{where}, row {len(lines) + 1} (line {reader.line_num}): {len(row)} fields, "
                                   f"column {header[need - 1]!r} is field {need}")
            for k, j in enumerate(index):
                cells[k].append(row[j])
            lines.append(reader.line_num)
    if not lines:
        raise DatasetError(f"{where}: no data rows after the header")
    cols = {}
    for k, name in enumerate(wanted):
        cols[name] = _column_values(cells[k], name, where, lines, allow_missing=name in positions and name != time)
    return RawRecording(
        path=where, kind="csv",
        time=cols[time] if time else None,
        positions=np.stack([cols[n] for n in positions], axis=1),
        actions=np.stack([cols[n] for n in actions], axis=1),
        time_name=time, position_names=tuple(positions), action_names=tuple(actions),
        lines=np.asarray(lines, np.int64),
    )


def _as_rows(arr: np.ndarray, name: str, path: str, n_rows: int | None) -> tuple[np.ndarray, str]:
    """An array as ``(T, d)`` rows and the layout it had: ``(T,)``, ``(T, d)`` or ``(d, T)``. The time axis is
    the one of length ``n_rows`` when that is known, else the longer one."""
    if arr.ndim == 1:
        return arr[:, None], "(T,)"
    if arr.ndim != 2:
        raise DatasetError(f"{path}: array {name!r} has shape {arr.shape}; a recording's arrays are (T,), "
                           "(T, d) or (d, T)")
    r, c = arr.shape
    if n_rows is not None and (r == n_rows) != (c == n_rows):
        return (arr, "(T, d)") if r == n_rows else (arr.T, "(d, T)")
    if r == c:
        raise DatasetError(f"{path}: array {name!r} is square {arr.shape}; cannot tell its time axis")
    return (arr, "(T, d)") if r > c else (arr.T, "(d, T)")


def read_npz(
    path: str | os.PathLike,
    *,
    positions: tuple[str, ...],
    actions: tuple[str, ...],
    time: str | None,
) -> RawRecording:
    """Read an ``.npz`` recording of named arrays.

    Each of ``positions`` and ``actions`` names one 2-D array (laid out ``(T, d)`` or ``(d, T)``; the time
    axis is the one whose length the other arrays share, else the longer one) or several 1-D arrays (one
    per coordinate or actuator). ``time`` names a 1-D array or is None. Raises :class:`DatasetError` naming
    the file and the array for a missing array, a bad shape, lengths that disagree or a non-finite time or
    action (naming its index); NaN positions are kept (dropouts).
    """
    where = str(path)
    contents = _npz_arrays(path, "recording")
    wanted = ([time] if time else []) + list(positions) + list(actions)
    missing = [n for n in wanted if n not in contents]
    if missing:
        raise DatasetError(f"{where}: no array {missing[0]!r}; the file has {sorted(contents)}")
    arrays = {}
    for name in wanted:
        try:
            arrays[name] = np.asarray(contents[name], np.float64)
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: array {name!r} is not numeric ({exc})") from exc
    n_rows = None
    if time:
        if arrays[time].ndim != 1:
            raise DatasetError(f"{where}: time array {time!r} has shape {arrays[time].shape}, expected (T,)")
        n_rows = arrays[time].shape[0]
    else:
        one_d = [a.shape[0] for a in arrays.values() if a.ndim == 1]
        axes = [set(a.shape) for a in arrays.values() if a.ndim == 2]
        common = set.intersection(*axes) if axes else set()
        if one_d:
            n_rows = one_d[0]
        elif len(common) == 1:
            n_rows = next(iter(common))
    layout: dict[str, str] = {}

    def block(names):
        parts, cols = [], []
        for name in names:
            rows, lay = _as_rows(arrays[name], name, where, n_rows)
            layout[name] = lay
            parts.append(rows)
            cols += [name] if rows.shape[1] == 1 else [f"{name}[{j}]" for j in range(rows.shape[1])]
        lengths = {p.shape[0] for p in parts}
        if len(lengths) > 1:
            raise DatasetError(f"{where}: arrays {list(names)} have different lengths {sorted(lengths)}")
        return np.concatenate(parts, axis=1), tuple(cols)

    pos, pos_names = block(positions)
    act, act_names = block(actions)
    t = arrays[time] if time else None
    lengths = {"positions": pos.shape[0], "actions": act.shape[0], **({"time": t.shape[0]} if time else {})}
    if len(set(lengths.values())) > 1:
        raise DatasetError(f"{where}: the arrays have different numbers of samples {lengths}")
    for names, arr in ([((time,), t[:, None])] if time else []) + [(act_names, act)]:
        bad = ~np.isfinite(arr)
        if bad.any():
            i, j = (int(x) for x in np.argwhere(bad)[0])
            col = names[j]
            raise DatasetError(f"{where}, index {i} of {col!r}: value is missing or not finite "
                               f"({int(bad.any(axis=1).sum())} such samples)")
    if np.isinf(pos).any():
        i = int(np.argwhere(np.isinf(pos))[0][0])
        raise DatasetError(f"{where}, index {i} of the positions: value is infinite")
    if pos.shape[0] == 0:
        raise DatasetError(f"{where}: the arrays hold no samples")

    return RawRecording(
        path=where, kind="npz", time=t, positions=pos, actions=act, time_name=time,
        position_names=pos_names, action_names=act_names, layout=layout,
    )
