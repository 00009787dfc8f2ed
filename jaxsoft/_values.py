"""Parsing of numeric command-line values: one value, a list ``V1,V2,...`` or a grid ``START:STOP:COUNT``."""

from __future__ import annotations

import re

import numpy as np

from ._errors import ConfigError

__all__ = ["parse_values"]

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_values(text: str, name: str, *, low: float | None = None, high: float | None = None,
                 strict_low: bool = False) -> tuple[float, ...]:
    """Parse ``START:STOP:COUNT`` (``COUNT`` equally spaced values, both ends included), a comma list
    ``V1,V2,...`` or one value. Raises :class:`ConfigError` naming ``name`` and the allowed forms."""
    forms = f"{name} takes START:STOP:COUNT (e.g. 0:1:21), a list V1,V2,... or one value"
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{forms}; got an empty value")
    s = text.strip()
    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3 or not all(re.fullmatch(_NUM, p.strip()) for p in parts[:2]):
            raise ConfigError(f"{forms}; got {text!r}")
        if not re.fullmatch(r"\+?\d+", parts[2].strip()):
            raise ConfigError(f"{name}: COUNT in START:STOP:COUNT must be a positive integer, got {parts[2]!r}")
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        if count < 1:
            raise ConfigError(f"{name}: COUNT in START:STOP:COUNT must be >= 1, got {count}")
        if stop < start:
            raise ConfigError(f"{name}: STOP must not be below START, got {text!r}")
        if count == 1 and stop != start:
            raise ConfigError(f"{name}: COUNT 1 needs START == STOP, got {text!r}")
        values = np.linspace(start, stop, count)
    else:
        parts = [p.strip() for p in s.split(",")]
        if not all(re.fullmatch(_NUM, p) for p in parts):
            raise ConfigError(f"{forms}; got {text!r}")
        values = np.asarray([float(p) for p in parts])
    if not np.all(np.isfinite(values)):
        raise ConfigError(f"{name} values must be finite, got {text!r}")
    lo_ok = True if low is None else bool(np.all(values > low) if strict_low else np.all(values >= low))
    hi_ok = True if high is None else bool(np.all(values <= high))
    if not (lo_ok and hi_ok):
        bracket = "(" if strict_low else "["
        rng = f"{bracket}{low if low is not None else '-inf'}, {high if high is not None else 'inf'}]"
        raise ConfigError(f"{name} values must lie in {rng}, got {text!r}")
    if len(set(np.round(values, 12))) != len(values):
        raise ConfigError(f"{name} values must be distinct, got {text!r}")
    return tuple(round(float(v), 12) for v in values)
