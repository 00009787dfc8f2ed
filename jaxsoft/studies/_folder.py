"""A study's results folder and the configuration it holds: a resumed run must be the same run."""

from __future__ import annotations

import json
import os

from .._errors import ConfigError
from .._io import atomic_write_text

__all__ = ["check_folder_config", "write_folder_config", "differences"]


def differences(old: dict, new: dict, fields=None) -> str:
    """The ``fields`` (default every key of ``new``) where ``old`` and ``new`` differ, as
    ``"name: OLD there, NEW now; ..."``; empty when they agree."""
    keys = list(new) if fields is None else list(fields)
    return "; ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now" for k in keys if old.get(k) != new.get(k))


def check_folder_config(out: str, config: dict, study: str) -> bool:
    """Compare ``config`` with the ``out/config.json`` of an earlier run, if there is one.

    Returns:
        ``True`` when ``out`` holds a run of this configuration (resume it), ``False`` when it holds none.

    Raises:
        ConfigError: ``out`` holds a ``study`` run of another configuration; the fields that differ are named.
    """
    path = os.path.join(out, "config.json")
    if not os.path.exists(path):
        return False
    with open(path) as fh:
        old = json.load(fh)
    diff = differences(old, config)
    if diff:
        raise ConfigError(f"{out} holds {study} run of another configuration ({diff}); give another --out")
    return True


def write_folder_config(out: str, config: dict) -> None:
    """Write ``out/config.json`` (atomically)."""
    atomic_write_text(os.path.join(out, "config.json"), json.dumps(config, indent=1))
