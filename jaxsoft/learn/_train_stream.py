"""Training of the streaming LSTM (``LSTMConfig(streaming=True)``) by truncated back-propagation through time.

The same run, split, normalisation, optimiser, loss, early stopping and test-error definition as the window
model (:mod:`jaxsoft.learn._train`), so that the two test errors compare:

* Features ``x_t = [p_{t+1}, p_t, a_{t-1}]`` (normalised; ``a_{-1} = 0``) and labels ``a_t`` for every ``t``.
  The window model's sample ``k`` is ``t = W + k``: training is ``t < W + i_val``, validation and test the
  window model's validation and test times exactly.
* Stateful truncated BPTT: the training range is cut into ``S = max(1, batch_size // W)`` contiguous streams
  (a random offset below ``W`` each epoch); one optimiser step runs every stream ``W`` ticks further from the
  state the previous step left (gradient stopped there), on the mean squared error of all ``S x W`` ticks.
  So a step sees about ``batch_size`` samples and an epoch about as many steps as the window model's, while
  the state the network learns to use is the one it carries in closed loop, over the whole run.
* Dropout between layers (fresh masks every tick) during training only.
* Validation and test run the network once over the whole run from the rested state (``W`` ticks at
  ``p_0``, no action; the controller's ``init``), with the measured past actions (teacher forcing, as the
  window model's windows hold them).
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import ConfigError, DatasetError
from ..controllers._lstm import LSTMConfig, LSTMParams, compute_normalisation, init_lstm_params
from ..controllers._lstm_stream import rest_features, rested_state, stream_cell, stream_features

__all__ = ["stream_data", "stream_predict", "train_streaming_lstm"]


def stream_data(positions, actions, norm) -> tuple[np.ndarray, np.ndarray]:
    """``(x (T, features), y (T, act))``: every tick's feature row and normalised action label."""
    positions = np.asarray(positions, np.float32)
    actions = np.asarray(actions, np.float32)
    prev = np.concatenate([np.zeros_like(actions[:1]), actions[:-1]], axis=0)  # a_{-1} = 0: at rest
    x = stream_features(norm, positions[1:], positions[:-1], prev)
    y = (actions - np.asarray(norm.act_mean)) / np.asarray(norm.act_std)
    return np.asarray(x, np.float32), y.astype(np.float32)


def stream_predict(config: LSTMConfig, variables, x, rest_x):
    """Normalised predictions for the feature rows ``x`` (``(T, features)``) of one run, the state carried
    from the rested state (``config.window`` ticks on the feature row ``rest_x``)."""
    p = variables["params"]

    def tick(carry, xt):
        h, c, out = stream_cell(p, config.layers, carry[0], carry[1], xt)
        return (h, c), out

    return jax.lax.scan(tick, rested_state(config, p, rest_x), x)[1]


@functools.lru_cache(maxsize=8)
def _build(config: LSTMConfig, lr: float, n_chunks: int, streams: int):
    tx = optax.adam(lr)
    L, H, W = config.layers, config.hidden, config.window
    cell = jax.vmap(lambda p, h, c, x, m: stream_cell(p, L, h, c, x, m), in_axes=(None, 0, 0, 0, 0))

    def epoch(variables, opt_state, key, rate, x_chunks, y_chunks):
        keep = 1.0 - rate

        def step(carry, xs):
            v, o, h, c = carry
            xc, yc, k = xs  # (W, S, F), (W, S, act)
            masks = jax.random.bernoulli(k, keep, (W, streams, max(L - 1, 1), H)).astype(jnp.float32) / keep

            def loss(v):
                def tick(hc, inp):
                    x_t, m_t = inp
                    h, c, out = cell(v["params"], hc[0], hc[1], x_t, m_t)
                    return (h, c), out

                (h1, c1), out = jax.lax.scan(tick, (h, c), (xc, masks))
                return jnp.mean((out - yc) ** 2), (h1, c1)

            (l, (h1, c1)), g = jax.value_and_grad(loss, has_aux=True)(v)
            updates, o = tx.update(g, o, v)
            v = optax.apply_updates(v, updates)
            return (v, o, jax.lax.stop_gradient(h1), jax.lax.stop_gradient(c1)), l

        zeros = jnp.zeros((streams, L, H), jnp.float32)
        keys = jax.random.split(key, n_chunks)
        (variables, opt_state, _, _), losses = jax.lax.scan(
            step, (variables, opt_state, zeros, zeros), (x_chunks, y_chunks, keys))
        return variables, opt_state, jnp.mean(losses)

    return tx, jax.jit(epoch)


def _chunks(x, y, streams: int, window: int, offset: int):
    """Time-major chunks ``(n_chunks, W, S, ...)`` of ``S`` contiguous streams starting at ``offset``."""
    length = (x.shape[0] - offset) // streams
    n_chunks = length // window
    used = n_chunks * window

    def cut(a):
        a = a[offset: offset + streams * length].reshape(streams, length, -1)[:, :used]
        return np.ascontiguousarray(a.reshape(streams, n_chunks, window, -1).transpose(1, 2, 0, 3))

    return cut(x), cut(y)


