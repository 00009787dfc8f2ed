"""Offline training of the LSTM controller (section V-A).

* Samples: for each time ``t`` with a full window, the input is the window of Eq. 2 built from
  ``positions[t-W+1 : t+2]`` (including the *measured* next position ``p_{t+1}``, which the target
  replaces at control time) and ``actions[t-W : t]``; the label is ``actions[t]``.
* Split 70 / 10 / 20 (train / validation / test), contiguous in time, in that order, so that the
  test split is the last fifth of the run. Normalisation is fitted on the training split only.
* Adam (optax), learning rate 1e-3, batch 64, reshuffled every epoch; loss: mean squared error of the
  normalised action. One epoch is one compiled ``lax.scan`` over batches.
* Early stopping on the validation loss with patience 5: training stops after 5 epochs without a new
  best; the returned weights are those of the best epoch.
* **Test error** (our definition; the paper does not define its Table 1 figure): the mean absolute
  actuation error on the test split, prediction clipped to ``[-1, 1]``, divided by the actuation range
  2, in percent: ``100 * mean(|a_hat - a|) / 2``, averaged over samples and actuation channels.
* Reproducible: everything random (initialisation, shuffles, dropout) comes from ``seed``.

Several models of one shape (same layers, window, hidden; dropout and seed may differ) can be trained
together, vmapped over a leading model axis (:func:`train_lstm_group`); each keeps its own early stopping.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import ConfigError, DatasetError
from ._early_stop import EarlyStopping
from ..controllers._lstm import (
    LSTMConfig,
    LSTMParams,
    Normalisation,
    _net,
    compute_normalisation,
    dropout_masks,
    init_lstm_params,
)

from ._split import TEST_ERROR_DEFINITION as TEST_ERROR_DEFINITION
from ._split import TrainConfig as TrainConfig
from ._split import TrainResult as TrainResult
from ._split import _error_pct as _error_pct
from ._split import split_bounds as split_bounds

__all__ = [
    "TrainConfig",
    "TrainResult",
    "WindowedData",
    "make_windows",
    "split_bounds",
    "train_lstm",
    "train_lstm_group",
    "evaluate",
    "TEST_ERROR_DEFINITION",
]

@dataclasses.dataclass(frozen=True)
class WindowedData:
    """Normalised windows: ``x (n, window, features)``, labels ``y (n, act)`` normalised, ``a`` raw."""

    x: np.ndarray
    y: np.ndarray
    a: np.ndarray


def make_windows(config: LSTMConfig, positions, actions, norm: Normalisation) -> WindowedData:
    """All full windows of a run, normalised.

    Args:
        positions: ``(T + 1, obs)`` mm; actions: ``(T, act)``.
    Returns:
        windows for ``t = W ... T - 1`` (``T - W`` samples), oldest first.
    """
    W = config.window
    positions = np.asarray(positions, np.float32)
    actions = np.asarray(actions, np.float32)
    T = actions.shape[0]
    n = T - W
    if n < 1:
        raise DatasetError(f"{T} samples are too few for a window of {W}")
    pm, ps = np.asarray(norm.pos_mean), np.asarray(norm.pos_std)
    am, as_ = np.asarray(norm.act_mean), np.asarray(norm.act_std)
    pn = (positions - pm) / ps
    an = (actions - am) / as_
    t = np.arange(W, T)
    offs = np.arange(W)
    idx_tau = t[:, None] - W + 1 + offs[None, :]  # tau = t-W+1 ... t
    x = np.concatenate([pn[idx_tau + 1], pn[idx_tau], an[idx_tau - 1]], axis=-1)
    return WindowedData(x=x.astype(np.float32), y=an[t].astype(np.float32), a=actions[t])


def _predict(config: LSTMConfig, variables, x, chunk: int = 1024):
    net = _net(config)
    return jax.lax.map(lambda xi: net.apply(variables, xi), x, batch_size=min(chunk, x.shape[0]))


def evaluate(config: LSTMConfig, params: LSTMParams, positions, actions) -> dict:
    """Errors of trained ``params`` on a whole run (windows ``t >= W``): normalised MSE and error %."""
    win = make_windows(config, positions, actions, params.norm)
    pred = jax.jit(_predict, static_argnums=0)(config, params.variables, jnp.asarray(win.x))
    mse = float(jnp.mean((pred - win.y) ** 2))
    return {"mse": mse, "error_pct": float(_error_pct(pred, jnp.asarray(win.a), params.norm)), "n": len(win.y)}


def _over_models(fn, in_axes, n_models: int):
    """``fn`` mapped over a leading model axis: ``jax.vmap`` for several models; for one, the axis is
    squeezed off and put back, so the network's products stay plain matrix products. (A vmap over a model
    axis of size 1 turns every product of the unrolled LSTM into a batched product with a batch of one,
    which XLA's CPU backend runs about 3x slower: 46 against 18 ms per training step at batch 64.)"""
    if n_models > 1:
        return jax.vmap(fn, in_axes=in_axes)

    def one(*args):
        args = [a if ax is None else jax.tree_util.tree_map(lambda leaf: leaf[0], a) for a, ax in zip(args, in_axes)]
        return jax.tree_util.tree_map(lambda leaf: leaf[None], fn(*args))

    return one


