"""Configuration of ``jaxsoft reproduce``: the stages, the robots of each table, the paper's figures and
:class:`ReproduceConfig` (everything that fixes a run's numbers)."""

from __future__ import annotations

import dataclasses
import hashlib
import json

from .._paper import ALPHAS as ALPHAS
from .._paper import BETA3_W as BETA3_W
from .._paper import BETAS as BETAS
from .._paper import SWITCH_STEPS as SWITCH_STEPS

STAGES = ("collect", "train", "fig5b", "table1", "table2", "table3", "table4", "sim_study", "elastica_study",
          "controllers", "adapt", "interchange")
#: Stages of the 1-DOF arm (no four-chamber plant model).
ARM_STAGES = ("sim_study", "elastica_study")
#: Stages beyond the paper: not in ``--quick`` (their own commands, ``jaxsoft controllers --quick`` and
#: ``jaxsoft adapt --quick``, ``jaxsoft interchange --quick``, have quick modes).
BEYOND_STAGES = ("controllers", "adapt", "interchange")
#: The paper's experiments: what ``jaxsoft reproduce`` runs unless ``--beyond`` asks for the rest.
PAPER_STAGES = tuple(s for s in STAGES if s not in BEYOND_STAGES + ("elastica_study",))
#: The command that runs each stage beyond the paper's experiments (the report names it when it did not run).
BEYOND_COMMANDS = {"controllers": "jaxsoft reproduce --beyond (or jaxsoft controllers)",
                   "adapt": "jaxsoft reproduce --beyond (or jaxsoft adapt)",
                   "interchange": "jaxsoft reproduce --beyond (or jaxsoft interchange)",
                   "elastica_study": 'pip install -e ".[elastica]" && jaxsoft reproduce --beyond '
                                     "(or jaxsoft elastica-study)"}
#: Stages run on the main plant model only: the arm's studies (no plant model), the adaptive study and the
#: interchange study (``jaxsoft interchange --plant-model M`` for another). ``controllers`` runs on every
#: model, each with that model's dataset and LSTM.
MAIN_MODEL_ONLY_STAGES = ARM_STAGES + ("adapt", "interchange")


#: The paper's figures (percent of the working space; Fig. 5B in mm).
PAPER = {
    "table1": {"4-10-128-0.1": 1.84, "2-10-128-0.1": 2.16, "4-6-128-0.1": 2.75, "4-10-64-0.1": 2.98,
               "4-10-128-0.3": 3.20},
    "table2": {
        "alpha0-LSTM": {"A": (3.4, 2.7), "B": (3.3, 1.8)},
        "alpha*-LSTM": {"A": (4.3, 4.0), "B": (4.5, 3.2)},
        "alpha*-Hybrid": {"A": (3.3, 2.9), "B": (3.4, 2.5)},
        "beta*-LSTM": {"A": (6.8, 5.9), "B": (8.1, 6.1)},
        "beta*-Hybrid": {"A": (4.3, 4.1), "B": (4.9, 3.6)},
    },
    "table3": {
        "alpha*-4Hz": {"A": (3.0, 2.1), "B": (3.5, 2.1)},
        "alpha*-2.5Hz": {"A": (3.3, 2.8), "B": (3.8, 2.9)},
        "alpha*-300 steps": {"A": (4.2, 3.7), "B": (4.1, 2.2)},
        "alpha*-500 steps": {"A": (2.6, 2.3), "B": (3.7, 2.9)},
        "beta*-4Hz": {"A": (4.4, 4.0), "B": (5.0, 3.2)},
        "beta*-2.5Hz": {"A": (4.5, 4.1), "B": (5.1, 4.0)},
        "beta*-300 steps": {"A": (4.9, 3.9), "B": (6.2, 4.8)},
        "beta*-500 steps": {"A": (3.8, 3.7), "B": (6.2, 5.2)},
    },
    "table4": {"100": (8.7, 7.5), "200": (6.1, 5.6), "300": (5.1, 3.9), "350": (3.9, 2.5)},
    "table4_hybrid_alpha1": 4.1,
    "sim_study": {"Hybrid": (2.8, 3.4), "CC": (3.0, 3.9)},
    "fig5b": {"alpha_vs_alpha0_mm": 1.52, "beta_vs_alpha0_mm": 5.21},
}


