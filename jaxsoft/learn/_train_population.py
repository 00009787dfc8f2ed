"""Many networks trained at once, each on its own data: a robot-specific controller for every robot of a
population, or networks trained on data pooled from several robots.

:func:`train_population` trains ``N`` networks of one configuration (LSTM or GRU) in one compiled program:
the model axis is vmapped through every training step and every validation pass, and each model keeps its
own early stopping, dropout masks, shuffles and normalisation, exactly as :func:`~jaxsoft.learn.train_lstm`
would give it alone (the same split, loss, optimiser and test error; see :mod:`jaxsoft.learn._train`).

A model's data is a list of *segments*, each a run ``(positions (T_s + 1, obs), actions (T_s, act))``: one
segment for a robot's own dataset, ``M`` for data pooled from ``M`` robots. Windows never cross a segment's
end. Every segment is split 70 / 10 / 20 in time on its own, and the model's training, validation and test
sets are the concatenations of its segments' parts, so a pooled model validates and tests on every robot it
saw. The normalisation comes from the training parts alone.

One compiled shape serves the whole group: where the models' sets differ in size (pooled data of different
``M``), each set is cut to the group's smallest (the last windows of the last segment go), and the number
cut is reported in ``PopulationTrainResult.windows_cut``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError, DatasetError
from ..controllers._lstm import LSTMConfig, LSTMParams, compute_normalisation, init_lstm_params
from ._split import TrainConfig, split_bounds
from ._early_stop import EarlyStopping
from ._train import _build_fns, _epoch_keys, _error_fn, make_windows

__all__ = ["PopulationTrainResult", "train_population", "population_member", "stack_segments"]


@dataclasses.dataclass
class PopulationTrainResult:
    """Outcome of :func:`train_population` for ``N`` models.

    Attributes:
        config: the network configuration (shared).
        params: ``LSTMParams`` whose every leaf carries a leading model axis ``N`` (the best validation
            epoch's weights, each model's own normalisation); :func:`population_member` takes one out.
        best_epoch: ``(N,)`` the epoch (1-based) of each model's best validation loss.
        epochs_run: ``(N,)`` the epochs each model trained before its early stop (or ``max_epochs``).
        stopped_early: ``(N,)`` bools.
        val_error_pct: ``(N,)`` the test-error definition of :mod:`jaxsoft.learn._train` on each model's own
            validation set.
        test_error_pct: ``(N,)`` the same on each model's own test set.
        split_sizes: ``(train, validation, test)`` windows per model (after the cut).
        windows_cut: ``(N,)`` windows each model lost to the common shape.
        train_time_s: wall time of the training loop, compilation included.
        compile_time_s: the first epoch's time minus the median epoch's (an estimate).
        seeds: ``(N,)`` each model's seed.
        train_config: the optimisation settings.
    """

    config: LSTMConfig
    params: LSTMParams
    best_epoch: np.ndarray
    epochs_run: np.ndarray
    stopped_early: np.ndarray
    val_error_pct: np.ndarray
    test_error_pct: np.ndarray
    split_sizes: tuple[int, int, int]
    windows_cut: np.ndarray
    train_time_s: float
    compile_time_s: float
    seeds: np.ndarray
    train_config: TrainConfig

    def __len__(self) -> int:
        return int(self.best_epoch.shape[0])

    def summary(self) -> dict:
        """JSON-ready per-model figures and the group's timings."""
        return {
            "config": self.config.label,
            "models": len(self),
            "best_epoch": self.best_epoch.tolist(),
            "epochs_run": self.epochs_run.tolist(),
            "stopped_early": self.stopped_early.tolist(),
            "val_error_pct": np.round(self.val_error_pct, 4).tolist(),
            "test_error_pct": np.round(self.test_error_pct, 4).tolist(),
            "split_sizes": list(self.split_sizes),
            "windows_cut": self.windows_cut.tolist(),
            "train_time_s": round(self.train_time_s, 2),
            "compile_time_s": round(self.compile_time_s, 2),
            "seeds": self.seeds.tolist(),
            "train_config": {**dataclasses.asdict(self.train_config), "split": list(self.train_config.split)},
        }


def population_member(params: LSTMParams, i: int) -> LSTMParams:
    """Model ``i`` of stacked parameters (a :class:`PopulationTrainResult`'s ``params``, or a population
    checkpoint's), as the ``LSTMParams`` of one network."""
    return jax.tree_util.tree_map(lambda leaf: leaf[i], params)