@functools.lru_cache(maxsize=16)
def _build_fns(config: LSTMConfig, lr: float, batch_size: int, n_batches: int, n_models: int = 1,
               data_per_model: bool = False):
    """Compiled epoch and validation functions over a leading model axis of ``n_models``; cached so that a
    second training run of the same shapes does not recompile. ``data_per_model``: the data arrays carry the
    model axis too (each model its own dataset, :mod:`._train_population`); otherwise every model trains on
    the same data."""
    net = _net(config)
    tx = optax.adam(lr)

    def loss_fn(variables, xb, yb, rate, key):
        masks = dropout_masks(key, rate, xb.shape[0], config)
        pred = jax.vmap(lambda x, m: net.apply(variables, x, m))(xb, masks)
        return jnp.mean((pred - yb) ** 2)

    def epoch(variables, opt_state, key, rate, x, y):
        k_perm, k_drop = jax.random.split(key)
        perm = jax.random.permutation(k_perm, x.shape[0])[: n_batches * batch_size].reshape(n_batches, batch_size)
        drop_keys = jax.random.split(k_drop, n_batches)

        def body(carry, xs):
            v, o = carry
            idx, k = xs
            loss, grads = jax.value_and_grad(loss_fn)(v, x[idx], y[idx], rate, k)
            updates, o = tx.update(grads, o, v)
            return (optax.apply_updates(v, updates), o), loss

        (variables, opt_state), losses = jax.lax.scan(body, (variables, opt_state), (perm, drop_keys))
        return variables, opt_state, jnp.mean(losses)

    def val_loss(variables, x, y):
        return jnp.mean((_predict(config, variables, x) - y) ** 2)

    data = 0 if data_per_model else None
    epoch_m = jax.jit(_over_models(epoch, (0, 0, 0, 0, data, data), n_models))
    val_m = jax.jit(_over_models(val_loss, (0, data, data), n_models))
    return tx, epoch_m, val_m


@jax.jit
def _epoch_keys(keys, epoch):
    return jax.vmap(lambda k: jax.random.fold_in(k, epoch))(keys)


@functools.lru_cache(maxsize=16)
def _error_fn(config: LSTMConfig, n_models: int = 1, data_per_model: bool = False):
    def err(variables_m, x, a, norm):
        return _error_pct(_predict(config, variables_m, x), a, norm)

    data = 0 if data_per_model else None
    return jax.jit(_over_models(err, (0, data, data, data), n_models))


