"""The memory-plane study's configuration (see :mod:`jaxsoft.studies.memory_plane`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..._errors import ConfigError

__all__ = ["MemoryPlaneConfig", "QUICK", "REAL_ROBOTS"]

#: The memory fingerprints of two real pneumatic soft robots (``../shared/FACTS.md``, "Real robots' memory";
#: docs/concepts/model.md): each FIR share's measured range (low, high). The paper group's four-chamber robot
#: (one recording, 5000 samples) and the SoRoLEX three-chamber arm (ten sessions resampled at 0.3 s).
REAL_ROBOTS = {
    "paper group's four-chamber robot": {"share_lag0": (0.06, 0.09), "share_lags_0_3": (0.47, 0.49),
                                         "share_beyond": (0.24, 0.24)},
    "SoRoLEX arm": {"share_lag0": (0.13, 0.30), "share_lags_0_3": (0.36, 0.73), "share_beyond": (0.05, 0.31)},
}


@dataclasses.dataclass(frozen=True)
class MemoryPlaneConfig:
    """Everything that fixes the study's numbers (written to ``config.json``; a resumed run must match it).

    Attributes:
        quick: the reduced smoke version (:data:`QUICK`).
        plant: a registered four-chamber plant (``four_chamber``, the line model, by default) or a robot file
            of the line model (``twin.json``): its robot is the source, the variants are drawn around it.
        line_scales: the response-time scales ``s`` of the pneumatic line (``jaxsoft.scale_line``: the line's
            time constant times ``s``), the plane's first axis.
        relaxation_scales: the relaxation scales ``r`` (``jaxsoft.scale_relaxation``: the relaxing stiffness
            times ``r``; 0 = an elastic body), the plane's second axis.
        variants: robots of the mold per cell (the same draw in every cell, scaled with it).
        variant_seed: the sampler's seed.
        spread: the sampler's relative spread (``None``: the mold's).
        samples: samples of the source robot's random walk in each cell, for that cell's LSTM (the paper's
            20000 by default).
        lstm: the cell LSTMs' Table 1 label.
        max_epochs: training budget (to early stopping, as ``jaxsoft reproduce``).
        patience: epochs without a better validation loss before a network stops.
        weights: the fixed ``w`` grid of the hybrid (0 = the LSTM alone, 1 = K alone).
        trajectories: tracking targets.
        trials: repeats per robot, ``w`` and trajectory.
        n_targets: targets per trajectory.
        fingerprint_samples: samples of the source's fingerprint walk in each cell (the calibration protocol).
        fingerprint_max_delta: that walk's largest change per step (the recordings' protocol).
        max_delta: the training walk's largest change per step.
        seed: master seed (data, training, plant noise).
    """

    quick: bool = False
    plant: str = "four_chamber"
    line_scales: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0, 2.0)
    relaxation_scales: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 4.0)
    variants: int = 64
    variant_seed: int = 0
    spread: float | None = None
    samples: int = 20000
    lstm: str = "4-10-128-0.1"
    max_epochs: int = 100
    patience: int = 5
    weights: tuple[float, ...] = tuple(float(w) for w in np.round(np.linspace(0.0, 1.0, 11), 6))
    trajectories: tuple[str, ...] = ("A", "B")
    trials: int = 1
    n_targets: int = 400
    fingerprint_samples: int = 5000
    fingerprint_max_delta: float = 0.14
    max_delta: float = 0.1
    seed: int = 0

    def __post_init__(self):
        from ...controllers._lstm import LSTMConfig

        def err(field, allowed, value):
            raise ConfigError(f"memory-plane config field '{field}' must be {allowed}, got {value!r}")

        for name in ("variants", "samples", "max_epochs", "patience", "trials", "n_targets", "fingerprint_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                err(name, "an integer >= 1", v)
        for name, low_ok in (("line_scales", False), ("relaxation_scales", True)):
            try:
                v = tuple(float(x) for x in getattr(self, name))
            except (TypeError, ValueError):
                err(name, "a list of numbers", getattr(self, name))
            arr = np.asarray(v)
            if (not v or not np.all(np.isfinite(arr)) or np.any(arr < 0) or (not low_ok and np.any(arr <= 0))
                    or len(set(v)) != len(v)):
                err(name, "distinct finite values " + (">= 0" if low_ok else "> 0"), getattr(self, name))
            object.__setattr__(self, name, v)
        w = tuple(float(x) for x in self.weights)
        if not w or len(set(w)) != len(w) or any(not 0.0 <= x <= 1.0 for x in w):
            err("weights", "distinct values in [0, 1]", self.weights)
        for need in (0.0, 1.0):
            if need not in w:
                err("weights", f"a grid holding {need:g} (the {'LSTM' if need == 0 else 'K'} alone)", self.weights)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        if not self.trajectories:
            err("trajectories", "at least one trajectory name", self.trajectories)
        cfg = LSTMConfig.from_label(self.lstm)
        if cfg.cell != "lstm" or cfg.streaming:
            err("lstm", "a window LSTM label (e.g. 4-10-128-0.1)", self.lstm)
        if self.samples < 3 * cfg.window + 40:
            err("samples", f"enough for windows of {cfg.window} (at least {3 * cfg.window + 40})", self.samples)
        if self.fingerprint_samples < 200:
            err("fingerprint_samples", "an integer >= 200 (the FIR's least squares)", self.fingerprint_samples)
        for name in ("max_delta", "fingerprint_max_delta"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 2):
                err(name, "in (0, 2]", v)

    @property
    def cells(self) -> list[tuple[float, float]]:
        """The plane's cells ``(s, r)``, line scale major."""
        return [(s, r) for s in self.line_scales for r in self.relaxation_scales]

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d


#: The quick version's sizes (a smoke run of the whole protocol in a few minutes on a 2-core CPU).
QUICK = dict(line_scales=(0.25, 1.0), relaxation_scales=(0.0, 1.0), variants=3, samples=1200, lstm="1-5-32-0.1",
             max_epochs=8, weights=(0.0, 0.1, 0.5, 1.0), trials=1, n_targets=100, fingerprint_samples=1200)