def stack_segments(positions, actions) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """One segment per model from stacked arrays ``positions (N, T + 1, obs)``, ``actions (N, T, act)``
    (e.g. :func:`jaxsoft.collect_batch`'s output): the argument :func:`train_population` takes."""
    positions, actions = np.asarray(positions), np.asarray(actions)
    if positions.ndim != 3 or actions.ndim != 3 or positions.shape[0] != actions.shape[0]:
        raise DatasetError(f"stacked positions {positions.shape} / actions {actions.shape}: expected (N, T + 1, "
                           "obs) / (N, T, act)")
    return [[(positions[i], actions[i])] for i in range(positions.shape[0])]


def _model_sets(config: LSTMConfig, segments, split, where: str):
    """Windows of one model: normalisation from the segments' training parts, then the parts concatenated."""
    W = config.window
    parts, train_p, train_a = [], [], []
    for s, (pos, act) in enumerate(segments):
        pos = np.asarray(pos, np.float64)
        act = np.asarray(act, np.float64)
        if pos.ndim != 2 or act.ndim != 2 or pos.shape[0] != act.shape[0] + 1 or pos.shape[1] != config.obs_dim \
                or act.shape[1] != config.act_dim:
            raise DatasetError(f"{where}, segment {s}: positions {pos.shape} / actions {act.shape} do not match "
                               f"the convention (T + 1, {config.obs_dim}) / (T, {config.act_dim})")
        if not (np.isfinite(pos).all() and np.isfinite(act).all()):
            raise DatasetError(f"{where}, segment {s}: non-finite positions or actions")
        n = act.shape[0] - W
        i_val, i_test = split_bounds(max(n, 0), split)
        if n < 1 or i_val < 1 or i_test - i_val < 1 or n - i_test < 1:
            raise DatasetError(f"{where}, segment {s}: {act.shape[0]} samples are too few for a window of {W} "
                               "and a training, validation and test part")
        parts.append((pos, act, i_val, i_test))
        train_p.append(pos[: W + i_val + 1])
        train_a.append(act[: W + i_val])
    norm = compute_normalisation(np.concatenate(train_p), np.concatenate(train_a))
    tr, va, te = [], [], []
    for pos, act, i_val, i_test in parts:
        win = make_windows(config, pos, act, norm)
        tr.append((win.x[:i_val], win.y[:i_val]))
        va.append((win.x[i_val:i_test], win.y[i_val:i_test], win.a[i_val:i_test]))
        te.append((win.x[i_test:], win.a[i_test:]))
    cat = lambda seq, k: np.concatenate([p[k] for p in seq])  # noqa: E731
    return norm, (cat(tr, 0), cat(tr, 1)), (cat(va, 0), cat(va, 1), cat(va, 2)), (cat(te, 0), cat(te, 1))