def train_lstm_group(
    configs: Sequence[LSTMConfig],
    positions,
    actions,
    train_config: TrainConfig = TrainConfig(),
    *,
    seeds: Sequence[int] | None = None,
    progress: bool = True,
    desc: str | None = None,
    budgets: Sequence[int] = (),
) -> list[TrainResult]:
    """Train several models of equal shape together (vmapped over a model axis).

    Long on purpose: the epoch loop, its per-model early stopping and best-parameter bookkeeping share
    state that splitting would thread through every helper; the compiled pieces are in ``_build_fns``.

    Args:
        configs: LSTM configurations that differ at most in ``dropout``.
        positions: ``(T + 1, obs)`` mm; actions: ``(T, act)``.
        train_config: optimisation settings; ``seed`` is used when ``seeds`` is ``None``.
        seeds: one seed per model (default: ``train_config.seed`` for all).
        progress: show a tqdm bar (one tick per epoch, train and validation loss).
        budgets: shorter epoch budgets (each in ``1 .. max_epochs``) whose results to keep as well: each
            result's ``prefixes[b]`` is what this training with ``max_epochs=b`` gives (the first ``b``
            epochs of this run: early stopping only looks back), at no extra training.
    Returns:
        one :class:`TrainResult` per configuration, each early-stopped on its own validation loss.
    """
    configs = list(configs)
    if not configs:
        raise ConfigError("configs must not be empty")
    base = dataclasses.replace(configs[0], dropout=0.0)
    if base.streaming:
        raise ConfigError("streaming LSTMs are trained one at a time (train_lstm)")
    for c in configs:
        if dataclasses.replace(c, dropout=0.0) != base:
            raise ConfigError(f"configs trained together must differ only in dropout: {configs[0]} vs {c}")
    budgets = sorted({int(b) for b in budgets})
    if any(b < 1 or b > train_config.max_epochs for b in budgets):
        raise ConfigError(f"budgets must lie in 1 .. max_epochs ({train_config.max_epochs}), got {budgets}")
    seeds = [train_config.seed] * len(configs) if seeds is None else list(seeds)
    if len(seeds) != len(configs):
        raise ConfigError(f"{len(seeds)} seeds for {len(configs)} configs")
    M = len(configs)
    tc = train_config
    positions = np.asarray(positions, np.float64)
    actions = np.asarray(actions, np.float64)
    if positions.shape[0] != actions.shape[0] + 1 or positions.shape[1] != base.obs_dim or actions.shape[1] != base.act_dim:
        raise DatasetError(
            f"positions {positions.shape} / actions {actions.shape} do not match the convention (T + 1, "
            f"{base.obs_dim}) / (T, {base.act_dim})"
        )
    T = actions.shape[0]
    n = T - base.window
    i_val, i_test = split_bounds(n, tc.split)
    if i_val < tc.batch_size or i_test - i_val < 1 or n - i_test < 1:
        raise DatasetError(
            f"{T} samples give split sizes {(i_val, i_test - i_val, n - i_test)}; need at least one batch "
            f"({tc.batch_size}) of training data and one validation and test sample"
        )
    # Normalisation from the training split only: windows t = W .. W + i_val - 1 use
    # positions[: W + i_val + 1] and actions[: W + i_val].
    norm = compute_normalisation(positions[: base.window + i_val + 1], actions[: base.window + i_val])
    win = make_windows(base, positions, actions, norm)
    x_tr, y_tr = jnp.asarray(win.x[:i_val]), jnp.asarray(win.y[:i_val])
    x_va, y_va = jnp.asarray(win.x[i_val:i_test]), jnp.asarray(win.y[i_val:i_test])
    x_te, a_te = jnp.asarray(win.x[i_test:]), jnp.asarray(win.a[i_test:])
    a_va = jnp.asarray(win.a[i_val:i_test])

    n_batches = i_val // tc.batch_size
    tx, epoch_m, val_m = _build_fns(base, float(tc.lr), int(tc.batch_size), n_batches, len(configs))

    keys = [jax.random.split(jax.random.PRNGKey(int(s))) for s in seeds]
    init_keys = jnp.stack([k[0] for k in keys])
    loop_keys = jnp.stack([k[1] for k in keys])
    variables = jax.jit(jax.vmap(lambda k: init_lstm_params(base, k).variables))(init_keys)
    opt_state = jax.jit(jax.vmap(tx.init))(variables)
    rates = jnp.asarray([c.dropout for c in configs], jnp.float32)

    stop = EarlyStopping(variables, patience=tc.patience, max_epochs=tc.max_epochs)
    histories: list[list[dict]] = [[] for _ in range(M)]
    epoch_times = []
    snapshots: dict[int, _Snapshot] = {}

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=tc.max_epochs, desc=desc or "+".join(c.label for c in configs), unit="epoch")
    t_start = time.perf_counter()
    for ep in range(1, tc.max_epochs + 1):
        t0 = time.perf_counter()
        ep_keys = _epoch_keys(loop_keys, ep)
        variables, opt_state, train_loss = epoch_m(variables, opt_state, ep_keys, rates, x_tr, y_tr)
        val = np.asarray(val_m(variables, x_va, y_va))
        train_loss = np.asarray(train_loss)
        epoch_times.append(time.perf_counter() - t0)
        for m in np.flatnonzero(stop.active):  # the models still training in this epoch
            histories[m].append({"epoch": ep, "train_loss": float(train_loss[m]), "val_loss": float(val[m]),
                                 "time_s": round(epoch_times[-1], 4)})
        stop.update(ep, val, variables)
        if bar is not None:
            post = {"train": f"{float(train_loss.mean()):.4f}", "val": f"{float(val.mean()):.4f}"}
            if M > 1:
                post["active"] = int(stop.active.sum())
            bar.set_postfix(post)
            bar.update(1)
        if ep in budgets:
            snapshots[ep] = _Snapshot(stop.best_variables, stop.best_epoch.copy(),
                                      np.where(stop.active, ep, stop.stopped_at), stop.stopped_early,
                                      [len(h) for h in histories], time.perf_counter() - t_start)
        if not stop.active.any():
            break
    train_time = time.perf_counter() - t_start
    if bar is not None:
        bar.close()

    err_m = _error_fn(base, len(configs))
    compile_est = max(0.0, epoch_times[0] - float(np.median(epoch_times))) if epoch_times else 0.0
    final = _Snapshot(stop.best_variables, stop.best_epoch, stop.stopped_at, stop.stopped_early,
                      [len(h) for h in histories], train_time)

    def results_of(snap: _Snapshot, max_epochs: int) -> list[TrainResult]:
        test_err = np.asarray(err_m(snap.best_vars, x_te, a_te, norm))
        val_err = np.asarray(err_m(snap.best_vars, x_va, a_va, norm))
        out = []
        for m, c in enumerate(configs):
            vars_m = jax.tree_util.tree_map(lambda v: v[m], snap.best_vars)
            out.append(
                TrainResult(
                    config=c,
                    params=LSTMParams(variables=vars_m, norm=norm),
                    history=histories[m][: snap.n_history[m]],
                    best_epoch=int(snap.best_epoch[m]),
                    epochs_run=int(min(snap.stopped_at[m], snap.n_history[m])),
                    stopped_early=bool(snap.stopped_early[m]),
                    val_error_pct=float(val_err[m]),
                    test_error_pct=float(test_err[m]),
                    train_time_s=snap.time_s,
                    compile_time_s=compile_est,
                    n_samples=T,
                    split_sizes=(i_val, i_test - i_val, n - i_test),
                    train_config=dataclasses.replace(tc, seed=int(seeds[m]), max_epochs=max_epochs),
                )
            )
        return out

    results = results_of(final, tc.max_epochs)
    for b in budgets:
        # A budget past the epoch where every model stopped gives the final state.
        for r, p in zip(results, results_of(snapshots.get(b, final), b)):
            r.prefixes[b] = p
    return results


