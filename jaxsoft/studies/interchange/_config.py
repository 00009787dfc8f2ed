"""The interchange study's configuration and its controllers (see :mod:`jaxsoft.studies.interchange`)."""

from __future__ import annotations

import dataclasses

from ..._errors import ConfigError

__all__ = ["InterchangeConfig", "QUICK", "FINETUNED", "PLANT_OF_MODEL", "SPECIFIC", "counterpart", "pooled_names", "shared_names", "specific_names"]

#: A four-chamber plant model (``FourChamberRobot(model=...)``) -> its registered plant.
PLANT_OF_MODEL = {"line": "four_chamber", "memory": "four_chamber_memory", "quasi_static": "four_chamber_quasi_static"}

#: The two shared controllers of the source's LSTM fine-tuned through the pooled robots (``finetune_steps`` > 0).
FINETUNED = ("LSTM fine-tuned (source)", "adaptive hybrid (fine-tuned LSTM)")
#: Robot-specific controllers (each robot's own network), in report order.
SPECIFIC = ("own LSTM", "own hybrid w=0.1", "own adaptive hybrid", "own GRU + K w=0.1", "own ARX")
#: For each shared controller, the robot-specific controller of the same family (``None``: no training,
#: hence no robot-specific twin; its ratio is taken against the best robot-specific controller only). The
#: ARX alone starts from the kinematics prior; the robot's own ARX starts from the least-squares fit of that
#: robot's own data, and both then fit online the same way.
COUNTERPART = {
    "LSTM (source)": "own LSTM",
    "hybrid w=0.1 (source LSTM)": "own hybrid w=0.1",
    "adaptive hybrid (source LSTM)": "own adaptive hybrid",
    "GRU + K w=0.1 (source GRU)": "own GRU + K w=0.1",
    "LSTM fine-tuned (source)": "own LSTM",
    "adaptive hybrid (fine-tuned LSTM)": "own adaptive hybrid",
    "K alone": None,
    "ARX alone": "own ARX",
}


def pooled_names(m: int) -> tuple[str, str]:
    """The two shared controllers of the LSTM trained on ``m`` robots' pooled data."""
    return f"LSTM pooled M={m}", f"adaptive hybrid (pooled M={m})"


def shared_names(config: "InterchangeConfig") -> tuple[str, ...]:
    """The shared controllers of a configuration, in report order."""
    names = ["hybrid w=0.1 (source LSTM)", "adaptive hybrid (source LSTM)", "LSTM (source)"]
    for m in config.pooled:
        names += pooled_names(m)
    if config.finetune_steps:
        names += list(FINETUNED)
    if config.gru:
        names.append("GRU + K w=0.1 (source GRU)")
    names += ["K alone", "ARX alone"]
    return tuple(names)


def specific_names(config: "InterchangeConfig") -> tuple[str, ...]:
    return tuple(n for n in SPECIFIC if config.gru or "GRU" not in n)


def counterpart(name: str) -> str | None:
    """The robot-specific controller a shared one is divided by (``None``: only the best of any family)."""
    if name.startswith("LSTM pooled"):
        return "own LSTM"
    if name.startswith("adaptive hybrid (pooled"):
        return "own adaptive hybrid"
    return COUNTERPART[name]


