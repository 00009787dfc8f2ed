"""The streaming LSTM: the same stacked LSTM, stepped once per control tick with its state carried over.

The window model (:mod:`jaxsoft.controllers._lstm`) recomputes its whole ``W``-step window every tick
(``W`` cells per layer, 9.3 MFLOP for 4-10-128); the streaming model keeps every layer's ``(h, c)``
between ticks and runs one cell per layer per tick (0.93 MFLOP: a tenth). Its input at tick ``t`` is the
window model's newest feature row, ``[p_{t+1}, p_t, a_{t-1}]`` normalised, so the two models have the same
parameters (names and shapes) and read the same data; they differ in what the state remembers: ``W`` steps
exactly for the window model, everything since the start of the run, as far as the LSTM keeps it, for the
streaming one. It is trained with truncated back-propagation through time on the same runs
(:mod:`jaxsoft.learn._train_stream`).

Select it with ``LSTMConfig(streaming=True)`` (label prefix ``stream-``, e.g. ``stream-4-10-128-0.1``); its
``window`` is then the truncation length of training and the number of rested ticks the controller's
``init`` runs the network on (the window model's assumption of a robot that rested before the run).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._types import Action, Array, Float, Observation

__all__ = ["StreamState", "stream_cell", "stream_features", "stream_init", "stream_step"]


def _sigmoid(x):
    return 0.5 * jnp.tanh(0.5 * x) + 0.5


class StreamState(NamedTuple):
    """State of the streaming LSTM controller.

    Attributes:
        h, c: ``(layers, hidden)``, every layer's hidden and cell state after the last tick.
        prev_action: ``(act,)``, the last applied action ``a_{t-1}``.
    """

    h: Float[Array, "layers hidden"]
    c: Float[Array, "layers hidden"]
    prev_action: Float[Array, "act"]


def stream_features(norm, next_position, position, prev_action) -> Float[Array, "features"]:
    """One feature row ``[p_{t+1}, p_t, a_{t-1}]`` normalised (the window model's newest row)."""
    pn1 = (next_position - norm.pos_mean) / norm.pos_std
    pn = (position - norm.pos_mean) / norm.pos_std
    an = (prev_action - norm.act_mean) / norm.act_std
    return jnp.concatenate([pn1, pn, an], axis=-1)


def stream_cell(params: dict, layers: int, h, c, x, dropout_mask=None):
    """One tick of the stacked LSTM (Eq. 1 per layer) from ``(h, c)`` (``(layers, hidden)`` each) on the
    feature row ``x``; ``dropout_mask`` (``(layers - 1, hidden)``, training only) multiplies each layer's
    output on its way up. Returns ``(h, c, out)`` with ``out`` the head's normalised action."""
    hs, cs = [], []
    below = x
    for layer in range(layers):
        g = below @ params[f"w_in_{layer}"] + h[layer] @ params[f"w_h_{layer}"] + params[f"b_{layer}"]
        i, f, gg, o = jnp.split(g, 4, axis=-1)
        c_l = _sigmoid(f) * c[layer] + _sigmoid(i) * jnp.tanh(gg)
        h_l = _sigmoid(o) * jnp.tanh(c_l)
        hs.append(h_l)
        cs.append(c_l)
        below = h_l if dropout_mask is None or layer == layers - 1 else h_l * dropout_mask[layer]
    out = below @ params["head"]["kernel"] + params["head"]["bias"]
    return jnp.stack(hs), jnp.stack(cs), out


def stream_init(config, params, first_observation: Observation) -> StreamState:
    """The state after ``config.window`` rested ticks (position ``first_observation``, action zero), as the
    window model's rested history assumes."""
    obs = jnp.asarray(first_observation)
    dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
    obs = obs.astype(dtype)
    zeros = jnp.zeros((config.layers, config.hidden), dtype)
    a0 = jnp.zeros((config.act_dim,), dtype)
    x = stream_features(params.norm, obs, obs, a0).astype(jnp.float32)
    p = params.variables["params"]

    def rest(carry, _):
        h, c = carry
        h, c, _ = stream_cell(p, config.layers, h, c, x)
        return (h, c), None

    (h, c), _ = jax.lax.scan(rest, (zeros.astype(jnp.float32), zeros.astype(jnp.float32)), None,
                             length=config.window)
    return StreamState(h=h.astype(dtype), c=c.astype(dtype), prev_action=a0)


def stream_step(config, params, state: StreamState, observation: Observation,
                target: Observation) -> tuple[StreamState, Action]:
    """One tick: the features of ``(target, observation, a_{t-1})``, one cell per layer, the action
    denormalised and clipped to ``[-1, 1]`` (the last action again if it is not finite)."""
    dtype = state.prev_action.dtype
    x = stream_features(params.norm, jnp.asarray(target, dtype), jnp.asarray(observation, dtype), state.prev_action)
    h, c, out = stream_cell(params.variables["params"], config.layers, state.h.astype(jnp.float32),
                            state.c.astype(jnp.float32), x.astype(jnp.float32))
    a = (out * params.norm.act_std + params.norm.act_mean).astype(dtype)
    ok = jnp.all(jnp.isfinite(a))
    a = jnp.clip(jnp.where(ok, a, state.prev_action), -1.0, 1.0)
    h = jnp.where(ok, h, state.h).astype(dtype)
    c = jnp.where(ok, c, state.c).astype(dtype)
    return StreamState(h=h, c=c, prev_action=a), a