class _Snapshot(NamedTuple):
    """The training's bookkeeping at the end of one epoch (per model): what a shorter budget returns."""

    best_vars: object
    best_epoch: np.ndarray
    stopped_at: np.ndarray
    stopped_early: np.ndarray
    n_history: list
    time_s: float


def train_lstm(
    config: LSTMConfig,
    positions,
    actions,
    train_config: TrainConfig = TrainConfig(),
    *,
    progress: bool = True,
    budgets: Sequence[int] = (),
) -> TrainResult:
    """Train one LSTM controller on a run (see the module docstring).

    A streaming configuration is trained by truncated BPTT (:mod:`jaxsoft.learn._train_stream`).

    Args:
        config: the network's ``LSTMConfig``; its ``obs_dim`` and ``act_dim`` must match the data.
        positions: ``(T + 1, obs)`` measured positions (mm for the four-chamber robot), as a dataset's.
        actions: ``(T, act)`` actions in ``[-1, 1]``; ``actions[t]`` held between ``positions[t]`` and
            ``positions[t + 1]``.
        train_config: optimisation settings (learning rate, batch, epochs, patience, split, seed).
        progress: show a tqdm bar (one tick per epoch).
        budgets: shorter epoch budgets whose results to keep in ``result.prefixes`` (see
            :func:`train_lstm_group`); not for a streaming configuration.

    Returns:
        A :class:`TrainResult`: ``params`` (the ``LSTMParams`` of the best validation epoch, with the
        training split's normalisation), the loss ``history``, ``best_epoch``, ``epochs_run``, the
        validation and test errors (% of the actuation range) and timings; ``summary()`` gives a
        JSON-ready dict.

    Raises:
        DatasetError: arrays whose shapes do not follow the dataset convention or ``config``, or too few
            samples for the window and the split (less than one training batch, or an empty validation
            or test part).

    Examples:
        >>> import jax, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> actions, positions = jaxsoft.collect(plant, jaxsoft.named_robot("alpha0"), jax.random.PRNGKey(0),
        ...                                      n_samples=400)
        >>> config = jaxsoft.LSTMConfig(layers=1, window=4, hidden=16)    # small; the paper's 4-10-128-0.1
        >>> result = jaxsoft.train_lstm(config, positions, actions, jaxsoft.TrainConfig(max_epochs=2),
        ...                             progress=False)
        >>> result.epochs_run
        2
        >>> path = jaxsoft.save_checkpoint("runs/small/lstm.msgpack", config, result.params,
        ...                                extra=result.summary())
    """
    if config.streaming:
        from ._train_stream import train_streaming_lstm

        if budgets:
            raise ConfigError("budgets are not available for a streaming LSTM")
        return train_streaming_lstm(config, positions, actions, train_config, progress=progress)
    return train_lstm_group([config], positions, actions, train_config, progress=progress, desc=config.label,
                            budgets=budgets)[0]