@dataclasses.dataclass(frozen=True)
class InterchangeConfig:
    """Everything that fixes the study's numbers (written to ``config.json``; a resumed run must match it).

    Attributes:
        quick: the reduced smoke version (:data:`QUICK`).
        plant: a registered four-chamber plant (``four_chamber`` is the default line model) or a robot file
            (``twin.json``): its robot is the source, the population is drawn around it.
        variants: robots of the population (each gets its own networks).
        variant_seed: the population sampler's seed; the pooled data come from robots of seed
            ``variant_seed + 1`` (none of them evaluated).
        spread: the sampler's relative spread (``None``: the mold's).
        samples: samples collected per robot, for the source's networks and each robot's own (the paper's
            20000 by default, as ``jaxsoft reproduce`` trains alpha0's LSTM); the pooled networks get the same
            total, ``samples // M`` from each of ``M`` robots.
        lstm: the networks' Table 1 label (the GRU has the same shape, ``gru-`` prefix).
        max_epochs: the training budget in epochs (Adam 1e-3, batch 64; to early stopping as ``jaxsoft
            reproduce``).
        patience: epochs without a new best validation loss before a network's training stops.
        pooled: the pool sizes ``M`` of the domain-randomised LSTMs.
        gru: also train GRUs (the source's for GRU + K, each robot's own).
        finetune_steps: Adam steps of the source's LSTM fine-tuned on closed-loop tracking error through the
            pooled robots (``jaxsoft adapt``'s fine-tune, :func:`~jaxsoft.studies.adapt.finetune_through_population`;
            0: no fine-tuned controllers).
        finetune_batch: pooled robots drawn per fine-tuning step.
        finetune_ticks: ticks of each fine-tuning rollout.
        finetune_lr: the fine-tuning's Adam learning rate.
        trajectories: tracking targets.
        trials: repeats per robot and trajectory.
        n_targets: targets per trajectory.
        robot_chunk: robots trained and evaluated together (one compiled training and one closed loop per
            chunk; the results are written chunk by chunk).
        run_chunk: closed-loop runs per compiled call.
        max_delta: the random actuation's largest change per step.
        seed: master seed (data, training, plant noise).
    """

    quick: bool = False
    plant: str = "four_chamber"
    variants: int = 256
    variant_seed: int = 0
    spread: float | None = None
    samples: int = 20000
    lstm: str = "4-10-128-0.1"
    max_epochs: int = 100
    patience: int = 5
    pooled: tuple[int, ...] = (1, 4, 16, 64)
    gru: bool = True
    finetune_steps: int = 30
    finetune_batch: int = 8
    finetune_ticks: int = 30
    finetune_lr: float = 1e-4
    trajectories: tuple[str, ...] = ("A", "B")
    trials: int = 3
    n_targets: int = 400
    robot_chunk: int = 32
    run_chunk: int = 64
    max_delta: float = 0.1
    seed: int = 0

    def __post_init__(self):
        from ...controllers._lstm import LSTMConfig

        for name in ("variants", "samples", "max_epochs", "patience", "trials", "n_targets", "robot_chunk",
                     "run_chunk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"interchange config field '{name}' must be an integer >= 1, got {v!r}")
        for name in ("finetune_steps",):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"interchange config field '{name}' must be an integer >= 0, got {v!r}")
        for name in ("finetune_batch", "finetune_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ConfigError(f"interchange config field '{name}' must be an integer >= 2, got {v!r}")
        if not (isinstance(self.finetune_lr, (int, float)) and 0 < self.finetune_lr < 1):
            raise ConfigError(f"interchange config field 'finetune_lr' must be in (0, 1), got {self.finetune_lr!r}")
        pooled = tuple(int(m) for m in self.pooled)
        if any(m < 1 for m in pooled) or len(set(pooled)) != len(pooled):
            raise ConfigError(f"interchange config field 'pooled' must list distinct pool sizes >= 1, got {self.pooled!r}")
        object.__setattr__(self, "pooled", pooled)
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        if not self.trajectories:
            raise ConfigError("interchange config field 'trajectories' must name at least one trajectory")
        cfg = LSTMConfig.from_label(self.lstm)
        if cfg.cell != "lstm" or cfg.streaming:
            raise ConfigError(f"interchange config field 'lstm' must name a window LSTM (e.g. 4-10-128-0.1), "
                              f"got {self.lstm!r}")
        per_pool = self.samples // max(pooled, default=1)
        if per_pool < 3 * cfg.window + 10:
            raise ConfigError(f"interchange: {self.samples} samples split over M={max(pooled)} robots leave "
                              f"{per_pool} per robot, too few for windows of {cfg.window}; raise --samples or "
                              "lower the largest pool")
        if not (0 < self.max_delta <= 2):
            raise ConfigError(f"interchange config field 'max_delta' must be in (0, 2], got {self.max_delta!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["pooled"], d["trajectories"] = list(self.pooled), list(self.trajectories)
        return d


#: The quick version's sizes (a smoke run of the whole protocol in a few minutes on a 2-core CPU).
QUICK = dict(variants=6, samples=1200, lstm="1-5-32-0.1", max_epochs=12, pooled=(1, 4), trials=1, n_targets=120,
             robot_chunk=6, run_chunk=32, finetune_steps=4, finetune_batch=4, finetune_ticks=12)
