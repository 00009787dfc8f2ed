"""The offline LSTM controller (Eq. 2 of the paper), in Flax; a GRU in place of the LSTM with ``cell="gru"``.

``a_t = LSTM(p_{t+1}; p_t, p_{t-1}, ...; a_{t-1}, a_{t-2}, ...)``. With a window of ``W`` (default 10)
previous steps the network reads a sequence of ``W`` feature vectors, oldest first; element ``k``
(time ``tau = t - W + 1 + k``) is ``[p_{tau+1}, p_tau, a_{tau-1}]`` in normalised units (``2 obs + act``
features, 6 for the four-chamber robot), so the last element carries the desired next position
``p_{t+1}``, the latest measured position ``p_t`` and the last action ``a_{t-1}``. A stack of
``layers`` LSTM layers (gate equations as Eq. 1, PyTorch gate order and initialisation) with dropout
between layers (as ``torch.nn.LSTM(dropout=...)``) is followed by a linear head on the top layer's
last hidden state, giving the normalised action. It needs ``W + 1`` positions ``p_{t-W+1} ... p_{t+1}``
and ``W`` actions ``a_{t-W} ... a_{t-1}``.

The network acts on one sequence (no batch axis); training vmaps it over a batch. Normalisation
(mean and standard deviation of positions and actions on the training split) is part of
:class:`LSTMParams` and is saved with the weights.

As a controller (:class:`LSTMController`) its state holds the last ``W`` measured positions and the
last ``W`` applied actions. At ``init`` the position history is filled with the first observation and
the action history with zeros: the history of a robot that rested, unactuated, before the run.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from ._interface import push
from .._errors import ConfigError
from ._lstm_cell import _sigmoid as _sigmoid
from ._lstm_cell import lstm_gates as lstm_gates
from .._types import Action, Array, Float, Observation

__all__ = [
    "CELLS",
    "LSTMConfig",
    "LSTMNet",
    "LSTMParams",
    "LSTMState",
    "LSTMController",
    "Normalisation",
    "init_lstm_params",
    "lstm_features",
    "lstm_action",
    "compute_normalisation",
    "dropout_masks",
]


#: The recurrent cells of the offline network.
CELLS = ("lstm", "gru")


@dataclasses.dataclass(frozen=True)
class LSTMConfig:
    """Shape-fixing configuration of the LSTM controller (Table 1: layers-window-hidden-dropout).

    Attributes:
        layers: number of stacked LSTM layers (4).
        window: number of previous time steps fed to the network (10).
        hidden: hidden state size (128).
        dropout: dropout rate between LSTM layers during training (0.1), in ``[0, 1)``.
        obs_dim: position dimension (2).
        act_dim: action dimension (2).
        cell: the recurrent cell, ``"lstm"`` (Eq. 1, the paper's) or ``"gru"`` (PyTorch's GRU equations,
            the paper's future work); the same features, window, dropout, head and training for both.
        streaming: an LSTM that carries its state from tick to tick and runs one cell per layer per tick
            (:mod:`jaxsoft.controllers._lstm_stream`; a tenth of the window model's cost), trained with
            truncated back-propagation through ``window`` ticks; ``False`` (default): the paper's window model.
    """

    layers: int = 4
    window: int = 10
    hidden: int = 128
    dropout: float = 0.1
    obs_dim: int = 2
    act_dim: int = 2
    cell: str = "lstm"
    streaming: bool = False

    def __post_init__(self):
        for name in ("layers", "window", "hidden", "obs_dim", "act_dim"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"LSTM config field '{name}' must be an integer >= 1, got {value!r}")
        if not (isinstance(self.dropout, (int, float, np.floating)) and 0.0 <= float(self.dropout) < 1.0):
            raise ConfigError(f"LSTM config field 'dropout' must be in [0, 1), got {self.dropout!r}")
        if self.cell not in CELLS:
            raise ConfigError(f"LSTM config field 'cell' must be one of {CELLS}, got {self.cell!r}")
        if not isinstance(self.streaming, (bool, np.bool_)):
            raise ConfigError(f"LSTM config field 'streaming' must be true or false, got {self.streaming!r}")
        if self.streaming and self.cell != "lstm":
            raise ConfigError(f"a streaming model is an LSTM (cell 'lstm'), got cell {self.cell!r}")

    @property
    def features(self) -> int:
        """Features per sequence element: ``[p_{tau+1}, p_tau, a_{tau-1}]``."""
        return 2 * self.obs_dim + self.act_dim

    @property
    def label(self) -> str:
        """Table 1's name, ``layers-window-hidden-dropout`` (e.g. ``4-10-128-0.1``); a GRU's carries the
        prefix ``gru-`` (``gru-4-10-128-0.1``), a streaming LSTM's ``stream-`` (``stream-4-10-128-0.1``)."""
        prefix = "stream-" if self.streaming else ("" if self.cell == "lstm" else f"{self.cell}-")
        return f"{prefix}{self.layers}-{self.window}-{self.hidden}-{self.dropout:g}"

    @classmethod
    def from_label(cls, label: str, *, default_dropout: float = 0.1, **fields) -> "LSTMConfig":
        """The configuration a Table 1 label names: ``layers-window-hidden-dropout`` (``4-10-128-0.1``) or
        ``layers-window-hidden`` (dropout ``default_dropout``, the paper's 0.1), optionally prefixed by the
        cell (``gru-4-10-128-0.1``; no prefix: LSTM) or by ``stream`` (the streaming LSTM). ``fields`` sets
        the others (``obs_dim``, ...).

        Raises:
            ConfigError: a label of another form, or values out of range, naming the label.
        """
        parts = str(label).strip().split("-")
        if parts and parts[0].lower() == "stream":
            fields = {**fields, "streaming": True}
            parts = parts[1:]
        elif parts and parts[0].lower() in CELLS:
            fields = {**fields, "cell": parts[0].lower()}
            parts = parts[1:]
        if len(parts) not in (3, 4):
            raise ConfigError(
                f"LSTM label must read layers-window-hidden[-dropout] (e.g. 4-10-128-0.1), got {label!r}"
            )
        try:
            layers, window, hidden = (int(p) for p in parts[:3])
            dropout = float(parts[3]) if len(parts) == 4 else float(default_dropout)
        except ValueError:
            raise ConfigError(
                "LSTM label must read layers-window-hidden[-dropout] with integer layers, window and hidden "
                f"and a numeric dropout (e.g. 4-10-128-0.1), got {label!r}"
            ) from None
        return cls(layers=layers, window=window, hidden=hidden, dropout=dropout, **fields)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LSTMConfig":
        """The configuration of ``d`` (a dict without ``cell``, as written before the GRU existed, is an LSTM)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigError(f"unknown LSTM config fields {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**d)


class Normalisation(NamedTuple):
    """Affine normalisation, fitted on the training split: ``x_n = (x - mean) / std``.

    Attributes:
        pos_mean, pos_std: ``(obs_dim,)``, position units (mm).
        act_mean, act_std: ``(act_dim,)``, actuation units.
    """

    pos_mean: Float[Array, "obs"]
    pos_std: Float[Array, "obs"]
    act_mean: Float[Array, "act"]
    act_std: Float[Array, "act"]

    @classmethod
    def identity(cls, obs_dim: int, act_dim: int, dtype=jnp.float32) -> "Normalisation":
        return cls(
            jnp.zeros(obs_dim, dtype), jnp.ones(obs_dim, dtype), jnp.zeros(act_dim, dtype), jnp.ones(act_dim, dtype)
        )


def compute_normalisation(positions, actions, min_std: float = 1e-6) -> Normalisation:
    """Mean and standard deviation per dimension (std floored at ``min_std``), as float32.

    Args:
        positions: ``(n, obs)``; actions: ``(n', act)``.
    """
    positions = np.asarray(positions, np.float64)
    actions = np.asarray(actions, np.float64)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Normalisation(
        f32(positions.mean(0)),
        f32(np.maximum(positions.std(0), min_std)),
        f32(actions.mean(0)),
        f32(np.maximum(actions.std(0), min_std)),
    )


class LSTMParams(NamedTuple):
    """The LSTM controller's parameters: network weights and the normalisation they were trained with.

    Attributes:
        variables: the Flax variables ``{"params": ...}`` of the network (shapes fixed by the
            ``LSTMConfig``).
        norm: the ``Normalisation`` of positions (mm) and actions fitted on the training split.
    """

    variables: Any  # flax variables {"params": ...}
    norm: Normalisation


class LSTMNet(nn.Module):
    """Stacked LSTM (Eq. 1) + linear head, on one sequence of shape ``(window, features)``.

    ``__call__(x, dropout_mask=None)``: ``dropout_mask`` of shape ``(layers - 1, window, hidden)``
    multiplies the output of every layer but the last (inverted dropout: entries ``0`` or
    ``1 / (1 - rate)``, see :func:`dropout_masks`); ``None`` at inference. Passing the mask rather
    than a key keeps the rate a traced value and draws the random bits for a whole batch at once.
    Returns the normalised action, shape ``(act_dim,)``.
    """

    hidden: int
    layers: int
    act_dim: int
    cell: str = "lstm"

    @nn.compact
    def __call__(self, x, dropout_mask=None):
        H = self.hidden
        bound = 1.0 / np.sqrt(H)
        uniform = lambda key, shape, dtype=jnp.float32: jax.random.uniform(  # noqa: E731
            key, shape, dtype, -bound, bound
        )
        if self.cell == "lstm":
            return nn.Dense(self.act_dim, name="head")(self._lstm_top(x, dropout_mask, uniform))
        h_seq = x
        for layer in range(self.layers):
            h_seq = self._gru_layer(layer, h_seq, uniform)
            if dropout_mask is not None and layer < self.layers - 1:
                h_seq = h_seq * dropout_mask[layer]
        return nn.Dense(self.act_dim, name="head")(h_seq[-1])

    def _lstm_top(self, x, dropout_mask, uniform):
        """The top layer's last hidden state of the stacked LSTM (Eq. 1), computed as a wavefront.

        Cell ``(layer l, step t)`` needs only ``(l - 1, t)`` and ``(l, t - 1)``, so the cells of one
        anti-diagonal ``l + t = s`` are independent: the window (fixed and short) is unrolled and the
        ``window + layers - 1`` waves are emitted in order, which lets XLA overlap the products of a wave's
        layers instead of running ``layers`` scans one after the other. Layer 0's input projection of all
        steps is one product; a deeper layer's input and recurrent products are one product of
        ``[h_below, h]`` with the stacked ``[w_in; w_h]``. The sigmoid is written as
        ``0.5 tanh(x / 2) + 0.5`` (the same function; one transcendental that XLA vectorises well on a
        CPU). Parameters and their names are those of a layer-by-layer ``lax.scan``, which this equals to
        float rounding (``tests/controllers/test_lstm.py``).
        """
        H, L, W = self.hidden, self.layers, x.shape[0]
        weights = []
        for layer in range(L):
            n_in = x.shape[-1] if layer == 0 else H
            w_in = self.param(f"w_in_{layer}", uniform, (n_in, 4 * H))
            w_h = self.param(f"w_h_{layer}", uniform, (H, 4 * H))
            b = self.param(f"b_{layer}", uniform, (4 * H,))
            weights.append((w_in, w_h, b))
        gates0 = x @ weights[0][0] + weights[0][2]  # (window, 4H): layer 0's input projection, all steps
        stacked = [None] + [jnp.concatenate([w_in, w_h], axis=0) for w_in, w_h, _ in weights[1:]]
        zeros = jnp.zeros((H,), gates0.dtype)
        h, c = [zeros] * L, [zeros] * L
        for s in range(W + L - 1):
            h_new, c_new = list(h), list(c)
            for layer in range(max(0, s - W + 1), min(L, s + 1)):
                t = s - layer
                if layer == 0:
                    g = gates0[t] + h[0] @ weights[0][1]
                else:
                    below = h[layer - 1]  # layer - 1 at step t, from the previous wave
                    if dropout_mask is not None:
                        below = below * dropout_mask[layer - 1, t]
                    g = jnp.concatenate([below, h[layer]]) @ stacked[layer] + weights[layer][2]
                h_new[layer], c_new[layer] = lstm_gates(g, c[layer])
            h, c = h_new, c_new
        return h[L - 1]

    def _gru_layer(self, layer: int, h_seq, uniform):
        """One GRU layer over the sequence (PyTorch's equations and gate order ``r, z, n``)::

            r = sigmoid(W_ir x + b_ir + W_hr h + b_hr)
            z = sigmoid(W_iz x + b_iz + W_hz h + b_hz)
            n = tanh(W_in x + b_in + r * (W_hn h + b_hn))
            h = (1 - z) * n + z * h
        """
        H = self.hidden
        w_in = self.param(f"w_in_{layer}", uniform, (h_seq.shape[-1], 3 * H))
        w_h = self.param(f"w_h_{layer}", uniform, (H, 3 * H))
        b = self.param(f"b_{layer}", uniform, (3 * H,))
        b_h = self.param(f"b_h_{layer}", uniform, (3 * H,))
        gates_in = h_seq @ w_in + b  # (window, 3H)

        def cell(h, g_in):
            g_h = h @ w_h + b_h
            r = jax.nn.sigmoid(g_in[:H] + g_h[:H])
            z = jax.nn.sigmoid(g_in[H : 2 * H] + g_h[H : 2 * H])
            n = jnp.tanh(g_in[2 * H :] + r * g_h[2 * H :])
            h = (1.0 - z) * n + z * h
            return h, h

        _, out = jax.lax.scan(cell, jnp.zeros((H,), gates_in.dtype), gates_in)
        return out


def dropout_masks(key, rate, batch: int, config: LSTMConfig) -> Float[Array, "batch layers_1 window hidden"]:
    """Inverted-dropout masks for a batch: ``bernoulli(1 - rate) / (1 - rate)``, shape
    ``(batch, layers - 1, window, hidden)``; ``rate`` may be traced (``0`` gives all ones)."""
    keep = 1.0 - rate
    shape = (batch, max(config.layers - 1, 0), config.window, config.hidden)
    return jax.random.bernoulli(key, keep, shape).astype(jnp.float32) / keep


def _net(config: LSTMConfig) -> LSTMNet:
    if config.cell == "lstm":  # the LSTM's module exactly as before the GRU existed
        return LSTMNet(hidden=config.hidden, layers=config.layers, act_dim=config.act_dim)
    return LSTMNet(hidden=config.hidden, layers=config.layers, act_dim=config.act_dim, cell=config.cell)


def init_lstm_params(config: LSTMConfig, key, norm: Normalisation | None = None) -> LSTMParams:
    """Randomly initialised weights for ``config`` (PyTorch-style uniform) and ``norm`` (identity default).

    Args:
        config: the network's shapes (layers, window, hidden size, observation and action sizes, cell).
        key: PRNG key of the initialisation; the same key gives the same weights.
        norm: the normalisation to store with the weights; ``None`` is the identity (zero mean, unit std).

    Returns:
        ``LSTMParams`` of an untrained network (train it with :func:`jaxsoft.train_lstm`).
    """
    x = jnp.zeros((config.window, config.features), jnp.float32)
    variables = jax.jit(_net(config).init)(key, x)  # one compiled call instead of one per parameter shape
    if norm is None:
        norm = Normalisation.identity(config.obs_dim, config.act_dim)
    return LSTMParams(variables=variables, norm=norm)


def lstm_features(norm: Normalisation, positions: Array, actions: Array) -> Float[Array, "window features"]:
    """The network input from raw histories.

    Args:
        norm: the normalisation.
        positions: ``(window + 1, obs)``, ``p_{t-W+1} ... p_t, p_{t+1}`` (mm).
        actions: ``(window, act)``, ``a_{t-W} ... a_{t-1}``.
    Returns:
        ``(window, 2 obs + act)``: rows ``[p_{tau+1}, p_tau, a_{tau-1}]`` normalised.
    """
    pn = (positions - norm.pos_mean) / norm.pos_std
    an = (actions - norm.act_mean) / norm.act_std
    return jnp.concatenate([pn[1:], pn[:-1], an], axis=-1)


def lstm_action(config: LSTMConfig, params: LSTMParams, positions: Array, actions: Array) -> Action:
    """Eq. 2 at inference (no dropout): the action for the histories, denormalised, *unclipped*.

    Args as :func:`lstm_features`. Returns ``(act_dim,)``.
    """
    x = lstm_features(params.norm, positions, actions).astype(jnp.float32)
    out = _net(config).apply(params.variables, x)
    return out * params.norm.act_std + params.norm.act_mean


class LSTMState(NamedTuple):
    """History buffers of the LSTM controller (oldest first).

    Attributes:
        pos_hist: ``(window, obs)``, the last measured positions ``p_{t-W+1} ... p_t``.
        act_hist: ``(window, act)``, the last applied actions ``a_{t-W} ... a_{t-1}``.
    """

    pos_hist: Float[Array, "window obs"]
    act_hist: Float[Array, "window act"]


@dataclasses.dataclass(frozen=True)
class LSTMController:
    """The LSTM as a controller: ``step`` feeds the stored histories and the target to the network.

    A streaming configuration (``config.streaming``) keeps the LSTM's own state instead of the histories
    (:class:`jaxsoft.controllers._lstm_stream.StreamState`) and runs one cell per layer per tick.

    Attributes:
        config: the network's ``LSTMConfig`` (static: it fixes the shapes); the weights are the
            ``LSTMParams`` passed to ``init`` and ``step``.

    Examples:
        >>> import jax, jax.numpy as jnp, jaxsoft
        >>> config = jaxsoft.LSTMConfig(layers=1, window=4, hidden=8)          # small; the paper's 4-10-128
        >>> params = jaxsoft.init_lstm_params(config, jax.random.PRNGKey(0))   # untrained: see train_lstm
        >>> lstm = jaxsoft.LSTMController(config)
        >>> state = lstm.init(params, jnp.zeros(2))                           # first measured position (mm)
        >>> state, action = lstm.step(params, state, jnp.zeros(2), jnp.array([5.0, 0.0]))
        >>> action.shape                                                      # in [-1, 1]
        (2,)
    """

    config: LSTMConfig = LSTMConfig()

    @property
    def obs_dim(self) -> int:
        return self.config.obs_dim

    @property
    def act_dim(self) -> int:
        return self.config.act_dim

    def init(self, params: LSTMParams, first_observation: Observation) -> LSTMState:
        """Position history filled with ``first_observation``, action history with zeros (a rested robot);
        a streaming model runs ``window`` such rested ticks instead."""
        if self.config.streaming:
            from ._lstm_stream import stream_init

            return stream_init(self.config, params, first_observation)
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        W = self.config.window
        return LSTMState(
            pos_hist=jnp.broadcast_to(obs.astype(dtype), (W, self.config.obs_dim)),
            act_hist=jnp.zeros((W, self.config.act_dim), dtype),
        )

    def step(
        self, params: LSTMParams, state: LSTMState, observation: Observation, target: Observation
    ) -> tuple[LSTMState, Action]:
        """Push ``p_t``, evaluate Eq. 2 with ``p_{t+1} = target``, clip to ``[-1, 1]``, push the action."""
        if self.config.streaming:
            from ._lstm_stream import stream_step

            return stream_step(self.config, params, state, observation, target)
        dtype = state.pos_hist.dtype
        pos_hist = push(state.pos_hist, jnp.asarray(observation, dtype))
        positions = jnp.concatenate([pos_hist, jnp.asarray(target, dtype)[None]], axis=0)
        a = lstm_action(self.config, params, positions, state.act_hist).astype(dtype)
        a = jnp.where(jnp.all(jnp.isfinite(a)), a, state.act_hist[-1])
        a = jnp.clip(a, -1.0, 1.0)
        return LSTMState(pos_hist=pos_hist, act_hist=push(state.act_hist, a)), a

    def observe_action(self, state: LSTMState, applied_action: Action) -> LSTMState:
        """Replace the newest stored action by the one really applied."""
        if self.config.streaming:
            return state._replace(prev_action=jnp.clip(jnp.asarray(applied_action, state.prev_action.dtype), -1, 1))
        a = jnp.clip(jnp.asarray(applied_action, state.act_hist.dtype), -1.0, 1.0)
        return state._replace(act_hist=state.act_hist.at[-1].set(a))
