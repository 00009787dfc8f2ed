"""A small LSTM forward model (Flax): actions in, tip positions out, the learned baseline of ``jaxsoft identify``.

It sees only actions, as the twin does: a sequence of ``warmup + window`` actions from a zero state, and is
trained (Adam, mean squared error on the normalised positions of the last ``window`` steps) on windows of
the fitted part's first 7/8, early-stopped on the last 1/8 (the paper's 70 / 10 split of the 80 %). Its
prediction of ``positions[t + 1]`` is its last output after the ``warmup + window`` actions ending at ``t``:
its memory is that long by construction.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax


@dataclasses.dataclass(frozen=True)
class ForwardConfig:
    """Sizes of the LSTM forward model.

    Attributes:
        hidden: LSTM hidden size; ``sequence``: actions per input sequence (periods).
        window: trailing steps of a sequence in the loss; ``stride``: periods between training windows.
        max_epochs, patience: early stopping on the validation loss; ``batch``, ``lr``: Adam's.
        seed: PRNG seed of the initialisation and the shuffling.
    """

    hidden: int = 32
    sequence: int = 65
    window: int = 25
    stride: int = 4
    max_epochs: int = 150
    patience: int = 10
    batch: int = 32
    lr: float = 3e-3
    seed: int = 0


QUICK_FORWARD = ForwardConfig(hidden=16, sequence=35, window=15, stride=8, max_epochs=25, patience=4)


class _Net(nn.Module):
    hidden: int

    @nn.compact
    def __call__(self, x):  # x: (sequence, 2) -> (sequence, 2)
        h = nn.RNN(nn.OptimizedLSTMCell(self.hidden))(x[None])[0]
        return nn.Dense(2)(h)


def _windows(actions, positions, ends, length):
    """Inputs ``(n, length, act)`` (zeros before the data's start) ending at periods ``ends`` and the positions
    ``(n, length, 2)`` after each of their actions."""
    pad_a = np.concatenate([np.zeros((length, actions.shape[1])), actions])
    pad_p = np.concatenate([np.repeat(positions[:1], length, axis=0), positions])
    x = np.stack([pad_a[e + 1:e + 1 + length] for e in ends])
    y = np.stack([pad_p[e + 2:e + 2 + length] for e in ends])
    return x, y


def fit_forward_lstm(actions: np.ndarray, positions: np.ndarray, n_train: int, config: ForwardConfig) -> dict:
    """Train the forward model on the first ``n_train`` periods and predict every later position.

    Args:
        actions: ``(T, act)`` in [-1, 1]; positions: ``(T + 1, 2)`` (mm).
        n_train: fitted periods (the rest is held out).
        config: :class:`ForwardConfig`.

    Returns:
        ``predictions`` ``(T - n_train, 2)`` of ``positions[n_train + 1:]`` (mm), ``epochs``, ``best_epoch``,
        ``val_loss`` (normalised MSE), ``n_train_windows``, ``config``.
    """
    L, W = config.sequence, config.window
    mean, std = positions[:n_train + 1].mean(0), positions[:n_train + 1].std(0) + 1e-9
    norm_p = (positions - mean) / std
    n_fit = int(round(n_train * 7 / 8))
    ends_tr = np.arange(W - 1, n_fit, config.stride)
    ends_va = np.arange(n_fit + W - 1, n_train, max(1, config.stride // 2))
    if ends_va.size == 0:
        ends_va = ends_tr[-max(1, ends_tr.size // 8):]
    xtr, ytr = _windows(actions, norm_p, ends_tr, L)
    xva, yva = _windows(actions, norm_p, ends_va, L)
    net = _Net(config.hidden)
    key = jax.random.PRNGKey(config.seed)
    k_init, key = jax.random.split(key)
    variables = net.init(k_init, jnp.zeros((L, actions.shape[1]), jnp.float32))
    opt = optax.adam(config.lr)
    opt_state = opt.init(variables)

    def loss(v, x, y):
        pred = jax.vmap(lambda xi: net.apply(v, xi))(x)
        return jnp.mean((pred[:, -W:] - y[:, -W:]) ** 2)

    @jax.jit
    def epoch(v, s, x, y, perm):
        n_b = x.shape[0] // config.batch

        def body(carry, idx):
            v, s = carry
            g = jax.grad(loss)(v, x[idx], y[idx])
            upd, s = opt.update(g, s, v)
            return (optax.apply_updates(v, upd), s), None

        (v, s), _ = jax.lax.scan(body, (v, s), perm[:n_b * config.batch].reshape(n_b, config.batch))
        return v, s

    val = jax.jit(loss)
    xtr_j, ytr_j = jnp.asarray(xtr, jnp.float32), jnp.asarray(ytr, jnp.float32)
    xva_j, yva_j = jnp.asarray(xva, jnp.float32), jnp.asarray(yva, jnp.float32)
    best, best_v, best_epoch, waited, ep = np.inf, variables, 0, 0, 0
    for ep in range(1, config.max_epochs + 1):
        key, k = jax.random.split(key)
        perm = jax.random.permutation(k, xtr.shape[0])
        variables, opt_state = epoch(variables, opt_state, xtr_j, ytr_j, perm)
        v_loss = float(val(variables, xva_j, yva_j))
        if v_loss < best:
            best, best_v, best_epoch, waited = v_loss, variables, ep, 0
        else:
            waited += 1
            if waited >= config.patience:
                break
    ends_te = np.arange(n_train, actions.shape[0])
    xte, _ = _windows(actions, norm_p, ends_te, L)
    pred = jax.jit(jax.vmap(lambda xi: net.apply(best_v, xi)[-1]))(jnp.asarray(xte, jnp.float32))
    return {"predictions": np.asarray(pred, np.float64) * std + mean, "epochs": ep, "best_epoch": best_epoch,
            "val_loss": float(best), "n_train_windows": int(xtr.shape[0]), "config": dataclasses.asdict(config)}