def train_population(
    config: LSTMConfig,
    segments: Sequence[Sequence[tuple[Any, Any]]],
    train_config: TrainConfig = TrainConfig(),
    *,
    seeds: Sequence[int] | None = None,
    progress: bool = True,
    desc: str | None = None,
    log: Callable[[str], None] | None = None,
    log_every: int = 10,
) -> PopulationTrainResult:
    """Train one network per entry of ``segments``, all at once (vmapped over the model axis).

    Args:
        config: the network (``LSTMConfig``, ``cell`` ``"lstm"`` or ``"gru"``; not a streaming LSTM).
        segments: per model, a list of runs ``(positions (T_s + 1, obs), actions (T_s, act))``
            (:func:`stack_segments` makes one run per model out of stacked arrays).
        train_config: optimisation settings (as :func:`~jaxsoft.learn.train_lstm`).
        seeds: one seed per model (default ``train_config.seed + i`` for model ``i``).
        progress: a tqdm bar, one tick per epoch, with the number of models still training.
        desc: the bar's label.
        log: called with one line every ``log_every`` epochs and at the last (the epoch, the models still
            training, the mean validation loss, seconds so far): progress where no bar is shown (a log file).
        log_every: epochs between two ``log`` lines.

    Returns:
        A :class:`PopulationTrainResult` (stacked parameters, per-model early stopping and errors).

    Raises:
        ConfigError: a streaming configuration, no models, or a seed count that differs from the models'.
        DatasetError: a segment whose shapes do not follow the dataset convention or ``config``, non-finite
            values, too few samples for a window and the split, or fewer training windows than one batch.

    Examples:
        >>> import jax, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> robots = jaxsoft.sample_variants(jax.random.PRNGKey(0), 8)
        >>> actions, positions = jaxsoft.collect_batch(plant, robots, jax.random.PRNGKey(1), n_samples=600)
        >>> result = jaxsoft.train_population(jaxsoft.LSTMConfig(layers=1, window=4, hidden=16),
        ...                                   jaxsoft.stack_segments(positions, actions), progress=False)
        >>> result.test_error_pct.shape                          # one network per robot
        (8,)
    """
    if config.streaming:
        raise ConfigError("a streaming LSTM is trained one at a time (jaxsoft.train_lstm)")
    segments = [list(s) for s in segments]
    if not segments or any(not s for s in segments):
        raise ConfigError("train_population needs at least one model, each with at least one segment")
    N = len(segments)
    seeds = [int(train_config.seed) + i for i in range(N)] if seeds is None else [int(s) for s in seeds]
    if len(seeds) != N:
        raise ConfigError(f"{len(seeds)} seeds for {N} models")
    tc = train_config
    base = dataclasses.replace(config, dropout=0.0)
    sets = [_model_sets(base, segs, tc.split, f"model {i}") for i, segs in enumerate(segments)]
    n_tr = min(s[1][0].shape[0] for s in sets)
    n_va = min(s[2][0].shape[0] for s in sets)
    n_te = min(s[3][0].shape[0] for s in sets)
    if n_tr < tc.batch_size:
        raise DatasetError(f"the smallest model's training set holds {n_tr} windows, fewer than one batch "
                           f"({tc.batch_size}); collect more samples")
    cut = np.asarray([s[1][0].shape[0] - n_tr + s[2][0].shape[0] - n_va + s[3][0].shape[0] - n_te for s in sets])
    stack = lambda f: jnp.asarray(np.stack([f(s) for s in sets]))  # noqa: E731
    x_tr, y_tr = stack(lambda s: s[1][0][:n_tr]), stack(lambda s: s[1][1][:n_tr])
    x_va, y_va, a_va = (stack(lambda s, k=k: s[2][k][:n_va]) for k in range(3))
    x_te, a_te = (stack(lambda s, k=k: s[3][k][:n_te]) for k in range(2))
    norms = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[s[0] for s in sets])

    n_batches = n_tr // tc.batch_size
    tx, epoch_m, val_m = _build_fns(base, float(tc.lr), int(tc.batch_size), n_batches, N, True)
    keys = [jax.random.split(jax.random.PRNGKey(s)) for s in seeds]
    init_keys = jnp.stack([k[0] for k in keys])
    loop_keys = jnp.stack([k[1] for k in keys])
    variables = jax.jit(jax.vmap(lambda k: init_lstm_params(base, k).variables))(init_keys)
    opt_state = jax.jit(jax.vmap(tx.init))(variables)
    rates = jnp.full((N,), config.dropout, jnp.float32)

    stop = EarlyStopping(variables, patience=tc.patience, max_epochs=tc.max_epochs)
    epoch_times = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=tc.max_epochs, desc=desc or f"{N} x {config.label}", unit="epoch")
    t_start = time.perf_counter()
    for ep in range(1, tc.max_epochs + 1):
        t0 = time.perf_counter()
        variables, opt_state, train_loss = epoch_m(variables, opt_state, _epoch_keys(loop_keys, ep), rates,
                                                   x_tr, y_tr)
        val = np.asarray(val_m(variables, x_va, y_va))
        epoch_times.append(time.perf_counter() - t0)
        stop.update(ep, val, variables)
        active = stop.active
        if bar is not None:
            bar.set_postfix({"train": f"{float(np.mean(train_loss)):.4f}", "val": f"{float(val.mean()):.4f}",
                             "active": int(active.sum())})
            bar.update(1)
        if log is not None and (ep % max(1, int(log_every)) == 0 or not active.any() or ep == tc.max_epochs):
            log(f"{desc or config.label}: epoch {ep}/{tc.max_epochs}, {int(active.sum())} of {N} models still "
                f"training, mean validation loss {float(val.mean()):.4f}, {time.perf_counter() - t_start:.0f} s")
        if not active.any():
            break
    train_time = time.perf_counter() - t_start
    if bar is not None:
        bar.close()
    err_m = _error_fn(base, N, True)
    best_vars = stop.best_variables
    test_err = np.asarray(err_m(best_vars, x_te, a_te, norms), np.float64)
    val_err = np.asarray(err_m(best_vars, x_va, a_va, norms), np.float64)
    compile_est = max(0.0, epoch_times[0] - float(np.median(epoch_times))) if epoch_times else 0.0
    return PopulationTrainResult(
        config=config,
        params=LSTMParams(variables=best_vars, norm=norms),
        best_epoch=stop.best_epoch.astype(int),
        epochs_run=stop.epochs_run(len(epoch_times)).astype(int),
        stopped_early=stop.stopped_early,
        val_error_pct=val_err,
        test_error_pct=test_err,
        split_sizes=(int(n_tr), int(n_va), int(n_te)),
        windows_cut=cut.astype(int),
        train_time_s=train_time,
        compile_time_s=compile_est,
        seeds=np.asarray(seeds, int),
        train_config=tc,
    )
