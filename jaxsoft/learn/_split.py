"""What LSTM training shares between the window model (:mod:`._train`) and the streaming one
(:mod:`._train_stream`): the optimisation settings, the contiguous train / validation / test split, the
test-error definition and the result record. One module below both, so neither imports the other."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from ..controllers._lstm import LSTMConfig, LSTMParams, Normalisation

__all__ = ["TEST_ERROR_DEFINITION", "TrainConfig", "TrainResult", "split_bounds"]

TEST_ERROR_DEFINITION = (
    "mean absolute actuation error on the test split (last 20 % of the run, prediction clipped to "
    "[-1, 1]) divided by the actuation range 2, in %"
)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (the authors' sister code: Adam 1e-3, batch 64, patience 5).

    Attributes:
        lr: Adam learning rate.
        batch_size: samples per step.
        max_epochs: upper bound on epochs.
        patience: epochs without a new best validation loss before stopping.
        split: fractions (train, validation, test), contiguous in time; must sum to 1.
        seed: PRNG seed for initialisation, shuffling and dropout.
    """

    lr: float = 1e-3
    batch_size: int = 64
    max_epochs: int = 100
    patience: int = 5
    split: tuple[float, float, float] = (0.7, 0.1, 0.2)
    seed: int = 0

    def __post_init__(self):
        if not (self.lr > 0 and np.isfinite(self.lr)):
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        for name in ("batch_size", "max_epochs", "patience"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if len(self.split) != 3 or min(self.split) <= 0 or abs(sum(self.split) - 1.0) > 1e-9:
            raise ConfigError(f"split must be three positive fractions summing to 1, got {self.split}")


def split_bounds(n: int, split: Sequence[float]) -> tuple[int, int]:
    """Indices ``(i_val, i_test)`` so that samples ``[0, i_val)`` train, ``[i_val, i_test)`` validate."""
    i_val = int(round(n * split[0]))
    i_test = int(round(n * (split[0] + split[1])))
    return i_val, i_test


@dataclasses.dataclass
class TrainResult:
    """Outcome of training one model.

    Attributes:
        config: the LSTM configuration.
        params: weights of the best validation epoch, with the training split's normalisation.
        history: per epoch ``{"epoch", "train_loss", "val_loss", "time_s"}`` (normalised MSE; wall time
            of the epoch, the first one including compilation).
        best_epoch: epoch (1-based) of the best validation loss.
        epochs_run: epochs trained before early stopping (or ``max_epochs``).
        stopped_early: whether patience ran out (otherwise ``max_epochs`` was reached).
        val_error_pct, test_error_pct: the test-error definition above on the validation / test split.
        train_time_s: wall time of the training loop, compilation included.
        compile_time_s: time of the first epoch minus the median epoch time (an estimate).
        n_samples: dataset size ``T``; split sizes in ``split_sizes``.
        prefixes: for each epoch budget asked of the training (``budgets`` of
            :func:`~jaxsoft.learn.train_lstm_group`), the result that the same training with
            ``max_epochs`` set to that budget gives: early stopping only looks back, so a shorter budget's
            run is the first epochs of this one. Not part of :meth:`summary`.
    """

    config: LSTMConfig
    params: LSTMParams
    history: list
    best_epoch: int
    epochs_run: int
    stopped_early: bool
    val_error_pct: float
    test_error_pct: float
    train_time_s: float
    compile_time_s: float
    n_samples: int
    split_sizes: tuple
    train_config: TrainConfig
    prefixes: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_summary(cls, config: LSTMConfig, params: LSTMParams, summary: dict) -> TrainResult:
        """The result back from its :meth:`summary` and weights (e.g. a checkpoint saved with
        ``extra=result.summary()``); ``prefixes`` are not kept."""
        tc = dict(summary["train_config"])
        tc["split"] = tuple(tc["split"])
        return cls(config=config, params=params, history=list(summary.get("history", [])),
                   best_epoch=int(summary["best_epoch"]), epochs_run=int(summary["epochs_run"]),
                   stopped_early=bool(summary["stopped_early"]), val_error_pct=float(summary["val_error_pct"]),
                   test_error_pct=float(summary["test_error_pct"]), train_time_s=float(summary["train_time_s"]),
                   compile_time_s=float(summary["compile_time_s"]), n_samples=int(summary["n_samples"]),
                   split_sizes=tuple(summary["split_sizes"]), train_config=TrainConfig(**tc))

    def summary(self) -> dict:
        """JSON-friendly summary (no weights)."""
        return {
            "config": self.config.to_dict(),
            "label": self.config.label,
            "train_config": dataclasses.asdict(self.train_config),
            "best_epoch": self.best_epoch,
            "epochs_run": self.epochs_run,
            "stopped_early": self.stopped_early,
            "val_error_pct": self.val_error_pct,
            "test_error_pct": self.test_error_pct,
            "test_error_definition": TEST_ERROR_DEFINITION,
            "train_time_s": self.train_time_s,
            "compile_time_s": self.compile_time_s,
            "n_samples": self.n_samples,
            "split_sizes": list(self.split_sizes),
            "history": self.history,
        }


def _error_pct(pred_n, a_true, norm: Normalisation):
    a_hat = jnp.clip(pred_n * norm.act_std + norm.act_mean, -1.0, 1.0)
    return 100.0 * jnp.mean(jnp.abs(a_hat - a_true)) / 2.0
