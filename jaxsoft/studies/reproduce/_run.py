"""The per-run context of ``jaxsoft reproduce``: output folders, the stage cache, cached arrays."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..._io import atomic_write, atomic_write_text
from ..._io import json_default as _json_default
from ._config import ReproduceConfig


class _Run:
    """Per-run context: output folders, config, logger, cached intermediate objects."""

    def __init__(self, out: Path, config: ReproduceConfig, log: Callable[[str], None], model: str | None = None):
        self.out = out
        self.config = config
        self.log = log
        self.model = config.plant_models[0] if model is None else model
        self.stage_dir = out / "stages"
        self.cache_dir = out / "cache"
        self.fig_dir = out
        for d in (self.stage_dir, self.cache_dir):
            d.mkdir(parents=True, exist_ok=True)
        self.objects: dict[str, Any] = {}

    def plant(self, period_s: float):
        """The four-chamber plant of this run's model at ``period_s``."""
        from ...plants._pneumatic import FourChamberRobot

        return FourChamberRobot(period_s=float(period_s), model=self.model)

    def stage_path(self, name: str) -> Path:
        return self.stage_dir / f"{name}.json"

    def load_stage(self, name: str) -> dict | None:
        p = self.stage_path(name)
        if not p.is_file():
            return None
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        if data.get("config_hash") != self.config.hash():
            return None
        return data

    def save_stage(self, name: str, result: dict, wall_s: float, cpu_s: float | None = None) -> None:
        data = {"stage": name, "config_hash": self.config.hash(), "wall_s": wall_s, "cpu_s": cpu_s,
                "result": result}
        atomic_write_text(self.stage_path(name), json.dumps(data, indent=1, default=_json_default))

    def save_arrays(self, name: str, **arrays) -> None:
        atomic_write(self.cache_dir / f"{name}.npz", lambda f: np.savez(f, **arrays))

    def load_arrays(self, name: str) -> dict:
        with np.load(self.cache_dir / f"{name}.npz", allow_pickle=False) as z:
            return {k: z[k] for k in z.files}


def _ms(stats: dict) -> dict:
    return {"mean": float(stats["mean"]), "std": float(stats["std"])}