def train_streaming_lstm(config: LSTMConfig, positions, actions, train_config=None, *, progress: bool = True):
    """Train a streaming LSTM on a run (module docstring); returns a :class:`jaxsoft.learn._train.TrainResult`."""
    from ._split import TrainConfig, TrainResult, _error_pct, split_bounds

    if not config.streaming:
        raise ConfigError(f"train_streaming_lstm needs a streaming config, got {config.label}")
    tc = train_config or TrainConfig()
    positions = np.asarray(positions, np.float64)
    actions = np.asarray(actions, np.float64)
    if positions.shape[0] != actions.shape[0] + 1 or positions.shape[1] != config.obs_dim \
            or actions.shape[1] != config.act_dim:
        raise DatasetError(f"positions {positions.shape} / actions {actions.shape} do not match the convention "
                           f"(T + 1, {config.obs_dim}) / (T, {config.act_dim})")
    W = config.window
    T = actions.shape[0]
    n = T - W
    i_val, i_test = split_bounds(n, tc.split)
    streams = max(1, tc.batch_size // W)
    if i_val < tc.batch_size or i_test - i_val < 1 or n - i_test < 1 or i_val // streams < W:
        raise DatasetError(f"{T} samples give split sizes {(i_val, i_test - i_val, n - i_test)}; need at least "
                           f"one batch ({tc.batch_size}) of training data and one validation and test sample")
    norm = compute_normalisation(positions[: W + i_val + 1], actions[: W + i_val])
    x, y = stream_data(positions, actions, norm)
    rest_x = rest_features(norm, jnp.asarray(positions[0], jnp.float32), config.act_dim)
    x_all, train_end = jnp.asarray(x), W + i_val
    x_to_val = x_all[: W + i_test]  # what validation needs: the run up to the end of its split
    y_val, a_val = y[W + i_val: W + i_test], actions[W + i_val: W + i_test]
    a_test = actions[W + i_test:]
    n_chunks = _chunks(x[:train_end], y[:train_end], streams, W, W - 1)[0].shape[0]
    tx, epoch_fn = _build(config, float(tc.lr), n_chunks, streams)
    predict = jax.jit(stream_predict, static_argnums=0)

    k_init, k_loop = jax.random.split(jax.random.PRNGKey(int(tc.seed)))
    variables = init_lstm_params(config, k_init).variables
    opt_state = tx.init(variables)
    rng = np.random.default_rng(int(tc.seed))
    best, best_val, best_epoch, since, history = variables, np.inf, 0, 0, []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=tc.max_epochs, desc=config.label, unit="epoch")
    t_start = time.perf_counter()
    stopped = False
    for ep in range(1, tc.max_epochs + 1):
        t0 = time.perf_counter()
        xc, yc = _chunks(x[:train_end], y[:train_end], streams, W, int(rng.integers(0, W)))
        variables, opt_state, train_loss = epoch_fn(variables, opt_state, jax.random.fold_in(k_loop, ep),
                                                    jnp.float32(config.dropout), jnp.asarray(xc[:n_chunks]),
                                                    jnp.asarray(yc[:n_chunks]))
        pred = np.asarray(predict(config, variables, x_to_val, rest_x))
        val = float(np.mean((pred[W + i_val:] - y_val) ** 2))
        history.append({"epoch": ep, "train_loss": float(train_loss), "val_loss": val,
                        "time_s": round(time.perf_counter() - t0, 4)})
        if val < best_val:
            best, best_val, best_epoch, since = variables, val, ep, 0
        else:
            since += 1
        if bar is not None:
            bar.set_postfix({"train": f"{float(train_loss):.4f}", "val": f"{val:.4f}"})
            bar.update(1)
        if since >= tc.patience:
            stopped = True
            break
    train_time = time.perf_counter() - t_start
    if bar is not None:
        bar.close()
    pred = predict(config, best, x_all, rest_x)
    val_err = float(_error_pct(pred[W + i_val: W + i_test], jnp.asarray(a_val), norm))
    test_err = float(_error_pct(pred[W + i_test:], jnp.asarray(a_test), norm))
    times = [h["time_s"] for h in history]
    return TrainResult(
        config=config, params=LSTMParams(variables=best, norm=norm), history=history, best_epoch=best_epoch,
        epochs_run=len(history), stopped_early=stopped, val_error_pct=val_err, test_error_pct=test_err,
        train_time_s=train_time, compile_time_s=max(0.0, times[0] - float(np.median(times))),
        n_samples=T, split_sizes=(i_val, i_test - i_val, n - i_test), train_config=dataclasses.replace(tc),
    )
