"""The LSTM cell update (Eq. 1), shared by the window LSTM (:mod:`._lstm`) and the streaming one
(:mod:`._lstm_stream`): one module below both, so neither imports the other's internals."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["lstm_gates"]


def _sigmoid(x):
    """The logistic function as ``0.5 tanh(x / 2) + 0.5``."""
    return 0.5 * jnp.tanh(0.5 * x) + 0.5


def lstm_gates(g, c):
    """Eq. 1 from the gate pre-activations ``g`` (``(..., 4H)``, PyTorch order ``i, f, g, o``) and the cell
    state ``c``: returns the new ``(h, c)``. The one cell update of the window and the streaming LSTM."""
    i, f, gg, o = jnp.split(g, 4, axis=-1)
    c = _sigmoid(f) * c + _sigmoid(i) * jnp.tanh(gg)
    return _sigmoid(o) * jnp.tanh(c), c
