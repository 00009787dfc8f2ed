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
from ._lstm_cell import lstm_gates

__all__ = ["StreamState", "rest_features", "rested_state", "stream_cell", "stream_features", "stream_init",
           "stream_step"]


class StreamState(NamedTuple):
    """State of the streaming LSTM controller.

    Attributes:
        h, c: ``(layers, hidden)``, every layer's hidden and cell state after the last tick.
        prev_action: ``(act,)``, the last applied action ``a_{t-1}``.
    """

    h: Float[Array, "layers hidden"]
    c: Float[Array, "layers hidden"]
    prev_action: Float[Array, "act"]


def stream_features(norm, next_position, position, prev_action) -> Float[Array, "... features"]:
    """Feature rows ``[p_{t+1}, p_t, a_{t-1}]`` normalised (the window model's newest row); leading axes
    broadcast, so a whole run's rows come from ``(T, obs)`` / ``(T, act)`` arrays at once."""
    pn1 = (next_position - norm.pos_mean) / norm.pos_std
    pn = (position - norm.pos_mean) / norm.pos_std
    an = (prev_action - norm.act_mean) / norm.act_std
    return jnp.concatenate([pn1, pn, an], axis=-1)


def rest_features(norm, position, act_dim: int) -> Float[Array, "features"]:
    """The feature row of a robot resting at ``position`` with no action (``[p, p, 0]`` normalised)."""
    position = jnp.asarray(position)
    return stream_features(norm, position, position, jnp.zeros((act_dim,), position.dtype))


def rested_state(config, params: dict, rest_x):
    """Every layer's ``(h, c)`` (``(layers, hidden)`` each, float32) after ``config.window`` ticks on the
    feature row ``rest_x`` from zero: the state the controller starts from and training evaluates from."""
    zeros = jnp.zeros((config.layers, config.hidden), jnp.float32)

    def rest(carry, _):
        h, c, _ = stream_cell(params, config.layers, carry[0], carry[1], rest_x)
        return (h, c), None

    return jax.lax.scan(rest, (zeros, zeros), None, length=config.window)[0]


def stream_cell(params: dict, layers: int, h, c, x, dropout_mask=None):
    """One tick of the stacked LSTM (Eq. 1 per layer) from ``(h, c)`` (``(layers, hidden)`` each) on the
    feature row ``x``; ``dropout_mask`` (``(layers - 1, hidden)``, training only) multiplies each layer's
    output on its way up. Returns ``(h, c, out)`` with ``out`` the head's normalised action."""
    hs, cs = [], []
    below = x
    for layer in range(layers):
        g = below @ params[f"w_in_{layer}"] + h[layer] @ params[f"w_h_{layer}"] + params[f"b_{layer}"]
        h_l, c_l = lstm_gates(g, c[layer])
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
    rest_x = rest_features(params.norm, obs.astype(dtype), config.act_dim).astype(jnp.float32)
    h, c = rested_state(config, params.variables["params"], rest_x)
    return StreamState(h=h.astype(dtype), c=c.astype(dtype), prev_action=jnp.zeros((config.act_dim,), dtype))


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
