"""What an import is told about a recording: its columns, units, the range of its actions, the control
period, the alignment of positions to actions and the dropout thresholds. Every choice lands in the
dataset's metadata.

The same fields come from the command line's flags or from a small TOML mapping (flags win), e.g. for the
SoRoLEX sessions::

    time = "time"
    positions = ["1_x", "1_y", "1_z"]
    actions = ["control_pressure_0", "control_pressure_1", "control_pressure_2"]
    position_unit = "m"
    alignment = "after"        # the position of a row was measured after its command was applied
    period_s = 0.3
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

from .._errors import ConfigError

__all__ = ["AUTO_TIME", "POSITION_UNITS", "TIME_UNITS", "ImportSpec", "load_mapping", "parse_action_range"]

#: ``time`` value meaning: the column or array named ``time`` if the recording has one, else none.
AUTO_TIME = "auto"
#: Millimetres per unit of the tracker.
POSITION_UNITS = {"m": 1000.0, "cm": 10.0, "mm": 1.0}
#: Seconds per unit of the time column.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
ALIGNMENTS = ("after", "before")
ACTION_RULES = ("mean", "start")


@dataclasses.dataclass(frozen=True)
class ImportSpec:
    """How to read one recording.

    Attributes:
        positions: position columns (CSV) or arrays (npz), in the tracker's frame; 3 are projected onto
            their best-fit plane, 1 or 2 are kept as they are.
        actions: action columns or arrays, one per actuator (any number).
        alignment: ``"after"``: a row's position was measured after its command was applied (the command
            was in force during the interval that ends at the row); ``"before"``: it was measured before
            (the command is in force from the row on).
        position_unit: the tracker's unit, ``"m"``, ``"cm"`` or ``"mm"``.
        time: the time column, None for a recording without one (one row per control period), or
            :data:`AUTO_TIME` (a column named ``time`` if there is one).
        time_unit: ``"s"``, ``"ms"``, ``"us"`` or ``"ns"``.
        action_range: ``None`` (each actuator's own range in the data) or one ``(low, high)`` pair per
            actuator, or a single pair for all, in device units; mapped linearly onto ``[-1, 1]``.
        period_s: control period of the dataset (s); None: the period at which the commands change
            (a recording with time) -- required for a recording without time.
        action_rule: how a resampled period's action is formed: ``"mean"``, the time-weighted mean of the
            command over the period (the held command when it does not change within it), or ``"start"``,
            the command in force at the period's start (sample and hold).
        robot: name recorded in the dataset (default: the file's stem).
        frozen_s: a marker that repeats the very same position for at least this long (s) ...
        frozen_jump_mm: ... and then jumps by more than this (mm) in one sample was lost by the tracker
            (a marker at rest repeats its reading too, but leaves it by the tracker's resolution). 0 makes
            every such repeat a dropout.
        min_segment_periods: valid stretches shorter than this (periods) are dropped, and reported.
        delimiter: CSV field separator.
    """

    positions: tuple[str, ...]
    actions: tuple[str, ...]
    alignment: str
    position_unit: str
    time: str | None = AUTO_TIME
    time_unit: str = "s"
    action_range: tuple[tuple[float, float], ...] | None = None
    period_s: float | None = None
    action_rule: str = "mean"
    robot: str | None = None
    frozen_s: float = 0.1
    frozen_jump_mm: float = 0.5
    min_segment_periods: int = 10
    delimiter: str = ","

    def __post_init__(self):
        object.__setattr__(self, "positions", tuple(self.positions))
        object.__setattr__(self, "actions", tuple(self.actions))
        if not self.positions:
            raise ConfigError("positions: name at least one position column")
        if not self.actions:
            raise ConfigError("actions: name at least one action column (one per actuator)")
        names = list(self.positions) + list(self.actions) + ([self.time] if self.time not in (None, AUTO_TIME) else [])
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"column {dupes[0]!r} is named twice (positions, actions and time must differ)")
        if self.alignment not in ALIGNMENTS:
            raise ConfigError(f"alignment must be 'after' (--positions-after-actions) or 'before' "
                              f"(--positions-before-actions), got {self.alignment!r}")
        if self.position_unit not in POSITION_UNITS:
            raise ConfigError(f"position_unit must be one of {sorted(POSITION_UNITS)}, got {self.position_unit!r}")
        if self.time_unit not in TIME_UNITS:
            raise ConfigError(f"time_unit must be one of {sorted(TIME_UNITS)}, got {self.time_unit!r}")
        if self.period_s is not None and not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ConfigError(f"period_s must be a positive number of seconds, got {self.period_s}")
        if self.action_range is not None:
            rng = tuple((float(lo), float(hi)) for lo, hi in self.action_range)
            if len(rng) == 1 and len(self.actions) > 1:
                rng = rng * len(self.actions)
            if len(rng) != len(self.actions):
                raise ConfigError(f"action_range: {len(rng)} ranges for {len(self.actions)} actuators")
            for name, (lo, hi) in zip(self.actions, rng):
                if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                    raise ConfigError(f"action_range of {name!r}: need low < high, got [{lo}, {hi}]")
            object.__setattr__(self, "action_range", rng)
        if self.action_rule not in ACTION_RULES:
            raise ConfigError(f"action_rule must be one of {ACTION_RULES}, got {self.action_rule!r}")
        if not (math.isfinite(self.frozen_s) and self.frozen_s > 0):
            raise ConfigError(f"frozen_s must be a positive number of seconds, got {self.frozen_s}")
        if not (math.isfinite(self.frozen_jump_mm) and self.frozen_jump_mm >= 0):
            raise ConfigError(f"frozen_jump_mm must be >= 0, got {self.frozen_jump_mm}")
        if int(self.min_segment_periods) < 1:
            raise ConfigError(f"min_segment_periods must be >= 1, got {self.min_segment_periods}")

    def record(self) -> dict:
        """The spec as JSON (kept in the metadata)."""
        d = dataclasses.asdict(self)
        d["positions"], d["actions"] = list(self.positions), list(self.actions)
        if self.action_range is not None:
            d["action_range"] = [list(r) for r in self.action_range]
        return d


def parse_action_range(text: str) -> tuple[tuple[float, float], ...] | None:
    """``--action-range``: ``"data"`` (None: the data's own), ``"LO:HI"`` (all actuators) or
    ``"LO:HI,LO:HI,..."`` (one per actuator). Raises :class:`ConfigError` naming the bad part."""
    text = text.strip()
    if text == "data":
        return None
    out = []
    for part in text.split(","):
        try:
            lo, hi = (float(x) for x in part.split(":"))
        except ValueError:
            raise ConfigError(f"--action-range: {part!r} is not LO:HI (e.g. 0:6, or -50:50,-50:50; "
                              "or 'data')") from None
        out.append((lo, hi))
    return tuple(out)


_MAPPING_KEYS = {f.name for f in dataclasses.fields(ImportSpec)}


def load_mapping(path: str | os.PathLike) -> dict[str, Any]:
    """The fields of an :class:`ImportSpec` from a TOML file (keys as the attribute names; ``action_range``
    as ``"data"``, ``[lo, hi]`` or ``[[lo, hi], ...]``; ``time = false`` for no time column).

    Raises:
        ConfigError: the file is missing or not TOML, or has an unknown key (the message lists the keys).
    """
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"--map {p}: no such file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--map {p}: not a TOML file ({exc})") from exc
    unknown = sorted(set(data) - _MAPPING_KEYS)
    if unknown:
        raise ConfigError(f"--map {p}: unknown key {unknown[0]!r}; the keys are {sorted(_MAPPING_KEYS)}")
    out = dict(data)
    for key in ("positions", "actions"):
        if key in out:
            value = out[key]
            out[key] = (value,) if isinstance(value, str) else tuple(str(v) for v in value)
    if "time" in out and out["time"] is False:
        out["time"] = None
    if "action_range" in out:
        value = out["action_range"]
        if value == "data":
            out["action_range"] = None
        elif isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value):
            out["action_range"] = ((value[0], value[1]),)
        elif isinstance(value, list) and all(isinstance(v, list) and len(v) == 2 for v in value):
            out["action_range"] = tuple((v[0], v[1]) for v in value)
        else:
            raise ConfigError(f"--map {p}: action_range must be \"data\", [lo, hi] or [[lo, hi], ...], got {value!r}")
    return out