@dataclasses.dataclass(frozen=True)
class ReproduceConfig:
    """Everything that fixes the numbers of a run (hashed into every stage's cache key).

    Attributes:
        quick: the reduced smoke version (fewer samples, a small LSTM, fewer trials).
        seed: master seed; every stage derives its keys from it.
        n_samples: samples collected from alpha0.
        period_s: control period of data collection and of Tables 2 and 4 (s).
        lstm: LSTM configuration as ``layers-window-hidden-dropout`` (Table 1's label).
        max_epochs: the LSTM's training budget in epochs (Adam 1e-3, batch 64 as the authors' sister code).
        patience: epochs without a new best validation loss before the LSTM's training stops.
        table1_configs: labels of the Table 1 configurations.
        table1_max_epochs: training budget of each Table 1 configuration.
        table1_samples: samples (from the start of the collected run) Table 1 trains on.
        trials: trials per robot and configuration.
        n_targets: targets of trajectories A and B (Table 2).
        table3_periods_s: control periods of Table 3 with their labels.
        table3_targets: target counts of Table 3 at ``period_s``.
        calib_workspace_samples: Fig. 5B protocol: random smooth actuation samples on alpha0 for the
            working space.
        calib_compare_steps: Fig. 5B protocol: length of the shared actuation sequence for the
            robot-to-robot distances.
        chunk: most runs per compiled closed-loop call.
        plant_models: the four-chamber plant models to run every table on (``FourChamberRobot(model=...)``);
            the first is the main one (top-level figures of ``results.json``, ``OUT/``), each other one is
            reported beside it (``OUT/<model>/``). The simulation study's arm is the same for all. Default:
            the default plant alone (``jaxsoft reproduce --plant-models default,quasi_static`` adds the other).
        sim_diagnostics: the simulation study also runs its diagnostics (other CC gains and hybrid weights,
            the noise-free nominal arm; they explain the result, nothing is chosen from them): beyond the
            paper, so ``jaxsoft reproduce --beyond`` turns them on.
    """

    quick: bool = False
    seed: int = 0
    n_samples: int = 20000
    period_s: float = 0.3
    lstm: str = "4-10-128-0.1"
    max_epochs: int = 100  # to early stopping (patience 5): 19 epochs, 108 s for the 4-10-128-0.1 LSTM
    patience: int = 5
    table1_configs: tuple = ("4-10-128-0.1", "2-10-128-0.1", "4-6-128-0.1", "4-10-64-0.1", "4-10-128-0.3")
    table1_max_epochs: int = 10
    table1_samples: int = 20000
    trials: int = 3
    n_targets: int = 400
    table3_periods_s: tuple = (("4Hz", 0.25), ("2.5Hz", 0.4))
    table3_targets: tuple = (300, 500)
    calib_workspace_samples: int = 20000
    calib_compare_steps: int = 1000
    chunk: int = 64
    plant_models: tuple = ("line",)
    sim_diagnostics: bool = False

    def __post_init__(self):
        from ..._errors import ConfigError
        from ...plants._pneumatic import MODELS, resolve_model

        models = tuple(resolve_model(m) for m in self.plant_models)
        if not models or len(set(models)) != len(models) or any(m not in MODELS for m in models):
            raise ConfigError(f"plant_models must be distinct names from {MODELS}, got {self.plant_models!r}")
        object.__setattr__(self, "plant_models", models)

    @classmethod
    def full(cls, **overrides) -> ReproduceConfig:
        return cls(**overrides)

    @classmethod
    def quick_config(cls, **overrides) -> ReproduceConfig:
        base = dict(
            quick=True, n_samples=1200, lstm="1-10-32-0.1", max_epochs=3,
            # One shape, five dropout rates (between the two layers): one vmapped group, one compilation.
            table1_configs=("2-10-16-0.1", "2-10-16-0", "2-10-16-0.2", "2-10-16-0.3", "2-10-16-0.5"),
            table1_max_epochs=1, table1_samples=1200, trials=1, calib_workspace_samples=2000,
            calib_compare_steps=300,
        )
        base.update(overrides)
        return cls(**base)

    def with_table1_cells(self, cells: tuple) -> ReproduceConfig:
        """This configuration with Table 1 on each recurrent cell of ``cells`` (``"lstm"``, ``"gru"``): the
        LSTM labels of ``table1_configs`` once per cell (``gru-`` prefixed for the GRU), in ``cells``' order."""
        from ..._errors import ConfigError

        bad = [c for c in cells if c not in ("lstm", "gru")]
        if bad or not cells:
            raise ConfigError(f"Table 1 cells must be 'lstm' and/or 'gru', got {cells!r}")
        base = [label.removeprefix("gru-") for label in self.table1_configs]
        base = list(dict.fromkeys(base))
        labels = tuple(label if c == "lstm" else f"gru-{label}" for c in cells for label in base)
        return dataclasses.replace(self, table1_configs=labels)

    def hash(self) -> str:
        return hashlib.sha256(json.dumps(dataclasses.asdict(self), sort_keys=True).encode()).hexdigest()[:16]


def _lstm_config(label: str):
    from ...controllers._lstm import LSTMConfig

    return LSTMConfig.from_label(label)
