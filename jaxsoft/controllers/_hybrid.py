"""The hybrid controller (Eq. 5): ``a = w a_K + (1 - w) a_LSTM``.

The hybrid combines an *offline* controller (the LSTM) and an *online* one (the kinematics controller),
both following the :mod:`jaxsoft.controllers._interface` interface. Each tick both propose an action, the blend is
clipped to ``[-1, 1]`` and recorded in both sub-controllers' histories as the action applied (so the
kinematics fit sees the action the robot really received).

``w`` is a traced value of :class:`HybridParams` (built and validated by :func:`hybrid_params`), so a
sweep can ``jax.vmap`` over it. The schedule for
the paper's ablation (Table 4): from tick ``switch_step`` on (ticks counted from 0 in the state), ``w``
is 1 (kinematics only); ``switch_step=None`` (never) by default.

With ``w = 0`` the hybrid's actions equal the offline controller's exactly; with ``w = 1`` the online
controller's (in floating point: ``0 * x + y == y``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._types import Action, Array, Observation, Scalar

__all__ = ["HybridController", "HybridParams", "HybridState", "NEVER", "check_hybrid_values", "hybrid_params"]

#: ``switch_step`` value meaning "never switch" (the largest int32).
NEVER = int(np.iinfo(np.int32).max)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class HybridParams(NamedTuple):
    """Parameters of the hybrid controller (a pytree; build and validate with :func:`hybrid_params`).

    Attributes:
        offline: the offline controller's parameters (e.g. :class:`jaxsoft.LSTMParams`).
        online: the online controller's parameters (e.g. :class:`jaxsoft.KinematicsParams`).
        w: weight of the online (kinematics) action, in ``[0, 1]`` (0.1 in the paper; 0.5 for beta3).
            A scalar, or an array with a leading axis for a vmapped sweep.
        switch_step: int tick from which ``w = 1`` (ablation); ``NEVER`` by default.

    As an ``in_axes`` tree for ``jax.vmap`` the same tuple holds axes: ``HybridParams(None, None, 0, None)``
    maps over ``w`` only.
    """

    offline: Any
    online: Any
    w: Scalar = 0.1
    switch_step: Array = NEVER


def check_hybrid_values(w: Any, switch_step: Any) -> None:
    """Raise ``ParameterError`` for a concrete ``w`` outside ``[0, 1]`` (or not finite) or a concrete
    ``switch_step`` that is not a non-negative integer; traced values pass."""
    if _is_concrete(w):
        w_np = np.asarray(w, dtype=float)
        if not np.all(np.isfinite(w_np)) or np.any(w_np < 0.0) or np.any(w_np > 1.0):
            raise ParameterError(f"w (the weight of the kinematics action in Eq. 5) must be in [0, 1], got {w!r}")
    if _is_concrete(switch_step):
        s_np = np.asarray(switch_step)
        if not np.issubdtype(s_np.dtype, np.integer) or np.any(s_np < 0):
            raise ParameterError(
                f"switch_step must be a non-negative integer tick (or None for never), got {switch_step!r}"
            )


def hybrid_params(offline: Any, online: Any, w: Any = 0.1, switch_step: Any = None) -> HybridParams:
    """Validated :class:`HybridParams`: ``w`` as float32, ``switch_step`` as int32 (``None``: never).

    ``w`` and ``switch_step`` may carry a leading axis (one value per run of a vmapped batch).

    Args:
        offline: the offline controller's parameters (e.g. ``LSTMParams``).
        online: the online controller's parameters (e.g. ``KinematicsParams``).
        w: weight of the online action, in ``[0, 1]``: a scalar or an array ``(runs,)``.
        switch_step: tick from which ``w = 1`` (an int >= 0, or an int array ``(runs,)``); ``None`` never.

    Returns:
        ``HybridParams(offline, online, w, switch_step)`` with ``w`` float32 and ``switch_step`` int32
        (traced values are passed through unchanged).

    Raises:
        ParameterError: ``w`` outside ``[0, 1]`` or not finite; ``switch_step`` negative or not an integer.
    """
    switch_step = NEVER if switch_step is None else switch_step
    check_hybrid_values(w, switch_step)
    if _is_concrete(w):
        w = jnp.asarray(w, jnp.float32)
    if _is_concrete(switch_step):
        switch_step = jnp.asarray(np.asarray(switch_step), jnp.int32)
    return HybridParams(offline, online, w, switch_step)


class HybridState(NamedTuple):
    """The sub-controllers' states and the tick counter (ticks taken so far)."""

    offline: Any
    online: Any
    t: Array


@dataclasses.dataclass(frozen=True)
class HybridController:
    """Eq. 5 over any two controllers with the same ``obs_dim`` / ``act_dim``.

    Attributes:
        offline: e.g. ``LSTMController(config)``.
        online: e.g. ``KinematicsController()``.
    """

    offline: Any
    online: Any

    def __post_init__(self):
        if (self.offline.obs_dim, self.offline.act_dim) != (self.online.obs_dim, self.online.act_dim):
            raise ParameterError(
                "offline and online controllers must have equal obs_dim/act_dim, got "
                f"{(self.offline.obs_dim, self.offline.act_dim)} and {(self.online.obs_dim, self.online.act_dim)}"
            )

    obs_dim = property(lambda self: self.offline.obs_dim, doc="the sub-controllers' observation size")
    act_dim = property(lambda self: self.offline.act_dim, doc="the sub-controllers' action size")

    def init(self, params: HybridParams, first_observation: Observation) -> HybridState:
        check_hybrid_values(params.w, params.switch_step)  # concrete values only: a hand-built tuple too
        return HybridState(
            offline=self.offline.init(params.offline, first_observation),
            online=self.online.init(params.online, first_observation),
            t=jnp.zeros((), jnp.int32),
        )

    def weight(self, params: HybridParams, t: Array) -> Scalar:
        """The schedule: ``w`` before ``switch_step``, 1 from it on."""
        return jnp.where(t >= params.switch_step, jnp.ones_like(params.w), params.w)

    def step(
        self, params: HybridParams, state: HybridState, observation: Observation, target: Observation
    ) -> tuple[HybridState, Action]:
        s_off, a_off = self.offline.step(params.offline, state.offline, observation, target)
        s_on, a_on = self.online.step(params.online, state.online, observation, target)
        w = self.weight(params, state.t).astype(a_on.dtype)
        a = jnp.clip(w * a_on + (1 - w) * a_off, -1.0, 1.0)
        s_off = self.offline.observe_action(s_off, a)
        s_on = self.online.observe_action(s_on, a)
        return HybridState(offline=s_off, online=s_on, t=state.t + 1), a

    def observe_action(self, state: HybridState, applied_action: Action) -> HybridState:
        return state._replace(
            offline=self.offline.observe_action(state.offline, applied_action),
            online=self.online.observe_action(state.online, applied_action),
        )
